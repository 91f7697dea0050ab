"""The timeline with several objects: the onion skin of a scene whose objects have their
own handles and keys, and the key track's gestures (the playhead over a key, a key
dragged, the picture after a scrub)."""
from __future__ import annotations

import json

import numpy as np
from PIL import Image
from PySide6.QtCore import QEvent, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication

from ebd.jobs import deforming

from .test_editor import dialogs, editor  # noqa: F401 - fixtures
from .test_editor_rig import CONTOUR

#: Three squares of a 300x200 image, and the handles (rest points) of each: 1, 2 and 3.
SQUARES = [[(20, 60), (90, 60), (90, 140), (20, 140)],
           [(115, 60), (185, 60), (185, 140), (115, 140)],
           [(210, 60), (280, 60), (280, 140), (210, 140)]]
HANDLES = [[(55, 100)], [(130, 100), (170, 100)], [(225, 80), (265, 80), (245, 125)]]


def three_squares(folder) -> str:
    """A project of three objects: the first keyed at frames 0 and 10, the second at 0
    and 20, the third not keyed (its handles hold still)."""
    img = np.full((200, 300, 3), 255, np.uint8)
    for (x0, y0), _, (x1, y1), _ in SQUARES:
        img[y0:y1, x0:x1] = (200, 40 + x0 // 2, 60)
    Image.fromarray(img).save(folder / "three.png")
    moves = [(0, 30), (15, 0), None]
    objects = []
    for contour, rest, move in zip(SQUARES, HANDLES, moves):
        handles = [{"rest": list(p), "target": list(p)} for p in rest]
        obj = {"contour": contour, "handles": handles, "mesh": {"max_area": 120}}
        if move is not None:
            last = 10 if move[1] else 20
            moved = [[x + move[0], y + move[1]] for x, y in rest]
            obj["keyframes"] = [{"frame": 0, "targets": [list(p) for p in rest]},
                                {"frame": last, "targets": moved}]
        objects.append(obj)
    doc = {"image": "three.png", "animation": {"frames": 24}, "objects": objects}
    path = folder / "three.ebd.json"
    path.write_text(json.dumps(doc))
    return path


def at_handles(w, vertices: np.ndarray) -> np.ndarray:
    return vertices[w.mesh.handles]


def vertex_targets(w, targets: np.ndarray) -> np.ndarray:
    """Where the handles' vertices go for scene ``targets``."""
    rest = np.concatenate([np.asarray(o.rest, float) for o in w.doc.state.objects])
    return targets + w.mesh.rest[w.mesh.handles] - rest


def test_onion_skin_with_three_objects_of_their_own_handles(editor, qtbot, tmp_path):
    w = editor
    failures: list[str] = []
    w.worker.signals.failed.connect(failures.append)
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 6, timeout=15000)
    w.doc.state.select_object(1)  # the edited object is not the one whose keys are nearest
    w.timeline.onion.setChecked(True)
    w.timeline.set_frame(5)
    qtbot.waitUntil(lambda: len(w.canvas.onion) == 2, timeout=20000)
    assert not failures
    (before, _), (after, _) = w.canvas.onion
    s = w.doc.state
    assert s.neighbouring_keys(5) == (0, 10)
    for pose, frame in ((before, 0), (after, 10)):
        expected = vertex_targets(w, s.scene_targets_at(frame))
        assert np.abs(at_handles(w, pose) - expected).max() < 1e-6
    # at frame 10 the second object is halfway to its last key, the third where it was
    assert np.allclose(s.scene_targets_at(10)[1:3], [[137.5, 100], [177.5, 100]])
    assert np.allclose(s.scene_targets_at(10)[3:], HANDLES[2])
    # past the first object's last key, the next key is the second object's
    w.timeline.set_frame(15)
    qtbot.waitUntil(lambda: len(w.canvas.onion) == 2 and np.abs(
        at_handles(w, w.canvas.onion[1][0])
        - vertex_targets(w, s.scene_targets_at(20))).max() < 1e-6, timeout=20000)
    assert not failures


def bar_event(bar, kind: str, x: float, y: float) -> None:
    """A left-button mouse event on the timeline's key bar, at widget point (x, y)."""
    local = QPointF(x, y)
    glob = QPointF(bar.mapToGlobal(local.toPoint()))
    types = {"press": QEvent.MouseButtonPress, "move": QEvent.MouseMove,
             "release": QEvent.MouseButtonRelease}
    held = Qt.NoButton if kind == "release" else Qt.LeftButton
    button = Qt.NoButton if kind == "move" else Qt.LeftButton
    QApplication.sendEvent(bar, QMouseEvent(types[kind], local, glob, button, held,
                                            Qt.NoModifier))


def settled_solve(w, frame: int) -> np.ndarray:
    """The command line's picture of the project at ``frame`` (a cold solve)."""
    w.doc.state.show_frame(frame)
    return deforming.solve_project(w.doc.to_project()).result.vertices


def test_a_scrub_from_a_key_leaves_the_key_and_shows_the_frame(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    bar, s = w.timeline.bar, w.doc.state
    w.timeline.set_frame(10)  # the playhead on the first object's last key
    keys = [list(o.keyframes) for o in s.objects]
    # pressed on the playhead, on the key track and on the ruler: a scrub each time
    for y in (bar.track_y(), bar.RULER / 2):
        x = bar._x(10)
        bar_event(bar, "press", x, y)
        for f in (9, 7, 4):
            bar_event(bar, "move", bar._x(f), y)
        bar_event(bar, "release", bar._x(4), y)
        assert w.current_frame == 4 and bar.frame == 4
        assert [list(o.keyframes) for o in s.objects] == keys
        w.timeline.set_frame(10)
    # after the scrub, the canvas settles on the frame's own picture
    bar_event(bar, "press", bar._x(10), bar.RULER / 2)
    bar_event(bar, "move", bar._x(6), bar.RULER / 2)
    bar_event(bar, "release", bar._x(6), bar.RULER / 2)
    assert w.wait_converged()
    shown = w.canvas.vertices.copy()
    assert np.abs(shown - settled_solve(w, 6)).max() <= 0.25
    # a key beside the playhead is dragged on the key track, and the playhead stays:
    # the frame shows the moved keys' pose at once, and settles on its picture
    w.timeline.set_frame(4)
    bar_event(bar, "press", bar._x(10), bar.track_y())
    bar_event(bar, "move", bar._x(14), bar.track_y())
    bar_event(bar, "release", bar._x(14), bar.track_y())
    assert w.current_frame == 4 and [f for f, _ in s.objects[0].keyframes] == [0, 14]
    assert w.doc.undo_stack.undoText() == "Move keyframe 10 to 14"
    assert np.allclose(s.scene_targets(), s.scene_targets_at(4))
    assert w.wait_converged()
    assert np.abs(w.canvas.vertices - settled_solve(w, 4)).max() <= 0.25


def test_a_new_file_starts_paused_at_frame_0_without_auto_key(editor, qtbot, tmp_path,
                                                              dialogs):
    """What one file's session chose (the frame, playback, Auto-Key, the dope sheet's
    scroll) does not carry over into the next file opened, whose pose stays as saved; a
    timeline made shorter brings the current frame within it."""
    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    w.rig.show_docks()
    w.timeline.set_frame(23)
    w.rig.auto_key_action.setChecked(True)
    w.timeline.play.setChecked(True)
    assert w.playback.playing
    short = tmp_path / "short"
    short.mkdir()
    doc = json.loads(three_squares(short).read_text())
    doc["animation"]["frames"] = 21  # its keys end at 20
    (short / "three.ebd.json").write_text(json.dumps(doc))
    assert w.open_path(short / "three.ebd.json"), dialogs.messages
    assert w.current_frame == 0 and w.timeline.bar.frame == 0
    assert w.timeline.frame.value() == 0
    assert not w.playback.playing and not w.timeline.play.isChecked()
    assert not w.timeline.timer.isActive()
    assert not w.rig.auto_key_action.isChecked()
    assert w.rig.scroll.verticalScrollBar().value() == 0
    assert w.timeline.play_range(21) == (0, 20, "loop")
    assert not w.doc.dirty
    assert np.allclose(w.doc.state.scene_targets(),
                       [p for handles in HANDLES for p in handles])
    # a shorter timeline: the playhead, and with it the current frame, at its last frame
    w.timeline.set_frame(6)
    w.timeline.length.setValue(4)
    assert w.timeline.bar.frame == w.current_frame == 3


def test_a_file_opened_while_another_plays_plays_itself(editor, qtbot, tmp_path, dialogs):
    """Playing a scene of six handles, then opening a project of five: the poses asked of
    the first are not solved on the second's mesh (no error), and the second plays."""
    from .test_editor import SWAY

    w = editor
    failures: list[str] = []
    w.worker.signals.failed.connect(failures.append)
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 6, timeout=15000)
    w.timeline.play.setChecked(True)
    qtbot.waitUntil(lambda: bool(w.playback._asked), timeout=15000)
    assert w.open_path(SWAY), dialogs.messages
    assert w.wait_converged()
    assert len(w.mesh.handles) == 5 and not w.playback.playing
    w.timeline.play.setChecked(True)
    qtbot.waitUntil(lambda: w.playback.clock is not None and w.playback.clock.shown >= 3,
                    timeout=30000)
    w.timeline.play.setChecked(False)
    assert failures == [] and not w.status_iter.text().startswith("not solved")


def posed_at(w, frame: int) -> bool:
    """Whether the state shows ``frame``'s pose, as a scrub there poses it."""
    probe = w.doc.state.copy()
    probe.show_frame(frame)
    return (np.array_equal(probe.scene_targets(), w.doc.state.scene_targets())
            and [o.angles for o in probe.objects] == [o.angles for o in w.doc.state.objects])


def test_undo_and_redo_at_another_frame_show_the_playheads_frame(editor, qtbot, tmp_path):
    """A pin keyed at frame 10 (Auto-Key), then the playhead at 0: undo and redo there
    show frame 0's pose, as a scrub to it does (the steps' states were posed at frame 10,
    and the canvas had shown that pose with the playhead at 0)."""
    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    s = w.doc.state
    assert s.active == 0
    w.rig.auto_key_action.setChecked(True)
    w.timeline.set_frame(10)
    w.tools["handles"].selected = {0}
    w.pins.show()
    w.pins.field.fixed.setChecked(True)
    w.pins.field.angle.setValue(90.0)
    assert w.doc.state.objects[0].angles == [90.0]
    w.timeline.set_frame(0)
    at_0 = w.doc.state.scene_targets().copy()
    assert np.allclose(at_0, [p for handles in HANDLES for p in handles])

    for step in (w.doc.undo_stack.undo, w.doc.undo_stack.redo, w.doc.undo_stack.undo):
        step()
        assert w.current_frame == 0 and posed_at(w, 0)
        assert np.allclose(w.doc.state.scene_targets(), at_0)  # not frame 10's, 30 px on
    assert w.wait_converged()
    assert np.abs(w.canvas.vertices - settled_solve(w, 0)).max() <= 0.25


def test_the_interpolation_box_is_off_once_every_key_has_its_own_easing(editor, qtbot,
                                                                        tmp_path):
    """The timeline's one interpolation eases whole-pose keyframes: once every keyed
    object is keyed per channel, the box is off and its tooltip sends to the Curve Editor
    (it had still said "linear" over keys the Dope Sheet showed as Bezier)."""
    from ebd.project import keying

    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    box = w.timeline.interp
    assert box.isEnabled()

    def per_channel(s) -> None:
        for o in s.objects[:2]:
            keying.set_keys(o, keying.channel_rows(o), 5, s.interpolation, s.n_frames)

    assert w.objects.edit("Key frame 5", per_channel)
    assert not w.doc.state.objects[0].keyframes and w.doc.state.objects[0].keys
    assert not box.isEnabled() and "Curve Editor" in box.toolTip()
    w.doc.undo_stack.undo()
    assert box.isEnabled() and "whole-pose" in box.toolTip()


def test_merged_steps_resize_mode_and_a_shorter_timeline_show_the_playheads_frame(
        editor, qtbot, tmp_path):
    """The playhead's pose after: the redo of a slider's steps merged across a scrub (made
    at frames 0 and 10, redone at 0); an undo made in Resize mode, seen back in Deform; a
    timeline shortened under the playhead, which drops a key past its end (the state had
    kept frame 10's or frame 15's pose)."""
    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    stack = w.doc.undo_stack
    w.params.param_changed("lambda_r", w.doc.state.lambda_r + 0.01)
    w.timeline.set_frame(10)
    w.params.param_changed("lambda_r", w.doc.state.lambda_r + 0.01)
    assert stack.count() == 1 and stack.undoText() == "Change rigid from"  # one step
    stack.undo()
    w.timeline.set_frame(0)
    stack.redo()
    assert w.current_frame == 0 and posed_at(w, 0)
    w.timeline.set_frame(10)
    assert w.objects.edit("Send backward", lambda s: s.move_in_depth({0}, -0.1))
    w.timeline.set_frame(0)
    w.set_mode("resize")
    stack.undo()
    w.set_mode("deform")
    assert w.current_frame == 0 and posed_at(w, 0)
    w.timeline.set_frame(15)
    w.timeline.length.setValue(12)  # the second object's key at 20 goes
    assert w.doc.state.n_frames == 12 and w.current_frame == 11
    assert all(f < 12 for o in w.doc.state.objects for f, _ in o.keyframes)
    assert posed_at(w, 11)
    stack.undo()
    assert w.doc.state.n_frames == 24 and posed_at(w, w.current_frame)


def test_a_wheel_over_the_timelines_boxes_still_steps_them(editor, qtbot, tmp_path):
    """The timeline scrolls only sideways: a wheel over its frame box steps the frame, as
    it did (the panels' filter had sent it to a scroll area with nothing to scroll)."""
    from .test_editor_desk import wheel

    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    w.timeline.set_frame(5)
    wheel(w.timeline.frame, 1)
    assert w.current_frame == 6


def test_the_dope_sheet_opens_tall_enough_for_six_rows(editor, qtbot, tmp_path):
    """Brought up (the Bones tool, View > Dope Sheet), the dope sheet shows six of its
    rows at least, where the window has the room (it had opened with the timeline's
    height: about two rows)."""
    from ebd.editor.rig import ROWS_SHOWN

    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    sheet = w.rig.sheet
    w.rig.show_docks()
    qtbot.waitUntil(lambda: sheet.isVisible() and len(sheet.rows) > ROWS_SHOWN)
    wanted = sheet.RULER + sheet.ROW * ROWS_SHOWN
    qtbot.waitUntil(lambda: w.rig.scroll.viewport().height() >= wanted)
    assert w.canvas.height() > w.height() / 3  # the canvas keeps most of the window


def test_a_scrub_that_only_turns_a_pin_shows_the_frames_picture(editor, qtbot, tmp_path):
    """Two frames with the same targets and another pin angle: a scrub between them
    settles on each frame's own picture (the command line's), not on the picture of the
    angle the solver was last set up with."""
    img = np.full((160, 240, 3), 250, np.uint8)
    img[50:110, 25:225] = (60, 120, 200)
    img[50:110, 25:225:12] = (240, 200, 40)
    Image.fromarray(img).save(tmp_path / "limb.png")
    doc = {"image": "limb.png", "contour": CONTOUR, "mesh": {"max_area": 150},
           "handles": [{"rest": [40, 80], "target": [40, 80]},
                       {"rest": [200, 80], "target": [200, 80], "angle": 0.0}],
           "animation": {"frames": 24},
           "keys": [{"channel": "pin", "handle": 1, "frame": 0, "value": 60.0},
                    {"channel": "pin", "handle": 1, "frame": 10, "value": 0.0}]}
    (tmp_path / "pin.ebd.json").write_text(json.dumps(doc))
    w = editor
    assert w.open_path(str(tmp_path / "pin.ebd.json"))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    for frame, angle in ((10, 0.0), (0, 60.0), (5, 30.0)):
        w.timeline.set_frame(frame)
        assert w.doc.state.objects[0].angles[1] == angle
        assert w.wait_converged()
        shown = w.canvas.vertices.copy()
        assert np.abs(shown - settled_solve(w, frame)).max() <= 0.25, frame


def test_the_view_menu_brings_the_dope_sheet_and_curve_editor_to_the_front(editor, qtbot,
                                                                            tmp_path):
    """Each is a tab behind the timeline or the energy plot: its View entry shows it as
    the front tab (it had opened behind the other, and looked as if nothing happened)."""
    w = editor
    assert w.open_path(three_squares(tmp_path))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=15000)
    rig = w.rig
    for dock, other in ((rig.dope_dock, w.timeline_dock), (rig.curve_dock, w.plot_dock)):
        assert dock.isHidden()
        dock.toggleViewAction().trigger()
        qtbot.waitUntil(lambda dock=dock: not dock.visibleRegion().isEmpty())
        assert other.visibleRegion().isEmpty()  # behind it
