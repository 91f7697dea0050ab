"""The side panels: deformation and resizing parameters, as pyqtgraph parameter trees.

Each panel declares its parameters once (a pyqtgraph ``Parameter`` group, with
superqt sliders for the continuous ones); a parameter named like an
:class:`ebd.edits.EditState` field is shown from the state by ``show_state`` and
reported by ``changed(name, value)`` when the user changes it.
"""
from __future__ import annotations

import math

from pyqtgraph.parametertree import Parameter, ParameterTree, registerParameterType
from pyqtgraph.parametertree.parameterTypes import WidgetParameterItem
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QHeaderView, QLabel, QVBoxLayout, QWidget
from superqt import QDoubleSlider, QLabeledDoubleSlider
from superqt.utils import signals_blocked

from ebd.solver.deform import METHODS as DEFORM_METHODS
from ebd.solver.resize import METHODS as RESIZE_METHODS

from .. import defaults
from ebd.solver.limits import MAX_SIDE

#: The mesh density slider's range of largest triangle areas (px^2).
AREA_RANGE = (4.0, 2000.0)


def _area_text(area: float) -> str:
    return f"largest triangle {area:g} px\u00b2"


class _SliderItem(WidgetParameterItem):
    """A superqt labelled slider (opts ``limits``, ``decimals``), always shown."""

    def __init__(self, param, depth):
        super().__init__(param, depth)
        self.hideWidget = False

    def makeWidget(self) -> QWidget:
        w = QLabeledDoubleSlider(Qt.Horizontal)
        w.setRange(*self.param.opts["limits"])
        w.setDecimals(self.param.opts.get("decimals", 2))
        w.sigChanged = w.valueChanged
        return w


class _AreaSliderItem(WidgetParameterItem):
    """Mesh density: the largest triangle area on a log scale, denser to the right,
    with the area written under the slider."""

    def __init__(self, param, depth):
        super().__init__(param, depth)
        self.hideWidget = False

    def makeWidget(self) -> QWidget:
        w = QWidget()
        slider = QDoubleSlider(Qt.Horizontal)
        slider.setRange(*map(math.log2, AREA_RANGE))
        slider.setInvertedAppearance(True)
        label = QLabel()
        layout = QVBoxLayout(w)
        layout.setContentsMargins(0, 2, 0, 2)
        layout.setSpacing(0)
        layout.addWidget(slider)
        layout.addWidget(label)

        def value() -> float:
            return round(2.0 ** slider.value(), 2)

        def set_value(area: float) -> None:
            slider.setValue(math.log2(max(area, AREA_RANGE[0])))
            label.setText(_area_text(area))  # the state's own figure, off the slider's grid

        slider.valueChanged.connect(lambda _: label.setText(_area_text(value())))
        w.slider, w.label = slider, label
        w.value, w.setValue, w.sigChanged = value, set_value, slider.valueChanged
        return w


class _SliderParameter(Parameter):
    itemClass = _SliderItem


class _AreaParameter(Parameter):
    itemClass = _AreaSliderItem


registerParameterType("ebd-slider", _SliderParameter)
registerParameterType("ebd-area", _AreaParameter)


def _slider(name: str, title: str, lo: float, hi: float, value: float, decimals: int = 2,
            **opts) -> dict:
    return dict(name=name, title=title, type="ebd-slider", limits=(lo, hi), decimals=decimals,
                value=value, **opts)


class _Panel(QWidget):
    """A parameter tree over an information line."""

    #: (EditState field, value) of a parameter the user changed
    changed = Signal(str, object)

    #: the parameters shown from and reported to the state, and how a value is reported
    STATE: dict = {}

    def __init__(self, children: list[dict], parent: QWidget | None = None):
        super().__init__(parent)
        # no reset buttons: the defaults are the document's (app.defaults), not the panel's
        children = [dict(c, default=None) for c in children]
        self.params = Parameter.create(name="parameters", type="group", children=children)
        self.tree = ParameterTree(showHeader=False)
        self.tree.setParameters(self.params, showTop=False)
        self.tree.header().setSectionResizeMode(1, QHeaderView.Stretch)
        self.info = QLabel()
        self.info.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.tree, 1)
        layout.addWidget(self.info)
        self.params.sigTreeStateChanged.connect(self._tree_changed)

    def _tree_changed(self, _, changes) -> None:
        for param, change, value in changes:
            if change == "value":
                self.param_changed(param.name(), value)

    def param_changed(self, name: str, value) -> None:
        """A parameter changed by the user (or a test): report it."""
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
    """Method, mesh density, saliency, the two saliency thresholds, export background."""

    STATE = {"deform_method": str, "max_area": float, "saliency_enabled": bool,
             "lambda_s": _two_decimals, "lambda_r": _two_decimals}

    def __init__(self, parent: QWidget | None = None):
        super().__init__([
            dict(name="deform_method", title="Method", type="list", limits=list(DEFORM_METHODS),
                 value=defaults.DEFORM_METHOD,
                 tip="ebd: saliency-driven sets ranked within the shape, with a rigidity term "
                     "(repeatable, rigid detail); ebd-paper: the paper's exact energy; arap: "
                     "rigid everywhere; arap-imh05: LSCM then one rigid iteration; lscm; mls"),
            dict(name="max_area", title="Mesh density", type="ebd-area", value=defaults.MAX_AREA,
                 tip="Right: a denser mesh (smaller triangles)"),
            dict(name="saliency_enabled", title="Image saliency", type="bool", value=True,
                 tip="Rigid where the image is detailed"),
            _slider("lambda_s", "lambda_s", 0.01, 0.98, defaults.LAMBDA_S),
            _slider("lambda_r", "lambda_r", 0.02, 1.0, defaults.LAMBDA_R),
            dict(name="background", title="Export over", type="list",
                 limits=["transparent", "original"], value="transparent",
                 tip="Export over transparency (PNG) or over the original image with the "
                     "vacated area inpainted"),
        ], parent)


class ResizePanel(_Panel):
    """Output size with an aspect lock and slider, method, gamma, cell size, protect brush."""

    STATE = {"resize_method": str, "gamma": _two_decimals, "cell": float}
    clear_protect = Signal()
    #: the protect brush's radius changed (px)
    brush_changed = Signal(float)

    ASPECT_RANGE = 1.5  # the slider spans widths of 2^-1.5 .. 2^1.5 of the source aspect

    def __init__(self, brush_radius: float, parent: QWidget | None = None):
        super().__init__([
            dict(name="width", title="Width", type="int", limits=(1, MAX_SIDE), value=1,
                 suffix="px"),
            dict(name="height", title="Height", type="int", limits=(1, MAX_SIDE), value=1,
                 suffix="px"),
            dict(name="lock", title="Lock aspect ratio", type="bool", value=False),
            _slider("aspect", "Aspect", -self.ASPECT_RANGE, self.ASPECT_RANGE, 0.0,
                    tip="log2 of the width factor at the current height"),
            dict(name="resize_method", title="Method", type="list", limits=list(RESIZE_METHODS),
                 value=defaults.RESIZE_METHOD),
            _slider("gamma", "gamma", 1.0, 4.0, defaults.GAMMA),
            dict(name="cell", title="Cell size", type="int", limits=(4, 128),
                 value=int(defaults.CELL), suffix="px"),
            _slider("brush", "Brush radius", 2.0, 200.0, brush_radius, 0),
            dict(name="clear", title="Clear protection", type="action"),
        ], parent)
        self.source = (1, 1)
        self.params.child("clear").sigActivated.connect(self.clear_protect)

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
            self.params.child("aspect").setOpts(enabled=not value)
        elif name == "brush":
            self.brush_changed.emit(float(value))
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

    def show_state(self, s, source: tuple[int, int]) -> None:
        self.source = source
        self._show_size(*s.out_size)
        super().show_state(s)
