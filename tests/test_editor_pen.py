"""A tablet pen on the canvas, with synthesised QTabletEvents: its pressure scales the
brush's radius or its strength, as the panel chooses, and its eraser end erases."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QEvent, QPointF, Qt
from PySide6.QtGui import QInputDevice, QPointingDevice, QTabletEvent
from PySide6.QtWidgets import QApplication

from .test_editor import dialogs, editor  # noqa: F401 - fixtures
from .test_editor_protect import COFFEE, resize_mode

CAPS = QInputDevice.Capability.Position | QInputDevice.Capability.Pressure
PEN = QPointingDevice("test pen", 7001, QInputDevice.DeviceType.Stylus,
                      QPointingDevice.PointerType.Pen, CAPS, 1, 2)
ERASER = QPointingDevice("test pen eraser", 7002, QInputDevice.DeviceType.Stylus,
                         QPointingDevice.PointerType.Eraser, CAPS, 1, 2)
KINDS = {"press": QEvent.TabletPress, "move": QEvent.TabletMove,
         "release": QEvent.TabletRelease}


def tablet(canvas, kind: str, scene_point, pressure: float, device=PEN) -> bool:
    """Send one pen event at an image point; whether the canvas took it."""
    local = QPointF(*canvas.to_widget(np.asarray(scene_point, float)))
    glob = QPointF(canvas.mapToGlobal(local.toPoint()))
    held = Qt.NoButton if kind == "release" else Qt.LeftButton
    button = Qt.NoButton if kind == "move" else Qt.LeftButton
    ev = QTabletEvent(KINDS[kind], device, local, glob, pressure, 0.0, 0.0, 0.0, 0.0, 0.0,
                      Qt.NoModifier, button, held)
    QApplication.sendEvent(canvas, ev)
    return ev.isAccepted()


def stroke(canvas, points, pressures, device=PEN) -> None:
    assert tablet(canvas, "press", points[0], pressures[0], device)
    for p, pressure in zip(points[1:], pressures[1:]):
        assert tablet(canvas, "move", p, pressure, device)
    assert tablet(canvas, "release", points[-1], 0.0, device)


def painted_height(mask: np.ndarray, x: int) -> int:
    """How many pixels of column ``x`` the stroke painted."""
    return int((mask[:, x] > 0).sum())


def test_pen_pressure_widens_the_stroke_and_the_eraser_end_erases(editor):
    w, c = editor, editor.canvas
    resize_mode(w, COFFEE, 600)  # the source's size: image points are the scene's
    w.set_tool("brush")
    brush = w.tools["brush"]
    radius = brush.radius
    xs = np.linspace(150, 450, 31)
    stroke(c, [(x, 200) for x in xs], np.linspace(0.1, 1.0, len(xs)))
    mask = w.doc.state.protect
    assert w.doc.undo_stack.undoText() == "Paint protection"
    heights = [painted_height(mask, x) for x in (160, 250, 350, 440)]
    assert heights == sorted(heights) and heights[0] < heights[-1] / 3
    assert abs(heights[-1] - 2 * radius) <= 4  # full pressure: the brush's own radius
    assert mask[200, 160] == 255 and mask[200, 440] == 255  # the full strength throughout
    # the eraser end, across the stroke's wide end
    stroke(c, [(400, y) for y in range(150, 251, 10)], [1.0] * 11, ERASER)
    assert w.doc.undo_stack.undoText() == "Erase protection"
    mask = w.doc.state.protect
    assert mask[200, 400] == 0 and mask[200, 440] == 255 and mask[200, 300] == 255
    # pressure sets the strength instead: a half-pressed stroke paints half weights
    w.resize_panel.params["pressure"] = "strength"
    assert brush.pressure == "strength"
    stroke(c, [(x, 320) for x in range(150, 451, 10)], [0.5] * 31)
    mask = w.doc.state.protect
    assert 120 <= mask[320, 300] <= 135 and (mask[260:, 300] > 0).sum() >= 2 * radius - 2
    w.doc.undo_stack.undo()
    assert w.doc.state.protect[320, 300] == 0


def test_a_pen_leaves_the_other_tools_to_its_mouse_events(editor):
    """Tools without a pen of their own get the pen's events again as a mouse's."""
    w, c = editor, editor.canvas
    w.open_path(COFFEE)
    assert w.canvas.tool is w.tools["contour"]
    assert not tablet(c, "press", (200, 200), 0.5)
