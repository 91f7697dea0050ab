"""The selected bone's angle limits in the deformation panel: shown for the bone tool's
selected bone and set there as one undo step (:func:`ebd.project.rigging.set_limits`).
Turning the bone, dragging its chain by inverse kinematics and pasting a pose then keep
its angle within them."""
from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QGridLayout, QLabel, QWidget
from superqt.utils import signals_blocked

from ebd.editor.host import EditorWindow
from ebd.project import rigging
from ebd.solver.limits import MAX_ANGLE

#: The span offered around the bone's angle when limits are first turned on (degrees).
FIRST_SPAN = 90.0


class BoneLimitsField(QWidget):
    """Whether the selected bone's angle is limited, and its min and max (degrees,
    counter-clockwise on screen, relative to its parent)."""

    #: the limits set by the user: (min, max), or None (no limits)
    changed = Signal(object)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.limited = QCheckBox("Limited")
        self.limited.setToolTip("Keep the selected bone's angle between a min and a max "
                                "while it is turned or its chain is dragged")
        self.low, self.high = QDoubleSpinBox(), QDoubleSpinBox()
        for box, name in ((self.low, "min"), (self.high, "max")):
            box.setRange(-MAX_ANGLE, MAX_ANGLE)
            box.setDecimals(1)
            box.setSuffix("\u00b0")
            box.setKeyboardTracking(False)  # one change per value typed, not per digit
            box.setToolTip(f"The selected bone's {name}imum angle, relative to its parent")
        # a box reports its own limit; the other keeps its exact value (the boxes round)
        self.low.valueChanged.connect(lambda v: self._report(0, float(v)))
        self.high.valueChanged.connect(lambda v: self._report(1, float(v)))
        self._shown: tuple[float, float]  # the limits shown, exact (set by show_limits)
        grid = QGridLayout(self)  # two rows: the panel is narrow
        grid.setContentsMargins(0, 0, 0, 0)
        grid.addWidget(self.limited, 0, 0, 1, 3)
        grid.addWidget(self.low, 1, 0)
        grid.addWidget(QLabel("to"), 1, 1)
        grid.addWidget(self.high, 1, 2)
        grid.setColumnStretch(0, 1)
        grid.setColumnStretch(2, 1)
        self.limited.toggled.connect(lambda on: self._report())
        self.show_limits(None, 0.0, False)

    def show_limits(self, limits: tuple[float, float] | None, angle: float,
                    enabled: bool) -> None:
        """Show a bone's limits (None: none, offered around its ``angle``) without
        reporting them; ``enabled``: a bone is selected."""
        low, high = self._shown = limits or (angle - FIRST_SPAN, angle + FIRST_SPAN)
        with signals_blocked(self.limited), signals_blocked(self.low), \
                signals_blocked(self.high):
            self.limited.setChecked(limits is not None)
            self.low.setValue(low)
            self.high.setValue(high)
        self.limited.setEnabled(enabled)
        self.low.setEnabled(enabled and limits is not None)
        self.high.setEnabled(enabled and limits is not None)

    def _report(self, which: int | None = None, value: float = 0.0) -> None:
        """Report the limits: with ``which`` (0 min, 1 max), that one set to ``value``."""
        on = self.limited.isChecked()
        self.low.setEnabled(on)
        self.high.setEnabled(on)
        limits = list(self._shown)
        if which is not None:
            limits[which] = value
            self._shown = (limits[0], limits[1])
        self.changed.emit(self._shown if on else None)


class BoneLimitsController:
    """Keeps the panel's limits field on the selected bone and sets its limits."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc
        self.tool = window.tools["bones"]
        self.field = BoneLimitsField()
        form = window.deform_panel.form  # the field under its title: the panel is narrow
        title = QLabel("Bone limits")
        title.setToolTip("The angle limits of the bone the Bones tool selected")
        form.addRow(title)
        form.addRow(self.field)
        self.field.changed.connect(self.set_limits)
        self.tool.selection_changed.append(lambda _: self.show())
        self.doc.state_changed.connect(self.show)
        self.show()

    def selected(self):
        """The selected bone of the active object (None: none)."""
        s = self.doc.state
        name = self.tool.selected
        return next((b for b in s.objects[s.active].bones if b.name == name), None)

    def show(self) -> None:
        bone = self.selected()
        self.field.show_limits(None if bone is None else bone.limits,
                               0.0 if bone is None else bone.angle, bone is not None)

    def set_limits(self, limits: tuple[float, float] | None) -> None:
        bone = self.selected()
        if bone is None or bone.limits == limits:
            return
        text = "Free bone angle" if limits is None else "Set bone limits"
        if not self.w.objects.edit(text, lambda s: rigging.set_limits(
                s.objects[s.active], bone.name, limits)):
            self.show()  # refused: the field shows the limits kept
            return
        s, bar = self.doc.state, self.w.statusBar()
        past = rigging.keys_past_limits(s.objects[s.active], bone.name)
        if past:
            bar.showMessage(rigging.past_limits_words(bone.name, past), 10000)
        elif "past its limits" in bar.currentMessage():
            bar.clearMessage()  # the note on the limits before no longer holds
