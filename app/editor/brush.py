"""The brush: paints the resize masks with the mouse or a pen (pressure, eraser end)."""
from __future__ import annotations

import moderngl
import numpy as np
from PySide6.QtCore import QEvent, Qt
from PySide6.QtGui import QPointingDevice

from ebd.editor.tools import Tool, ToolHost, colours
from ebd.project.picking import paint_segment, rest_point

#: What a pen's pressure may scale: the brush's radius, or its strength.
PRESSURES = ("radius", "strength")

class BrushTool(Tool):
    """Paint a resize mask (left button, or a pen) or erase it (right button, or the pen's
    eraser end), feathered by the hardness, over the live result: a point on the resized
    picture paints the image point the grid shows there. A pen's pressure scales the
    radius or the strength (:attr:`pressure`). Escape puts the brush down."""

    #: The least pressure counted: the lightest touch still paints a thin, faint line.
    MIN_PRESSURE = 0.05

    def __init__(self, editor: ToolHost):
        super().__init__(editor)
        self.radius = 24.0
        self.hardness = 0.5
        self.paints = "protect"  # the mask painted (ebd.edits.MASKS)
        self.pressure = PRESSURES[0]  # what a pen's pressure scales
        self.cursor: np.ndarray | None = None
        self._value: bool | None = None
        self._pen = False  # the stroke is a pen's
        self._stroke_radius = self.radius  # the radius painted last
        self._mask: np.ndarray | None = None
        self._last: np.ndarray | None = None
        self._before = None

    def press(self, p, event) -> None:
        if event.button() in (Qt.LeftButton, Qt.RightButton) and self._value is None:
            self._begin(p, event.button() == Qt.LeftButton)

    def move(self, p, event) -> None:
        self.cursor = p
        if self._value is not None and not self._pen:
            self._paint_to(p, self.radius, 1.0)
        self.canvas.update()

    def release(self, p, event) -> None:
        if self._value is not None and not self._pen:
            self._end()

    def tablet(self, p, event) -> bool:
        """A pen's stroke: the tip paints and the eraser end erases, the pressure scaling
        the radius or the strength. False leaves the event to come again as a mouse's
        (a barrel button, or a pen over the canvas)."""
        kind = event.type()
        if kind == QEvent.TabletPress and event.button() == Qt.LeftButton:
            if self._value is not None:
                return True  # a mouse stroke goes on
            self._pen = True
            eraser = event.pointerType() == QPointingDevice.PointerType.Eraser
            self._begin(p, not eraser, *self._pressed(event.pressure()))
            return True
        if not self._pen:
            return False
        if kind == QEvent.TabletMove:
            self.cursor = p
            self._paint_to(p, *self._pressed(event.pressure()))
            self.canvas.update()
        elif kind == QEvent.TabletRelease:
            self._pen = False
            self._end()
        return True

    def _pressed(self, pressure: float) -> tuple[float, float]:
        """The radius and strength a pen paints with at ``pressure`` (0-1)."""
        pressure = float(np.clip(pressure, self.MIN_PRESSURE, 1.0))
        if self.pressure == "radius":
            return self.radius * pressure, 1.0
        return self.radius, pressure

    def key(self, event) -> bool:
        if event.key() == Qt.Key_Escape and self._value is None:
            self.editor.set_tool("none")
            return True
        return False

    def _image_point(self, p) -> np.ndarray:
        """The image point under ``p``: where the shown grid takes it from (the point
        itself while the source image is shown), clipped to the grid."""
        c = self.canvas
        p = np.asarray(p, float)
        if c.mesh is None or c.vertices is None or not c.output_size:
            return p
        w, h = c.output_size
        q = rest_point(np.clip(p, 0, [w - 1e-6, h - 1e-6]), c.vertices, c.mesh.triangles,
                       c.mesh.rest)
        return p if q is None else q

    def _begin(self, p, value: bool, radius: float | None = None,
               strength: float = 1.0) -> None:
        """Start a stroke that paints (``value``) or erases, with a first dab at ``p``."""
        self._before = self.doc.snapshot()
        self._mask = self.doc.state.mask_to_paint(self.doc.size, self.paints)
        self._value = value
        self._last = self._image_point(p)
        self._stamp(self._last, self._last, self.radius if radius is None else radius, strength)

    def _paint_to(self, p, radius: float, strength: float) -> None:
        q = self._image_point(p)
        self._stamp(self._last, q, radius, strength)
        self._last = q

    def _end(self) -> None:
        erase = not self._value
        self._value = self._mask = None
        self._stroke_radius = self.radius
        self.doc.commit(self._before, "Erase protection" if erase else "Paint protection")

    def _stamp(self, a, b, radius: float, strength: float) -> None:
        """Paint the segment a-b at ``radius`` and ``strength``, and show the mask."""
        paint_segment(self._mask, a, b, radius, self._value, self.hardness, strength)
        self._stroke_radius = radius
        s = self.doc.state
        s.masks_changed()
        self.canvas.set_mask(s.protect, s.keep)

    def overlays(self) -> list:
        if self.cursor is None:
            return []
        a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        radius = self._stroke_radius if self._pen else self.radius
        ring = self.cursor + radius * np.stack([np.cos(a), np.sin(a)], axis=1)
        return [(ring, colours((1, 1, 1, 0.9), len(ring)), moderngl.LINE_LOOP, 1.0)]
