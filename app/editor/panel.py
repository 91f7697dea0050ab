"""The side panels: deformation and resizing parameters, labelled sliders (superqt)."""
from __future__ import annotations

import math

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QFormLayout, QHBoxLayout, QLabel,
                               QPushButton, QSpinBox, QWidget)
from superqt import QDoubleSlider, QLabeledDoubleSlider

from solver.deform import METHODS as DEFORM_METHODS
from solver.limits import MAX_SIDE
from solver.resize import METHODS as RESIZE_METHODS



def _slider(lo: float, hi: float, decimals: int = 2) -> QLabeledDoubleSlider:
    s = QLabeledDoubleSlider(Qt.Horizontal)
    s.setRange(lo, hi)
    s.setDecimals(decimals)
    return s


class DeformPanel(QWidget):
    """Method, mesh density, saliency and the two saliency thresholds."""

    #: (name, value) of a changed parameter
    changed = Signal(str, object)

    def __init__(self, parent=None):
        super().__init__(parent)
        form = QFormLayout(self)
        self.method = QComboBox()
        self.method.addItems(DEFORM_METHODS)
        self.method.setToolTip("ebd: the paper's saliency-driven sets; arap: rigid everywhere; "
                               "arap-imh05: LSCM then one rigid iteration; lscm; mls")
        # mesh density as log2 of the largest triangle area (px^2), shown as the area
        self.density = QDoubleSlider(Qt.Horizontal)
        self.density.setRange(math.log2(4.0), math.log2(2000.0))
        self.density_label = QLabel()
        self.saliency = QCheckBox("Image saliency (rigid where detailed)")
        self.lambda_s = _slider(0.01, 0.98, 2)
        self.lambda_r = _slider(0.02, 1.0, 2)
        self.background = QComboBox()
        self.background.addItems(["transparent", "original"])
        self.background.setToolTip("Export over transparency (PNG) or over the original image "
                                   "with the vacated area inpainted")
        self.info = QLabel()
        self.info.setWordWrap(True)
        form.addRow("Method", self.method)
        form.addRow("Mesh density", self.density)
        form.addRow("", self.density_label)
        self.density.setToolTip("Right: a denser mesh (smaller triangles)")
        self.density.setInvertedAppearance(True)
        form.addRow(self.saliency)
        form.addRow("lambda_s", self.lambda_s)
        form.addRow("lambda_r", self.lambda_r)
        form.addRow("Export over", self.background)
        form.addRow(self.info)
        self._quiet = False
        self.method.currentTextChanged.connect(lambda v: self._emit("deform_method", v))
        self.density.valueChanged.connect(lambda v: self._emit("max_area", round(2.0 ** v, 2)))
        self.saliency.toggled.connect(lambda v: self._emit("saliency_enabled", bool(v)))
        self.lambda_s.valueChanged.connect(lambda v: self._emit("lambda_s", round(v, 2)))
        self.lambda_r.valueChanged.connect(lambda v: self._emit("lambda_r", round(v, 2)))

    def _emit(self, name: str, value) -> None:
        if name == "max_area":
            self.density_label.setText(f"largest triangle {value:g} px\u00b2")
        if not self._quiet:
            self.changed.emit(name, value)

    def show_state(self, s) -> None:
        """Show a document state without emitting changes."""
        self._quiet = True
        try:
            self.method.setCurrentText(s.deform_method)
            self.density.setValue(math.log2(max(s.max_area, 4.0)))
            self.density_label.setText(f"largest triangle {s.max_area:g} px\u00b2")
            self.saliency.setChecked(s.saliency_enabled)
            self.lambda_s.setValue(s.lambda_s)
            self.lambda_r.setValue(s.lambda_r)
        finally:
            self._quiet = False


class ResizePanel(QWidget):
    """Output size with an aspect lock and slider, method, gamma, cell size, protect brush."""

    changed = Signal(str, object)
    clear_protect = Signal()

    ASPECT_RANGE = 1.5  # the slider spans widths of 2^-1.5 .. 2^1.5 of the source aspect

    def __init__(self, parent=None):
        super().__init__(parent)
        form = QFormLayout(self)
        self.source = (1, 1)
        self.width_box, self.height_box = QSpinBox(), QSpinBox()
        for box in (self.width_box, self.height_box):
            box.setRange(1, MAX_SIDE)
            box.setSuffix(" px")
            box.setKeyboardTracking(False)
        self.lock = QCheckBox("Lock aspect ratio")
        self.aspect = _slider(-self.ASPECT_RANGE, self.ASPECT_RANGE, 2)
        self.aspect.setToolTip("log2 of the width factor at the current height")
        self.method = QComboBox()
        self.method.addItems(RESIZE_METHODS)
        self.gamma = _slider(1.0, 4.0, 2)
        self.cell = QSpinBox()
        self.cell.setRange(4, 128)
        self.cell.setSuffix(" px")
        self.brush = _slider(2.0, 200.0, 0)
        self.clear = QPushButton("Clear protection")
        size_row = QHBoxLayout()
        size_row.addWidget(self.width_box)
        size_row.addWidget(QLabel("\u00d7"))
        size_row.addWidget(self.height_box)
        form.addRow("Size", size_row)
        form.addRow(self.lock)
        form.addRow("Aspect", self.aspect)
        form.addRow("Method", self.method)
        form.addRow("gamma", self.gamma)
        form.addRow("Cell size", self.cell)
        form.addRow("Brush radius", self.brush)
        form.addRow(self.clear)
        self.info = QLabel()
        self.info.setWordWrap(True)
        form.addRow(self.info)
        self._quiet = False
        self.width_box.valueChanged.connect(self._width_changed)
        self.height_box.valueChanged.connect(self._height_changed)
        self.aspect.valueChanged.connect(self._aspect_changed)
        self.method.currentTextChanged.connect(lambda v: self._emit("resize_method", v))
        self.gamma.valueChanged.connect(lambda v: self._emit("gamma", round(v, 2)))
        self.cell.valueChanged.connect(lambda v: self._emit("cell", float(v)))
        self.clear.clicked.connect(self.clear_protect)
        self.lock.toggled.connect(lambda on: self.aspect.setEnabled(not on))

    def _emit(self, name: str, value) -> None:
        if not self._quiet:
            self.changed.emit(name, value)

    def _show_size(self, w: int, h: int) -> None:
        """Show an output size in the two boxes and the aspect slider (no signals)."""
        quiet, self._quiet = self._quiet, True
        try:
            self.width_box.setValue(w)
            self.height_box.setValue(h)
            sw, sh = self.source
            self.aspect.setValue(math.log2((w / h) / (sw / sh)))
        finally:
            self._quiet = quiet

    def _set_size(self, w: int, h: int) -> None:
        self._show_size(w, h)
        self._emit("out_size", (w, h))

    def _width_changed(self, w: int) -> None:
        if self._quiet:
            return
        h = self.height_box.value()
        if self.lock.isChecked():
            h = max(1, round(w * self.source[1] / self.source[0]))
        self._set_size(w, h)

    def _height_changed(self, h: int) -> None:
        if self._quiet:
            return
        w = self.width_box.value()
        if self.lock.isChecked():
            w = max(1, round(h * self.source[0] / self.source[1]))
        self._set_size(w, h)

    def _aspect_changed(self, v: float) -> None:
        if self._quiet:
            return
        h = self.height_box.value()
        w = max(1, round(h * self.source[0] / self.source[1] * 2.0 ** v))
        self._set_size(w, h)

    def show_state(self, s, source: tuple[int, int]) -> None:
        self._quiet = True
        try:
            self.source = source
            self._show_size(*s.out_size)
            self.method.setCurrentText(s.resize_method)
            self.gamma.setValue(s.gamma)
            self.cell.setValue(int(s.cell))
        finally:
            self._quiet = False
