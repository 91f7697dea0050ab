"""The one output policy (``ebd.outputs``) on every command: no output replaces an input
of its run or another output, through symlinks and hard links; unnamed side files are
never replaced unless ebd wrote them; special files are never replaced. Each refusal is
one line with exit code 2, before any work, and leaves every file as it was."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.exports.mesh.motion import export_files
from ebd.io.outputs import OutputPlan, SideFileExists, was_written
from ebd.io.paths import check_inside

from .conftest import ROOT, one_line_error, run_cli


def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (links as what they name) by its relative path."""
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else b"<special>")
            for p in sorted(folder.rglob("*")) if p.is_file() or p.is_fifo()}


@pytest.fixture
def photo(tmp_path) -> Path:
    """A small photograph and a protect mask beside it."""
    Image.open(ROOT / "assets" / "chelsea.png").convert("RGB").resize((90, 60)).save(
        tmp_path / "in.png")
    Image.fromarray(np.full((60, 90), 255, np.uint8)).save(tmp_path / "mask.png")
    return tmp_path / "in.png"


@pytest.fixture
def sway(tmp_path) -> Path:
    """The rocket's animation project with its image, in ``tmp_path``."""
    shutil.copy(ROOT / "assets" / "rocket.jpg", tmp_path / "rocket.jpg")
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    doc["image"] = "rocket.jpg"
    keys = doc["animation"]["keyframes"][:2]
    keys[1]["frame"] = 3
    doc["animation"].update(frames=4, keyframes=keys)
    path = tmp_path / "s.ebd.json"
    path.write_text(json.dumps(doc))
    return path


def refused(folder: Path, *args, words=()) -> str:
    before = listing(folder)
    line = one_line_error(*run_cli(*args), *words)
    assert listing(folder) == before
    return line


# --- outputs onto the run's own inputs ---------------------------------------------------

@pytest.mark.parametrize("extra", [
    ("-o", "o.png", "--report", "in.png"),
    ("-o", "o.png", "--mesh-out", "in.png"),
    ("-o", "in.png"),
    ("-o", "link.png"),
    ("-o", "hard.png"),
    ("-o", "mask.png", "--protect", "mask.png"),
    ("-o", "o.png", "--report", "mask.png", "--protect", "mask.png"),
])
def test_resize_never_replaces_its_inputs(photo, extra):
    folder = photo.parent
    (folder / "link.png").symlink_to("in.png")
    os.link(photo, folder / "hard.png")
    argv = [str(folder / a) if not a.startswith("-") else a for a in extra]
    refused(folder, "resize", photo, "--width", "120", *argv, words=("same file",))


def test_video_resize_never_replaces_its_video(clip, tmp_path):
    video = tmp_path / "in.mp4"
    shutil.copy(clip, video)
    refused(tmp_path, "resize", video, "-o", tmp_path / "o.mp4", "--width", "100",
            "--report", video, words=("same file",))


@pytest.fixture(scope="module")
def clip(tmp_path_factory, clips_module):
    return clips_module.moving_object_clip(tmp_path_factory.mktemp("clip") / "c.mp4",
                                           (64, 48), 6, 3)


def test_compare_never_replaces_a_project_or_its_image(sway):
    folder = sway.parent
    for extra in (("-o", folder / "f.png", "--csv", sway), ("-o", folder / "rocket.jpg"),
                  ("-o", folder / "f.png", "--table", folder / "rocket.jpg")):
        refused(folder, "compare", sway, "--methods", "lscm", *extra, words=("same file",))


def test_a_frames_folder_never_holds_an_input(sway):
    folder = sway.parent
    refused(folder, "animate", sway, "-o", str(folder) + "/", words=("holds",))


# --- side files --------------------------------------------------------------------------

def test_a_gltf_never_replaces_a_bin_ebd_did_not_write(sway):
    folder = sway.parent
    (folder / "model.bin").write_bytes(b"someone else's buffer")
    refused(folder, "animate", sway, "-o", folder / "model.gltf", words=("model.bin",))
    code, err = run_cli("animate", sway, "-o", folder / "model.gltf", "--replace-side-files")
    assert code == 0, err
    assert (folder / "model.bin").read_bytes() != b"someone else's buffer"
    assert was_written(folder / "model.bin") and was_written(folder / "model.gltf")
    code, err = run_cli("animate", sway, "-o", folder / "model.gltf")  # ebd's own .bin
    assert code == 0, err
    (folder / "model.bin").write_bytes(b"edited since")  # changed: no longer ebd's
    refused(folder, "animate", sway, "-o", folder / "model.gltf", words=("model.bin",))


def test_spine_pages_are_named_apart_from_the_image(tmp_path, sway):
    """``-o rocket.spine.json`` beside the project's rocket.jpg and an unrelated
    rocket.png: the page is rocket.spine.png, and an atlas ebd did not write is kept."""
    (tmp_path / "rocket.png").write_bytes(b"an unrelated picture")
    code, err = run_cli("deform", sway, "-o", tmp_path / "rocket.spine.json")
    assert code == 0, err
    atlas = (tmp_path / "rocket.atlas").read_text(encoding="utf-8")
    assert atlas.splitlines()[0] == "rocket.spine.png"
    assert Image.open(tmp_path / "rocket.spine.png").size == Image.open(
        tmp_path / "rocket.jpg").size
    assert (tmp_path / "rocket.png").read_bytes() == b"an unrelated picture"
    (tmp_path / "other.atlas").write_text("someone else's atlas")
    refused(tmp_path, "deform", sway, "-o", tmp_path / "other.spine.json",
            words=("other.atlas", "did not write"))


def test_a_spine_export_beside_a_png_image_of_its_name(tmp_path):
    """The most natural command, ``-o cat.spine.json`` beside the project's cat.png."""
    Image.open(ROOT / "assets" / "rocket.jpg").save(tmp_path / "cat.png")
    doc = json.loads((ROOT / "assets" / "rocket-bend.ebd.json").read_text())
    doc["image"] = "cat.png"
    (tmp_path / "cat.ebd.json").write_text(json.dumps(doc))
    before = (tmp_path / "cat.png").read_bytes()
    code, err = run_cli("deform", tmp_path / "cat.ebd.json", "-o", tmp_path / "cat.spine.json")
    assert code == 0, err
    assert (tmp_path / "cat.png").read_bytes() == before
    assert (tmp_path / "cat.spine.png").is_file()


# --- special files -----------------------------------------------------------------------

def special_files(folder: Path) -> list[Path]:
    """A FIFO, a symlink to this process's standard output and, as root, a character
    device (the kind of /dev/null)."""
    os.mkfifo(folder / "fifo")
    read_end, _ = os.pipe()  # what standard output is when piped
    (folder / "stdout").symlink_to(f"/proc/self/fd/{read_end}")
    made = [folder / "fifo", folder / "stdout"]
    if os.geteuid() == 0:
        os.mknod(folder / "null", 0o600 | 0o020000, os.makedev(1, 3))
        made.append(folder / "null")
    return made


def test_special_files_are_never_replaced(photo):
    folder = photo.parent
    for special in special_files(folder):
        kind = os.stat(special).st_mode
        for option in ("--report", "--mesh-out"):
            refused(folder, "resize", photo, "--width", "120", "-o", folder / "o.png", option,
                    special, words=("only regular files",))
            assert os.stat(special).st_mode == kind


def test_a_symlink_loop_is_one_line(photo):
    folder = photo.parent
    (folder / "loop.json").symlink_to("loop.json")
    refused(folder, "resize", photo, "--width", "120", "-o", folder / "o.png", "--report",
            folder / "loop.json", words=("symlink loop",))


# --- the plan itself ---------------------------------------------------------------------

def test_the_plan_refuses_names_the_system_cannot_hold(tmp_path):
    for name, words in (("a\x00b.png", "NUL"), ("x" * 300 + ".png", "304 bytes"),
                        ("\ud800.png", "cannot encode")):
        plan = OutputPlan()
        with pytest.raises(UserError, match=words):
            plan.write("-o", tmp_path / name)


def test_an_unnamed_side_file_is_allowed_by_the_plan_option(tmp_path):
    (tmp_path / "a.bin").write_bytes(b"x")
    plan = OutputPlan()
    plan.write("-o", tmp_path / "a.gltf")
    plan.write("the .bin", tmp_path / "a.bin", side=True)
    with pytest.raises(SideFileExists):
        plan.check()
    plan.replace_side_files = True
    plan.check()


def test_writes_stay_inside_their_folder(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out" / "sub").symlink_to(tmp_path / "elsewhere")
    (tmp_path / "out" / "inner").mkdir()
    (tmp_path / "out" / "in").symlink_to(tmp_path / "out" / "inner")
    check_inside(tmp_path / "out", tmp_path / "out" / "in" / "a.png", "output")
    with pytest.raises(UserError, match="leads out"):
        check_inside(tmp_path / "out", tmp_path / "out" / "sub" / "a.png", "output")


NAMES = ["in.png", "mask.png", "link.png", "hard.png", "o.png", "o.json", "r.json", "fifo",
         "sub/o.png", "sub"]


@given(outputs=st.lists(st.sampled_from(NAMES), min_size=1, max_size=3))
def test_fuzzed_output_paths_never_replace_an_input(tmp_path_factory, outputs):
    """Any choice of -o, --mesh-out and --report among the inputs, links to them, each
    other, a FIFO and a folder: the run succeeds and the inputs are unchanged, or it is
    one line with exit code 2 and nothing changed."""
    folder = tmp_path_factory.mktemp("fuzz")
    Image.open(ROOT / "assets" / "chelsea.png").convert("RGB").resize((48, 32)).save(
        folder / "in.png")
    Image.fromarray(np.full((32, 48), 255, np.uint8)).save(folder / "mask.png")
    (folder / "link.png").symlink_to("in.png")
    os.link(folder / "in.png", folder / "hard.png")
    os.mkfifo(folder / "fifo")
    (folder / "sub").mkdir()
    inputs = {n: (folder / n).read_bytes() for n in ("in.png", "mask.png")}
    argv = ["resize", folder / "in.png", "--width", "60", "--protect", folder / "mask.png"]
    for option, name in zip(("-o", "--mesh-out", "--report"), outputs):
        argv += [option, folder / name]
    if "-o" not in argv:
        argv += ["-o", folder / "o.png"]
    code, err = run_cli(*argv)
    if code != 0:
        one_line_error(code, err)
    assert {n: (folder / n).read_bytes() for n in inputs} == inputs
    assert (folder / "fifo").is_fifo() and (folder / "sub").is_dir()


SIDE_NAMES = ["model", "rocket", "s", "in"]


@given(stem=st.sampled_from(SIDE_NAMES), kind=st.sampled_from([".gltf", ".spine.json", ".glb"]),
       existing=st.sets(st.sampled_from([".bin", ".atlas", ".spine.png", ".png", ".gltf"])),
       ours=st.booleans(), allow=st.booleans())
def test_fuzzed_side_files_are_replaced_only_when_ebd_wrote_them(tmp_path_factory, stem, kind,
                                                                   existing, ours, allow):
    """An export beside files of its side files' names, foreign or ebd's own: a foreign one
    is kept (one line, exit 2) unless --replace-side-files; the project and its image never
    change."""
    folder = tmp_path_factory.mktemp("side")
    shutil.copy(ROOT / "assets" / "rocket.jpg", folder / "rocket.jpg")
    doc = json.loads((ROOT / "assets" / "rocket-bend.ebd.json").read_text())
    doc["image"] = "rocket.jpg"
    (folder / "p.ebd.json").write_text(json.dumps(doc))
    out = folder / f"{stem}{kind}"
    if ours:  # ebd's own earlier export of the same name
        assert run_cli("deform", folder / "p.ebd.json", "-o", out, "--replace-side-files")[0] == 0
    for suffix in existing:
        side = folder / f"{stem}{suffix}"
        if not side.exists() or not ours:
            side.write_bytes(b"someone else's " + suffix.encode())
    inputs = {n: (folder / n).read_bytes() for n in ("p.ebd.json", "rocket.jpg")}
    before = listing(folder)
    code, err = run_cli("deform", folder / "p.ebd.json", "-o", out,
                        *(["--replace-side-files"] if allow else []))
    sides = {f.name for f in export_files(out)[1:]}
    foreign = {p for p in before if b"someone else's" in before[p]}
    if foreign & sides and not allow:
        one_line_error(code, err, "did not write")
        assert listing(folder) == before
    else:
        assert code == 0, err
        for name in foreign - sides - {out.name}:  # not this export's: never touched
            assert (folder / name).read_bytes() == before[name], name
    assert {n: (folder / n).read_bytes() for n in inputs} == inputs


@pytest.mark.parametrize("out", ["m.gltf", "m.spine.json"])
def test_a_dangling_symlink_where_a_side_file_goes_is_kept(tmp_path, out):
    """A symlink to nothing where an export's side file goes is the user's: kept (one
    line, exit 2) unless --replace-side-files; a write had replaced the link with a file."""
    shutil.copy(ROOT / "assets" / "rocket.jpg", tmp_path / "rocket.jpg")
    doc = json.loads((ROOT / "assets" / "rocket-bend.ebd.json").read_text())
    (tmp_path / "p.ebd.json").write_text(json.dumps(dict(doc, image="rocket.jpg")))
    side = export_files(tmp_path / out)[-1]
    side.symlink_to(tmp_path / "later" / side.name)
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / out)
    one_line_error(code, err, f"{side.name} is a symlink to nothing", "--replace-side-files")
    assert side.is_symlink() and not (tmp_path / out).exists()
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / out,
                        "--replace-side-files")
    assert code == 0, err
    assert side.is_file() and not side.is_symlink()


@given(fps=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from(["0", "-1", "1e400", "nan", "24", "0.1", "240", "241",
                                      "abc", ""])),
       out=st.sampled_from(["a.gif", "a.mp4", "frames/", "a.glb", "a.spine.json"]))
def test_fuzzed_fps_values_are_taken_or_one_line(tmp_path_factory, sway_doc, fps, out):
    """Any --fps for every animation output: written, or one line with exit code 2 and
    nothing written."""
    folder = tmp_path_factory.mktemp("fps")
    shutil.copy(ROOT / "assets" / "rocket.jpg", folder / "rocket.jpg")
    (folder / "s.ebd.json").write_text(json.dumps(sway_doc))
    before = listing(folder)
    code, err = run_cli("animate", folder / "s.ebd.json", "-o", f"{folder}/{out}", "--fps",
                        str(fps))
    if code != 0:
        one_line_error(code, err)
        assert listing(folder) == before


@pytest.fixture(scope="module")
def sway_doc() -> dict:
    """The rocket's animation, 3 frames."""
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    doc["image"] = "rocket.jpg"
    keys = doc["animation"]["keyframes"][:2]
    keys[1]["frame"] = 2
    doc["animation"].update(frames=3, keyframes=keys)
    return doc
