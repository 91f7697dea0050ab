"""The rig in the editor, driven like a user drives it: bones drawn and posed on the
canvas (forward and inverse kinematics), the dope sheet's box selection, moves, deletes
and copy and paste, the curve editor's Bezier handles, auto-key, and loop and ping-pong
playback; each edit one undo step."""
from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
from PIL import Image
from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QHelpEvent, QKeyEvent, QMouseEvent
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QToolTip

from ebd.editor.tools import shown_targets
from ebd.project.bones import end_point, forward, rotate
from ebd.project.channels import BONE, HANDLE, PIN, value_at
from ebd.project.easing import EASINGS, Easing

from .conftest import ROOT
from .test_editor import dialogs, editor, mouse  # noqa: F401 - fixtures

CONTOUR = [(20, 40), (230, 40), (230, 120), (20, 120)]


def limb_project(folder: Path, keyed: bool = False) -> Path:
    """A 240x160 picture of a bar, its outline and one handle; ``keyed``: a bone and keys
    on the handle (frames 0 and 10) and the bone (0, 10 and 20)."""
    img = np.full((160, 240, 3), 250, np.uint8)
    img[50:110, 25:225] = (60, 120, 200)
    img[50:110, 25:225:12] = (240, 200, 40)
    Image.fromarray(img).save(folder / "limb.png")
    doc: dict = {"image": "limb.png", "contour": CONTOUR, "mesh": {"max_area": 150},
                 "handles": [{"rest": [200, 80], "target": [200, 80]}],
                 "animation": {"frames": 24}}
    if keyed:
        doc["bones"] = [{"name": "arm", "head": [40, 80], "tail": [120, 80]}]
        doc["keys"] = [
            {"channel": "handle", "handle": 0, "frame": 0, "value": [200, 80]},
            {"channel": "handle", "handle": 0, "frame": 10, "value": [200, 95]},
            {"channel": "bone", "bone": "arm", "frame": 0, "value": 0},
            {"channel": "bone", "bone": "arm", "frame": 10, "value": 20},
            {"channel": "bone", "bone": "arm", "frame": 20, "value": 0}]
    path = folder / "limb.ebd.json"
    path.write_text(json.dumps(doc))
    return path


def shot(w, tmp_path, name: str) -> None:
    """A screenshot of the window, in EBD_TEST_SHOTS when set (to look at)."""
    w.screenshot().save(str(Path(os.environ.get("EBD_TEST_SHOTS") or tmp_path) / name))


def drag(canvas, points, modifiers=Qt.NoModifier) -> None:
    mouse(canvas, "press", points[0], modifiers=modifiers)
    for p in points[1:]:
        mouse(canvas, "move", p, modifiers=modifiers)
    mouse(canvas, "release", points[-1], modifiers=modifiers)


def bones_of(w):
    return w.doc.state.objects[w.doc.state.active].bones


def test_bone_chain_drawn_turned_and_posed_by_ik(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(limb_project(tmp_path))
    assert not w.rig.dope_dock.isVisible()  # until the rig is used
    w.set_tool("bones")
    assert w.tool_actions["bones"].isChecked() and w.rig.dope_dock.isVisible()
    drag(w.canvas, [(40, 80), (70, 80), (100, 80)])
    drag(w.canvas, [(100, 80), (130, 80), (160, 80)], Qt.ShiftModifier)  # a child
    upper, lower = bones_of(w)
    assert (upper.parent, lower.parent) == (None, upper.name)
    assert lower.head == upper.tail and np.allclose([upper.tail, lower.tail],
                                                    [(100, 80), (160, 80)], atol=1e-6)
    # refusals: one line each, the bones kept
    drag(w.canvas, [(40, 140), (120, 140)])
    assert "outside" in w.statusBar().currentMessage() and len(bones_of(w)) == 2
    w.statusBar().clearMessage()
    drag(w.canvas, [(60, 60), (60, 60)])  # a click beside the bones: it deselects, no more
    assert w.tools["bones"].selected is None and len(bones_of(w)) == 2
    jitter = 1.0 / w.canvas.zoom  # a screen pixel: still a click, no bone of a pixel
    drag(w.canvas, [(60, 60), (60 + jitter, 60 + jitter)])
    assert len(bones_of(w)) == 2
    assert w.statusBar().currentMessage() == "" and w.doc.undo_stack.count() == 2
    drag(w.canvas, [(160, 80), (160, 80)], Qt.ShiftModifier)  # a child of no length
    assert "length" in w.statusBar().currentMessage() and len(bones_of(w)) == 2
    w.statusBar().clearMessage()
    drag(w.canvas, [(160, 80), (160 + jitter, 80 + jitter)], Qt.ShiftModifier)  # nor a pixel
    assert "length" in w.statusBar().currentMessage() and len(bones_of(w)) == 2
    steps = w.doc.undo_stack.count()
    # forward kinematics: the root's tail dragged 30 degrees about its head
    a = math.radians(30)
    drag(w.canvas, [(100, 80), (40 + 60 * math.cos(a), 80 - 60 * math.sin(a))])
    upper, lower = bones_of(w)
    assert abs(upper.angle - 30) < 1e-9 and lower.angle == 0
    placed = forward(bones_of(w))
    child_tail = placed[lower.name].apply(lower.head, lower.tail)
    by_hand = np.array([40, 80]) + rotate([120, 0], 30)  # the child turned with it
    assert np.abs(child_tail - by_hand).max() < 1e-9
    # a turn cancelled by Escape halfway: the pose it began with, no undo step
    mouse(w.canvas, "press", tuple(child_tail))
    mouse(w.canvas, "move", (150, 120))
    QApplication.sendEvent(w.canvas, QKeyEvent(QEvent.KeyPress, Qt.Key_Escape, Qt.NoModifier))
    mouse(w.canvas, "release", (150, 120))
    assert [b.angle for b in bones_of(w)] == [upper.angle, 0]
    assert w.doc.undo_stack.count() == steps + 1
    # inverse kinematics: the chain's end Ctrl-dragged to a reachable target
    target = (150.0, 55.0)
    drag(w.canvas, [tuple(child_tail), (155, 60), target], Qt.ControlModifier)
    assert np.linalg.norm(end_point(bones_of(w), lower.name) - target) < 0.01
    assert w.doc.undo_stack.count() == steps + 2
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) > 3, timeout=15000)
    assert w.wait_converged()
    shot(w, tmp_path, "rig-posed-chain.png")
    w.doc.undo_stack.undo()  # the IK pose
    assert abs(bones_of(w)[0].angle - 30) < 1e-9
    w.doc.undo_stack.undo()  # the turn
    assert [b.angle for b in bones_of(w)] == [0, 0]
    w.tools["bones"].selected = upper.name
    QApplication.sendEvent(w.canvas, QKeyEvent(QEvent.KeyPress, Qt.Key_Delete, Qt.NoModifier))
    assert bones_of(w) == ()  # with its child
    w.doc.undo_stack.undo()
    assert len(bones_of(w)) == 2


def sheet_event(sheet, kind: str, pos: QPointF, modifiers=Qt.NoModifier) -> None:
    types = {"press": QEvent.MouseButtonPress, "move": QEvent.MouseMove,
             "release": QEvent.MouseButtonRelease}
    buttons = Qt.NoButton if kind == "release" else Qt.LeftButton
    button = Qt.NoButton if kind == "move" else Qt.LeftButton
    glob = QPointF(sheet.mapToGlobal(pos.toPoint()))
    QApplication.sendEvent(sheet, QMouseEvent(types[kind], pos, glob, button, buttons,
                                              modifiers))


def typed(w, qtbot, widget, key, modifiers=Qt.NoModifier) -> None:
    """A key typed into the focused ``widget`` as the window system sends it: past the
    window's shortcuts first."""
    w.activateWindow()
    widget.setFocus()
    qtbot.waitUntil(widget.hasFocus)
    QTest.keyClick(w.windowHandle(), key, modifiers)


def frames_of(w, row) -> list[int]:
    """The frames of the keys of a dope sheet's ``row``: (object, channel)."""
    index, channel = row
    o = w.doc.state.objects[index]
    return sorted(k.frame for k in o.keys if k.channel == channel)


def test_dope_sheet_box_select_move_delete_copy_paste_with_undo(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    sheet, arm, handle = w.rig.sheet, (0, (BONE, "arm")), (0, (HANDLE, 0))
    w.rig.show_docks()  # as View > Dope Sheet does
    qtbot.waitUntil(lambda: sheet.isVisible() and len(sheet.rows) == 2)
    assert [c for _, c in sheet.rows] == [handle, arm]  # one object: no heading row
    # a box around the bone's keys at 10 and 20
    a, b = sheet.key_point((arm, 10)), sheet.key_point((arm, 20))
    sheet_event(sheet, "press", a + QPointF(-12, -8))
    sheet_event(sheet, "move", b + QPointF(4, 8))
    sheet_event(sheet, "release", b + QPointF(4, 8))
    assert sheet.selected == {(arm, 10), (arm, 20)}
    # dragged 2 frames later: one undo step
    to = QPointF(sheet.x_of(12), a.y())
    sheet_event(sheet, "press", a)
    sheet_event(sheet, "move", to)
    sheet_event(sheet, "release", to)
    assert frames_of(w, arm) == [0, 12, 22] and sheet.selected == {(arm, 12), (arm, 22)}
    w.doc.undo_stack.undo()
    assert frames_of(w, arm) == [0, 10, 20]
    w.doc.undo_stack.redo()
    sheet.select({(arm, 12), (arm, 22)})  # undo dropped the selection of the keys it moved
    # copy the two, paste them at frame 2 (over the handle's row too: not on it)
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier)
    w.timeline.set_frame(1)
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    assert frames_of(w, arm) == [0, 1, 11, 12, 22]
    values = {k.frame: k.value for k in w.doc.state.objects[0].keys if k.channel == arm[1]}
    assert values[1] == values[12] == (20.0,) and values[11] == values[22] == (0.0,)
    w.doc.undo_stack.undo()
    assert frames_of(w, arm) == [0, 12, 22]
    # a click selects one key, Delete deletes it
    sheet_event(sheet, "press", sheet.key_point((handle, 10)))
    sheet_event(sheet, "release", sheet.key_point((handle, 10)))
    assert sheet.selected == {(handle, 10)}
    typed(w, qtbot, sheet, Qt.Key_Delete)  # the keys', not the handles (the window's Delete)
    assert frames_of(w, handle) == [0] and frames_of(w, arm) == [0, 12, 22]
    assert len(w.doc.state.targets) == 1
    w.doc.undo_stack.undo()
    assert frames_of(w, handle) == [0, 10]
    sheet.select(set())  # Delete with nothing selected: how to select, nothing deleted
    steps = w.doc.undo_stack.count()
    typed(w, qtbot, sheet, Qt.Key_Delete)
    assert "No keys are selected" in w.statusBar().currentMessage()
    assert w.doc.undo_stack.count() == steps and len(w.doc.state.targets) == 1
    sheet.select({(arm, 12), (handle, 10)})
    assert w.wait_converged()
    shot(w, tmp_path, "rig-dope-sheet.png")


def test_the_dope_sheet_shows_every_object_and_edits_them_in_one_step(editor, qtbot,
                                                                        tmp_path):
    """Three objects: a heading row each and their handles' rows below; a box over two
    objects' keys moves both in one undo step, a move one of them refuses moves neither,
    copy and paste keep their timing across the objects, and Delete deletes both."""
    from .test_editor_timeline import three_squares

    w = editor
    assert w.open_path(three_squares(tmp_path))
    sheet = w.rig.sheet
    w.rig.show_docks()
    qtbot.waitUntil(lambda: sheet.isVisible() and len(sheet.rows) == 9)
    assert [label for label, c in sheet.rows if c is None] == [
        "Object 1", "Object 2", "Object 3"]
    first, second = (0, (HANDLE, 0)), (1, (HANDLE, 0))
    assert [c for _, c in sheet.rows if c is not None][:3] == [first, second, (1, (HANDLE, 1))]
    # each row says its object too, for when the heading has scrolled away; the label's
    # tooltip is the whole name
    assert [label for label, c in sheet.rows if c is not None][:3] == [
        "1: handle 1", "2: handle 1", "2: handle 2"]
    y = sheet.key_point((second, 0)).y()
    QApplication.sendEvent(sheet, QHelpEvent(QEvent.ToolTip, QPoint(10, int(y)),
                                             sheet.mapToGlobal(QPoint(10, int(y)))))
    assert QToolTip.text() == "2: handle 1"
    assert frames_of(w, first) == [] and sheet.keys[first] == {0: "linear", 10: "linear"}
    a, b = sheet.key_point((first, 10)), sheet.key_point((second, 20))
    sheet_event(sheet, "press", a + QPointF(-8, -8))
    sheet_event(sheet, "move", b + QPointF(4, 8))
    sheet_event(sheet, "release", b + QPointF(4, 8))
    assert sheet.selected == {(first, 10), (second, 20)}
    steps = w.doc.undo_stack.count()
    to = QPointF(sheet.x_of(12), a.y())
    sheet_event(sheet, "press", a)
    sheet_event(sheet, "move", to)
    sheet_event(sheet, "release", to)
    assert frames_of(w, first) == [0, 12] and frames_of(w, second) == [0, 22]
    assert frames_of(w, (1, (HANDLE, 1))) == [0, 20]  # not selected: stays
    assert w.doc.undo_stack.count() == steps + 1
    w.doc.undo_stack.undo()
    assert sheet.keys[first] == {0: "linear", 10: "linear"}  # the objects' keyframes again
    assert sheet.keys[second] == {0: "linear", 20: "linear"}
    w.doc.undo_stack.redo()
    sheet.select({(first, 12), (second, 22)})
    w.rig.move_keys(2)  # the second's key would leave the 24 frames: neither moves
    assert frames_of(w, first) == [0, 12] and frames_of(w, second) == [0, 22]
    assert w.statusBar().currentMessage() == ("Object 2: Frame 24 is outside the timeline "
                                              "(0..23)")
    assert w.doc.undo_stack.count() == steps + 1
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier)
    w.timeline.set_frame(2)
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    assert frames_of(w, first) == [0, 2, 12] and frames_of(w, second) == [0, 12, 22]
    assert sheet.selected == {(first, 2), (second, 12)}
    assert w.statusBar().currentMessage() == "Pasted 2 keys at frame 2"
    typed(w, qtbot, sheet, Qt.Key_Delete)
    assert frames_of(w, first) == [0, 12] and frames_of(w, second) == [0, 22]
    w.doc.undo_stack.undo()
    assert frames_of(w, first) == [0, 2, 12] and frames_of(w, second) == [0, 12, 22]
    # one easing for every selected key, in one undo step
    sheet.select({(first, 0), (second, 0)})
    steps = w.doc.undo_stack.index()
    w.rig.set_easing(Easing("ease-in-out"))
    assert sheet.keys[first][0] == sheet.keys[second][0] == "ease-in-out"
    assert w.doc.undo_stack.index() == steps + 1
    # keys of one object paste back onto it, whichever object is active, until another
    # object is made active after the copy: then onto that one
    w.doc.state.select_object(0)
    sheet.select({(second, 22)})
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier)
    w.timeline.set_frame(6)
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    assert frames_of(w, second) == [0, 6, 12, 22] and frames_of(w, first) == [0, 2, 12]
    assert w.statusBar().currentMessage() == "Pasted 1 key at frame 6 onto object 2"
    w.doc.undo_stack.undo()
    before = w.doc.undo_stack.index()
    w.objects.edit("Move handle", lambda s: s.targets.__setitem__(0, (56.0, 101.0)))
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)  # the active one edited, not chosen
    assert frames_of(w, second) == [0, 6, 12, 22]
    w.doc.undo_stack.undo()
    w.select_object(2)
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    assert frames_of(w, (2, (HANDLE, 0))) == [6] and frames_of(w, second) == [0, 12, 22]
    assert w.doc.undo_stack.undoText() == "Paste 1 key at frame 6"
    while w.doc.undo_stack.index() > before:
        w.doc.undo_stack.undo()
    assert w.wait_converged()
    shot(w, tmp_path, "rig-dope-sheet-objects.png")
    # the first object deleted: nothing stays selected under the renumbered rows, and the
    # keys copied from the two objects go back onto those two, wherever they now are
    sheet.select({(first, 2), (second, 12)})
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier)
    sheet.select({(first, 0)})
    w.doc.state.active = 0
    w.objects.delete_object()
    assert sheet.selected == set()
    assert len(w.doc.state.objects) == 2
    w.timeline.set_frame(4)
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    assert "has changed or is gone" in w.statusBar().currentMessage()
    assert frames_of(w, (0, (HANDLE, 0))) == [0, 12, 22]  # nothing pasted
    w.doc.undo_stack.undo()  # the object back
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    assert frames_of(w, first) == [0, 2, 4, 12] and frames_of(w, second) == [0, 12, 14, 22]
    # scrolled down, the frame ruler stays at the top of the rows in view, and scrubs there
    bar = sheet.parentWidget().parentWidget().verticalScrollBar()
    qtbot.waitUntil(lambda: bar.maximum() > 0)
    bar.setValue(bar.maximum())
    top = sheet.ruler_top()
    assert top == bar.maximum() > 0
    sheet_event(sheet, "press", QPointF(sheet.x_of(7), top + 5))
    sheet_event(sheet, "release", QPointF(sheet.x_of(7), top + 5))
    assert w.timeline.bar.frame == 7
    # and under it, the heading of the object whose rows are in view; a press there takes
    # no key of the row it covers
    row, y = sheet.sticky_heading()
    first = sheet.rows[sheet.row_at(top + sheet.RULER)][0]
    assert y == top + sheet.RULER and sheet.rows[row][0] == f"Object {first.split(':')[0]}"
    sheet.select(set())
    for f in (0, 12, 14, 22):
        sheet_event(sheet, "press", QPointF(sheet.x_of(f), y + sheet.ROW / 2))
        sheet_event(sheet, "release", QPointF(sheet.x_of(f), y + sheet.ROW / 2))
    assert sheet.selected == set()
    # half-way past the second object's heading, the first's is pushed up by it
    second_heading = [r for r, (_, c) in enumerate(sheet.rows) if c is None][1]
    bar.setValue(int(sheet.ROW * (second_heading - 0.5)))
    assert sheet.ruler_top() == bar.value()
    assert sheet.sticky_heading() == (0, sheet.RULER + sheet.ROW * (second_heading - 1))
    bar.setValue(bar.maximum())
    shot(w, tmp_path, "rig-dope-sheet-scrolled.png")


def plot_event(plot, kind: str, pos: QPointF) -> None:
    types = {"press": QEvent.MouseButtonPress, "move": QEvent.MouseMove,
             "release": QEvent.MouseButtonRelease}
    buttons = Qt.NoButton if kind == "release" else Qt.LeftButton
    button = Qt.NoButton if kind == "move" else Qt.LeftButton
    glob = QPointF(plot.mapToGlobal(pos.toPoint()))
    QApplication.sendEvent(plot.viewport(), QMouseEvent(types[kind], pos, glob, button,
                                                        buttons, Qt.NoModifier))


def test_curve_editor_drags_a_bezier_monotone_in_time(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    w.rig.show_docks()  # as View > Curve Editor does
    sheet, curves, arm = w.rig.sheet, w.rig.curves, (BONE, "arm")
    sheet.select({((0, arm), 0)})
    assert curves.kind.currentText() == "linear" and "frame 0 to 10" in curves.info.text()
    curves.kind.setCurrentIndex(EASINGS.index("bezier"))
    curves.kind.activated.emit(EASINGS.index("bezier"))
    key = next(k for k in w.doc.state.objects[0].keys if (k.channel, k.frame) == (arm, 0))
    assert key.easing.kind == "bezier"
    steps = w.doc.undo_stack.count()
    plot = curves.plot
    qtbot.waitUntil(lambda: plot.isVisible() and plot.plotItem.vb.width() > 100)
    start = plot.handle_pos(1)
    beyond = QPointF(plot.width() + 50, start.y() - 40)  # past x = 1: kept at 1
    lifted = plot._at(beyond)[1]
    plot_event(plot, "press", start)
    plot_event(plot, "move", (start + beyond) / 2)
    plot_event(plot, "move", beyond)
    plot_event(plot, "release", beyond)
    key = next(k for k in w.doc.state.objects[0].keys if (k.channel, k.frame) == (arm, 0))
    x1, y1, x2, y2 = key.easing.curve
    assert x2 == 1.0 and y2 == lifted > 2 / 3 and 0 <= x1 <= 1  # from linear's (2/3, 2/3)
    assert w.doc.undo_stack.count() == steps + 1
    t = np.linspace(0, 1, 41)  # the curve runs forward in time: x(s) monotone
    s = np.linspace(0, 1, 41)
    xs = 3 * (1 - s) ** 2 * s * x1 + 3 * (1 - s) * s ** 2 * x2 + s ** 3
    assert np.all(np.diff(xs) >= 0) and t[-1] == 1
    shot(w, tmp_path, "rig-curve-editor.png")
    w.doc.undo_stack.undo()
    key = next(k for k in w.doc.state.objects[0].keys if (k.channel, k.frame) == (arm, 0))
    assert key.easing.curve != (x1, y1, x2, y2)


def test_a_bezier_handle_dragged_back_leaves_the_other_where_it_is(editor, qtbot, tmp_path):
    """A handle dragged above the curve's range grows the progress axis; dragged back,
    the axis stays, so the other handle stays under the mouse's next press (the axis had
    shrunk back, moving it)."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    w.rig.show_docks()
    sheet, curves, arm = w.rig.sheet, w.rig.curves, (BONE, "arm")
    sheet.select({((0, arm), 0)})
    curves.kind.setCurrentIndex(EASINGS.index("bezier"))
    curves.kind.activated.emit(EASINGS.index("bezier"))
    plot = curves.plot
    qtbot.waitUntil(lambda: plot.isVisible() and plot.plotItem.vb.width() > 100)
    top = plot.plotItem.vb.mapViewToScene(QPointF(0.5, 1.1)).y()
    start = plot.handle_pos(1)
    high = QPointF(start.x(), plot.mapFromScene(QPointF(0, top)).y() - 30.0)  # above 1.1

    def drag_handle(a, b) -> None:
        plot_event(plot, "press", a)
        plot_event(plot, "move", b)
        plot_event(plot, "release", b)
    drag_handle(start, high)
    assert plot.plotItem.vb.viewRange()[1][1] > 1.2  # grown to hold it
    other = plot.handle_pos(0)
    x2 = plot.handles[1][0]
    down = QPointF(plot.mapFromScene(plot.plotItem.vb.mapViewToScene(QPointF(x2, 0.8))))
    drag_handle(plot.handle_pos(1), down)
    key = next(k for k in w.doc.state.objects[0].keys if (k.channel, k.frame) == (arm, 0))
    assert key.easing.curve[3] < 1.0  # back down
    moved = plot.handle_pos(0) - other
    assert abs(moved.x()) < 0.5 and abs(moved.y()) < 0.5, moved


def test_curve_editor_draws_a_catmull_rom_key_as_its_span_plays(editor, qtbot, tmp_path):
    """A Catmull-Rom key's curve is its span's progress as the timeline plays it (the
    keys around it bend it), not the straight line it had been drawn as."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    w.rig.show_docks()
    sheet, curves, arm = w.rig.sheet, w.rig.curves, (BONE, "arm")
    sheet.select({((0, arm), 0)})  # the arm's keys: 0, 20 and 0 degrees at 0, 10 and 20
    curves.kind.setCurrentIndex(EASINGS.index("catmull-rom"))
    curves.kind.activated.emit(EASINGS.index("catmull-rom"))
    o = w.doc.state.objects[0]
    assert next(k for k in o.keys if (k.channel, k.frame) == (arm, 0)).easing.kind == \
        "catmull-rom"
    xs, ys = curves.plot.curve_item.getData()
    track = [k for k in o.keys if k.channel == arm]
    played = np.array([value_at(track, f)[0] for f in 10 * np.asarray(xs)])
    assert np.allclose(ys, played / 20.0, atol=1e-9)
    assert np.abs(ys - xs).max() > 0.05  # a bend, not the straight line
    shot(w, tmp_path, "rig-curve-catmull-rom.png")


def test_auto_key_keys_a_moved_handle_at_the_current_frame(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(limb_project(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None)
    w.set_tool("handles")
    w.timeline.set_frame(6)
    w.rig.auto_key_action.setChecked(True)
    at = shown_targets(w)[0]  # where the handle is drawn: its vertex, beside its point
    drag(w.canvas, [at, at + (5, 5), at + (10, 10)])
    o = w.doc.state.objects[0]
    assert [(k.channel, k.frame) for k in o.keys] == [((HANDLE, 0), 6)]
    assert np.allclose(o.keys[0].value, (210, 90), atol=1e-6)
    assert w.doc.undo_stack.undoText() == "Move handle"
    # the whole pose copied, and pasted at frame 12 over another: keyed there too
    w.rig.copy_pose_button.click()
    w.timeline.set_frame(12)
    at = shown_targets(w)[0]
    drag(w.canvas, [at, at - (20, 20)])
    assert np.allclose(w.doc.state.targets, [(190, 70)], atol=1e-6)
    w.rig.paste_pose_button.click()
    assert np.allclose(w.doc.state.targets, [(210, 90)], atol=1e-6)
    assert [k.frame for k in w.doc.state.objects[0].keys] == [6, 12]
    assert np.allclose(w.doc.state.objects[0].keys[1].value, (210, 90), atol=1e-6)
    assert w.doc.undo_stack.undoText() == "Paste pose"
    w.doc.undo_stack.undo()
    w.doc.undo_stack.undo()  # the move at 12, keyed there
    assert [k.frame for k in w.doc.state.objects[0].keys] == [6]
    w.doc.undo_stack.undo()  # the move and its key: one step
    assert w.doc.state.objects[0].keys == () and w.doc.state.targets == [(200.0, 80.0)]
    w.rig.auto_key_action.setChecked(False)
    at = shown_targets(w)[0]
    drag(w.canvas, [at, at + (10, 10)])
    assert w.doc.state.objects[0].keys == ()
    assert np.allclose(w.doc.state.targets, [(210, 90)], atol=1e-6)


def test_loop_and_ping_pong_over_a_range(editor):
    timeline = editor.timeline
    seen: list[int] = []
    timeline.frame_changed.connect(seen.append)
    timeline.range_in.setValue(3)
    timeline.range_out.setValue(6)
    timeline.set_frame(5)
    timeline.play.setChecked(True)  # no keyframes: each tick moves the playhead on
    timeline.timer.stop()  # the test's ticks alone
    seen.clear()
    for _ in range(6):
        timeline.timer.timeout.emit()
    assert seen == [6, 3, 4, 5, 6, 3]
    timeline.play_mode.setCurrentText("ping-pong")
    seen.clear()
    for _ in range(8):
        timeline.timer.timeout.emit()
    assert seen == [4, 5, 6, 5, 4, 3, 4, 5]


def test_the_playback_range_and_mode_are_kept_with_the_project(editor, tmp_path):
    """The range and mode set in the timeline are saved as the project's ``playback``
    and shown again when it is opened or reloaded; a range to the end still runs to the
    end of a longer timeline, and a new image plays the whole range again."""
    w, timeline = editor, editor.timeline
    project = limb_project(tmp_path, keyed=True)
    assert w.open_path(project)
    assert "playback" not in json.loads(project.read_text())
    timeline.range_in.setValue(3)
    timeline.range_out.setValue(6)
    timeline.play_mode.setCurrentText("ping-pong")
    assert w.files.save_to(project)
    assert json.loads(project.read_text())["playback"] == {"mode": "ping-pong", "in": 3,
                                                           "out": 6, "frame": 0}
    timeline.range_in.setValue(0)
    timeline.range_out.setValue(timeline.range_out.maximum())
    timeline.play_mode.setCurrentText("loop")
    assert w.open_path(project)
    assert (timeline.play_range(w.doc.state.n_frames)) == (3, 6, "ping-pong")
    timeline.range_out.setValue(timeline.range_out.maximum())  # to the end
    assert w.files.save_to(project)
    assert json.loads(project.read_text())["playback"] == {"mode": "ping-pong", "in": 3,
                                                           "out": None, "frame": 0}
    doc = json.loads(project.read_text())
    doc["animation"]["frames"] = 40
    doc["playback"] = {"mode": "loop", "in": 2, "out": 9}
    project.write_text(json.dumps(doc))  # another program's edit, then the reload
    assert w.files.reload_from_disk()
    assert timeline.play_range(40) == (2, 9, "loop")
    w.params.param_changed("n_frames", 6)  # shorter: the range within it
    assert timeline.play_range(6) == (2, 5, "loop")
    w.doc.undo_stack.undo()  # and back
    assert timeline.play_range(40) == (2, 9, "loop")
    doc["playback"] = {"mode": "loop", "in": 2, "out": None}
    project.write_text(json.dumps(doc))
    assert w.open_path(project)
    assert timeline.play_range(40) == (2, 39, "loop")
    w.params.param_changed("n_frames", 60)
    assert timeline.play_range(60) == (2, 59, "loop")
    timeline.range_out.setValue(30)
    w.params.param_changed("n_frames", 12)  # shorter, saved, opened and longer again
    assert timeline.play_range(12) == (2, 11, "loop") and w.files.save_to(project)
    assert json.loads(project.read_text())["playback"] == {"mode": "loop", "in": 2, "out": 30,
                                                           "frame": 0}
    assert w.open_path(project)
    assert timeline.play_range(12) == (2, 11, "loop")
    w.params.param_changed("n_frames", 60)
    assert timeline.play_range(60) == (2, 30, "loop")
    w.doc.open_image(tmp_path / "limb.png")
    assert timeline.play_range(w.doc.state.n_frames) == (0, w.doc.state.n_frames - 1, "loop")
    assert w.doc.to_project().extra.get("playback") is None


def test_a_project_reopens_at_the_frame_it_was_saved_at(editor, tmp_path):
    """The pose a project keeps is the one shown when it was saved: it reopens (and
    reloads) with the playhead at that frame, so a key set at once keys that frame (it had
    reopened at frame 0 over frame 12's pose, and K keyed that pose at frame 0)."""
    w, timeline = editor, editor.timeline
    project = tmp_path / "sway.ebd.json"
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    shutil.copy(ROOT / "assets" / doc["image"], tmp_path / doc["image"])
    project.write_text(json.dumps(doc))
    assert w.open_path(project)
    timeline.set_frame(12)
    at_12 = [tuple(t) for t in w.doc.state.targets]
    assert at_12 != [tuple(h["target"]) for h in doc["handles"]]  # frame 0's pose
    assert w.files.save_to(project)
    assert json.loads(project.read_text())["playback"]["frame"] == 12
    timeline.set_frame(0)
    assert w.open_path(project)
    assert w.keyframes.current_frame == 12 and timeline.frame.value() == 12
    assert w.rig.sheet.frame == 12
    assert [tuple(t) for t in w.doc.state.targets] == at_12
    keys_before = [k["frame"] for k in doc["animation"]["keyframes"]]
    w.keyframes.set_keyframe()
    assert sorted({f for f, _ in w.doc.state.keyframes}) == sorted({*keys_before, 12})
    timeline.set_frame(30)
    assert w.files.save_to(project)
    timeline.set_frame(5)
    assert w.files.reload_from_disk()
    assert w.keyframes.current_frame == 30


def test_undo_of_a_reload_at_another_frame_brings_the_work_back(editor, tmp_path):
    """Unkeyed work at frame 5, then Reload from disk of a file saved at frame 30 with an
    unkeyed pose of its own: Undo shows the work again at frame 5, and Redo the file's
    pose at frame 30 (each had been posed at the other's frame by its keys, losing it);
    the Delete Keyframe button follows the playhead."""
    from ebd.project.objects import as_point

    w, timeline = editor, editor.timeline
    project = tmp_path / "sway.ebd.json"
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    shutil.copy(ROOT / "assets" / doc["image"], tmp_path / doc["image"])
    project.write_text(json.dumps(doc))

    def nudge(s):
        o = s.objects[s.active]
        o.targets = [as_point((x + 17.0, y + 9.0)) for x, y in o.targets]

    def pose():
        return [tuple(map(float, t)) for t in w.doc.state.targets]
    assert w.open_path(project)
    timeline.set_frame(30)
    assert w.objects.edit("Nudge", nudge)  # unkeyed, in the file
    on_disk = pose()
    assert w.files.save_to(project)
    timeline.set_frame(5)
    assert w.objects.edit("Nudge", nudge)  # unkeyed work
    work = pose()
    assert w.files.reload_from_disk()
    assert w.keyframes.current_frame == 30 and pose() == on_disk
    w.doc.undo_stack.undo()
    assert w.keyframes.current_frame == 5 and pose() == work
    w.doc.undo_stack.redo()
    assert w.keyframes.current_frame == 30 and pose() == on_disk
    keyed = sorted(f for f, _ in w.doc.state.keyframes)
    timeline.set_frame(1)
    doc = json.loads(project.read_text())
    doc["playback"]["frame"] = keyed[1]
    project.write_text(json.dumps(doc))
    assert w.files.reload_from_disk()
    assert w.keyframes.current_frame == keyed[1] and timeline.del_button.isEnabled()


def test_a_bad_playback_in_a_project_is_one_line_and_keeps_the_work(editor, dialogs,
                                                                    tmp_path):
    w = editor
    project = limb_project(tmp_path, keyed=True)
    assert w.open_path(project)
    kept = w.doc.snapshot()
    doc = json.loads(project.read_text())
    bad = tmp_path / "bad.ebd.json"
    for playback, words in [({"mode": "bounce"}, "unknown playback mode 'bounce'"),
                            ({"in": 5, "out": 2}, "playback.out must be a whole number from 5"),
                            ({"in": 10 ** 6}, "playback.in must be a whole number from 0"),
                            ({"mode": "x" * 5000}, "unknown playback mode 'xxx"),
                            ({"in": 2.5}, "playback.in must be a whole number"),
                            ([1, 2], "playback must be an object"),
                            ({"start": 1}, "unknown field 'start'")]:
        bad.write_text(json.dumps(dict(doc, playback=playback)))
        assert not w.open_path(bad)
        text = dialogs.messages[-1]
        assert words in text and "bad.ebd.json" in text and len(text.splitlines()) == 1, text
        assert len(text) < 300 + len(str(bad)), text
        assert w.doc.state.same(kept) and w.doc.path == project


def test_limits_that_keys_pass_say_which_keys_play_at_them(editor, tmp_path):
    """Limits set after keying: the keys past them are kept (they play at the limit), and
    the status bar names their frames, which the canvas alone does not show."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    w.set_tool("bones")
    w.tools["bones"].selected = "arm"
    w.bone_limits.field.limited.setChecked(True)
    w.bone_limits.field.high.setValue(15.0)
    message = w.statusBar().currentMessage()
    assert "Bone arm: a key past its limits (frame 10) plays at the limit" in message, message
    assert [k.value for k in w.doc.state.objects[0].keys if k.channel[0] == "bone"] == [
        (0.0,), (20.0,), (0.0,)]  # kept
    w.bone_limits.field.high.setValue(25.0)
    assert "past its limits" not in w.statusBar().currentMessage()


def test_the_dope_sheet_grows_for_the_bones_drawn_after_it_opened(editor, qtbot, tmp_path):
    """The sheet opened with one row (the Bones tool on an object of one handle): each
    bone drawn then adds a row, and the sheet grows to keep them in sight (it had stayed
    at its first height, hiding the second bone's row)."""
    w = editor
    assert w.open_path(limb_project(tmp_path))
    w.set_tool("bones")
    sheet = w.rig.sheet
    qtbot.waitUntil(lambda: sheet.isVisible() and len(sheet.rows) == 1)
    QApplication.processEvents()  # the sizing queued when it was brought up: one row
    drag(w.canvas, [(40, 80), (70, 80), (100, 80)])
    drag(w.canvas, [(100, 80), (130, 80), (160, 80)], Qt.ShiftModifier)
    drag(w.canvas, [(160, 80), (180, 80), (200, 70)], Qt.ShiftModifier)
    assert len(sheet.rows) == 4
    wanted = sheet.RULER + sheet.ROW * 4
    qtbot.waitUntil(lambda: w.rig.scroll.viewport().height() >= wanted)


def test_bone_limits_set_in_the_panel_hold_turns_and_ik_with_undo(editor, qtbot, tmp_path):
    """The selected bone's limits set in the deformation panel: its angle is brought
    within them and its keys are played within them, a turn and an IK drag stay within
    them, min > max is refused in one line with the limits kept, a limit edited keeps the
    other's exact value, and each change is one undo step."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    w.set_tool("bones")
    field = w.bone_limits.field
    assert not field.limited.isEnabled()  # no bone selected
    w.tools["bones"].selected = "arm"
    assert field.limited.isEnabled() and not field.limited.isChecked()
    steps = w.doc.undo_stack.count()
    field.high.setValue(15.0)  # not limited yet: nothing changes
    assert bones_of(w)[0].limits is None and w.doc.undo_stack.count() == steps
    field.limited.setChecked(True)
    assert bones_of(w)[0].limits == (-90.0, 15.0)
    obj = w.doc.state.objects[w.doc.state.active]
    assert [k.value[0] for k in obj.keys if k.channel == (BONE, "arm")] == [0, 20, 0]
    anim = w.doc.state.animation([w.doc.state.active]).objects[0]
    assert [anim.pose(f)["arm"] for f in (5, 10, 15)] == [10.0, 15.0, 10.0]  # held at 15
    field.low.setValue(-10.0)
    assert bones_of(w)[0].limits == (-10.0, 15.0)
    assert w.doc.undo_stack.count() == steps + 2
    field.low.setValue(40.0)  # above max: refused, kept
    assert "greater than max" in w.statusBar().currentMessage()
    assert bones_of(w)[0].limits == (-10.0, 15.0) and field.low.value() == -10.0
    # a turn of the tail 60 degrees about the head stops at the max
    head = np.array([40.0, 80.0])
    a = math.radians(60)
    drag(w.canvas, [(120, 80), tuple(head + 80 * np.array([math.cos(a), -math.sin(a)]))])
    assert bones_of(w)[0].angle == 15.0
    # the chain's end dragged below the bar by IK: at the min
    drag(w.canvas, [tuple(end_point(bones_of(w), "arm")), (100, 130), (110, 150)],
         Qt.ControlModifier)
    assert -10.0 - 1e-9 <= bones_of(w)[0].angle <= 15.0 + 1e-9
    assert abs(bones_of(w)[0].angle + 10.0) < 1e-6
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) > 1, timeout=15000)
    assert w.wait_converged()
    shot(w, tmp_path, "rig-bone-limits.png")
    w.bone_limits.show()
    w.bone_limits.field._shown = (-10.04, 15.0)  # as a file may give them: the box rounds
    field.high.setValue(14.0)
    assert bones_of(w)[0].limits == (-10.04, 14.0)
    w.doc.undo_stack.undo()
    for _ in range(4):  # the IK drag, the turn, the min, the limits
        w.doc.undo_stack.undo()
    assert bones_of(w)[0].limits is None and bones_of(w)[0].angle == 0
    obj = w.doc.state.objects[w.doc.state.active]
    assert [k.value[0] for k in obj.keys if k.channel == (BONE, "arm")] == [0, 20, 0]
    assert not field.limited.isChecked()


def test_auto_key_keys_a_turned_pin_and_freeing_it_drops_its_keys(editor, qtbot, tmp_path):
    """A pinned handle's angle set in the panel with auto-key on is keyed at the current
    frame (one undo step each), shows as a row of the dope sheet, turns at the frames
    between, and freeing the pin removes its keys with it."""
    w = editor
    assert w.open_path(limb_project(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None)
    w.set_tool("handles")
    w.tools["handles"].selected = frozenset({0})
    field = w.pins.field
    field.fixed.setChecked(True)  # pinned at 0 degrees: not a key
    assert w.doc.state.angles == [0.0] and w.doc.state.objects[0].keys == ()
    w.rig.auto_key_action.setChecked(True)
    steps = w.doc.undo_stack.count()
    for frame, angle in ((0, 10.0), (8, 50.0)):
        w.timeline.set_frame(frame)
        field.angle.setValue(angle)
    o = w.doc.state.objects[0]
    assert [(k.channel, k.frame, k.value) for k in o.keys] == [
        ((PIN, 0), 0, (10.0,)), ((PIN, 0), 8, (50.0,))]
    assert w.doc.undo_stack.count() == steps + 2
    assert "pin 1" in [label for label, _ in w.rig.sheet.rows]
    assert w.wait_converged()
    shot(w, tmp_path, "rig-pin-keys.png")
    w.timeline.set_frame(4)
    assert w.doc.state.angles == [30.0]  # the playhead's frame turns the pin
    field.fixed.setChecked(False)  # freed: its keys go
    assert w.doc.state.angles == [None] and w.doc.state.objects[0].keys == ()
    w.doc.undo_stack.undo()
    assert len(w.doc.state.objects[0].keys) == 2


def test_a_pin_first_keyed_after_the_pose_says_that_it_holds_back(editor, qtbot, tmp_path):
    """A pin keyed first at frame 20 of an object keyed from frame 0 turns the frames
    before too (a value holds before its first key): the status bar says so, and says
    nothing once the pin is keyed at frame 0 as well."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    qtbot.waitUntil(lambda: w.mesh is not None)
    w.set_tool("handles")
    w.tools["handles"].selected = frozenset({0})
    field = w.pins.field
    field.fixed.setChecked(True)
    w.rig.auto_key_action.setChecked(True)
    w.timeline.set_frame(20)
    field.angle.setValue(45.0)
    assert ((PIN, 0), 20) in [(k.channel, k.frame) for k in w.doc.state.objects[0].keys]
    held = ("Pin 1 is first keyed at frame 20, after keys from frame 0: before it, it holds "
            "that key's value. Key it at frame 0 to keep its value there.")
    qtbot.waitUntil(lambda: w.statusBar().currentMessage() == held)
    w.timeline.set_frame(5)
    assert w.doc.state.angles == [45.0]  # what the note warns of
    w.statusBar().clearMessage()
    w.timeline.set_frame(0)
    field.angle.setValue(0.0)
    w.timeline.set_frame(10)
    assert w.doc.state.angles == [22.5]
    # keys pasted as a channel's first, after the pose's: said after the paste's own words
    w.rig.show_docks()
    sheet = w.rig.sheet
    qtbot.waitUntil(lambda: sheet.isVisible())
    handle = (0, (HANDLE, 0))
    sheet.select({(handle, 10)})
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier)
    sheet.select({(handle, 0), (handle, 10)})
    w.statusBar().clearMessage()
    typed(w, qtbot, sheet, Qt.Key_Delete)
    QApplication.processEvents()  # a note would be said now
    assert w.statusBar().currentMessage() == ""  # the pin's keys are still the first
    w.timeline.set_frame(12)
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier)
    qtbot.waitUntil(lambda: "Handle 1 is first keyed at frame 12" in
                    w.statusBar().currentMessage())
    assert w.statusBar().currentMessage().startswith("Pasted 1 key at frame 12")


def test_the_bones_tool_shows_the_handles_dimmed(editor, qtbot, tmp_path):
    """With the Bones tool the handles still show, dimmed, where the picture has them (a
    refusal names a handle on a bone to move, and none was to be seen)."""
    import moderngl

    from ebd.editor.tools import RESTING_HANDLE

    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    assert w.wait_converged()
    w.set_tool("bones")
    points = [(p, c) for p, c, mode, _ in w.tools["bones"].overlays()
              if mode == moderngl.POINTS and np.allclose(c, RESTING_HANDLE)]
    assert len(points) == 1 and len(points[0][0]) == 1
    w.set_tool("handles")  # where the handle tool draws it
    drawn = [p for p, c, mode, _ in w.tools["handles"].overlays()
             if mode == moderngl.POINTS and len(p) == 1]
    assert np.array_equal(points[0][0], drawn[-1])


def test_a_pasted_pose_is_keyed_whole_with_auto_key(editor, qtbot, tmp_path):
    """With Auto-Key on, Paste Pose keys every handle and bone of the pose at the frame,
    those already there too (only changed channels had been keyed), in one step, and says
    so; with it off it poses without keys and says that."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    qtbot.waitUntil(lambda: w.mesh is not None)
    w.timeline.set_frame(10)
    w.rig.copy_pose_button.click()
    w.timeline.set_frame(15)  # the handle holds frame 10's value; the bone does not
    w.rig.auto_key_action.setChecked(True)
    steps = w.doc.undo_stack.count()
    w.rig.paste_pose_button.click()
    o = w.doc.state.objects[0]
    assert {k.channel for k in o.keys if k.frame == 15} == {(HANDLE, 0), (BONE, "arm")}
    assert w.doc.undo_stack.count() == steps + 1
    assert w.statusBar().currentMessage() == "Pasted the pose, keyed at frame 15"
    w.doc.undo_stack.undo()
    assert not any(k.frame == 15 for k in w.doc.state.objects[0].keys)
    w.rig.auto_key_action.setChecked(False)
    w.rig.paste_pose_button.click()
    assert not any(k.frame == 15 for k in w.doc.state.objects[0].keys)
    assert w.statusBar().currentMessage() == "Pasted the pose (Auto-Key is off: not keyed)"
