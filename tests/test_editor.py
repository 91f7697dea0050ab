"""The editor driven like a user drives it: a real window on Xvfb, mouse and key events."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from PIL import Image
from PySide6.QtCore import QEvent, QPointF, QSettings, Qt
from PySide6.QtGui import QKeyEvent, QMouseEvent
from PySide6.QtWidgets import QApplication, QMessageBox

from ebd.editor import files as editor_files
from ebd.editor.compare_view import CompareDialog
from ebd.editor.files import outside_image_text
from ebd.editor.recovery import recovery_folder
from ebd.editor.settings import RECENT_MAX
from ebd.editor.window import MainWindow
from ebd.model.prepare import prepare
from ebd.project.document import image_outside
from ebd.solver.deform import DeformSolver
from ebd.solver.local_global import StopCriterion
from ebd.solver.trimesh import TriMesh

from .conftest import ROOT

COFFEE = ROOT / "assets" / "coffee.jpg"
SAMPLE = ROOT / "assets" / "rocket-bend.ebd.json"


class Dialogs:
    """Stands in for message boxes: records what they said, answers as told."""

    def __init__(self):
        self.messages: list[str] = []
        self.answers: list = []

    def warning(self, parent, title, text, *args, **kwargs):
        self.messages.append(text)
        return QMessageBox.Ok

    def question(self, parent, title, text, *args, **kwargs):
        self.messages.append(text)
        return self.answers.pop(0) if self.answers else QMessageBox.Discard

    def image_outside(self, parent, project, image) -> tuple[bool, bool]:
        """The question about a project's image outside its folder, not remembered."""
        answer = self.question(parent, "", outside_image_text(project, image))
        return answer == QMessageBox.Yes, False


@pytest.fixture
def dialogs(monkeypatch):
    d = Dialogs()
    monkeypatch.setattr(QMessageBox, "warning", d.warning)
    monkeypatch.setattr(QMessageBox, "critical", d.warning)
    monkeypatch.setattr(QMessageBox, "question", d.question)
    monkeypatch.setattr(editor_files, "ask_image_outside", d.image_outside)
    return d


def name_application(name: str) -> None:
    """Name the application, and so the folders of its settings and recovery files."""
    app = QApplication.instance()
    app.setOrganizationName(name)
    app.setApplicationName(name)


def make_window(qtbot, name: str = "ebd-editor-tests") -> MainWindow:
    name_application(name)
    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1200, 800)
    w.show()
    qtbot.waitExposed(w)
    return w


def forget_window_layout(name: str = "ebd-editor-tests") -> None:
    """Drop the window layout the last editor of application ``name`` kept."""
    name_application(name)
    settings = QSettings()
    settings.remove("window")
    settings.sync()


@pytest.fixture
def editor(qtbot, dialogs):
    """A window with the first layout (not the one an earlier test's window closed with:
    its docks shown, its size), closed after the test without asking to save."""
    forget_window_layout()
    w = make_window(qtbot)
    yield w
    w.doc.undo_stack.setClean()
    w.close()


def mouse(canvas, kind: str, scene_point, button=Qt.LeftButton, modifiers=Qt.NoModifier,
          held=Qt.LeftButton):
    """Send one mouse event at a point given in image coordinates."""
    local = QPointF(*canvas.to_widget(np.asarray(scene_point, float)))
    glob = QPointF(canvas.mapToGlobal(local.toPoint()))
    if kind == "press":
        ev = QMouseEvent(QEvent.MouseButtonPress, local, glob, button, button, modifiers)
    elif kind == "release":
        ev = QMouseEvent(QEvent.MouseButtonRelease, local, glob, button, Qt.NoButton, modifiers)
    else:
        ev = QMouseEvent(QEvent.MouseMove, local, glob, Qt.NoButton, held, modifiers)
    QApplication.sendEvent(canvas, ev)


def click(canvas, p, **kw) -> None:
    mouse(canvas, "press", p, **kw)
    mouse(canvas, "release", p, **kw)


def key(widget, k, modifiers=Qt.NoModifier) -> None:
    QApplication.sendEvent(widget, QKeyEvent(QEvent.KeyPress, k, modifiers))


def drawn(canvas, qtbot) -> None:
    """Wait until the canvas has drawn what it holds now: its next frame is on screen."""
    with qtbot.waitSignal(canvas.frameSwapped, timeout=10000):
        canvas.update()


def caught_up(w: MainWindow, qtbot) -> None:
    """Wait until the canvas shows a frame of the last request posted (a drag that pauses
    until the picture follows)."""
    qtbot.waitUntil(lambda: w.last_frame is not None and w.last_frame.seq == w.posted_seq,
                    timeout=10000)


def frame_array(canvas) -> np.ndarray:
    img = canvas.grabFramebuffer().convertToFormat(canvas.grabFramebuffer().Format.Format_RGBA8888)
    ptr = img.constBits()
    return np.frombuffer(ptr, np.uint8).reshape(img.height(), img.bytesPerLine() // 4, 4)[
        :, :img.width()].copy()


# a contour around the coffee cup of assets/coffee.jpg (600x400)
CUP = [(180, 80), (420, 80), (470, 180), (430, 330), (200, 330), (150, 200)]


def vertex_targets(w: MainWindow, targets) -> np.ndarray:
    """Where the handles' vertices go for handle ``targets``: each moves by its handle's
    displacement from its rest point."""
    return (np.asarray(targets, float) + w.mesh.rest[w.mesh.handles]
            - np.asarray(w.doc.state.rest, float))


def draw_cup(w: MainWindow, qtbot) -> None:
    w.open_path(COFFEE)
    c = w.canvas
    for p in CUP:
        click(c, p)
    click(c, CUP[0])  # the first point closes the contour
    assert w.doc.state.closed
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)


def test_handles_added_removed_and_repinned_keep_the_mesh(editor, qtbot):
    """A handle change attaches the handles to the mesh on screen (no re-mesh, no new
    factorisation) and settles to a full rebuild's picture."""
    w, c = editor, editor.canvas
    draw_cup(w, qtbot)
    for p in [(230, 200), (400, 200)]:
        click(c, p)
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 2, timeout=10000)
    assert w.wait_converged()
    rest = w.mesh.rest
    click(c, (320, 290))  # a third handle
    qtbot.waitUntil(lambda: len(w.mesh.handles) == 3, timeout=10000)
    assert w.wait_converged()  # the solver thread is idle: its state can be read
    assert w.mesh.rest is rest and "handles" in w.worker._prepared.times
    mouse(c, "press", (400, 200), modifiers=Qt.ControlModifier)  # re-pin the second one
    for k in range(1, 11):
        mouse(c, "move", (400 - 2.0 * k, 200 + 3.0 * k), modifiers=Qt.ControlModifier)
    mouse(c, "release", (380, 230), modifiers=Qt.ControlModifier)
    assert np.allclose(w.doc.state.rest[1], (380, 230), atol=0.5)
    assert w.doc.undo_stack.undoText() == "Re-pin handle"
    qtbot.waitUntil(lambda: w.mesh is not None and w.mesh.generation == w.generation,
                    timeout=10000)
    assert w.wait_converged() and w.mesh.rest is rest
    assert tuple(w.worker._prepared.problem.objects[0].rest[1]) == w.doc.state.rest[1]
    w.doc.state.targets[2] = (330.0, 310.0)
    w.sync()
    assert w.wait_converged()
    rebuilt = prepare(w.session.deform_problem()).solver.solve(np.array(w.doc.state.targets))
    assert np.abs(c.vertices - rebuilt.vertices).max() <= 1e-6
    w.tools["handles"].selected = {0}
    w.tools["handles"].delete_selected()
    qtbot.waitUntil(lambda: len(w.mesh.handles) == 2, timeout=10000)
    assert w.mesh.rest is rest


def test_draw_contour_add_handles_and_drag(editor, qtbot):
    w, c = editor, editor.canvas
    draw_cup(w, qtbot)
    assert w.canvas.tool is w.tools["handles"]
    for p in [(230, 200), (400, 200)]:
        click(c, p)
    assert np.allclose(w.doc.state.rest, [(230, 200), (400, 200)], atol=1e-9)
    start = list(w.doc.state.targets)
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 2, timeout=10000)
    assert w.wait_converged()
    before = frame_array(c)
    solved_before = w.worker.solved
    # a drag of 60 moves sent faster than the solver runs
    mouse(c, "press", (400, 200))
    path = [(400 + 1.0 * k, 200 - 1.2 * k) for k in range(1, 61)]
    posted = []
    for k, p in enumerate(path):
        mouse(c, "move", p)
        posted.append(w.posted_seq)
        if k % 10 == 0:
            caught_up(w, qtbot)
    mouse(c, "release", path[-1])
    assert w.wait_converged()
    assert len(set(posted)) == 60
    assert w.worker.dropped > 0, "stale requests must be dropped"
    assert w.worker.solved - solved_before < 60 + 20
    assert w.last_frame.seq == w.posted_seq
    # the drawn frame changed, the handle is at its target
    after = frame_array(c)
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 0.5
    assert np.allclose(w.doc.state.targets[1], path[-1])
    assert np.abs(c.vertices[w.mesh.handles] - vertex_targets(w, w.doc.state.targets)).max() < 1e-6
    # the shown result is the settled one: the state's own picture, a cold solve of the
    # same targets as the command line makes, whatever path the drag took
    assert w.last_frame.converged
    assert np.array_equal(c.vertices, w.last_frame.vertices)
    # the contour meshed: the cup's, grown by the expansion
    mesh = TriMesh(w.mesh.rest, w.mesh.triangles, w.mesh.handles,
                   w.mesh.prepared.mesh.contour, np.asarray(w.doc.state.rest, float))
    solver = DeformSolver(mesh, w.mesh.saliency)
    targets = np.array([start[0], path[-1]])
    cold = solver.solve(targets)
    # the second handle was imposed on the first one's factorisation (a Schur complement)
    # for the drag's previews; the settled solve ran on a solver factored for the state,
    # as the command line's is: the same picture, fold-free stage included (up to the
    # rounding of this test's mesh, whose triangles are in drawing order)
    assert np.abs(cold.vertices - c.vertices).max() <= 1e-6
    # the first stage settles at its minimum: further plain iterations move no vertex by
    # 0.1 px; it folds a triangle at the handle the shape turns about, as ARAP does, and
    # the fold-free stage unfolds it
    first_stage = DeformSolver(mesh, w.mesh.saliency)
    first_stage.unfolds = False
    first = first_stage.solve(targets)
    further = first_stage.solve(targets, start=first.vertices, accelerate=False,
                                stop=StopCriterion("paper", 0.0, 1.0, 2000))
    assert np.abs(further.vertices - first.vertices).max() <= 0.1
    assert further.initial_energy - further.energies[-1] <= 1e-4 * further.energies[-1]
    arap = DeformSolver(mesh, w.mesh.saliency, "arap").solve(targets)
    assert first.flipped <= arap.flipped
    assert len(w.last_frame.flipped) == 0 and w.last_frame.fold_free is True
    # the whole drag is one undo step, restoring exact positions
    dragged = list(w.doc.state.targets)
    assert np.allclose(dragged[1], path[-1], atol=1e-9)
    w.doc.undo_stack.undo()
    assert w.doc.state.targets == start
    w.doc.undo_stack.redo()
    assert w.doc.state.targets == dragged


def test_undo_redo_walks_through_every_edit(editor, qtbot):
    w, c = editor, editor.canvas
    draw_cup(w, qtbot)
    states = [w.doc.snapshot()]
    click(c, (300, 200))
    states.append(w.doc.snapshot())
    w.deform_panel.params["lambda_s"] = 0.2
    states.append(w.doc.snapshot())
    mouse(c, "press", (300, 200))
    mouse(c, "move", (320, 210))
    mouse(c, "release", (320, 210))
    states.append(w.doc.snapshot())
    key(c, Qt.Key_Delete)
    states.append(w.doc.snapshot())
    assert w.doc.state.rest == []
    stack = w.doc.undo_stack
    for s in reversed(states[:-1]):
        stack.undo()
        assert w.doc.state.same(s)
    for s in states[1:]:
        stack.redo()
        assert w.doc.state.same(s)


def test_contour_editing_keys_and_refusals(editor, qtbot, dialogs):
    w, c = editor, editor.canvas
    w.open_path(COFFEE)
    for p in [(100, 100), (300, 100), (120, 300), (300, 260)]:  # a bow tie
        click(c, p)
    key(c, Qt.Key_Backspace)
    assert len(w.doc.state.contour) == 3
    click(c, (300, 260))
    key(c, Qt.Key_Return)
    assert not w.doc.state.closed
    assert any("intersects itself" in m for m in dialogs.messages)
    # a click outside the shape with the handle tool does nothing harmful
    w.clear_contour()
    draw_cup(w, qtbot)
    w.set_tool("handles")
    click(c, (20, 20))
    assert w.doc.state.rest == []


def test_lasso_and_rubber_band_selection(editor, qtbot):
    w, c = editor, editor.canvas
    w.open_path(COFFEE)
    t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    loop = np.stack([320 + 150 * np.cos(t), 210 + 110 * np.sin(t)], axis=1)
    mouse(c, "press", loop[0])
    for p in loop[1:]:
        mouse(c, "move", p)
    mouse(c, "release", loop[-1])
    assert w.doc.state.closed and len(w.doc.state.contour) > 20
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    for p in [(250, 200), (300, 200), (400, 220)]:
        click(c, p)
    tool = w.tools["handles"]
    click(c, (250, 200))
    click(c, (300, 200), modifiers=Qt.ShiftModifier)
    assert tool.selected == {0, 1}
    mouse(c, "press", (250, 200))  # dragging one of the selection moves them all
    mouse(c, "move", (260, 190))
    mouse(c, "release", (260, 190))
    assert np.allclose(w.doc.state.targets, [(260, 190), (310, 190), (400, 220)], atol=1e-6)
    mouse(c, "press", (10, 10))  # a rubber band from outside the shape
    mouse(c, "move", (420, 240))
    mouse(c, "release", (420, 240))
    assert tool.selected == {0, 1, 2}
    key(c, Qt.Key_Delete)
    assert w.doc.state.rest == []


def test_aspect_slider_sets_the_rendered_size(editor, qtbot):
    w = editor
    w.open_path(COFFEE)
    w.set_mode("resize")
    assert w.wait_converged()
    w.resize_panel.params["aspect"] = 0.8
    out_w, out_h = w.doc.state.out_size
    assert out_h == 400 and out_w == round(600 * 2 ** 0.8)
    assert w.wait_converged()
    assert w.last_frame.output_size == (out_w, out_h)
    assert len(w.last_frame.flipped) == 0
    rendered = w.canvas.render_offscreen((out_w, out_h), None, samples=0)
    assert rendered.shape == (out_h, out_w, 4)
    # on screen: the drawn picture has the output's aspect ratio
    w.canvas.fit()
    drawn(w.canvas, qtbot)
    frame = frame_array(w.canvas)
    bg = np.array([43, 43, 46])
    lit = np.abs(frame[..., :3].astype(int) - bg).sum(axis=2) > 30
    ys, xs = np.nonzero(lit)
    aspect = (xs.max() - xs.min() + 1) / (ys.max() - ys.min() + 1)
    assert abs(aspect - out_w / out_h) < 0.03 * out_w / out_h


def test_panels_set_the_state_one_rule_refuses(editor, qtbot):
    """Each panel parameter sets its state field; lambda_s >= lambda_r is refused and the
    panel shows the state again; the aspect lock keeps the source's ratio."""
    w = editor
    w.open_path(COFFEE)
    deform, resize = w.deform_panel.params, w.resize_panel.params
    for name, value in (("deform_method", "arap"), ("max_area", 120.0),
                        ("saliency_enabled", False), ("lambda_s", 0.2), ("lambda_r", 0.6)):
        deform[name] = value
        assert getattr(w.doc.state, name) == value
    deform["lambda_s"] = 0.7
    assert w.doc.state.lambda_s == 0.2 and deform["lambda_s"] == pytest.approx(0.2)
    assert "lambda_s must stay below lambda_r" in w.statusBar().currentMessage()
    w.set_mode("resize")
    for name, value in (("resize_method", "uniform"), ("gamma", 3.0), ("cell", 24)):
        resize[name] = value
        assert getattr(w.doc.state, name) == value
    resize["lock"] = True
    assert not resize.widget("aspect").isEnabled()
    resize["width"] = 300
    assert w.doc.state.out_size == (300, 200) and resize["height"] == 200
    resize["brush"] = 40.0
    assert w.tools["brush"].radius == 40.0
    w.doc.undo_stack.undo()  # the size, in one step
    assert w.doc.state.out_size == (600, 400) and resize["width"] == 600


def test_protect_brush_paints_and_undoes(editor, qtbot):
    w, c = editor, editor.canvas
    w.open_path(COFFEE)
    w.set_mode("resize")
    w.set_tool("brush")
    mouse(c, "press", (300, 200))
    mouse(c, "move", (340, 220))
    mouse(c, "release", (340, 220))
    mask = w.doc.state.protect
    assert mask is not None and mask[200, 300] and mask[220, 340] and not mask[10, 10]
    assert w.wait_converged()
    w.doc.undo_stack.undo()
    assert w.doc.state.protect is None or not w.doc.state.protect.any()


def test_save_then_load_gives_the_same_project(editor, qtbot, tmp_path, dialogs):
    w, c = editor, editor.canvas
    draw_cup(w, qtbot)
    click(c, (250, 200))
    click(c, (400, 220))
    mouse(c, "press", (400, 220))
    mouse(c, "move", (420, 180))
    mouse(c, "release", (420, 180))
    w.set_mode("resize")
    w.set_tool("brush")
    mouse(c, "press", (100, 100))
    mouse(c, "release", (100, 100))
    w.resize_panel.params["width"] = 500
    path = tmp_path / "cup.ebd.json"
    assert w.files.save_to(path)
    assert not w.doc.dirty
    saved = w.doc.snapshot()
    doc = json.loads(path.read_text())
    assert doc["contour"] and len(doc["handles"]) == 2 and doc["resize"]["size"] == [500, 400]
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)  # the image is outside the project's folder
    assert w2.open_path(path)
    assert w2.doc.state.same(saved)
    assert w2.doc.mode == "resize"
    w2.close()


def test_bad_files_give_a_message_and_keep_the_work(editor, qtbot, tmp_path, dialogs):
    w = editor
    draw_cup(w, qtbot)
    kept = w.doc.snapshot()
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG not really")
    bad_json = tmp_path / "bad.ebd.json"
    bad_json.write_text("{ not json")
    bad_contour = tmp_path / "nan.ebd.json"
    bad_contour.write_text(json.dumps({"image": str(COFFEE), "contour": [[0, 0], [1, "x"]]}))
    for path in (broken, bad_json, bad_contour, tmp_path / "missing.jpg"):
        assert not w.open_path(path)
    assert len(dialogs.messages) == 4
    assert "not valid JSON" in dialogs.messages[1]
    assert w.doc.state.same(kept) and w.doc.image_path == COFFEE.resolve()


def test_export_writes_the_converged_result(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(SAMPLE)
    assert w.wait_converged()
    png = tmp_path / "out.png"
    assert w.export(png)
    from PIL import Image
    im = Image.open(png)
    assert im.mode == "RGBA" and im.size == w.doc.size
    alpha = np.asarray(im)[..., 3]
    assert 0 < (alpha > 0).mean() < 0.5  # the object alone, over transparency


def test_an_export_waits_for_the_settled_picture(editor, qtbot, tmp_path):
    w = editor
    assert w.open_path(SAMPLE)
    assert w.wait_converged()
    s = w.doc.state
    s.targets = [(x + 15.0, y) for x, y in s.targets]  # new targets, not solved yet
    w.sync()
    assert w.export(tmp_path / "out.png")
    assert w.last_frame.converged and w.last_frame.seq == w.posted_seq
    assert np.abs(w.canvas.vertices[w.mesh.handles] - vertex_targets(w, s.targets)).max() < 1e-6


def test_solver_errors_reach_the_status_bar(editor, qtbot):
    w = editor
    draw_cup(w, qtbot)
    w.doc.state.lambda_s = 0.9  # above lambda_r: the solver refuses it
    w.sync()
    qtbot.waitUntil(lambda: "Solver error" in w.statusBar().currentMessage(), timeout=10000)
    assert w.worker.isRunning()


def test_the_status_bar_says_a_settle_runs_until_its_frame(editor, qtbot):
    """A drag's settle says "settling…" as it begins (a fold-free settle can take seconds),
    and no preview's figures come after it; the settled frame's figures replace it."""
    w, c = editor, editor.canvas
    draw_cup(w, qtbot)
    click(c, (230, 200))
    click(c, (400, 200))
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 2, timeout=10000)
    assert w.wait_converged()
    with qtbot.waitSignal(w.worker.signals.settling, timeout=10000) as began:
        mouse(c, "press", (400, 200))
        mouse(c, "move", (430, 160))
        mouse(c, "release", (430, 160))
    assert began.args == [w.session.generation]
    assert w.wait_converged()
    # as a settle begins after a preview: the preview's figures due in a moment are dropped
    w.throttled_status(w.session.last_frame)
    w.show_settling(w.session.generation)
    assert w.status_iter.text() == "settling…" and w.status_time.text() == ""
    w.throttled_status.flush()  # what was due now: nothing
    assert w.status_iter.text() == "settling…"
    # and a settle's own frame replaces it (another drag's: the last one may have come
    # before the lines above, which the test, not the solver, ran late)
    mouse(c, "press", (430, 160))
    mouse(c, "move", (440, 150))
    mouse(c, "release", (440, 150))
    assert w.wait_converged()
    qtbot.waitUntil(lambda: w.status_iter.text().endswith("converged"), timeout=10000)


#: An object whose contour is still being drawn (not meshed: the objects after it are
#: the scene's first, second, ... but still the document's second, third, ...).
OPEN_OBJECT = {"contour": [[20, 20], [80, 20], [80, 80]], "contour_closed": False,
               "handles": []}


def test_the_status_bar_says_a_settled_shape_overlaps_itself(editor, qtbot, tmp_path):
    """A bar's end pinned at 180 degrees on a coarse mesh: nothing flips, but the turned
    one-ring lies over its neighbours, and the settled frame's figures say so, naming the
    bar by its number in the document (after an object still being drawn)."""
    from benchmarks.bench_gestures import BAR

    Image.new("RGB", (600, 600), (200, 180, 160)).save(tmp_path / "bar.png")
    handles = [{"rest": list(p), "target": list(p)} for p in [(102, 272), (102, 328),
                                                             (497, 300)]]
    handles[2]["angle"] = 180.0
    bar = {"contour": BAR, "handles": handles, "mesh": {"max_area": 80}}
    doc = {"image": "bar.png", "objects": [OPEN_OBJECT, bar]}
    (tmp_path / "bar.ebd.json").write_text(json.dumps(doc))
    w = editor
    assert w.open_path(tmp_path / "bar.ebd.json")
    assert w.doc.state.ready_objects() == [1]
    assert w.wait_converged()
    qtbot.waitUntil(lambda: "the shape overlaps itself" in w.status_time.text(),
                    timeout=20000)
    assert w.status_time.text().endswith("the shape overlaps itself (object 2)")
    assert "flipped" not in w.status_time.text()


def test_a_handle_on_a_turned_bone_is_named_by_its_objects_number(editor, qtbot, tmp_path):
    """The third object's handle lies on its bone, turned 30 degrees: the status bar names
    the third object, not the scene's second (the first is still being drawn)."""
    Image.new("RGB", (300, 300), (220, 220, 220)).save(tmp_path / "limb.png")
    square = {"contour": [[20, 120], [120, 120], [120, 220], [20, 220]],
              "mesh": {"max_area": 40}, "handles": [{"rest": [30, 130], "target": [30, 130]}]}
    limb = {"contour": [[150, 140], [270, 140], [270, 160], [150, 160]],
            "mesh": {"max_area": 12},
            "handles": [{"rest": [185.6, 150.4], "target": [185.6, 150.4]}],
            "bones": [{"name": "upper", "head": [160.0, 150.0], "tail": [210.0, 150.0],
                       "angle": 30.0}]}
    (tmp_path / "p.ebd.json").write_text(json.dumps(
        {"image": "limb.png", "objects": [OPEN_OBJECT, square, limb]}))
    w = editor
    failures: list[str] = []
    w.worker.signals.failed.connect(failures.append)
    assert w.open_path(tmp_path / "p.ebd.json")
    qtbot.waitUntil(lambda: bool(failures), timeout=20000)
    assert failures[0].startswith('object 3: handle 1 lies on bone "upper"'), failures
    assert w.status_iter.text().startswith("not solved")


SWAY = ROOT / "assets" / "rocket-sway.ebd.json"


def test_timeline_keys_scrub_undo_and_round_trip(editor, qtbot, tmp_path, dialogs):
    w, c = editor, editor.canvas
    draw_cup(w, qtbot)
    click(c, (230, 200))
    click(c, (400, 200))
    qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 2, timeout=10000)
    w.set_keyframe()  # frame 0: the rest pose
    w.timeline.set_frame(20)
    mouse(c, "press", (400, 200))
    mouse(c, "move", (430, 160))
    mouse(c, "release", (430, 160))
    key(c, Qt.Key_K)  # the canvas passes K to the window's "Set Keyframe"
    s = w.doc.state
    assert [f for f, _ in s.keyframes] == [0, 20]
    assert w.timeline.bar.keys == [0, 20]
    w.timeline.set_frame(10)  # halfway: linear interpolation of the dragged handle
    assert np.allclose(w.doc.state.targets[1], np.add((400, 200), (430, 160)) / 2, atol=1e-6)
    assert w.wait_converged()
    assert np.abs(c.vertices[w.mesh.handles] - vertex_targets(w, w.doc.state.targets)).max() < 1e-6
    w.move_keyframe(20, 30)
    assert [f for f, _ in w.doc.state.keyframes] == [0, 30]
    w.doc.undo_stack.undo()
    assert [f for f, _ in w.doc.state.keyframes] == [0, 20]
    # adding a handle keeps every keyframe's target count in step
    w.timeline.set_frame(0)
    click(c, (300, 250))
    assert all(len(t) == 3 for _, t in w.doc.state.keyframes)
    path = tmp_path / "anim.ebd.json"
    assert w.files.save_to(path)
    saved = w.doc.snapshot()
    doc = json.loads(path.read_text())
    assert [k["frame"] for k in doc["animation"]["keyframes"]] == [0, 20]
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)  # the image is outside the project's folder
    assert w2.open_path(path)
    assert w2.doc.state.same(saved)
    w2.close()


def test_onion_skin_shows_neighbouring_keys(editor, qtbot):
    w = editor
    assert w.open_path(SWAY)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    w.timeline.onion.setChecked(True)
    w.timeline.set_frame(18)
    qtbot.waitUntil(lambda: len(w.canvas.onion) == 2, timeout=20000)
    (prev_pose, _), (next_pose, _) = w.canvas.onion
    tip = w.mesh.handles[4]
    keys = w.doc.state.keyframes
    assert np.allclose(prev_pose[tip], vertex_targets(w, keys[1][1])[4], atol=1e-6)  # frame 12
    assert np.allclose(next_pose[tip], vertex_targets(w, keys[2][1])[4], atol=1e-6)  # frame 24


def test_editor_exports_an_animation_and_cancel_leaves_nothing(editor, qtbot, tmp_path,
                                                               monkeypatch):
    w = editor
    assert w.open_path(SWAY)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    w.doc.state.n_frames = 8
    w.doc.state.keyframes = [(0, w.doc.state.keyframes[0][1]), (7, w.doc.state.keyframes[1][1])]
    out = tmp_path / "anim.gif"
    assert w.export_animation(out)
    frames = list(iio.imiter(out))
    assert len(frames) == 8 and frames[0].shape[:2] == (427, 640)
    # the last frame is the second keyframe over the inpainted original, as ebd deform draws
    # it: where the object stood (the contour's box) no ghost of it is left
    from .test_animation import keyframe_render, psnr
    ref = keyframe_render(SWAY, w.doc.state.keyframes[1][1])
    box = (slice(125, 400), slice(305, 339))
    assert psnr(frames[-1][box], ref[box]) > 21  # 17 dB with the ghost, 23-24 without
    # cancel after the second frame: nothing under the target name
    from PySide6.QtWidgets import QProgressDialog
    original = QProgressDialog.setValue

    def cancel_at_two(self, value):
        if value == 2:  # before the modal dialog's setValue runs the queued events
            self.cancel()
        original(self, value)
    monkeypatch.setattr(QProgressDialog, "setValue", cancel_at_two)
    assert not w.export_animation(tmp_path / "cancelled.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim.gif"]
    mesh_json = tmp_path / "mesh.json"
    monkeypatch.setattr(QProgressDialog, "setValue", original)
    # an MP4 of the 640x427 picture says in the status bar that it was made even (the note
    # went to the editor's standard error alone)
    assert w.export_animation(tmp_path / "anim.mp4")
    assert w.statusBar().currentMessage() == (
        f"Exported 8 frames to {tmp_path / 'anim.mp4'}; 640x427 padded to 640x428 "
        "(H.264 video needs even sizes)")
    assert w.export_animation(mesh_json)
    doc = json.loads(mesh_json.read_text())
    assert len(doc["frames"]) == 8 and len(doc["frames"][0]["vertices"]) == len(w.mesh.rest)
    # the Export Animation dialog starts at the last one's file, of its type (it had gone
    # back to the project's folder each time, then kept the name with the GIF type), named
    # first after the project
    import ebd.editor.exports
    starts = []

    answers = [(str(tmp_path / "chosen.mp4"), "MP4 video (*.mp4)"),
               (str(tmp_path / "my.frames"), "PNG frames, a folder (*)"), ("", "")]

    def save_name(parent, title, start, filters, selected):
        starts.append((start, selected))
        return answers.pop(0)
    monkeypatch.setattr(ebd.editor.exports.QFileDialog, "getSaveFileName", save_name)
    for _ in answers[:]:
        w.exports.export_animation_dialog()
    assert starts == [(str(SWAY.parent / "rocket-sway.gif"), "Animated GIF (*.gif)"),
                      (str(tmp_path / "chosen.mp4"), "MP4 video (*.mp4)"),
                      (str(tmp_path / "my.frames") + "/", "PNG frames, a folder (*)")]


def test_an_export_that_fails_says_why_and_leaves_nothing(editor, qtbot, tmp_path, dialogs):
    w = editor
    assert w.open_path(SWAY)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    w.doc.state.lambda_s = 0.9  # above lambda_r: the export's solver refuses it
    assert not w.export_animation(tmp_path / "anim.gif")
    assert len(dialogs.messages) == 1 and "lambda" in dialogs.messages[0]
    assert list(tmp_path.iterdir()) == []


def open_small_coffee_to_resize(w, tmp_path) -> None:
    """The coffee photograph at 150x100, open in Resize mode (a quick comparison)."""
    small = tmp_path / "small.png"
    Image.open(COFFEE).convert("RGB").resize((150, 100)).save(small)
    assert w.open_path(small)
    w.set_mode("resize")


def test_compare_view_shows_every_method(editor, qtbot, tmp_path):
    w = editor
    open_small_coffee_to_resize(w, tmp_path)
    w.resize_panel.params["width"] = 220
    dialog = w.compare_methods()
    assert dialog is not None
    methods = [dialog.table.item(i, 1).text() for i in range(dialog.table.rowCount())]
    assert methods == ["uniform", "seam", "oss", "ebd-global", "ebd"]
    assert all(dialog.table.item(i, 2).text() == "220x100" for i in range(5))
    # every column of the figure holds a picture
    from .test_baselines import picture_columns
    assert picture_columns(dialog.figure, 30, 260) == 5
    dialog.close()
    assert w.open_path(SAMPLE)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    dialog = w.compare_methods()
    methods = [dialog.table.item(i, 1).text() for i in range(dialog.table.rowCount())]
    assert methods == ["lscm", "arap-imh05", "arap", "mls", "ebd-paper", "ebd"]
    dialog.close()
    # a closed comparison is deleted with its pictures, not kept with the window
    QApplication.sendPostedEvents(None, QEvent.DeferredDelete)
    assert w.findChildren(CompareDialog) == []


# --- recovery, settings and images outside the project ----------------------------------


@pytest.fixture
def recovery_dir(qapp):
    """The test application's recovery folder, emptied first."""
    name_application("ebd-editor-tests")
    folder = recovery_folder()
    shutil.rmtree(folder, ignore_errors=True)
    return folder


def cup_project(folder: Path) -> Path:
    """A project on the coffee cup (contour closed, no handles) beside its own image copy."""
    shutil.copy(COFFEE, folder / "coffee.jpg")
    path = folder / "cup.ebd.json"
    path.write_text(json.dumps({"image": "coffee.jpg", "contour": CUP}))
    return path


def crash(w: MainWindow) -> None:
    """Stop a window as a crash would stop its editor: its recovery file stays, and its lock
    goes with the process (a real crash is in test_killed_editor_is_restored_on_relaunch)."""
    w.worker.stop()
    w.autosave_timer.stop()
    w.recovery_slot.release()
    w.recovery_slot = None
    w.doc.undo_stack.setClean()
    w.close()


def test_bare_launch_offers_an_untitled_documents_work(qtbot, dialogs, recovery_dir):
    w = make_window(qtbot)
    draw_cup(w, qtbot)
    click(w.canvas, (300, 200))
    edited = w.doc.snapshot()
    w.autosave()
    autosave = w.recovery_slot.path
    assert autosave.parent == recovery_dir and autosave.name.startswith("untitled-")
    crash(w)
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)
    assert w2.offer_recovery()
    assert "coffee.jpg" in dialogs.messages[-1]
    assert w2.doc.state.same(edited) and w2.doc.dirty and w2.doc.path is None
    assert w2.recovery_slot.path == autosave and autosave.is_file()  # until saved or discarded
    w2.doc.undo_stack.setClean()
    w2.close()
    assert not autosave.exists()


def test_an_edit_after_an_undo_is_autosaved(qtbot, dialogs, tmp_path, recovery_dir):
    """Undo, then another edit, leaves the undo history where the last autosave had it
    with other work: that work is autosaved too (it had been skipped, so a crash brought
    back the edit the user had undone)."""
    w = make_window(qtbot)
    assert w.open_path(cup_project(tmp_path))
    click(w.canvas, (250, 200))
    w.autosave()
    w.doc.undo_stack.undo()
    click(w.canvas, (350, 220))
    latest = w.doc.snapshot()
    w.autosave()
    crash(w)
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)
    assert w2.offer_recovery()
    assert w2.doc.state.same(latest)
    w2.doc.undo_stack.setClean()
    w2.close()


def test_two_windows_keep_their_own_autosaves(qtbot, dialogs, tmp_path, recovery_dir):
    project = cup_project(tmp_path)
    windows = [make_window(qtbot), make_window(qtbot)]
    for w, p in zip(windows, [(250, 200), (350, 220)]):
        assert w.open_path(project)
        click(w.canvas, p)
        w.autosave()
    w1, w2 = windows
    assert w1.recovery_slot.path != w2.recovery_slot.path
    assert len(list(recovery_dir.glob("*.ebd.json"))) == 2
    for w, p in zip(windows, [(250, 200), (350, 220)]):
        saved = json.loads(w.recovery_slot.path.read_text())
        assert np.allclose([h["rest"] for h in saved["handles"]], [p], atol=1e-9)
        assert saved["recovery_of"] == str(project.resolve())
    click(w1.canvas, (300, 150))  # later autosaves go to the same file each
    w1.autosave()
    assert len(json.loads(w1.recovery_slot.path.read_text())["handles"]) == 2
    assert len(json.loads(w2.recovery_slot.path.read_text())["handles"]) == 1
    assert dialogs.messages == []
    for w in windows:
        w.doc.undo_stack.setClean()
        w.close()
    assert list(recovery_dir.iterdir()) == []


def test_a_live_windows_work_is_not_offered_to_another(qtbot, dialogs, tmp_path, recovery_dir):
    project = cup_project(tmp_path)
    w1 = make_window(qtbot)
    assert w1.open_path(project)
    click(w1.canvas, (250, 200))
    w1.autosave()
    autosaved = w1.recovery_slot.path.read_text()
    w2 = make_window(qtbot)
    dialogs.answers += [QMessageBox.No, QMessageBox.No]  # a No here would delete it
    assert not w2.offer_recovery()  # a bare launch
    assert w2.open_path(project)  # the same project
    assert dialogs.messages == [] and len(dialogs.answers) == 2
    assert w1.recovery_slot.path.read_text() == autosaved
    for w in (w1, w2):
        w.doc.undo_stack.setClean()
        w.close()


def test_reopening_a_project_offers_its_unsaved_work(qtbot, tmp_path, recovery_dir, monkeypatch):
    project = cup_project(tmp_path)
    w1 = make_window(qtbot)
    assert w1.open_path(project)
    click(w1.canvas, (250, 200))
    edited = w1.doc.snapshot()
    w1.autosave()
    autosave = w1.recovery_slot.path
    crash(w1)
    asked, answers = [], [QMessageBox.Yes]

    def question(parent, title, text, *args, **kwargs):
        asked.append((text, autosave.is_file()))
        return answers.pop(0)
    monkeypatch.setattr(QMessageBox, "question", question)
    # File > Open (or the command line, or a drop) on the same project: Yes restores it
    w2 = make_window(qtbot)
    assert w2.open_path(project)
    assert len(asked) == 1 and asked[0][1] and "cup.ebd.json" in asked[0][0]
    assert w2.doc.state.same(edited) and w2.doc.dirty and w2.doc.path == project
    assert autosave.is_file()  # now the autosave of this window, until it saves
    assert w2.files.save_to(project)
    assert not autosave.exists()
    saved = w2.doc.snapshot()
    # Open Recent, after another crash: No deletes the autosave, the project opens as saved
    click(w2.canvas, (350, 220))
    w2.autosave()
    autosave = w2.recovery_slot.path
    crash(w2)
    answers.append(QMessageBox.No)
    w3 = make_window(qtbot)
    [action] = [a for a in w3.recent_menu.actions() if a.text() == str(project.resolve())]
    action.trigger()
    assert asked[1][1] and not autosave.exists()
    assert w3.doc.state.same(saved) and not w3.doc.dirty and w3.recovery_slot is None
    w3.close()
    assert list(recovery_dir.iterdir()) == []


def test_killed_editor_is_restored_on_relaunch(qtbot, dialogs, tmp_path, monkeypatch):
    """A real editor process, edited with xdotool's clicks and killed with SIGKILL."""
    assert shutil.which("xdotool"), "xdotool is needed (scripts/setup.sh installs it)"
    project = cup_project(tmp_path)
    env = dict(os.environ, XDG_DATA_HOME=str(tmp_path / "data"),
               XDG_CONFIG_HOME=str(tmp_path / "config"))
    config = tmp_path / "config" / "ebd-editor" / "ebd-editor.conf"
    config.parent.mkdir(parents=True)
    config.write_text("[recovery]\nautosave_seconds=0.5\n")  # the autosave comes sooner
    log = (tmp_path / "editor.log").open("w")
    editor = subprocess.Popen([sys.executable, "-m", "ebd.editor.main", str(project)], cwd=ROOT,
                              env=env, stdout=log, stderr=subprocess.STDOUT)

    def xdotool(*args) -> str:
        return subprocess.run(["xdotool", *map(str, args)], check=True, capture_output=True,
                              text=True, timeout=90).stdout
    try:
        xdotool("search", "--sync", "--all", "--pid", editor.pid, "--name", r"cup\.ebd\.json")
        # the canvas is the editor's native child window
        [canvas] = [w for w in xdotool("search", "--onlyvisible", "--pid", editor.pid).split()
                    if xdotool("getwindowname", w).strip() == "ebd-editor"]
        # the window is laid out before it is shown, and named once the project is open
        shown = xdotool("getwindowgeometry", "--shell", canvas)
        geometry = dict(line.split("=") for line in shown.split())
        cw, ch = int(geometry["WIDTH"]), int(geometry["HEIGHT"])
        zoom = 0.95 * min(cw / 600, ch / 400)  # the canvas fits the 600x400 image
        offset = np.array([(cw - 600 * zoom) / 2, (ch - 400 * zoom) / 2])
        press, release = np.array([cw // 2, ch // 2]), np.array([cw // 2 + 40, ch // 2 - 30])
        xdotool("mousemove", "--window", canvas, *press, "click", "1")  # a handle
        # the edit marks the title: the handle is there to be dragged
        xdotool("search", "--sync", "--all", "--pid", editor.pid, "--name", r"cup\.ebd\.json\*")
        assert xdotool("getwindowgeometry", "--shell", canvas) == shown  # the layout held
        xdotool("mousemove", "--window", canvas, *press, "mousedown", "1",  # dragged
                "mousemove", "--window", canvas, *(press + release) // 2,
                "mousemove", "--window", canvas, *release, "mouseup", "1")
        rest, target = (press - offset) / zoom, (release - offset) / zoom
        folder = tmp_path / "data" / "ebd-editor" / "ebd-editor" / "recovery"

        def autosaved() -> bool:
            files = list(folder.glob("*.ebd.json"))
            return len(files) == 1 and np.allclose(
                json.loads(files[0].read_text())["handles"][0]["target"], target, atol=1e-6)
        qtbot.waitUntil(autosaved, timeout=30000)
        xdotool("mousemove", "--window", canvas, *release, "mousedown", "1",  # a new drag
                "mousemove", "--window", canvas, *(release + 25))
        editor.kill()  # SIGKILL, in the middle of the drag
        editor.wait(30)
    finally:
        if editor.poll() is None:
            editor.kill()
        subprocess.run(["xdotool", "mouseup", "1"], timeout=30)
        log.close()
        print((tmp_path / "editor.log").read_text())  # shown when the test fails
    [lock] = folder.glob("*.lock")  # left by the killed process, naming it
    assert lock.read_text().split("\n")[0] == str(editor.pid)
    # the relaunch on the project (as ebd-editor PROJECT does it), in this process
    monkeypatch.setenv("XDG_DATA_HOME", env["XDG_DATA_HOME"])
    monkeypatch.setenv("XDG_CONFIG_HOME", env["XDG_CONFIG_HOME"])
    w = make_window(qtbot, name="ebd-editor")
    try:
        dialogs.answers.append(QMessageBox.Yes)
        assert w.open_path(project)
        assert dialogs.messages and "Restore" in dialogs.messages[-1]
        assert np.allclose(w.doc.state.rest, [rest], atol=1e-6)
        assert np.allclose(w.doc.state.targets, [target], atol=1e-6)
        assert w.doc.dirty and w.doc.path == project
        w.doc.undo_stack.setClean()
        w.close()
        assert list(folder.iterdir()) == []
    finally:
        name_application("ebd-editor-tests")


REMEMBER = """
import sys, time
from pathlib import Path
from PySide6.QtCore import QCoreApplication
from ebd.editor.settings import remember_recent
app = QCoreApplication([])
app.setOrganizationName("ebd-editor-tests")
app.setApplicationName("ebd-editor-tests")
go, entry = Path(sys.argv[1]), Path(sys.argv[2])
entry.with_suffix(".ready").touch()
while not go.exists():
    time.sleep(0.001)
remember_recent(entry)
"""


def test_recent_files_kept_by_editors_side_by_side(qtbot, tmp_path):
    """Editors that add to the recent files at the same moment keep every entry."""
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "config"))
    go = tmp_path / "go"
    entries = [tmp_path / f"project-{k}.ebd.json" for k in range(RECENT_MAX)]
    procs = [subprocess.Popen([sys.executable, "-c", REMEMBER, str(go), str(e)], cwd=ROOT,
                              env=env) for e in entries]
    try:
        qtbot.waitUntil(lambda: all(e.with_suffix(".ready").exists() for e in entries),
                        timeout=60000)
        go.touch()
        assert [p.wait(60) for p in procs] == [0] * len(procs)
    finally:
        for p in procs:
            p.kill()
    conf = tmp_path / "config" / "ebd-editor-tests" / "ebd-editor-tests.conf"
    recent = QSettings(str(conf), QSettings.IniFormat).value("recent")
    assert sorted(recent) == sorted(str(e.resolve()) for e in entries)


def test_image_outside_project(tmp_path):
    (tmp_path / "inside").mkdir()
    project = tmp_path / "inside" / "p.ebd.json"
    for name in ("in.png", "outside.png"):
        (tmp_path / ("inside" if name == "in.png" else "") / name).write_bytes(b"")
    (tmp_path / "inside" / "link-out.png").symlink_to(tmp_path / "outside.png")
    (tmp_path / "inside" / "link-in.png").symlink_to(tmp_path / "inside" / "in.png")
    assert not image_outside(project, project.parent / "in.png")
    assert not image_outside(project, project.parent / "link-in.png")
    assert not image_outside(project, project.parent / tmp_path / "inside" / "in.png")
    assert not image_outside(project, project.parent / "sub/../in.png")
    assert image_outside(project, project.parent / "../outside.png")
    assert image_outside(project, project.parent / tmp_path / "outside.png")
    assert image_outside(project, project.parent / "link-out.png")


def test_an_image_outside_the_project_is_asked_about(editor, qtbot, tmp_path, dialogs):
    w = editor
    draw_cup(w, qtbot)
    kept = w.doc.snapshot()
    (tmp_path / "project").mkdir()
    shutil.copy(COFFEE, tmp_path / "private.jpg")
    (tmp_path / "project" / "link.jpg").symlink_to(tmp_path / "private.jpg")
    for image in (str(tmp_path / "private.jpg"), "../private.jpg", "link.jpg"):
        path = tmp_path / "project" / "shared.ebd.json"
        path.write_text(json.dumps({"image": image, "contour": CUP}))
        dialogs.answers.append(QMessageBox.No)
        assert not w.open_path(path)
        assert str(tmp_path / "private.jpg") in dialogs.messages[-1]
        assert w.doc.state.same(kept) and w.doc.image_path == COFFEE.resolve()
    dialogs.answers.append(QMessageBox.Yes)
    assert w.open_path(path)
    assert w.doc.image_path == (tmp_path / "private.jpg").resolve()
    inside = cup_project(tmp_path / "project")
    n = len(dialogs.messages)
    assert w.open_path(inside) and len(dialogs.messages) == n  # nothing asked


def test_a_wait_with_background_shows_the_filled_vacated_area(editor, qtbot):
    """The sample's bent rocket moved off its place: waiting with ``background`` (as
    --screenshot does) ends once the display shows its place filled, not the rocket."""
    w = editor
    assert w.open_path(SAMPLE)
    assert w.wait_converged(60, background=True)
    assert w.canvas.showing_vacated and w.canvas.vacated is not None
    factors = w.canvas.proxy_factors()
    x0, y0 = (np.array([305, 125]) * factors).astype(int)  # the rocket's nose, before
    x1, y1 = (np.array([339, 180]) * factors).astype(int)
    before = w.canvas.proxy[y0:y1, x0:x1, :3].astype(int)
    after = w.canvas.vacated[y0:y1, x0:x1, :3].astype(int)
    assert np.abs(after - before).mean() > 10  # the white rocket's gone from under it


@pytest.mark.parametrize("value, seconds", [(None, 5.0), ("2", 2.0), ("0", 0.5), ("1e9", 600.0),
                                            ("nan", 5.0), ("soon", 5.0)])
def test_the_autosave_interval_is_a_bounded_setting(qtbot, value, seconds):
    from PySide6.QtCore import QSettings

    from ebd.editor.settings import autosave_seconds

    name_application("ebd-editor-tests")  # the settings of the window made below
    settings = QSettings()
    if value is None:
        settings.remove("recovery/autosave_seconds")
    else:
        settings.setValue("recovery/autosave_seconds", value)
    try:
        assert autosave_seconds() == seconds
        w = make_window(qtbot)
        assert w.autosave_timer.interval() == round(seconds * 1000)
    finally:
        settings.remove("recovery/autosave_seconds")

