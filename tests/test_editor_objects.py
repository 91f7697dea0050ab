"""Several objects in the editor: a second object drawn, selected by a click, brought
forward and sent backward (the overlap on screen shows the one in front), a handle
turned by an Alt-drag, all undoable and saved."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt

from ebd.editor.tools import shown_targets
from ebd.project.document import load_project

from .test_editor import click, dialogs, drawn, editor, frame_array, mouse  # noqa: F401 - fixtures
from .test_objects import BLUE, BLUE_SQUARE, RED, RED_SQUARE, squares_image


def draw(w, contour) -> None:
    for p in contour:
        click(w.canvas, p)
    click(w.canvas, contour[0])
    assert w.doc.state.closed


def shown_colour(w, p) -> np.ndarray:
    """The canvas's colour at the scene point ``p``."""
    pixels = frame_array(w.canvas)
    x, y = (w.canvas.to_widget(np.asarray(p, float)) * w.canvas.devicePixelRatio()).astype(int)
    return pixels[y, x, :3].astype(int)


def settle(w, qtbot, handles: int) -> None:
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == handles,
                    timeout=15000)
    assert w.wait_converged()
    drawn(w.canvas, qtbot)


def two_squares(w, qtbot, tmp_path) -> None:
    """Both squares outlined, two handles each; the red one's dragged onto the blue."""
    w.open_path(tmp_path / squares_image(tmp_path))
    draw(w, RED_SQUARE)
    for p in [(60, 100), (110, 100)]:
        click(w.canvas, p)
    w.new_object()
    assert w.doc.state.active == 1 and w.canvas.tool is w.tools["contour"]
    draw(w, BLUE_SQUARE)
    for p in [(190, 100), (240, 100)]:
        click(w.canvas, p)
    settle(w, qtbot, 4)
    click(w.canvas, (85, 80))  # inside the red square: it becomes the one edited
    assert w.doc.state.active == 0 and w.doc.undo_stack.undoText() == "Select object 1"
    w.tools["handles"].selected = {0, 1}
    mouse(w.canvas, "press", (60, 100))
    for k in range(1, 14):
        mouse(w.canvas, "move", (60 + 10 * k, 100))
    mouse(w.canvas, "release", (190, 100))
    settle(w, qtbot, 4)


def test_objects_overlap_in_the_order_their_depths_give(editor, qtbot, tmp_path):
    w = editor
    two_squares(w, qtbot, tmp_path)
    assert np.abs(shown_colour(w, (215, 100)) - BLUE).max() < 40  # ties: the later in front
    w.tools["handles"].selected = set()
    w.move_in_depth(1.0)  # the whole red object forward
    assert w.doc.state.depths == [1.0, 1.0]
    settle(w, qtbot, 4)
    assert np.abs(shown_colour(w, (215, 100)) - RED).max() < 40
    w.doc.undo_stack.undo()
    settle(w, qtbot, 4)
    assert np.abs(shown_colour(w, (215, 100)) - BLUE).max() < 40
    w.doc.undo_stack.redo()
    path = tmp_path / "two.ebd.json"
    assert w.files.save_to(path)
    project = load_project(path)
    assert len(project.objects) == 2 and list(project.objects[0].depths()) == [1.0, 1.0]


def two_handles_on_the_red_square(w, qtbot, tmp_path):
    """The red square outlined, with handles at (50, 100) and (120, 100), settled."""
    w.open_path(tmp_path / squares_image(tmp_path))
    draw(w, RED_SQUARE)
    for p in [(50, 100), (120, 100)]:
        click(w.canvas, p)
    settle(w, qtbot, 2)
    return w


def test_an_alt_drag_turns_a_handle(editor, qtbot, tmp_path):
    w = two_handles_on_the_red_square(editor, qtbot, tmp_path)
    # grab to the right of the handle as drawn, then go round to above it: 90 degrees
    x, y = shown_targets(w)[0]
    mouse(w.canvas, "press", (x, y), modifiers=Qt.AltModifier)
    for a in np.radians(np.linspace(0, 90, 10)):
        mouse(w.canvas, "move", (x + 20 * np.cos(a), y - 20 * np.sin(a)),
              modifiers=Qt.AltModifier)
    mouse(w.canvas, "release", (x, y - 20), modifiers=Qt.AltModifier)
    assert w.doc.state.angles[0] == 90.0 and w.doc.undo_stack.undoText() == "Turn handle"
    # the turn is a new setup on the same mesh: the old settled frame stays on screen, and
    # is not the new state's picture (an export waits for that)
    assert w.last_frame.generation != w.generation and not w.session.settled()
    settle(w, qtbot, 2)
    assert np.isclose(w.worker._prepared.problem.objects[0].angles[0], 90.0)
    w.tools["handles"].free_rotation(0)
    assert w.doc.state.angles[0] is None
    w.doc.undo_stack.undo()
    assert w.doc.state.angles[0] == 90.0


def test_an_overlapping_contour_is_refused_and_the_work_kept(editor, qtbot, tmp_path, dialogs):
    w = editor
    w.open_path(tmp_path / squares_image(tmp_path))
    draw(w, RED_SQUARE)
    w.new_object()
    for p in [(100, 50), (200, 50), (200, 150), (100, 150)]:
        click(w.canvas, p)
    click(w.canvas, (100, 50))
    assert not w.doc.state.closed and "another object" in dialogs.messages[-1]
    assert w.doc.state.objects[0].closed and len(w.doc.state.objects) == 2
    w.delete_object()
    assert len(w.doc.state.objects) == 1 and w.doc.state.closed


def ring_point(w, centre, degrees: float) -> np.ndarray:
    """The scene point on the rotation ring around ``centre`` at ``degrees``
    (counter-clockwise on screen)."""
    r = w.tools["handles"].RING / w.canvas.zoom
    a = np.radians(degrees)
    return np.asarray(centre, float) + r * np.array([np.cos(a), -np.sin(a)])


def test_a_click_on_the_ring_that_turns_nothing_adds_a_handle(editor, qtbot, tmp_path):
    """The ring of a lone selected handle lies about 30 screen px round it, where another
    handle often goes: a click there (no turn) adds that handle, as a click beside the
    ring does, and leaves the first unturned; a press that turns still turns."""
    w = two_handles_on_the_red_square(editor, qtbot, tmp_path)
    click(w.canvas, (50, 100))
    assert w.tools["handles"].selected == {0}
    centre = shown_targets(w)[0]  # the ring is drawn round the handle as drawn
    click(w.canvas, ring_point(w, centre, 0.0))
    assert len(w.doc.state.targets) == 3 and w.doc.state.angles[0] is None
    assert w.doc.undo_stack.undoText() == "Add handle"
    assert w.tools["handles"].selected == {2}
    assert np.abs(np.subtract(w.doc.state.targets[2], ring_point(w, centre, 0.0))).max() < 1.0
    w.doc.undo_stack.undo()
    click(w.canvas, (50, 100))
    mouse(w.canvas, "press", ring_point(w, centre, 0.0))
    mouse(w.canvas, "move", ring_point(w, centre, 30.0))
    mouse(w.canvas, "release", ring_point(w, centre, 30.0))
    assert len(w.doc.state.targets) == 2 and abs(w.doc.state.angles[0] - 30.0) <= 1.0


def test_the_rotation_ring_and_the_angle_field_turn_a_handle(editor, qtbot, tmp_path):
    w = two_handles_on_the_red_square(editor, qtbot, tmp_path)
    click(w.canvas, (50, 100))  # the handle alone is selected: its ring shows
    field = w.pins.field
    assert w.tools["handles"].selected == {0} and field.fixed.isEnabled()
    assert not field.fixed.isChecked()
    target = w.doc.state.targets[0]
    centre = shown_targets(w)[0]  # the ring is drawn round the handle as drawn
    # grab the ring at 20 degrees, go round by 125 degrees
    mouse(w.canvas, "press", ring_point(w, centre, 20.0))
    for a in np.linspace(20.0, 145.0, 12):
        mouse(w.canvas, "move", ring_point(w, centre, a))
    mouse(w.canvas, "release", ring_point(w, centre, 145.0))
    assert abs(w.doc.state.angles[0] - 125.0) <= 1.0
    assert w.doc.undo_stack.undoText() == "Turn handle" and w.doc.state.targets[0] == target
    assert field.fixed.isChecked() and abs(field.angle.value() - 125.0) <= 1.0
    # the panel's field sets the angle exactly, as one undo step
    field.angle.setValue(-30.0)
    assert w.doc.state.angles[0] == -30.0
    assert w.doc.undo_stack.undoText() == "Set handle angle"
    w.doc.undo_stack.undo()
    assert abs(w.doc.state.angles[0] - 125.0) <= 1.0 and abs(field.angle.value() - 125.0) <= 1.0
    field.fixed.setChecked(False)
    assert w.doc.state.angles[0] is None
    assert w.doc.undo_stack.undoText() == "Free rotation"
    field.fixed.setChecked(True)  # fixed at 0 degrees: a step of its own, so named
    assert w.doc.state.angles[0] == 0.0
    assert w.doc.undo_stack.undoText() == "Fix handle rotation"
    w.doc.undo_stack.undo()
    assert w.doc.state.angles[0] is None
    # with two handles selected there is no ring, and the field is off: the press on
    # the shape where the ring was adds a handle
    w.tools["handles"].selected = {0, 1}
    assert not field.fixed.isEnabled()
    click(w.canvas, ring_point(w, centre, 0.0))
    assert w.doc.state.angles[0] is None and len(w.doc.state.targets) == 3
