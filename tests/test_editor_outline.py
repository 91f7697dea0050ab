"""Objects from pixels in the editor, driven like a user drives it: the offer of an image's
opaque region, the Select Object tool (GrabCut in a worker thread), the expansion
control, holes on the canvas and in the solver's problem."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from PySide6.QtCore import Qt

from ebd.defaults import EXPANSION
from ebd.project.edits import EditState

from .conftest import ROOT
from .test_editor import dialogs, drawn, editor, frame_array, mouse  # noqa: F401 - fixtures

ROCKET = ROOT / "assets" / "rocket.jpg"


def shoot(w, tmp_path: Path, name: str) -> None:
    """A screenshot of the window, in EBD_TEST_SHOTS when set (to look at), else tmp_path."""
    w.screenshot().save(str(Path(os.environ.get("EBD_TEST_SHOTS") or tmp_path) / name))


def ring_png(path, size=(240, 200)) -> None:
    """An RGBA picture of a ring (anti-aliased) on transparency: an object with a hole."""
    import cv2

    w, h = size
    rgba = np.zeros((h * 4, w * 4, 4), np.uint8)
    cv2.circle(rgba, (480, 400), 320, (200, 120, 40, 255), -1, cv2.LINE_AA)
    cv2.circle(rgba, (480, 400), 140, (0, 0, 0, 0), -1, cv2.LINE_AA)
    rgba[..., :3] = np.where(rgba[..., 3:] > 0, (200, 120, 40), 0)
    Image.fromarray(cv2.resize(rgba, size, interpolation=cv2.INTER_AREA), "RGBA").save(path)


def test_an_image_with_transparency_offers_its_opaque_region(editor, qtbot, tmp_path):
    w = editor
    path = tmp_path / "ring.png"
    ring_png(path)
    w.open_path(path)
    assert w.alpha_button.isVisible() and w.alpha_action.isEnabled()
    w.alpha_button.click()
    qtbot.waitUntil(lambda: w.doc.state.closed, timeout=10000)
    s = w.doc.state
    assert len(s.holes) == 1 and not w.alpha_button.isVisible()
    assert w.canvas.tool is w.tools["handles"]
    assert w.doc.undo_stack.count() == 1  # one step
    problem = w.session.deform_problem()
    assert len(problem.objects[0].holes) == 1 and problem.objects[0].expansion == EXPANSION
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    centroids = w.mesh.rest[w.mesh.triangles].mean(axis=1)
    assert np.hypot(*(centroids - (120, 100)).T).min() > 30  # nothing in the hole
    # a handle in the hole is not added; one on the ring is
    mouse(w.canvas, "press", (120, 100))
    mouse(w.canvas, "release", (120, 100))
    mouse(w.canvas, "press", (120, 40))
    mouse(w.canvas, "release", (120, 40))
    assert len(w.doc.state.rest) == 1
    w.set_tool("contour")
    drawn(w.canvas, qtbot)
    shoot(w, tmp_path, "alpha.png")
    w.doc.undo_stack.undo()  # the handle
    w.doc.undo_stack.undo()  # the object
    assert not w.doc.state.closed and w.doc.state.holes == []


def test_an_opaque_image_is_not_offered_and_the_action_says_why(editor, qtbot):
    w = editor
    w.open_path(ROCKET)
    assert not w.alpha_button.isVisible() and not w.alpha_action.isEnabled()
    w.object_from_alpha()
    assert "no alpha channel" in w.statusBar().currentMessage()
    assert not w.doc.state.closed


def test_select_object_outlines_the_rocket_in_a_worker(editor, qtbot, tmp_path):
    w, c = editor, editor.canvas
    w.open_path(ROCKET)
    w.tool_actions["select"].trigger()
    assert c.tool is w.tools["select"]
    mouse(c, "press", (296, 120))
    mouse(c, "move", (330, 300))
    mouse(c, "move", (354, 410))
    assert len(w.tools["select"].overlays()) == 1  # the rectangle is drawn
    mouse(c, "release", (354, 410))
    assert w.outline_job is not None and w.busy.isVisible()  # the GUI goes on meanwhile
    qtbot.waitUntil(lambda: w.doc.state.closed, timeout=20000)
    qtbot.waitUntil(lambda: w.outline_job is None, timeout=5000)
    assert not w.busy.isVisible()
    contour = np.asarray(w.doc.state.contour)
    assert 296 <= contour[:, 0].min() and contour[:, 0].max() <= 354
    assert w.doc.undo_stack.count() == 1
    # the proposal is today's contour: its points drag like any
    w.set_tool("contour")
    top = int(np.argmin(contour[:, 1]))
    mouse(c, "press", contour[top])
    mouse(c, "move", contour[top] + (0, -6))
    mouse(c, "release", contour[top] + (0, -6))
    assert w.doc.state.contour[top][1] == pytest.approx(contour[top, 1] - 6)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    assert w.wait_converged()
    drawn(w.canvas, qtbot)
    shoot(w, tmp_path, "grabcut.png")


def test_a_lasso_that_finds_nothing_says_so_and_keeps_the_work(editor, qtbot, tmp_path):
    w, c = editor, editor.canvas
    flat = tmp_path / "flat.png"
    Image.new("RGB", (200, 160), (90, 90, 90)).save(flat)
    w.open_path(flat)
    w.set_tool("select")
    points = [(40, 40), (160, 40), (160, 120), (40, 120)]
    mouse(c, "press", points[0], modifiers=Qt.ShiftModifier)
    for p in points[1:] + [(40, 60)]:
        mouse(c, "move", p, modifiers=Qt.ShiftModifier)
    mouse(c, "release", (40, 60), modifiers=Qt.ShiftModifier)
    qtbot.waitUntil(lambda: w.outline_job is None, timeout=20000)
    assert "Select object:" in w.statusBar().currentMessage()
    assert not w.doc.state.closed and w.doc.undo_stack.count() == 0


def test_the_expansion_control_remeshes(editor, qtbot):
    w = editor
    w.open_path(ROCKET)
    assert w.doc.state.expansion == EXPANSION
    w.doc.state.set_outline([(300, 150), (340, 150), (340, 400), (300, 400)], [], w.doc.size)
    w.doc.state_changed.emit()
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    width = np.ptp(w.mesh.rest[:, 0])
    assert width == pytest.approx(40 + 2 * EXPANSION, abs=0.3)
    w.deform_panel.params["expansion"] = 6.0
    assert w.doc.state.expansion == 6.0
    qtbot.waitUntil(lambda: w.mesh is not None and np.ptp(w.mesh.rest[:, 0]) > 50,
                    timeout=10000)
    w.doc.undo_stack.undo()
    assert w.doc.state.expansion == EXPANSION


def test_holes_and_expansion_survive_a_save(editor, qtbot, tmp_path):
    w = editor
    path = tmp_path / "ring.png"
    ring_png(path)
    w.open_path(path)
    w.object_from_alpha()
    qtbot.waitUntil(lambda: w.doc.state.closed, timeout=10000)
    project = tmp_path / "ring.ebd.json"
    assert w.files.save_to(project)
    state, _, _ = EditState.from_project(w.doc.to_project(), w.doc.size, project)
    assert state.same(w.doc.state)
    w.open_path(project)
    assert len(w.doc.state.holes) == 1 and w.doc.state.expansion == EXPANSION
