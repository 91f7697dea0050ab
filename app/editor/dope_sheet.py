"""The dope sheet: one row per handle, pinned angle and bone of every object (under a row
naming the object, where there are several), its keys as marks over the frames.

Click a key to select it (Shift adds or removes it), drag on empty rows for a box
selection, drag a selected key to move the selection in time; Delete deletes the
selected keys, Ctrl+C and Ctrl+V copy them and paste them at the playhead. A press on
the ruler scrubs; the ruler stays at the top of the rows in view, and under it the
heading of the object whose rows are in view. The widget only shows
and selects: the edits are signals, which the rig controller (:mod:`ebd.editor.rig`)
makes undo steps of.
"""
from __future__ import annotations

from PySide6.QtCore import QEvent, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QKeySequence, QPainter, QPen, QPolygonF
from PySide6.QtWidgets import QSizePolicy, QToolTip, QWidget

from ebd.project.keying import KeyId

#: The standard keys the sheet takes before the window's shortcuts.
SHEET_KEYS = (QKeySequence.Copy, QKeySequence.Paste, QKeySequence.SelectAll)
#: Mark colours by easing (the fill of a key's diamond).
EASING_COLOURS = {"step": (150, 150, 150), "linear": (200, 160, 60), "ease-in": (90, 190, 120),
                  "ease-out": (90, 160, 220), "ease-in-out": (120, 200, 200),
                  "bezier": (230, 110, 200), "catmull-rom": (240, 130, 70)}


class DopeSheet(QWidget):
    """Rows of keys: ``rows`` (label, channel; None for a heading), ``keys`` channel ->
    {frame: easing}."""

    scrubbed = Signal(int)
    moved = Signal(int)  # the selection, by frames
    delete_requested = Signal()
    copy_requested = Signal()
    paste_requested = Signal()
    selection_changed = Signal()

    LABELS, RULER, ROW = 96, 18, 20
    #: How near a mark's centre (px) a press takes its key.
    GRIP = 6.0

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setFocusPolicy(Qt.StrongFocus)
        self.setMinimumSize(320, 120)
        self.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Expanding)
        self.rows: list[tuple[str, tuple]] = []
        self.keys: dict[tuple, dict[int, str]] = {}
        self.n_frames, self.frame = 2, 0
        self.selected: set[KeyId] = set()
        self._press: QPointF | None = None
        self._band: QRectF | None = None
        self._drag_from: int | None = None  # the frame a move started at
        self._drag_by = 0

    # --- geometry -----------------------------------------------------------------
    def x_of(self, frame: float) -> float:
        span = max(self.width() - self.LABELS - 16, 1)
        return self.LABELS + 8 + span * frame / max(self.n_frames - 1, 1)

    def frame_at(self, x: float) -> int:
        span = max(self.width() - self.LABELS - 16, 1)
        f = (x - self.LABELS - 8) / span * max(self.n_frames - 1, 1)
        return int(min(max(round(f), 0), self.n_frames - 1))

    def ruler_top(self) -> float:
        """Where the frame ruler is drawn: at the top of the part of the sheet in view, so
        that it stays in sight as the rows scroll."""
        return float(self.visibleRegion().boundingRect().top())

    def in_ruler(self, pos: QPointF) -> bool:
        top = self.ruler_top()
        return top <= pos.y() < top + self.RULER

    def sticky_heading(self) -> tuple[int, float] | None:
        """The heading kept in sight under the ruler as its object's rows scroll, and its
        top: (row, y), pushed up by the next heading as that one arrives; None at the top."""
        under = self.ruler_top() + self.RULER
        if under <= self.RULER:
            return None
        first = self.row_at(under)
        headings = [r for r, (_, c) in enumerate(self.rows) if c is None]
        above = [r for r in headings if r <= first]
        if not above:
            return None
        below = [r for r in headings if r > first]
        y = under if not below else min(under, self.RULER + self.ROW * (below[0] - 1))
        return above[-1], y

    def in_heading(self, pos: QPointF) -> bool:
        """Whether ``pos`` is on the heading kept under the ruler."""
        sticky = self.sticky_heading()
        return sticky is not None and sticky[1] <= pos.y() < sticky[1] + self.ROW

    def y_of(self, row: int) -> float:
        return self.RULER + self.ROW * (row + 0.5)

    def key_point(self, key: KeyId) -> QPointF:
        """Where the mark of ``key`` is drawn (widget coordinates)."""
        row = [c for _, c in self.rows].index(key[0])
        return QPointF(self.x_of(key[1]), self.y_of(row))

    def row_at(self, y: float) -> int:
        """The row at height ``y`` (out of range above or below the rows)."""
        return int((y - self.RULER) // self.ROW)

    def key_under(self, pos: QPointF) -> KeyId | None:
        row = self.row_at(pos.y())
        if (not 0 <= row < len(self.rows) or pos.x() < self.LABELS or self.in_ruler(pos)
                or self.in_heading(pos)):
            return None
        channel = self.rows[row][1]
        near = [f for f in self.keys.get(channel, {})
                if abs(self.x_of(f) - pos.x()) <= self.GRIP]
        return (channel, min(near, key=lambda f: abs(self.x_of(f) - pos.x()))) if near else None

    def keys_in(self, rect: QRectF) -> set[KeyId]:
        out = set()
        for row, (_, channel) in enumerate(self.rows):
            for f in self.keys.get(channel, {}):
                if rect.contains(QPointF(self.x_of(f), self.y_of(row))):
                    out.add((channel, f))
        return out

    # --- contents -------------------------------------------------------------------
    def show_keys(self, rows: list[tuple[str, tuple]], keys: dict[tuple, dict[int, str]],
                  n_frames: int, frame: int) -> None:
        """Show these rows and keys (the selection keeps the keys still there)."""
        self.rows, self.keys, self.n_frames, self.frame = rows, keys, n_frames, frame
        held = {k for k in self.selected if k[1] in keys.get(k[0], {})}
        if held != self.selected:
            self.selected = held
            self.selection_changed.emit()
        self.setMinimumHeight(self.RULER + self.ROW * len(rows) + 4)
        self.update()

    def select(self, keys: set[KeyId]) -> None:
        if keys != self.selected:
            self.selected = set(keys)
            self.selection_changed.emit()
        self.update()

    # --- painting ---------------------------------------------------------------------
    def paintEvent(self, event) -> None:  # noqa: N802 - Qt API
        p = QPainter(self)
        p.setRenderHint(QPainter.Antialiasing)
        w, h = self.width(), self.height()
        p.fillRect(self.rect(), QColor(40, 40, 44))
        for row, (label, channel) in enumerate(self.rows):
            self._draw_label(p, label, self.RULER + self.ROW * row, channel is None, row % 2)
            for f, easing in self.keys.get(channel, {}).items():
                shown = f + self._drag_by if (channel, f) in self.selected else f
                x, y = self.x_of(shown), self.y_of(row)
                mark = QPolygonF([QPointF(x, y - 6), QPointF(x + 5, y), QPointF(x, y + 6),
                                  QPointF(x - 5, y)])
                chosen = (channel, f) in self.selected
                p.setBrush(QColor(255, 240, 90) if chosen
                           else QColor(*EASING_COLOURS.get(easing, (200, 160, 60))))
                p.setPen(QPen(QColor(255, 255, 255) if chosen else QColor(20, 20, 20), 1))
                p.drawPolygon(mark)
        sticky = self.sticky_heading()
        if sticky is not None:  # the heading of the rows in view, over those under it
            self._draw_label(p, self.rows[sticky[0]][0], sticky[1], True)
        top = self.ruler_top()  # over the rows scrolled under it
        p.fillRect(QRectF(0, top, w, self.RULER), QColor(56, 56, 62))
        step = max(1, self.n_frames // 24)
        p.setPen(QPen(QColor(110, 110, 120), 1))
        for f in range(0, self.n_frames, step):
            x = self.x_of(f)
            p.drawLine(QPointF(x, top + self.RULER - 5), QPointF(x, top + self.RULER - 1))
            if f % (step * 4) == 0:
                p.drawText(QPointF(x + 2, top + self.RULER - 6), str(f))
        x = self.x_of(self.frame)
        p.setPen(QPen(QColor(80, 180, 255), 2))
        p.drawLine(QPointF(x, 0), QPointF(x, h))
        if self._band is not None:
            p.setBrush(QColor(80, 180, 255, 40))
            p.setPen(QPen(QColor(80, 180, 255), 1, Qt.DashLine))
            p.drawRect(self._band)
        p.end()

    def _draw_label(self, p: QPainter, label: str, top: float, heading: bool,
                    shaded: bool = False) -> None:
        """A row's band from ``top`` and its label, elided: a heading's (an object's), or
        a channel's, ``shaded`` on every other row."""
        if heading or shaded:
            p.fillRect(QRectF(0, top, self.width(), self.ROW),
                       QColor(64, 64, 76) if heading else QColor(46, 46, 52))
        p.setPen(QColor(240, 240, 240) if heading else QColor(210, 210, 210))
        shown = p.fontMetrics().elidedText(label, Qt.ElideRight, self.LABELS - 8)
        p.drawText(QRectF(6, top, self.LABELS - 8, self.ROW), Qt.AlignVCenter, shown)

    # --- input ------------------------------------------------------------------------
    def mousePressEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.button() != Qt.LeftButton:
            return
        pos = event.position()
        if self.in_ruler(pos):
            self.scrubbed.emit(self.frame_at(pos.x()))
            return
        key = self.key_under(pos)
        shift = bool(event.modifiers() & Qt.ShiftModifier)
        if key is not None:
            if shift:
                self.select(self.selected ^ {key})
            elif key not in self.selected:
                self.select({key})
            if key in self.selected:
                self._drag_from, self._drag_by = key[1], 0
            return
        self._press = pos
        self._band = QRectF(pos, pos)
        if not shift:
            self.select(set())

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt API
        if not event.buttons() & Qt.LeftButton:
            return
        pos = event.position()
        if self.in_ruler(pos) and self._press is None and self._drag_from is None:
            self.scrubbed.emit(self.frame_at(pos.x()))
        elif self._drag_from is not None:
            self._drag_by = self.frame_at(pos.x()) - self._drag_from
            self.update()
        elif self._press is not None:
            self._band = QRectF(self._press, pos).normalized()
            self.update()

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.button() != Qt.LeftButton:
            return
        if self._drag_from is not None:
            by, self._drag_from, self._drag_by = self._drag_by, None, 0
            if by:
                self.moved.emit(by)
        elif self._band is not None:
            self.select(self.selected | self.keys_in(self._band))
        self._press = self._band = None
        self.update()

    def event(self, event) -> bool:  # noqa: D401 - Qt API
        """Take Delete and Ctrl+C, V and A before the window's shortcuts (Delete deletes
        the selected handles there); a row's whole name as the tooltip of its label."""
        if event.type() == QEvent.ToolTip:
            row = self.row_at(event.pos().y())
            if self.in_heading(QPointF(event.pos())):
                row = self.sticky_heading()[0]
            if event.pos().x() < self.LABELS and 0 <= row < len(self.rows):
                QToolTip.showText(event.globalPos(), self.rows[row][0], self)
            else:
                QToolTip.hideText()
            return True
        if event.type() == QEvent.ShortcutOverride and (
                event.key() in (Qt.Key_Delete, Qt.Key_Backspace)
                or any(event.matches(k) for k in SHEET_KEYS)):
            event.accept()
            return True
        return super().event(event)

    def keyPressEvent(self, event) -> None:  # noqa: N802 - Qt API
        """Delete, Copy, Paste and Select All of keys; the exact keys only (Ctrl+Shift+C
        and V are the window's Copy and Paste Pose)."""
        if event.key() in (Qt.Key_Delete, Qt.Key_Backspace):
            self.delete_requested.emit()  # with none selected, it says how to select
        elif event.matches(QKeySequence.Copy):
            self.copy_requested.emit()
        elif event.matches(QKeySequence.Paste):
            self.paste_requested.emit()
        elif event.matches(QKeySequence.SelectAll):
            self.select({(c, f) for c, fs in self.keys.items() for f in fs})
        else:
            super().keyPressEvent(event)
