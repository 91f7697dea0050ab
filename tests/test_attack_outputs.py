"""Regression tests for defects a hostile run against the output policy found: each test's
docstring names its defect. Those whose fix lies in code being moved are strict xfails
that say the fix."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from ebd.errors import UserError
from ebd.io.outputs import remember_written

from .conftest import ROOT, one_line_error, run_cli


@pytest.fixture
def photo(tmp_path) -> Path:
    """A small photograph."""
    Image.open(ROOT / "assets" / "chelsea.png").convert("RGB").resize((64, 48)).save(
        tmp_path / "in.png")
    return tmp_path / "in.png"


@pytest.fixture
def project(photo) -> Path:
    """A small project on ``photo``: a rectangle with three handles."""
    path = photo.parent / "p.ebd.json"
    path.write_text(json.dumps({
        "image": photo.name, "contour": [[10, 10], [50, 10], [50, 40], [10, 40]],
        "handles": [{"rest": [12, 12], "target": [12, 12]},
                    {"rest": [48, 38], "target": [52, 36]}],
        "mesh": {"max_area": 30}}))
    return path


def _record_lock(state: Path) -> Path:
    (state / "ebd").mkdir(parents=True)
    return state / "ebd" / "written.lock"


def test_a_fifo_at_the_written_record_lock_does_not_hang(photo, tmp_path):
    """Defect: a FIFO at the record's lock (``$XDG_STATE_HOME/ebd/written.lock``) made
    every command block forever after writing its output (``open(lock, "a")`` waits for a
    reader). The record is skipped instead."""
    state = tmp_path / "state"
    os.mkfifo(_record_lock(state))
    env = dict(os.environ, XDG_STATE_HOME=str(state))
    proc = subprocess.run([sys.executable, "-m", "ebd", "resize", str(photo), "-o",
                           str(tmp_path / "o.png"), "--width", "80"], env=env,
                          capture_output=True, text=True, timeout=60)  # a guard: it hung
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "o.png").is_file()


def test_a_symlink_at_the_written_record_lock_makes_no_file(photo, tmp_path, monkeypatch):
    """Defect: a symlink at the record's lock was followed, so remembering a write made
    an empty file wherever it pointed (as root, anywhere)."""
    state = tmp_path / "state"
    target = tmp_path / "elsewhere" / "made"
    target.parent.mkdir()
    _record_lock(state).symlink_to(target)
    monkeypatch.setenv("XDG_STATE_HOME", str(state))
    remember_written([photo])
    assert not target.exists()


def test_compare_refuses_a_bad_thumb_height_before_any_work(photo, tmp_path):
    """Defect: ``ebd compare --thumb-height 1`` ran every method first, printed its
    progress, and only then refused: two lines, and the work wasted."""
    code, err = run_cli("compare", photo, "-o", tmp_path / "f.png", "--methods", "uniform",
                        "--thumb-height", "1")
    one_line_error(code, err, "--thumb-height")
    assert not (tmp_path / "f.png").exists()


def test_a_project_is_never_saved_over_a_fifo(project, tmp_path):
    """Defect: writers outside an output plan (the editor's Save and Save As, its
    recovery, its compare figure) replaced a FIFO or device node by a regular file:
    ``check_writable`` let special files through."""
    from ebd.project.document import load_project

    fifo = tmp_path / "x.ebd.json"
    os.mkfifo(fifo)
    with pytest.raises(UserError, match="FIFO"):
        load_project(project).save(fifo)
    assert fifo.is_fifo()


def test_special_outputs_are_refused_by_the_name_the_user_gave(tmp_path):
    """Frames into a symlink to a FIFO (as /dev/stdout is, to /proc/.../fd/pipe:[...])
    are refused naming the link; a picture onto a folder says it is a folder (it had said
    "unknown image type (none)")."""
    from ebd.exports.frames import FrameWriter
    from ebd.exports.kinds import PICTURE, output_kind

    fifo, link = tmp_path / "pipe", tmp_path / "out"
    os.mkfifo(fifo)
    link.symlink_to(fifo)
    with pytest.raises(UserError, match=f"^cannot write {link}: it is a FIFO"):
        FrameWriter(link, 24)
    with pytest.raises(UserError, match=f"^cannot write {tmp_path}: it is a folder$"):
        output_kind(tmp_path, (PICTURE,))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "pipe"]


def test_the_editor_screenshot_never_replaces_the_projects_image(qtbot, project, photo,
                                                                  capsys):
    """Defect: ``ebd-editor p.ebd.json --screenshot in.png`` replaced the project's own
    image with the screenshot (exit 0): ``--screenshot`` bypassed the output policy, and
    it was not written atomically."""
    from ebd.editor.main import main

    before = photo.read_bytes()
    assert main([str(project), "--screenshot", str(photo)]) == 2
    assert photo.read_bytes() == before
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "same file" in err[0], err


def test_the_editor_screenshot_refuses_a_device(qtbot, project, tmp_path, capsys):
    """Defect: ``--screenshot`` onto a device (here a symlink to /dev/null) or a FIFO
    wrote into it (a FIFO without a reader blocked forever); only regular files are
    replaced."""
    from ebd.editor.main import main

    link = tmp_path / "shot.png"
    link.symlink_to(os.devnull)
    assert main([str(project), "--screenshot", str(link)]) == 2
    assert link.is_symlink()
    assert "only regular files" in capsys.readouterr().err


def test_the_compare_figure_is_never_saved_over_the_image(qtbot, photo, monkeypatch):
    """Defect: the editor's compare dialog saved its figure with ``save_image`` alone, so
    Save onto the document's image (or project) replaced it: the one output policy was
    not asked."""
    from PySide6.QtWidgets import QFileDialog, QMessageBox, QWidget

    from ebd.editor.compare_view import CompareDialog
    from ebd.io.files import load_image
    from ebd.jobs import compare

    rgba, _ = load_image(photo)
    comp = compare.compare_resize("in", rgba, (80, 48), ("uniform",))
    parent = QWidget()
    qtbot.addWidget(parent)
    parent.doc = SimpleNamespace(image_path=photo.resolve(), path=None)
    dialog = CompareDialog(parent, comp, [np.zeros((48, 80, 4), np.uint8)])
    warnings: list[str] = []
    monkeypatch.setattr(QFileDialog, "getSaveFileName", lambda *a, **k: (str(photo), ""))
    monkeypatch.setattr(QMessageBox, "warning", lambda _p, _t, text: warnings.append(text))
    before = photo.read_bytes()
    dialog.save_figure()
    assert photo.read_bytes() == before
    assert warnings and "same file" in warnings[0]


def test_two_inputs_written_to_one_file_through_a_symlink_inside_outdir(tmp_path):
    """Defect: with ``OUT/sub`` a symlink to ``OUT/other`` (inside OUT, so allowed),
    ``IN/sub/b.png`` and ``IN/other/b.png`` both write ``OUT/other/b.png``: the second is
    reported "already complete" (holding the other's picture) or replaces it. One of them
    must be a failed row ("is written to ... too")."""
    from ebd.jobs.batch.inputs import collect_items
    from ebd.jobs.resizing import SizeRule

    for sub in ("sub", "other"):
        (tmp_path / "IN" / sub).mkdir(parents=True)
        Image.new("RGB", (32, 24)).save(tmp_path / "IN" / sub / "b.png")
    (tmp_path / "OUT" / "other").mkdir(parents=True)
    (tmp_path / "OUT" / "sub").symlink_to("other")
    collected = collect_items([str(tmp_path / "IN")], str(tmp_path / "OUT"),
                                    SizeRule(width=40))
    assert len(collected.items) == 1
    assert len(collected.refused) == 1 and "too" in collected.refused[0]["error"]


def test_an_unknown_animation_output_names_every_type_the_export_writes(tmp_path):
    """The editor's animation export takes MESH.json too: an unknown type names it with
    the frames' and meshes' types (the frames' own message had left it out)."""
    from ebd.exports.kinds import FRAMES, GIF, MESH, MESH_JSON, MP4, output_kind

    for takes, words in [((MESH, MESH_JSON, GIF, MP4, FRAMES), ".spine.json or .json"),
                         ((MESH, GIF, MP4, FRAMES), ".gltf or .spine.json file")]:
        with pytest.raises(UserError) as caught:
            output_kind(tmp_path / "x.txt", takes)
        assert words in str(caught.value) and str(tmp_path / "x.txt") in str(caught.value)
