"""The timeline dock: keyframes of the handle targets, scrubbing, playback, onion skin."""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QPainter, QPen, QPolygonF
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QMenu,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import signals_blocked

from ebd import defaults
from ebd.project.keying import PLAY_MODES, PlayRange, next_play_frame
from ebd.solver.animation import INTERPOLATIONS

#: The interpolation box's tooltips: while it eases whole-pose keyframes, and once every
#: keyed object's keys are its own (each with its easing).
INTERPOLATION_TIP = "How the whole-pose keyframes are eased from one to the next"
KEYS_EASED_TIP = ("The keys are per handle and bone here, each with its own easing: set it "
                  "in the Curve Editor")


class KeyBar(QWidget):
    """A ruler over a key track: keyframes as diamonds on the track, the playhead as a
    line through both.

    Press or drag on the ruler to scrub, and on the track away from the diamonds; the
    playhead wins over a key under it. Drag a diamond on the track to move its
    keyframe (the playhead stays); right-click a diamond (under the playhead too) to
    delete it.
    """

    scrubbed = Signal(int)
    key_moved = Signal(int, int)  # from frame, to frame
    key_deleted = Signal(int)

    #: The ruler's height (px), over the key track.
    RULER = 16
    #: How near the playhead (px) a press takes the playhead rather than a key.
    PLAYHEAD_GRIP = 3.0
    #: How near a diamond's centre (px) a press takes its key.
    KEY_GRIP = 6.0

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMinimumHeight(self.RULER + 26)
        self.n_frames, self.frame, self.keys = defaults.FRAMES, 0, []
        self._dragging_key: int | None = None
        self._drag_to: int | None = None
        self._scrubbing = False

    def _x(self, frame: float) -> float:
        return 8 + (self.width() - 16) * frame / max(self.n_frames - 1, 1)

    def _frame_at(self, x: float) -> int:
        f = (x - 8) / max(self.width() - 16, 1) * max(self.n_frames - 1, 1)
        return int(min(max(round(f), 0), self.n_frames - 1))

    def track_y(self) -> float:
        """The key track's middle, where the diamonds are drawn."""
        return self.RULER + (self.height() - self.RULER) / 2

    def key_at(self, x: float, y: float | None = None) -> int | None:
        """The key a press at (x, y) takes: one on the track, not under the playhead
        (``y`` None: any key near ``x``, as the context menu takes it)."""
        if y is not None and (y < self.RULER or abs(x - self._x(self.frame))
                              <= self.PLAYHEAD_GRIP):
            return None
        near = [k for k in self.keys if abs(self._x(k) - x) <= self.KEY_GRIP]
        return min(near, key=lambda k: abs(self._x(k) - x)) if near else None

    def paintEvent(self, event) -> None:  # noqa: N802 - Qt API
        p = QPainter(self)
        p.setRenderHint(QPainter.Antialiasing)
        h, ruler = self.height(), self.RULER
        p.fillRect(self.rect(), QColor(40, 40, 44))
        p.fillRect(QRectF(0, 0, self.width(), ruler), QColor(56, 56, 62))
        p.setPen(QPen(QColor(110, 110, 120), 1))
        step = max(1, self.n_frames // 24)
        for f in range(0, self.n_frames, step):
            x = self._x(f)
            p.drawLine(QPointF(x, ruler - 5), QPointF(x, ruler - 1))
        keys = [self._drag_to if k == self._dragging_key and self._drag_to is not None else k
                for k in self.keys]
        y = self.track_y()
        for k in keys:
            x = self._x(k)
            diamond = QPolygonF([QPointF(x, y - 7), QPointF(x + 6, y), QPointF(x, y + 7),
                                 QPointF(x - 6, y)])
            p.setBrush(QColor(255, 200, 40) if k == self.frame else QColor(200, 160, 60))
            p.setPen(QPen(QColor(20, 20, 20), 1))
            p.drawPolygon(diamond)
        x = self._x(self.frame)
        p.setPen(QPen(QColor(80, 180, 255), 2))
        p.drawLine(QPointF(x, 0), QPointF(x, h))
        p.setBrush(QColor(80, 180, 255))
        p.drawPolygon(QPolygonF([QPointF(x - 5, 0), QPointF(x + 5, 0), QPointF(x, 7)]))
        p.setPen(QColor(220, 220, 220))
        p.drawText(QRectF(0, 0, self.width() - 4, ruler), Qt.AlignRight | Qt.AlignVCenter,
                   f"{self.frame}")

    def mousePressEvent(self, event) -> None:  # noqa: N802 - Qt API
        x, y = event.position().x(), event.position().y()
        key = self.key_at(x, None if event.button() == Qt.RightButton else y)
        if event.button() == Qt.RightButton and key is not None:
            menu = QMenu(self)
            menu.addAction(f"Delete keyframe {key}", lambda: self.key_deleted.emit(key))
            menu.exec(event.globalPosition().toPoint())
            return
        if event.button() != Qt.LeftButton:
            return
        if key is not None:
            self._dragging_key, self._drag_to = key, key
            self.update()
            return
        self._scrubbing = True
        self.scrubbed.emit(self._frame_at(x))

    def mouseMoveEvent(self, event) -> None:  # noqa: N802 - Qt API
        if not event.buttons() & Qt.LeftButton:
            return
        f = self._frame_at(event.position().x())
        if self._dragging_key is not None:
            self._drag_to = f
            self.update()
        elif self._scrubbing:
            self.scrubbed.emit(f)

    def mouseReleaseEvent(self, event) -> None:  # noqa: N802 - Qt API
        self._scrubbing = False
        if self._dragging_key is not None:
            src, dst = self._dragging_key, self._drag_to
            self._dragging_key = self._drag_to = None
            if dst is not None and dst != src:
                self.key_moved.emit(src, dst)
            self.update()


class TimelinePanel(QWidget):
    """Playback controls, keyframe buttons, timing settings and the key track."""

    frame_changed = Signal(int)
    set_key = Signal()
    delete_key = Signal()
    setting_changed = Signal(str, object)  # fps, n_frames, interpolation
    #: the playback's mode or range, changed by the user (a :class:`PlayRange`)
    play_range_changed = Signal(object)
    export = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.bar = KeyBar()
        self.play = QPushButton("Play")
        self.play.setCheckable(True)
        self.play.setToolTip("Play and pause over the range from 'in' to 'out' (P)")
        self.play_mode = QComboBox()
        self.play_mode.addItems(PLAY_MODES)
        self.play_mode.setToolTip("Loop: round and round; ping-pong: forth and back")
        self.range_in, self.range_out = QSpinBox(), QSpinBox()
        self.range_in.setPrefix("in ")
        self.range_out.setPrefix("out ")
        self.range_out.setRange(0, defaults.FRAMES - 1)
        self.range_out.setValue(defaults.FRAMES - 1)
        self._step = 1  # playing forward or (ping-pong) back
        self._play_range = PlayRange()  # the document's, as last shown or edited
        self.frame = QSpinBox()
        self.frame.setPrefix("frame ")
        self.key_button = QPushButton("Set keyframe")
        self.key_button.setToolTip("Store the current handle targets at this frame (K)")
        self.del_button = QPushButton("Delete keyframe")
        self.fps = QDoubleSpinBox()
        self.fps.setRange(1, 120)
        self.fps.setSuffix(" fps")
        self.length = QSpinBox()
        self.length.setRange(2, 10000)
        self.length.setSuffix(" frames")
        self.interp = QComboBox()
        self.interp.addItems(INTERPOLATIONS)
        self.onion = QCheckBox("Onion skin")
        self.onion.setToolTip("Outlines of the previous and next keyframes")
        self.export_button = QPushButton("Export…")
        for box in (self.range_in, self.range_out, self.frame, self.fps, self.length):
            # one change per value typed, not per digit: typing 36 frames set 3 first,
            # which dropped every key past frame 2
            box.setKeyboardTracking(False)
        row = QHBoxLayout()
        for w in (self.play, self.play_mode, self.range_in, self.range_out, self.frame,
                  self.key_button, self.del_button, QLabel("  "),
                  self.fps, self.length, self.interp, self.onion, self.export_button):
            row.addWidget(w)
        row.addStretch(1)
        col = QVBoxLayout(self)
        col.addLayout(row)
        col.addWidget(self.bar)
        self.timer = QTimer(self)
        self.timer.setTimerType(Qt.PreciseTimer)
        self.timer.timeout.connect(self.advance)
        self.play.toggled.connect(self._play)
        self.frame.valueChanged.connect(self.set_frame)
        self.bar.scrubbed.connect(self.set_frame)
        self.key_button.clicked.connect(self.set_key)
        self.del_button.clicked.connect(self.delete_key)
        self.export_button.clicked.connect(self.export)
        self.fps.valueChanged.connect(lambda v: self.setting_changed.emit("fps", float(v)))
        self.length.valueChanged.connect(lambda v: self.setting_changed.emit("n_frames", int(v)))
        self.interp.currentTextChanged.connect(
            lambda v: self.setting_changed.emit("interpolation", v))
        self.play_mode.currentTextChanged.connect(self._play_range_edited)
        self.range_in.valueChanged.connect(self._play_range_edited)
        self.range_out.valueChanged.connect(self._play_range_edited)

    def set_frame(self, f: int) -> None:
        """Move the playhead (scrub)."""
        f = int(min(max(f, 0), self.bar.n_frames - 1))
        with signals_blocked(self.frame):
            self.frame.setValue(f)
        self.bar.frame = f
        self.bar.update()
        self.frame_changed.emit(f)

    def start_over(self, play_range: PlayRange, n_frames: int) -> None:
        """A new document's timeline of ``n_frames``: paused at the frame it was saved at,
        playing by its ``play_range``; nothing emitted (the document's own pose, the pose
        at that frame when it was saved, stays as it was opened)."""
        with signals_blocked(self.play, self.frame):
            self.play.setChecked(False)
            self._play(False)
            self.frame.setRange(0, n_frames - 1)
        self.show_play_range(play_range, n_frames)
        self._step = 1
        self.show_playhead(min(play_range.frame, n_frames - 1))

    def show_playhead(self, frame: int) -> None:
        """Put the playhead at ``frame`` without emitting (the document's pose is already
        the one to show there), its Delete Keyframe button as that frame's keys say."""
        with signals_blocked(self.frame):
            self.frame.setRange(0, max(self.frame.maximum(), frame))
            self.frame.setValue(frame)
        self.bar.frame = frame
        self.del_button.setEnabled(frame in self.bar.keys)
        self.bar.update()

    def show_play_range(self, play_range: PlayRange, n_frames: int) -> None:
        """Show the document's ``play_range`` in a timeline of ``n_frames``, emitting
        nothing."""
        self._play_range = play_range
        first, last = play_range.bounds(n_frames)
        with signals_blocked(self.play_mode, self.range_in, self.range_out):
            self.play_mode.setCurrentText(play_range.mode)
            for box in (self.range_in, self.range_out):
                box.setRange(0, n_frames - 1)
            self.range_in.setValue(first)
            self.range_out.setValue(last)

    def _play_range_edited(self, *_) -> None:
        first, last = sorted((self.range_in.value(), self.range_out.value()))
        self._play_range = PlayRange(self.play_mode.currentText(), first,
                                     None if last == self.range_out.maximum() else last)
        self.play_range_changed.emit(self._play_range)

    def _play(self, on: bool) -> None:
        self.play.setText("Pause" if on else "Play")
        if on:
            self.timer.start(int(round(1000 / self.fps.value())))
        else:
            self.timer.stop()

    def play_range(self, n_frames: int) -> tuple[int, int, str]:
        """The first and last frames playback goes over, within ``n_frames``, and its mode
        (loop, ping-pong)."""
        first, last = sorted((self.range_in.value(), self.range_out.value()))
        last = min(last, n_frames - 1)
        return min(first, last), last, self.play_mode.currentText()

    def advance(self) -> None:
        """The next frame of playback over the range, by the play mode."""
        frame, self._step = next_play_frame(self.bar.frame, self._step,
                                            *self.play_range(self.bar.n_frames))
        self.set_frame(frame)

    def show_state(self, s) -> None:
        """Show the document's timeline settings and keys without emitting changes (and
        without repainting when they did not change: a slider step changes the state)."""
        keys = sorted({f for f, _ in s.keyframes} | {k.frame for k in s.objects[s.active].keys})
        # the one interpolation eases whole-pose keyframes only: keys of their own (every
        # object's, once keyed per channel) each have their own easing
        whole_pose = any(o.keyframes for o in s.objects) or not any(o.keys for o in s.objects)
        self.interp.setEnabled(whole_pose)
        self.interp.setToolTip(INTERPOLATION_TIP if whole_pose else KEYS_EASED_TIP)
        shown = (self.fps.value(), self.length.value(), self.interp.currentText(),
                 self.bar.n_frames, self.bar.keys, self.del_button.isEnabled())
        if shown == (s.fps, s.n_frames, s.interpolation, s.n_frames, keys,
                     self.bar.frame in keys) and self.bar.frame < s.n_frames:
            return
        with signals_blocked(self.fps, self.length, self.interp, self.frame):
            self.fps.setValue(s.fps)
            self.length.setValue(s.n_frames)
            self.interp.setCurrentText(s.interpolation)
            self.frame.setRange(0, s.n_frames - 1)
        self.show_play_range(self._play_range, s.n_frames)  # within the new length
        self.bar.n_frames = s.n_frames
        self.bar.keys = keys
        self.bar.frame = min(self.bar.frame, s.n_frames - 1)
        self.del_button.setEnabled(self.bar.frame in self.bar.keys)
        if self.timer.isActive():
            self.timer.setInterval(int(round(1000 / s.fps)))
        self.bar.update()
