"""The side panels: deformation and resizing parameters, declared once as fields.

A panel is a list of :class:`Field` declarations laid out in a form: its ``params``
(a :class:`Fields`) gives and takes the values by name, and a field named like an
:class:`ebd.edits.EditState` field is shown from the state by ``show_state`` and
reported by ``changed(name, value)`` when the user changes it. Every widget is a
QObject (no tree items whose lifetime Qt and Python could disagree on).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable

import numpy as np
from PySide6.QtCore import QEvent, QObject, Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt import QDoubleSlider, QLabeledDoubleSlider
from superqt.utils import signals_blocked

from ebd import defaults
from ebd.editor.brush import PRESSURES
from ebd.editor.words import methods_tip
from ebd.model.fill import FILLS
from ebd.solver.deform import METHODS as DEFORM_METHODS
from ebd.solver.limits import MAX_SIDE, MAX_STEINER_POINTS
from ebd.solver.resize import METHODS as RESIZE_METHODS
from ebd.solver.trimesh import estimate_vertices, max_area_for_vertices

#: The mesh density slider's range of vertex budgets.
VERTEX_RANGE = (50.0, float(MAX_STEINER_POINTS))


#: The expansion control's range (px).
EXPANSION_RANGE = (0.0, 20.0)

#: The resize grid's cell sizes (px); a big photograph's default is large
#: (edits.EditState.for_image).
CELL_RANGE = (4, 1024)


#: The aspect ratios pictures are named by, landscape and portrait; and the largest
#: terms of another ratio named as a fraction.
NAMED_RATIOS = [(a, b) for a, b in ((1, 1), (5, 4), (4, 3), (3, 2), (16, 10), (5, 3),
                                    (16, 9), (2, 1), (21, 9), (32, 9))
                for a, b in ((a, b), (b, a))]
RATIO_TERMS = 12

#: Joins a number to its unit, so that a wrapped label never starts a line with the unit.
NBSP = "\u00a0"


def _density_text(vertices: float, area: float, counted: bool) -> str:
    """The edited object's vertices (counted, or estimated) and its largest triangle."""
    count = f"{vertices:,.0f}{NBSP}vertices"
    return (f"this object: {count if counted else 'about ' + count} "
            f"(largest triangle {area:.4g}{NBSP}px\u00b2)")


def ratio_text(w: int, h: int) -> str:
    """An aspect ratio as pictures name it ("16:9 · 1.78"): a common one (marked "≈"
    when near it), else a fraction of small numbers, else the number alone."""
    ratio, exact = w / h, Fraction(w, h)
    named = [Fraction(a, b) for a, b in NAMED_RATIOS]
    if exact in named:
        a, b = NAMED_RATIOS[named.index(exact)]
        return f"{a}:{b} \u00b7 {ratio:.2f}"
    if exact.numerator <= RATIO_TERMS and exact.denominator <= RATIO_TERMS:
        return f"{exact.numerator}:{exact.denominator} \u00b7 {ratio:.2f}"
    near = min(named, key=lambda r: abs(r - exact))
    if abs(near - exact) <= 0.005 * ratio:
        a, b = NAMED_RATIOS[named.index(near)]
        return f"\u2248{a}:{b} \u00b7 {ratio:.2f}"
    return f"{ratio:.2f}"


class SliderKeys(QObject):
    """The keyboard for superqt's float sliders, which take focus but ignore keys: the
    arrows step a hundredth of the range, Page Up and Down a tenth, Home and End go to
    the ends. A focused slider claims these keys, so that the window's plain shortcuts
    (Left and Right step the frame) do not take them."""

    STEPS = {Qt.Key_Right: 0.01, Qt.Key_Up: 0.01, Qt.Key_Left: -0.01, Qt.Key_Down: -0.01,
             Qt.Key_PageUp: 0.1, Qt.Key_PageDown: -0.1, Qt.Key_Home: -1.0, Qt.Key_End: 1.0}

    def watch(self, slider: QDoubleSlider) -> None:
        """Give ``slider`` these keys, and focus from a click or Tab."""
        slider.setFocusPolicy(Qt.StrongFocus)
        slider.installEventFilter(self)

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt API
        kind = event.type()
        if kind not in (QEvent.ShortcutOverride, QEvent.KeyPress):
            return False
        step = self.STEPS.get(event.key())
        if step is None or event.modifiers() & ~Qt.KeypadModifier:
            return False
        if kind == QEvent.ShortcutOverride:
            event.accept()  # the key comes here as a key press
            return True
        low, high = obj.minimum(), obj.maximum()
        obj.setValue(min(max(obj.value() + step * (high - low), low), high))
        return True


class _AspectSlider(QWidget):
    """The aspect slider: its value is log2 of the width factor at the current height
    (the panel's), and its label the output's aspect ratio (:meth:`show_ratio`)."""

    valueChanged = Signal(float)

    def __init__(self, limits: tuple[float, float]) -> None:
        super().__init__()
        self.slider = QDoubleSlider(Qt.Horizontal)
        self.slider.setRange(*limits)
        self.label = QLabel()
        self.label.setMinimumWidth(self.label.fontMetrics().horizontalAdvance("≈16:10 · 0.00"))
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.slider, 1)
        layout.addWidget(self.label)
        self.slider.valueChanged.connect(self.valueChanged.emit)

    def value(self) -> float:
        return self.slider.value()

    def setValue(self, value: float) -> None:  # noqa: N802 - Qt naming
        self.slider.setValue(value)

    def show_ratio(self, w: int, h: int) -> None:
        self.label.setText(ratio_text(w, h))


@dataclass(frozen=True)
class Field:
    """One control: ``kind`` is ``choice`` (``limits`` the choices), ``bool``, ``int``,
    ``slider`` (``limits`` the range), ``density`` (the mesh's) or ``button``."""

    name: str
    title: str
    kind: str
    value: object = None
    limits: tuple = ()
    decimals: int = 2
    suffix: str = ""
    tip: str = ""


class _DensitySlider(QWidget):
    """Mesh density as the vertices it makes, on a log scale (more to the right), with the
    count written under it: estimated before meshing, counted once meshed. Its value is
    the largest triangle area that the state and the project keep (image px^2); the
    slider needs the closed contour (:meth:`set_contour`) to convert."""

    valueChanged = Signal(float)

    def __init__(self) -> None:
        super().__init__()
        self.slider = QDoubleSlider(Qt.Horizontal)
        self.slider.setRange(*map(math.log2, VERTEX_RANGE))
        self.label = QLabel()
        self.label.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 2, 0, 2)
        layout.setSpacing(0)
        layout.addWidget(self.slider)
        layout.addWidget(self.label)
        self.contour: np.ndarray | None = None
        self._contour_points: list | None = None  # as given, to see that it changed
        self.area = defaults.MAX_AREA
        self._counted: tuple | None = None  # (contour bytes, area, vertices) of the mesh made
        self._estimated: tuple | None = None  # (area, vertices) for the current contour
        self.slider.valueChanged.connect(self._moved)
        self.set_contour(None)

    def set_contour(self, contour) -> None:
        """The closed contour the density applies to (None: none yet)."""
        if contour == self._contour_points:
            return
        self._contour_points = None if contour is None else list(contour)
        self.contour = None if contour is None else np.asarray(contour, float).reshape(-1, 2)
        self._estimated = None
        self.slider.setEnabled(self.contour is not None)

    def value(self) -> float:
        return self.area

    def setValue(self, area: float) -> None:  # noqa: N802 - Qt naming
        self.area = float(area)
        if self.contour is not None:
            with signals_blocked(self.slider):
                self.slider.setValue(math.log2(np.clip(self.estimate(), *VERTEX_RANGE)))
        self._show()
        self.valueChanged.emit(self.area)

    def estimate(self) -> float:
        """The vertices the contour's mesh at the current area will have, about."""
        if self._estimated is None or self._estimated[0] != self.area:
            self._estimated = (self.area, estimate_vertices(self.contour, self.area))
        return self._estimated[1]

    def show_vertices(self, vertices: int, contour, area: float) -> None:
        """The vertex count of the mesh made of ``contour`` at ``area``."""
        self._counted = (np.asarray(contour, float).tobytes(), float(area), vertices)
        self._show()

    def _show(self) -> None:
        if self.contour is None:
            self.label.setText(f"largest triangle {self.area:.4g}{NBSP}px\u00b2 (the vertices "
                               "once the contour is closed)")
            return
        counted = self._counted
        if counted is not None and counted[:2] == (self.contour.tobytes(), self.area):
            self.label.setText(_density_text(counted[2], self.area, True))
        else:
            self.label.setText(_density_text(self.estimate(), self.area, False))

    def _moved(self, _) -> None:
        area = max_area_for_vertices(self.contour, 2.0 ** self.slider.value())
        self.area = float(f"{area:.4g}")
        self._show()
        self.valueChanged.emit(self.area)


@dataclass(frozen=True)
class _Control:
    """A field's widget, its value-changed signal, and how to read and set its value."""

    widget: QWidget
    signal: object
    get: Callable[[], object]
    put: Callable[[object], None]


def _make_control(field: Field) -> _Control:
    """The widget of a field, with its value set to the field's."""
    if field.kind == "choice":
        w = QComboBox()
        w.addItems(list(field.limits))
        c = _Control(w, w.currentTextChanged, w.currentText, lambda v: w.setCurrentText(str(v)))
    elif field.kind == "bool":
        w = QCheckBox()
        c = _Control(w, w.toggled, w.isChecked, lambda v: w.setChecked(bool(v)))
    elif field.kind == "int":
        w = QSpinBox()
        w.setKeyboardTracking(False)  # one change per value typed (a solve), not per digit
        w.setRange(*field.limits)
        w.setSuffix(f" {field.suffix}" if field.suffix else "")
        c = _Control(w, w.valueChanged, w.value, lambda v: w.setValue(int(v)))
    elif field.kind in ("slider", "density", "aspect"):
        if field.kind == "slider":
            w = QLabeledDoubleSlider(Qt.Horizontal)
            w.setRange(*field.limits)
            w.setDecimals(field.decimals)
        elif field.kind == "aspect":
            w = _AspectSlider(field.limits)
        else:
            w = _DensitySlider()
        c = _Control(w, w.valueChanged, w.value, lambda v: w.setValue(float(v)))
    elif field.kind == "button":
        w = QPushButton(field.title)
        return _Control(w, w.clicked, lambda: None, lambda v: None)
    else:
        raise ValueError(f"unknown field kind {field.kind!r}")
    c.put(field.value)
    return c


class Fields(QObject):
    """The values of a panel's fields by name; ``changed(name, value)`` when one changes
    (block this object's signals to set values without reporting them)."""

    changed = Signal(str, object)

    def __init__(self, fields: list[Field], form: QFormLayout):
        super().__init__()
        self._controls: dict[str, _Control] = {}
        self._titles = {f.name: f.title for f in fields}
        self._slider_keys = SliderKeys(self)
        for field in fields:
            c = _make_control(field)
            self._keyboard(c.widget)
            # rich text, which Qt wraps (a plain tooltip is one long line)
            c.widget.setToolTip(f"<p>{field.tip}</p>" if field.tip else "")
            if field.kind == "button":
                form.addRow(c.widget)
            else:
                form.addRow(field.title, c.widget)
            c.signal.connect(lambda *_, n=field.name: self.changed.emit(n, self[n]))
            self._controls[field.name] = c

    def _keyboard(self, widget: QWidget) -> None:
        """A slider's keys (:class:`SliderKeys`); a labelled slider is one Tab stop for
        its slider and one for its number, which takes a typed value."""
        if isinstance(widget, QLabeledDoubleSlider):
            widget.setFocusPolicy(Qt.NoFocus)
            widget.findChild(QLineEdit).setFocusPolicy(Qt.StrongFocus)  # its number
        for slider in widget.findChildren(QDoubleSlider):
            self._slider_keys.watch(slider)

    def widget(self, name: str) -> QWidget:
        return self._controls[name].widget

    def title(self, name: str) -> str | None:
        """The field's title as its row shows it (None: no such field)."""
        return self._titles.get(name)

    def __getitem__(self, name: str):
        return self._controls[name].get()

    def __setitem__(self, name: str, value) -> None:
        self._controls[name].put(value)


class _Panel(QWidget):
    """A form of fields over an information line."""

    #: (EditState field, value) of a parameter the user changed
    changed = Signal(str, object)

    #: the fields shown from and reported to the state, and how a value is reported
    STATE: dict = {}

    def __init__(self, fields: list[Field], parent: QWidget | None = None):
        super().__init__(parent)
        layout = QVBoxLayout(self)
        self.form = form = QFormLayout()  # a controller may add a row of its own
        layout.addLayout(form)
        self.params = Fields(fields, form)
        self.info = QLabel()
        self.info.setWordWrap(True)
        layout.addWidget(self.info)
        layout.addStretch(1)
        self.params.changed.connect(self.param_changed)

    def param_changed(self, name: str, value) -> None:
        """A field changed by the user (or a test): report it."""
        if name in self.STATE:
            self.changed.emit(name, self.STATE[name](value))

    def show_state(self, s) -> None:
        """Show a document state without reporting changes."""
        with signals_blocked(self.params):
            for name in self.STATE:
                self.params[name] = getattr(s, name)


def _two_decimals(v: float) -> float:
    return round(float(v), 2)


class DeformPanel(_Panel):
    """Method, mesh density, expansion, saliency, the two saliency thresholds, export
    background."""

    STATE = {"deform_method": str, "max_area": float, "saliency_enabled": bool,
             "lambda_s": _two_decimals, "lambda_r": _two_decimals,
             "expansion": lambda v: round(float(v), 1),
             "fill": str}

    def __init__(self, parent: QWidget | None = None):
        super().__init__([
            Field("deform_method", "Method", "choice", defaults.DEFORM_METHOD, DEFORM_METHODS,
                  tip=methods_tip("deform", DEFORM_METHODS)),
            Field("max_area", "Mesh density", "density", defaults.MAX_AREA,
                  tip="Right: more vertices (smaller triangles)"),
            Field("expansion", "Expansion (px)", "slider", defaults.EXPANSION,
                  EXPANSION_RANGE, decimals=1,
                  tip="How far the mesh reaches beyond the contour, so that anti-aliased "
                      "edges come along"),
            Field("saliency_enabled", "Follow image detail", "bool", True,
                  tip="Image saliency: keep the detailed parts rigid (off: the same "
                      "everywhere)"),
            Field("lambda_s", "Free to stretch", "slider", defaults.LAMBDA_S, (0.01, 0.98),
                  tip="Share of the shape free to stretch (λ<sub>s</sub>, "
                               "lambda_s): the least detailed part, by area, that may stretch "
                               "and shear; 0.33 frees the flattest third."),
            Field("lambda_r", "Rigid from", "slider", defaults.LAMBDA_R, (0.02, 1.0),
                  tip="Rigidity of detail (λ<sub>r</sub>, lambda_r): the parts "
                               "more detailed than this share of the shape only turn, never "
                               "stretch; 0.75 keeps the most detailed quarter rigid. In "
                               "between, parts may grow or shrink but keep their angles."),
            Field("background", "Export over", "choice", "transparent",
                  ("transparent", "original"),
                  tip="Export over transparency (PNG) or over the original image with the "
                      "vacated area inpainted. A JPEG, GIF or MP4 has no transparency: it "
                      "is always over the original, its transparent parts laid over white"),
            Field("canvas", "Export canvas", "choice", "auto", ("auto", "fit", "image"),
                  tip="The canvas of an exported picture or animation. fit: grown to hold "
                      "all of the deformed objects (every frame's), so nothing is cut off; "
                      "image: the image's, cutting off what leaves it; auto, as ebd deform "
                      "and ebd animate: image over an opaque original (the picture is the "
                      "photograph, whose frame stays), else fit (a cut-out "
                      "is one object, and nothing of it may be lost)"),
            Field("fill", "Fill vacated area", "choice", defaults.FILL, FILLS,
                  tip="How the area the object leaves is filled: telea continues the image "
                      "smoothly, shiftmap copies pieces of its texture (it can paste "
                      "structure and leave seams), fsr fits frequencies"),
        ], parent)

    def show_state(self, s) -> None:
        self.params.widget("max_area").set_contour(s.contour if s.closed else None)
        super().show_state(s)

    def show_vertices(self, vertices: int, contour, max_area: float) -> None:
        """The vertex count of the mesh made (of ``contour`` at ``max_area``)."""
        self.params.widget("max_area").show_vertices(vertices, contour, max_area)


class ResizePanel(_Panel):
    """Output size with an aspect lock and slider, method, gamma, cell size, the amount,
    the brush (radius, hardness, what it paints) and automatic protection."""

    STATE = {"resize_method": str, "gamma": _two_decimals, "cell": float,
             "amount": _two_decimals}
    clear_protect = Signal()
    #: the protect brush's radius changed (px)
    brush_changed = Signal(float)
    #: a brush setting changed: "hardness" (0-1), "paints" (a mask of ebd.edits.MASKS) or
    #: "pressure" (what a pen's pressure scales, ebd.editor.brush.PRESSURES)
    brush_setting = Signal(str, object)
    #: a command: "faces" or "skin" (paint them into the protect mask)
    protect_auto = Signal(str)
    #: what the brush's choices paint, by the name shown
    BRUSH_MASKS = {"protect shape": "protect", "keep size": "keep"}

    ASPECT_RANGE = 1.5  # the slider spans widths of 2^-1.5 .. 2^1.5 of the source aspect

    def __init__(self, brush_radius: float, parent: QWidget | None = None):
        super().__init__([
            Field("width", "Width", "int", 1, (1, MAX_SIDE), suffix="px",
                  tip="The output's width in pixels"),
            Field("height", "Height", "int", 1, (1, MAX_SIDE), suffix="px",
                  tip="The output's height in pixels"),
            Field("lock", "Lock aspect ratio", "bool", False,
                  tip="Keep the image's own aspect ratio: a new width sets the height, and "
                      "the other way round"),
            Field("aspect", "Aspect ratio", "aspect", 0.0,
                  (-self.ASPECT_RANGE, self.ASPECT_RANGE),
                  tip="Width to height of the output, at the current height"),
            Field("resize_method", "Method", "choice", defaults.RESIZE_METHOD, RESIZE_METHODS,
                  tip=methods_tip("resize", RESIZE_METHODS)),
            Field("gamma", "Stretch of flat areas", "slider", defaults.GAMMA, (1.0, 4.0),
                  tip="γ (gamma): how much more a flat region may stretch one way "
                               "than the other, against a detailed one; higher leaves more "
                               "of the stretch to flat regions."),
            Field("cell", "Cell size", "int", int(defaults.CELL), CELL_RANGE, suffix="px",
                  tip="The side of the grid's squares: smaller ones follow the detail more "
                      "closely and take longer"),
            Field("amount", "Amount", "slider", 1.0, (0.0, 1.0),
                  tip="0: uniform scaling, 1: the method's own; each grid point moves that far"),
            Field("paints", "Brush paints", "choice", "protect shape", tuple(self.BRUSH_MASKS),
                  tip="protect shape: may scale uniformly; keep size: neither grows nor shrinks"),
            Field("brush", "Brush radius", "slider", brush_radius, (2.0, 200.0), decimals=0,
                  tip="The protect brush's radius, in image pixels"),
            Field("hardness", "Brush hardness", "slider", 0.5, (0.0, 1.0),
                  tip="the part of the radius painted fully; beyond it the stroke fades out"),
            Field("pressure", "Pen pressure sets", "choice", PRESSURES[0], PRESSURES,
                  tip="What a tablet pen's pressure scales: the brush's radius, or its "
                      "strength (how fully a stroke paints); the pen's eraser end erases"),
            Field("faces", "Protect faces", "button",
                  tip="Find the faces in the image and paint them into the protect mask"),
            Field("skin", "Protect skin tones", "button",
                  tip="Paint the skin-toned regions into the protect mask"),
            Field("clear", "Clear protection", "button",
                  tip="Erase everything painted: the protect and the keep-size masks"),
        ], parent)
        self.source = (1, 1)

    def param_changed(self, name: str, value) -> None:
        w, h = self.params["width"], self.params["height"]
        sw, sh = self.source
        if name == "width" and self.params["lock"]:
            h = max(1, round(w * sh / sw))
        elif name == "height" and self.params["lock"]:
            w = max(1, round(h * sw / sh))
        elif name == "aspect":
            w = max(1, round(h * sw / sh * 2.0 ** value))
        elif name == "lock":
            self.params.widget("aspect").setEnabled(not value)
        elif name == "brush":
            self.brush_changed.emit(float(value))
        elif name == "clear":
            self.clear_protect.emit()
        elif name == "hardness":
            self.brush_setting.emit(name, float(value))
        elif name == "pressure":
            self.brush_setting.emit(name, value)
        elif name == "paints":
            self.brush_setting.emit(name, self.BRUSH_MASKS[value])
        elif name in ("faces", "skin"):
            self.protect_auto.emit(name)
        if name in ("width", "height", "aspect"):
            self._show_size(w, h)
            self.changed.emit("out_size", (w, h))
        super().param_changed(name, value)

    def _show_size(self, w: int, h: int) -> None:
        """Show an output size in the two boxes and the aspect slider (no signals)."""
        sw, sh = self.source
        with signals_blocked(self.params):
            self.params["width"], self.params["height"] = w, h
            self.params["aspect"] = math.log2((w / h) / (sw / sh))
        self.params.widget("aspect").show_ratio(w, h)

    def show_state(self, s, source: tuple[int, int]) -> None:
        self.source = source
        self._show_size(*s.out_size)
        super().show_state(s)
