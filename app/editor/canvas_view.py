"""The canvas's view: the zoom and the offset that take scene pixels to the window's."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF


class ViewTransform:
    """The view of a canvas (a mixin of :class:`ebd.editor.canvas.Canvas`, whose ``zoom``
    and ``offset`` it keeps): fit, zoom about a point, and scene and window
    coordinates."""

    def scene_size(self) -> tuple[float, float]:
        if self.mode == "resize" and self.output_size:
            return self.output_size
        if self.image is None:
            return (1.0, 1.0)
        return (self.image.shape[1], self.image.shape[0])

    def display_scale(self, size: tuple[float, float]) -> float:
        """The zoom (device pixels per scene pixel) at which :meth:`fit` shows a scene of
        ``size`` (W, H)."""
        return self._fit_zoom(size) * self.devicePixelRatio()

    def _fit_zoom(self, size: tuple[float, float]) -> float:
        w, h = max(self.width(), 1), max(self.height(), 1)
        return 0.95 * min(w / size[0], h / size[1])

    def fit(self) -> None:
        """Fit the scene into the window (and again whenever the window is resized, until
        the view is zoomed or panned)."""
        sw, sh = self.scene_size()
        w, h = max(self.width(), 1), max(self.height(), 1)
        self.zoom = self._fit_zoom((sw, sh))
        self.offset = np.array([(w - sw * self.zoom) / 2, (h - sh * self.zoom) / 2])
        self._fitted_view = (self.zoom, self.offset.copy())
        self.update()

    def fitted(self) -> bool:
        """Whether the view is still the one :meth:`fit` made."""
        view = getattr(self, "_fitted_view", None)
        return view is not None and view[0] == self.zoom and np.array_equal(view[1], self.offset)

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        refit = self.fitted()
        super().resizeEvent(event)
        if refit:
            self.fit()

    def zoom_by(self, factor: float, about: QPointF | None = None) -> None:
        """Zoom by ``factor`` keeping the scene point under ``about`` (widget px) fixed."""
        about = about or QPointF(self.width() / 2, self.height() / 2)
        p = np.array([about.x(), about.y()])
        new_zoom = float(np.clip(self.zoom * factor, 0.02, 64.0))
        self.offset = p - (p - self.offset) * (new_zoom / self.zoom)
        self.zoom = new_zoom
        self.update()

    def to_scene(self, pos: QPointF) -> np.ndarray:
        return (np.array([pos.x(), pos.y()]) - self.offset) / self.zoom

    def to_widget(self, p: np.ndarray) -> np.ndarray:
        return np.asarray(p) * self.zoom + self.offset

    def view_rect(self) -> tuple[float, float, float, float]:
        """The part of the scene in view (x0, y0, x1, y1, scene pixels)."""
        x0, y0 = self.to_scene(QPointF(0, 0))
        x1, y1 = self.to_scene(QPointF(self.width(), self.height()))
        return (x0, y0, x1, y1)

    def pick_radius(self) -> float:
        """Eight screen pixels in scene units."""
        return 8.0 / self.zoom
