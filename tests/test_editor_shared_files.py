"""Editors that share a project file, and files and names the editor cannot open: a save
over a file another writer changed is asked about and loses nothing; a bad name is a
message, and on the command line one line and exit code 2."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QApplication, QFileDialog, QMessageBox

from ebd.editor.window import MainWindow

from .conftest import ROOT
from .test_editor import (  # noqa: F401
    CUP,
    click,
    crash,
    cup_project,
    dialogs,
    make_window,
    mouse,
    recovery_dir,
)

HANDLE = (300.0, 200.0)


class Boxes:
    """Answers every message box that opens modally (a real QMessageBox's exec, not its
    static functions) with the next button named in ``answers`` (Cancel when none is
    left), recording what each box said."""

    def __init__(self):
        self.answers: list[str] = []
        self.texts: list[str] = []
        self._timer = QTimer()
        self._timer.setInterval(5)
        self._timer.timeout.connect(self._poll)
        self._timer.start()

    def _poll(self) -> None:
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox) or not box.isVisible():
            return
        self.texts.append(box.text())
        wanted = self.answers.pop(0) if self.answers else "Cancel"
        [button] = [b for b in box.buttons() if b.text().replace("&", "").rstrip("…") == wanted]
        button.click()

    def stop(self) -> None:
        self._timer.stop()


@pytest.fixture
def boxes():
    b = Boxes()
    yield b
    b.stop()


def handle_project(folder: Path) -> Path:
    """The cup project with one handle, at HANDLE."""
    path = cup_project(folder)
    doc = json.loads(path.read_text())
    doc["handles"] = [{"rest": list(HANDLE), "target": list(HANDLE)}]
    doc["fill"] = "telea"  # the quickest fill of the vacated areas: windows close at once
    path.write_text(json.dumps(doc))
    return path


def open_and_move(qtbot, project: Path, to) -> MainWindow:
    """A window on ``project`` with its handle dragged to ``to``."""
    w = make_window(qtbot)
    assert w.open_path(project)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=20000)
    c = w.canvas
    mouse(c, "press", HANDLE)
    mouse(c, "move", (np.add(HANDLE, to) / 2))
    mouse(c, "move", to)
    mouse(c, "release", to)
    assert np.allclose(w.doc.state.targets, [to]) and w.doc.dirty
    return w


def press_save(w: MainWindow) -> None:
    """Ctrl+S: the window's Save action."""
    [save] = [a for a in w.findChildren(QAction) if a.shortcut() == QKeySequence.Save]
    save.trigger()


def on_disk(path: Path, target) -> bool:
    """Whether the project file ``path`` holds its one handle at ``target``."""
    return np.allclose([h["target"] for h in json.loads(path.read_text())["handles"]],
                       [target])


def close(*windows: MainWindow) -> None:
    for w in windows:
        w.doc.undo_stack.setClean()
        w.close()


@pytest.mark.parametrize("answer", ["Cancel", "Save As", "Reload", "Overwrite"])
def test_two_editors_on_one_project_the_second_save_asks(qtbot, dialogs, boxes, tmp_path,
                                                         recovery_dir, monkeypatch, answer):
    project = handle_project(tmp_path)
    a = open_and_move(qtbot, project, (330.0, 170.0))
    b = open_and_move(qtbot, project, (270.0, 240.0))
    press_save(a)
    assert boxes.texts == [] and on_disk(project, (330.0, 170.0))
    elsewhere = tmp_path / "b.ebd.json"
    monkeypatch.setattr(QFileDialog, "getSaveFileName",
                        lambda *args, **kwargs: (str(elsewhere), "Projects (*.ebd.json)"))
    b_work = b.doc.snapshot()
    boxes.answers.append(answer)
    press_save(b)
    assert len(boxes.texts) == 1 and "changed on disk" in boxes.texts[0]
    if answer == "Overwrite":
        assert on_disk(project, (270.0, 240.0)) and not b.doc.dirty
    else:  # A's edit stays on disk, B's is kept
        assert on_disk(project, (330.0, 170.0))
    if answer == "Cancel":
        assert b.doc.dirty and b.doc.state.same(b_work)
    if answer == "Save As":
        assert on_disk(elsewhere, (270.0, 240.0)) and b.doc.path == elsewhere
    if answer == "Reload":
        assert np.allclose(b.doc.state.targets, [(330.0, 170.0)]) and not b.doc.dirty
        b.doc.undo_stack.undo()  # the reload is one undo step
        assert b.doc.state.same(b_work) and b.doc.dirty
        press_save(b)  # B has read A's file since: its save replaces it without a question
        assert len(boxes.texts) == 1 and on_disk(project, (270.0, 240.0))
    press_save(a)  # asked (and cancelled) only where B replaced the file A wrote
    replaced = answer in ("Overwrite", "Reload")
    assert len(boxes.texts) == (2 if replaced else 1)
    assert on_disk(project, (270.0, 240.0) if replaced else (330.0, 170.0))
    assert dialogs.messages == []
    close(a, b)


def test_recovered_autosaves_saved_in_turn_ask_before_the_older(qtbot, dialogs, boxes,
                                                                 tmp_path, recovery_dir):
    project = handle_project(tmp_path)
    a = open_and_move(qtbot, project, (330.0, 170.0))
    a.autosave()
    b = open_and_move(qtbot, project, (270.0, 240.0))
    b.autosave()  # the newer: offered first
    crash(a)
    crash(b)
    w1 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)
    assert w1.open_path(project)
    assert np.allclose(w1.doc.state.targets, [(270.0, 240.0)])
    press_save(w1)  # the file is still the one B's work is based on
    assert boxes.texts == [] and on_disk(project, (270.0, 240.0))
    close(w1)
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)
    assert w2.open_path(project)
    assert "changed on disk" in dialogs.messages[-1]  # said when offered
    assert np.allclose(w2.doc.state.targets, [(330.0, 170.0)]) and w2.doc.dirty
    boxes.answers.append("Cancel")
    press_save(w2)
    assert len(boxes.texts) == 1 and "changed on disk" in boxes.texts[0]
    assert on_disk(project, (270.0, 240.0)) and w2.doc.dirty
    boxes.answers.append("Overwrite")
    press_save(w2)
    assert len(boxes.texts) == 2 and on_disk(project, (330.0, 170.0))
    close(w2)
    assert list(recovery_dir.iterdir()) == []


def test_an_old_autosave_without_its_base_asks_before_saving(qtbot, dialogs, boxes, tmp_path,
                                                             recovery_dir):
    project = handle_project(tmp_path)
    a = open_and_move(qtbot, project, (330.0, 170.0))
    a.autosave()
    autosave = a.recovery_slot.path
    crash(a)
    doc = json.loads(autosave.read_text())
    del doc["recovery_base"]  # as autosaves were written before
    autosave.write_text(json.dumps(doc))
    w = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)
    assert w.open_path(project)
    press_save(w)
    assert len(boxes.texts) == 1 and on_disk(project, HANDLE)
    close(w)


def test_a_deleted_project_file_is_asked_about(qtbot, dialogs, boxes, tmp_path,
                                               recovery_dir):
    project = handle_project(tmp_path)
    w = open_and_move(qtbot, project, (330.0, 170.0))
    project.unlink()
    press_save(w)  # Cancel
    assert len(boxes.texts) == 1 and "deleted" in boxes.texts[0]
    assert not project.exists() and w.doc.dirty
    boxes.answers.append("Save")
    press_save(w)
    assert on_disk(project, (330.0, 170.0)) and not w.doc.dirty
    close(w)


def bad_projects(folder: Path) -> dict[str, Path]:
    """Projects whose image cannot be opened, for awkward reasons."""
    (folder / "loop-a.png").symlink_to("loop-b.png")
    (folder / "loop-b.png").symlink_to("loop-a.png")
    images = {"loop": "loop-a.png", "nul": "a\0b.png", "surrogate": "a\ud800b.png",
              "long": "x" * 300 + ".png", "folder": "."}
    paths = {}
    for name, image in images.items():
        paths[name] = folder / f"{name}.ebd.json"
        paths[name].write_text(json.dumps({"image": image, "contour": CUP}))
    return paths


def test_a_bad_project_gives_a_message_and_keeps_the_work(qtbot, dialogs, boxes, tmp_path,
                                                         recovery_dir, monkeypatch):
    project = handle_project(tmp_path)
    w = open_and_move(qtbot, project, (330.0, 170.0))
    kept = w.doc.snapshot()
    paths = bad_projects(tmp_path)
    for path in paths.values():
        assert not w.open_path(path)
    picked = iter(paths.values())  # and through File > Open, the work not saved first
    monkeypatch.setattr(QFileDialog, "getOpenFileName",
                        lambda *args, **kwargs: (str(next(picked)), ""))
    for _ in paths:
        w.open_dialog()
    n = len(paths)
    assert len(dialogs.messages) == 3 * n
    assert dialogs.messages[n::2] == ["Save the changes to this project first?"] * n
    assert dialogs.messages[n + 1::2] == dialogs.messages[:n]
    for text in dialogs.messages[:n]:
        assert len(text.splitlines()) == 1 and str(tmp_path) in text, text
    assert w.doc.state.same(kept) and w.doc.dirty and w.doc.path == project
    assert w.worker.isRunning()
    close(w)


@pytest.mark.parametrize("name", ["loop", "nul", "surrogate", "long argument"])
def test_the_command_line_on_a_bad_project_is_one_line_and_exit_2(tmp_path, name):
    paths = bad_projects(tmp_path)
    path = tmp_path / ("y" * 300 + ".ebd.json") if name == "long argument" else paths[name]
    env = dict(os.environ, XDG_DATA_HOME=str(tmp_path / "data"),
               XDG_CONFIG_HOME=str(tmp_path / "config"))
    proc = subprocess.run([sys.executable, "-m", "ebd.editor.main", str(path)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("ebd-editor: "), proc.stderr
    assert "Traceback" not in proc.stderr and "QThread" not in proc.stderr


def test_reloading_a_file_now_of_another_image_asks_first(qtbot, dialogs, boxes, tmp_path,
                                                          recovery_dir):
    project = handle_project(tmp_path)
    w = open_and_move(qtbot, project, (330.0, 170.0))
    work = w.doc.snapshot()
    shutil.copy(tmp_path / "coffee.jpg", tmp_path / "other.jpg")
    doc = json.loads(project.read_text())
    project.write_text(json.dumps(dict(doc, image="other.jpg")))  # another program's edit
    boxes.answers.append("Reload")
    dialogs.answers.append(QMessageBox.No)
    press_save(w)
    assert "cannot be undone" in dialogs.messages[-1]
    assert w.doc.state.same(work) and w.doc.dirty and w.doc.image_path.name == "coffee.jpg"
    boxes.answers.append("Reload")
    dialogs.answers.append(QMessageBox.Yes)
    press_save(w)
    assert len(boxes.texts) == 2 and w.doc.image_path.name == "other.jpg"
    assert np.allclose(w.doc.state.targets, [HANDLE]) and not w.doc.dirty
    press_save(w)  # the file is the one just read: no question
    assert len(boxes.texts) == 2 and on_disk(project, HANDLE)
    close(w)


def test_a_display_without_opengl_is_one_line_and_exit_2(tmp_path):
    """Qt's offscreen platform without an X display has no OpenGL for the canvas: one
    line, not a crash."""
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", XDG_DATA_HOME=str(tmp_path / "data"),
               XDG_CONFIG_HOME=str(tmp_path / "config"))
    env.pop("DISPLAY", None)
    proc = subprocess.run([sys.executable, "-m", "ebd.editor.main", "--screenshot",
                           str(tmp_path / "shot.png")], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    lines = [line for line in proc.stderr.splitlines() if line.startswith("ebd-editor: ")]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "no OpenGL 3.3" in lines[0], proc.stderr
    assert not (tmp_path / "shot.png").exists()
