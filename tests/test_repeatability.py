"""One state, one picture: the editor's settled picture against cold solves of its state.

Whatever path led to a state (a long drag and its undo, a reset pose, a reopened
file, a slider detour), the settled picture is the command line's for that state.
"""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from PySide6.QtWidgets import QMessageBox

from ebd.jobs import deforming
from ebd.model.prepare import image_saliency
from ebd.model.problems import ResizeProblem
from ebd.project.document import load_project
from ebd.solver.resize import build_resize_solver

from .conftest import ROOT
from .test_editor import (  # noqa: F401 - fixtures
    caught_up,
    crash,
    cup_project,
    dialogs,
    editor,
    make_window,
    mouse,
    recovery_dir,
    vertex_targets,
)
from .test_worker import recording_worker

SAMPLE = ROOT / "assets" / "rocket-bend.ebd.json"


def settled_vertices(w) -> np.ndarray:
    assert w.wait_converged()
    return w.canvas.vertices.copy()


def test_drag_undo_reset_and_reopen_show_the_state_picture(editor, qtbot, tmp_path, dialogs):
    w, c = editor, editor.canvas
    assert w.open_path(SAMPLE)
    bent = settled_vertices(w)
    # the command line's picture of the same project
    job = deforming.solve_project(load_project(SAMPLE))
    assert np.abs(job.result.vertices - bent).max() <= 0.25
    # a long, extreme drag of the nose handle, then undo: the picture comes back
    w.set_tool("handles")
    nose = np.array(w.doc.state.targets[4])
    mouse(c, "press", nose)
    for k in range(1, 80):
        a = k / 79 * 2 * np.pi
        mouse(c, "move", nose + [-150 * np.sin(a), 120 * (1 - np.cos(a)) + 40 * np.sin(3 * a)])
        if k % 8 == 0:
            caught_up(w, qtbot)
    mouse(c, "move", nose + [-60.0, 90.0])
    mouse(c, "release", nose + [-60.0, 90.0])
    dragged = settled_vertices(w)
    assert np.abs(dragged - bent).max() > 20
    w.doc.undo_stack.undo()
    assert np.abs(settled_vertices(w) - bent).max() <= 0.25
    # Reset Pose: every handle at rest gives the rest mesh; undo brings the bend back
    w.reset_pose()
    assert w.doc.state.targets == w.doc.state.rest
    assert np.abs(settled_vertices(w) - w.mesh.rest).max() <= 0.05
    w.doc.undo_stack.undo()
    assert np.abs(settled_vertices(w) - bent).max() <= 0.25
    # saved and reopened in another window: the same picture
    path = tmp_path / "again.ebd.json"
    assert w.files.save_to(path)
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)  # the sample's image lies outside tmp_path
    assert w2.open_path(path)
    assert np.abs(settled_vertices(w2) - bent).max() <= 0.25
    w2.doc.undo_stack.setClean()
    w2.close()


def test_a_recovered_project_shows_the_picture_it_had(qtbot, dialogs, tmp_path, recovery_dir):
    """Handles dragged, autosaved, the editor crashed: reopening the project restores the
    work, and the picture is the one shown before the crash."""
    project = cup_project(tmp_path)
    w = make_window(qtbot)
    assert w.open_path(project)
    s = w.doc.state
    before = w.doc.snapshot()
    s.rest, s.targets = [(230.0, 200.0), (400.0, 200.0)], [(230.0, 200.0), (455.0, 140.0)]
    w.doc.commit(before, "Add handles")
    shown = settled_vertices(w)
    w.autosave()
    crash(w)
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)
    assert w2.open_path(project)
    assert w2.doc.state.targets == s.targets
    assert np.abs(settled_vertices(w2) - shown).max() <= 0.25
    w2.doc.undo_stack.setClean()
    w2.close()


@pytest.fixture
def resize_worker(qtbot, monkeypatch):
    w = recording_worker(monkeypatch, 0.0)
    yield w
    w.stop()


def test_a_slider_detour_settles_to_the_cold_solve(resize_worker, qtbot):
    """Coffee x1.5, slid to x2.4, to x0.6 and back to x1.5 in 15 px steps with the
    editor's warm starts: the settled grid is the cold solve's."""
    w = resize_worker
    image = np.asarray(Image.open(ROOT / "assets" / "coffee.jpg").convert("RGBA"))
    h, width = image.shape[:2]
    w.post_setup(ResizeProblem(image), (int(1.5 * width), h))
    qtbot.waitUntil(lambda: bool(w.frames) and w.frames[-1].converged, timeout=20000)
    path = [*range(int(1.5 * width), int(2.4 * width), 15),
            *range(int(2.4 * width), int(0.6 * width), -15),
            *range(int(0.6 * width), int(1.5 * width), 15), int(1.5 * width)]
    for x in path:
        seq = w.post_target((x, h))
        qtbot.waitUntil(lambda s=seq: any(f.seq == s for f in w.frames), timeout=5000)
    qtbot.waitUntil(lambda: w.frames[-1].seq == seq and w.frames[-1].converged, timeout=20000)
    settled = w.frames[-1].vertices
    cold = build_resize_solver(image_saliency(image, None)).solve((int(1.5 * width), h))
    assert np.abs(settled - cold.vertices).max() <= 0.25
    # previews along the way were warm-started: not every one equals a cold solve
    assert any(not f.converged for f in w.frames)


def test_scrub_onion_skin_and_compare_view_agree(editor, qtbot):
    """A keyframe's picture: scrubbed to, as an onion-skin outline, and in the
    compare view, all the same vertices."""
    from ebd.jobs.compare import compare_deform

    w = editor
    assert w.open_path(SAMPLE)
    settled_vertices(w)
    s = w.doc.state
    bent, rest = list(s.targets), list(s.rest)
    w.timeline.onion.setChecked(True)
    w.timeline.set_frame(0)
    w.set_keyframe()
    w.timeline.set_frame(20)
    w.reset_pose()
    w.set_keyframe()
    w.timeline.set_frame(10)  # between the keys: the onion skin shows both
    qtbot.waitUntil(lambda: len(w.canvas.onion) == 2, timeout=20000)
    onion = {tuple(map(tuple, np.round(p[w.mesh.handles], 6))): p for p, _ in w.canvas.onion}
    w.timeline.set_frame(0)
    at_key = settled_vertices(w)
    assert w.doc.state.targets == bent
    pose = onion[tuple(map(tuple, np.round(vertex_targets(w, bent), 6)))]
    assert np.abs(pose - at_key).max() <= 0.25
    w.timeline.set_frame(20)
    assert np.abs(settled_vertices(w) - w.mesh.rest).max() <= 0.05
    assert w.doc.state.targets == rest
    w.timeline.set_frame(0)
    settled_vertices(w)
    comp = compare_deform("sample", w.doc.to_project(), w.doc.image, ("ebd",))
    assert np.abs(comp.entries[0].vertices - at_key).max() <= 0.25
