"""The selected pin's angle in the deformation panel: shown for the handle tool's one
selected handle, and set exactly there as one undo step (the rotation ring and the
Alt-drag set the same angle with the mouse)."""
from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QHBoxLayout, QWidget
from superqt.utils import signals_blocked

from ebd.editor.host import EditorWindow
from ebd.solver.limits import MAX_ANGLE


class PinAngleField(QWidget):
    """Whether the selected pin's angle is fixed, and the angle (degrees counter-clockwise
    on screen)."""

    #: the angle set by the user: degrees, or None (the pin turns freely)
    changed = Signal(object)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.fixed = QCheckBox("Fixed")
        self.fixed.setToolTip("Fix the selected handle's rotation; unchecked, the shape "
                              "turns freely around it")
        self.angle = QDoubleSpinBox()
        self.angle.setRange(-MAX_ANGLE, MAX_ANGLE)
        self.angle.setDecimals(1)
        self.angle.setSuffix("\u00b0")
        self.angle.setKeyboardTracking(False)  # one change per value typed, not per digit
        self.angle.setToolTip("The selected handle's angle, counter-clockwise; drag the ring "
                              "around the handle, or Alt-drag it, to turn it with the mouse")
        row = QHBoxLayout(self)
        row.setContentsMargins(0, 0, 0, 0)
        row.addWidget(self.fixed)
        row.addWidget(self.angle, 1)
        self.fixed.toggled.connect(self._fixed_toggled)
        self.angle.valueChanged.connect(lambda v: self.changed.emit(float(v)))
        self.show_angle(None, False)

    def show_angle(self, angle: float | None, enabled: bool) -> None:
        """Show a pin's angle (None: free) without reporting it; ``enabled``: one handle
        is selected."""
        with signals_blocked(self.fixed), signals_blocked(self.angle):
            self.fixed.setChecked(angle is not None)
            self.angle.setValue(0.0 if angle is None else angle)
        self.fixed.setEnabled(enabled)
        self.angle.setEnabled(enabled and angle is not None)

    def _fixed_toggled(self, on: bool) -> None:
        self.angle.setEnabled(on)
        self.changed.emit(float(self.angle.value()) if on else None)


class PinAngleController:
    """Keeps the panel's angle field on the selected handle and sets its angle."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc
        self.tool = window.tools["handles"]
        self.field = PinAngleField()
        window.deform_panel.form.addRow("Pin angle", self.field)
        self.field.changed.connect(self.set_angle)
        self.tool.selection_changed.append(lambda _: self.show())
        self.doc.state_changed.connect(self.show)
        self.show()

    def selected(self) -> int | None:
        """The one selected handle (None: none, or several)."""
        chosen = self.tool.selected
        if len(chosen) != 1:
            return None
        i = next(iter(chosen))
        return i if i < len(self.doc.state.targets) else None

    def show(self) -> None:
        i = self.selected()
        self.field.show_angle(None if i is None else self.doc.state.angles[i], i is not None)

    def set_angle(self, degrees: float | None) -> None:
        i = self.selected()
        if i is None or self.doc.state.angles[i] == degrees:
            return
        turned = degrees is not None and self.doc.state.angles[i] is not None
        text = ("Free rotation" if degrees is None else
                "Set handle angle" if turned else "Fix handle rotation")
        self.w.objects.edit(text, lambda s: s.set_angle(i, degrees), pose=turned)
