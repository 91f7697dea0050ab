"""The curve editor: the selected key's easing to the next key, as progress over time
between the two keys, with its type chosen from a list and, for a Bezier, its two control
handles dragged.

A handle's time (x) is kept in [0, 1], so the curve runs forward in time; its value (y)
may overshoot within :data:`ebd.project.easing.MAX_OVERSHOOT`. A drag shows the curve as
it goes and emits :attr:`CurveEditor.changed` once, at the release (one undo step).
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtWidgets import QComboBox, QHBoxLayout, QLabel, QVBoxLayout, QWidget

from ebd.project.easing import EASINGS, MAX_OVERSHOOT, Easing, bezier_controls, progress

#: The Bezier a key gets when it is made one from a step or Catmull-Rom.
DEFAULT_CURVE = (1 / 3, 0.0, 2 / 3, 1.0)
#: The times (0..1 of a key's span) the curve is drawn at.
CURVE_TIMES = np.linspace(0.0, 1.0, 121)


def as_bezier(easing: Easing) -> tuple[float, float, float, float]:
    """An easing's shape as a Bezier's control points (the default for step and
    Catmull-Rom, which have none of their own)."""
    if easing.kind in ("step", "catmull-rom"):
        return DEFAULT_CURVE
    x1, y1, x2, y2 = bezier_controls(easing, 0.0, 1.0)
    return (float(x1), float(y1), float(x2), float(y2))


def clamp_handle(x: float, y: float) -> tuple[float, float]:
    """A control handle kept forward in time and within the overshoot allowed."""
    return (float(np.clip(x, 0.0, 1.0)),
            float(np.clip(y, -MAX_OVERSHOOT, 1.0 + MAX_OVERSHOOT)))


class CurvePlot(pg.PlotWidget):
    """The plot: the easing curve and, for a Bezier, its handles, dragged with the
    mouse."""

    dragged = Signal()  # a handle moved (the curve follows)
    released = Signal()  # a drag ended

    #: How near (px) a press takes a handle.
    GRIP = 10.0

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMenuEnabled(False)
        self.setMouseEnabled(x=False, y=False)
        self.hideButtons()
        self.setXRange(0, 1, padding=0.05)
        self.setYRange(-0.1, 1.1, padding=0.05)
        self.setLabel("bottom", "time to the next key")
        self.setLabel("left", "progress")
        self.showGrid(x=True, y=True, alpha=0.2)
        self.curve_item = self.plot([], [], pen=pg.mkPen((240, 200, 80), width=2))
        self.arms = self.plot([], [], pen=pg.mkPen((200, 200, 200), width=1,
                                                   style=Qt.DashLine), connect="pairs")
        self.knobs = pg.ScatterPlotItem(size=11, brush=pg.mkBrush(230, 110, 200),
                                        pen=pg.mkPen("w"))
        self.addItem(self.knobs)
        self.easing = Easing()
        self.handles: list[tuple[float, float]] = []
        self.span: np.ndarray | None = None  # a Catmull-Rom span's progress at CURVE_TIMES
        self._held: int | None = None

    def show_easing(self, easing: Easing | None, span: np.ndarray | None = None,
                    keep_range: bool = False) -> None:
        """Show ``easing``; a Catmull-Rom key's curve is its ``span`` (its progress at
        :data:`CURVE_TIMES`, which the keys around it shape), a straight line without.
        ``keep_range``: the same key again (after a handle's drag), its progress axis kept
        where it still holds the curve, so the other handle stays where it was."""
        self.easing = easing or Easing()
        self.span = span if self.easing.kind == "catmull-rom" else None
        curve = self.easing.curve
        self.handles = [] if curve is None else [(curve[0], curve[1]), (curve[2], curve[3])]
        ys = [0.0, 1.0] + [y for _, y in self.handles]  # a drag keeps the range it began in
        if self.span is not None:
            ys += [float(self.span.min()), float(self.span.max())]
        low, high = self.plotItem.vb.viewRange()[1]
        if not (keep_range and low <= min(ys) - 0.1 and max(ys) + 0.1 <= high):
            self.setYRange(min(ys) - 0.1, max(ys) + 0.1, padding=0.05)
        self._redraw()

    def current(self) -> Easing:
        if self.easing.kind != "bezier":
            return self.easing
        (x1, y1), (x2, y2) = self.handles
        return Easing("bezier", (x1, y1, x2, y2))

    def _redraw(self) -> None:
        easing = self.current()
        if easing.kind == "step":
            xs, ys = np.array([0.0, 1.0, 1.0]), np.array([0.0, 0.0, 1.0])
        elif self.span is not None:
            xs, ys = CURVE_TIMES, self.span
        else:
            xs, ys = CURVE_TIMES, np.array([progress(easing, float(v)) for v in CURVE_TIMES])
        self.curve_item.setData(xs, ys)
        if self.handles:
            (x1, y1), (x2, y2) = self.handles
            self.arms.setData([0.0, x1, 1.0, x2], [0.0, y1, 1.0, y2])
            self.knobs.setData([x1, x2], [y1, y2])
        else:
            self.arms.setData([], [])
            self.knobs.setData([], [])

    def handle_pos(self, i: int) -> QPointF:
        """Where handle ``i`` is on the widget (its viewport's coordinates)."""
        scene = self.plotItem.vb.mapViewToScene(QPointF(*self.handles[i]))
        return QPointF(self.mapFromScene(scene))

    def _at(self, pos) -> tuple[float, float]:
        view = self.plotItem.vb.mapSceneToView(self.mapToScene(pos.toPoint()))
        return view.x(), view.y()

    def mousePressEvent(self, event) -> None:  # noqa: N802 - Qt API
        pos = event.position()
        near = [i for i in range(len(self.handles))
                if (self.handle_pos(i) - pos).manhattanLength() <= self.GRIP]
        if event.button() == Qt.LeftButton and near:
            self._held = near[0]
            return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self._held is None:
            super().mouseMoveEvent(event)
            return
        self.handles[self._held] = clamp_handle(*self._at(event.position()))
        self._redraw()
        self.dragged.emit()

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt API
        if self._held is None:
            super().mouseReleaseEvent(event)
            return
        self._held = None
        self.released.emit()


class CurveEditor(QWidget):
    """The easing list over the plot, for the key the dope sheet selected."""

    changed = Signal(object)  # the key's new Easing

    def __init__(self, parent=None):
        super().__init__(parent)
        self.kind = QComboBox()
        self.kind.addItems(EASINGS)
        self.kind.setToolTip("How the value runs from this key to the next")
        self.info = QLabel("Select a key in the dope sheet")
        self.plot = CurvePlot()
        self.plot.setMinimumSize(120, 40)  # small screens: the dock may get little room
        row = QHBoxLayout()
        row.addWidget(self.kind)
        row.addWidget(self.info, 1)
        col = QVBoxLayout(self)
        col.setContentsMargins(2, 2, 2, 2)
        col.addLayout(row)
        col.addWidget(self.plot, 1)
        self.kind.activated.connect(self._kind_chosen)
        self.plot.released.connect(lambda: self.changed.emit(self.plot.current()))
        self.show_key(None, "")

    def show_key(self, easing: Easing | None, text: str, span: np.ndarray | None = None
                 ) -> None:
        """Show a key's easing (None: no key selected), a Catmull-Rom one as its ``span``
        (:meth:`CurvePlot.show_easing`)."""
        self.kind.setEnabled(easing is not None)
        self.plot.setEnabled(easing is not None)
        if easing is not None:
            self.kind.setCurrentText(easing.kind)
        same = easing is not None and text == self.info.text()
        self.info.setText(text or "Select a key in the dope sheet")
        self.plot.show_easing(easing, span, keep_range=same)

    def _kind_chosen(self, index: int) -> None:
        kind = EASINGS[index]
        if kind == "bezier":
            easing = Easing("bezier", as_bezier(self.plot.current()))
        else:
            easing = Easing(kind)
        self.plot.show_easing(easing)
        self.changed.emit(easing)
