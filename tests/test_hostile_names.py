"""Awkward file names on the input side: ffmpeg never reads a name as one of its
protocols, and names the system cannot hold (NUL bytes, lone surrogates, over-long names)
and symlink loops are one line and exit code 2 for every kind of file a command reads or
writes; names that are not UTF-8 are handled. Every JSON goes through the bounded
reader."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import event, given
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.exports import frames as exports_frames
from ebd.jobs import video_files

from .conftest import ROOT, ffmpeg, one_line_error, run_cli

LONG = "x" * 300
FRAMES = 5


def noise_png(path: Path, size: tuple[int, int] = (40, 30)) -> Path:
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)).save(path)
    return path


def project_doc(image: str) -> dict:
    """A 40x30 image's rectangle with two handles, animated over three frames."""
    return {"image": image, "contour": [[8, 8], [32, 8], [32, 22], [8, 22]],
            "handles": [{"rest": [12, 15], "target": [12, 15]},
                        {"rest": [28, 15], "target": [30, 12]}],
            "mesh": {"max_area": 30},
            "animation": {"fps": 10, "frames": 3, "keyframes": [
                {"frame": 0, "targets": [[12, 15], [28, 15]]},
                {"frame": 2, "targets": [[12, 15], [30, 12]]}]}}


def write_project(path: Path, image: str = "img.png") -> Path:
    path.write_text(json.dumps(project_doc(image)))
    return path


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> dict[str, Path]:
    """``main``: 32x24, five frames and an AAC track; ``other``: 64x48, three frames."""
    folder = tmp_path_factory.mktemp("clips")
    main, other = folder / "main.mp4", folder / "other.mp4"
    ffmpeg("-f", "lavfi", "-i", f"testsrc=size=32x24:rate=10:duration={FRAMES / 10}",
           "-f", "lavfi", "-i", "sine=frequency=440:duration=0.5", "-pix_fmt", "yuv420p",
           "-c:a", "aac", "-shortest", main)
    ffmpeg("-f", "lavfi", "-i", "mandelbrot=size=64x48:rate=10", "-frames:v", "3",
           "-pix_fmt", "yuv420p", other)
    return {"main": main, "other": other}


def frames_of(path: str | Path) -> tuple[int, tuple[int, int]]:
    """A video's frame count and size, probed by ebd (whose paths ffmpeg reads as files)."""
    info = video_files.probe(path)
    return info.frames, info.size


# --- ffmpeg protocols ------------------------------------------------------------------

def test_a_concat_name_is_the_video_of_that_name(clips, tmp_path, monkeypatch):
    """``concat:c1.mp4|c2.mp4`` names a file; read as a protocol, ffmpeg would give the
    64x48 video of c1.mp4 and c2.mp4 instead. Its audio is copied from that file too."""
    monkeypatch.chdir(tmp_path)
    for name in ("c1.mp4", "c2.mp4"):
        shutil.copy(clips["other"], name)
    shutil.copy(clips["main"], "concat:c1.mp4|c2.mp4")
    code, err = run_cli("resize", "concat:c1.mp4|c2.mp4", "-o", "out.mp4", "--width", "16",
                        "--report", "r.json")
    assert code == 0, err
    assert frames_of(tmp_path / "out.mp4") == (FRAMES, (16, 24))
    assert json.loads((tmp_path / "r.json").read_text())["audio"] == "copied"


def test_a_concat_name_does_not_read_etc_passwd(clips, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.makedirs("concat:/etc")
    shutil.copy(clips["main"], "concat:/etc/passwd|a.mp4")
    code, err = run_cli("resize", "concat:/etc/passwd|a.mp4", "-o", "out.mp4", "--width", "16")
    assert code == 0, err
    assert "passwd" not in err and "root:" not in err
    assert frames_of(tmp_path / "out.mp4") == (FRAMES, (16, 24))


def test_a_pipe_name_does_not_read_standard_input(clips, tmp_path):
    """Standard input holds the other video: the frames that come out are the file's."""
    shutil.copy(clips["main"], tmp_path / "pipe:0.mp4")
    with open(clips["other"], "rb") as stdin:
        run = subprocess.run([sys.executable, "-m", "ebd", "resize", "pipe:0.mp4", "-o",
                              "out.mp4", "--width", "16"], cwd=tmp_path, stdin=stdin,
                             capture_output=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert frames_of(tmp_path / "out.mp4") == (FRAMES, (16, 24))


@pytest.mark.parametrize("output", ["pipe:1.mp4", "concat:/out.mp4"])
def test_an_mp4_output_of_a_protocol_name_is_that_file(clips, tmp_path, monkeypatch, output):
    monkeypatch.chdir(tmp_path)
    os.makedirs("concat:")
    code, err = run_cli("resize", clips["main"], "-o", output, "--width", "16")
    assert code == 0, err
    assert frames_of(tmp_path / output) == (FRAMES, (16, 24))
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".part")]


def test_every_path_ffmpeg_gets_is_an_absolute_file_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    encoder = exports_frames.h264_encoder(Path("pipe:0.mp4"), (16, 12), 10)
    assert encoder._args[-1] == f"file:{tmp_path}/pipe:0.mp4"
    assert "pipe:0" in encoder._args  # its frames still come on its standard input


# --- names the system cannot hold, and symlink loops -------------------------------------

BAD_NAMES = {"long": LONG, "nul": "a\x00b", "surrogate": "a\ud800b",
             "long-path": "/".join(["y" * 200] * 25)}
REASONS = {"long": "bytes, over the 255 a name can have", "nul": "cannot hold a NUL byte",
           "surrogate": "a character its file names cannot encode",
           "long-path": "bytes, over the 4096 a path can have", "loop": "a symlink loop"}


def bad_path(folder: Path, kind: str, ext: str) -> str:
    if kind == "loop":
        loop = folder / f"loop{ext}"
        os.symlink(loop.name, loop)
        return str(loop)
    return f"{folder}/{BAD_NAMES[kind]}{ext}"


ROLES = {
    "image": (".png", lambda f, bad: ["resize", bad, "-o", f / "out.png", "--width", "20"]),
    "-o": (".png", lambda f, bad: ["resize", f / "img.png", "-o", bad, "--width", "20"]),
    "--mesh-out": (".json", lambda f, bad: ["resize", f / "img.png", "-o", f / "out.png",
                                            "--width", "20", "--mesh-out", bad]),
    "project": (".ebd.json", lambda f, bad: ["deform", bad, "-o", f / "out.png"]),
    "deform -o": (".glb", lambda f, bad: ["deform", f / "p.ebd.json", "-o", bad]),
    "--protect": (".png", lambda f, bad: ["resize", f / "img.png", "-o", f / "out.png",
                                          "--width", "20", "--protect", bad]),
    "video": (".mp4", lambda f, bad: ["resize", bad, "-o", f / "out.mp4", "--width", "16"]),
    "video -o": (".mp4", lambda f, bad: ["resize", f / "main.mp4", "-o", bad,
                                         "--width", "16"]),
}


@pytest.mark.parametrize("kind", ["long", "nul", "surrogate", "long-path", "loop"])
@pytest.mark.parametrize("role", list(ROLES))
def test_an_awkward_name_is_one_line_and_exit_2(clips, tmp_path, role, kind):
    noise_png(tmp_path / "img.png")
    write_project(tmp_path / "p.ebd.json")
    shutil.copy(clips["main"], tmp_path / "main.mp4")
    ext, command = ROLES[role]
    before = sorted(os.listdir(tmp_path))
    code, err = run_cli(*command(tmp_path, bad_path(tmp_path, kind, ext)))
    assert REASONS[kind] in one_line_error(code, err)
    assert sorted(os.listdir(tmp_path)) == sorted(before + ([f"loop{ext}"] * (kind == "loop")))


@pytest.mark.parametrize("kind", ["long", "nul", "surrogate", "loop"])
def test_an_awkward_image_name_in_a_project_is_one_line(tmp_path, kind):
    noise_png(tmp_path / "img.png")
    image = Path(bad_path(tmp_path, kind, ".png")).name
    write_project(tmp_path / "p.ebd.json", image)
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "out.png")
    line = one_line_error(code, err)
    assert REASONS[kind] in line and (kind == "loop" or "p.ebd.json's image" in line)
    assert not (tmp_path / "out.png").exists()


def test_a_symlink_loop_project_image_with_allow_outside_is_one_line(tmp_path):
    os.symlink("loop.png", tmp_path / "loop.png")
    write_project(tmp_path / "p.ebd.json", "loop.png")
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "out.png",
                        "--allow-outside")
    one_line_error(code, err, "symlink loop")


# --- names that are not UTF-8 ------------------------------------------------------------

def ebd(*args: str | bytes | Path, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m ebd`` with standard output strict UTF-8, as in a UTF-8 locale other than
    C.UTF-8 (where Python would escape surrogates itself)."""
    env = dict(os.environ, PYTHONIOENCODING="utf-8")
    return subprocess.run([sys.executable, "-m", "ebd", *args], cwd=cwd, capture_output=True,
                          stdin=subprocess.DEVNULL, timeout=120, env=env)


def test_names_that_are_not_utf8_are_read_written_and_printed(tmp_path):
    noise_png(tmp_path / os.fsdecode(b"\xff.png"))
    run = ebd("resize", b"\xff.png", "-o", b"\xfe.png", "--width", "20",
              "--mesh-out", b"\xfd.json", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith(b"\xfe.png: 20x"), run.stdout  # the name's own bytes
    assert Image.open(tmp_path / os.fsdecode(b"\xfe.png")).size == (20, 30)
    assert json.loads((tmp_path / os.fsdecode(b"\xfd.json")).read_text())["faces"]


def test_a_project_image_name_that_is_not_utf8_loads(tmp_path):
    noise_png(tmp_path / os.fsdecode(b"\xff.png"))
    write_project(tmp_path / "p.ebd.json", os.fsdecode(b"\xff.png"))  # JSON's "\udcff"
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "out.png")
    assert code == 0, err
    assert Image.open(tmp_path / "out.png").size == (40, 30)


def test_a_gltf_whose_name_is_not_utf8_names_its_buffer_by_the_bytes(tmp_path):
    from .test_mesh_exports import validate

    write_project(tmp_path / "p.ebd.json")
    noise_png(tmp_path / "img.png")
    run = ebd("animate", "p.ebd.json", "-o", b"\xff.gltf", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    doc = json.loads((tmp_path / os.fsdecode(b"\xff.gltf")).read_text())
    assert doc["buffers"][0]["uri"] == "%FF.bin"
    assert (tmp_path / os.fsdecode(b"\xff.bin")).is_file()
    # node reads its argument as UTF-8: the document is validated under a UTF-8 name,
    # its buffer by its own
    shutil.copy(tmp_path / os.fsdecode(b"\xff.gltf"), tmp_path / "copy.gltf")
    report = validate(tmp_path / "copy.gltf")
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
    assert report["info"]["resources"][0]["byteLength"] > 0


def test_a_spine_atlas_names_a_page_that_is_not_utf8_by_its_bytes(tmp_path):
    write_project(tmp_path / "p.ebd.json")
    noise_png(tmp_path / "img.png")
    run = ebd("animate", "p.ebd.json", "-o", b"\xff.spine.json", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    atlas = (tmp_path / os.fsdecode(b"\xff.atlas")).read_bytes()
    assert atlas.startswith(b"\xff.spine.png\n")
    assert (tmp_path / os.fsdecode(b"\xff.spine.png")).is_file()


def test_an_unexpected_os_error_is_one_line_as_a_last_guard(tmp_path, monkeypatch):
    """What the readers and writers do not catch themselves is still one line."""
    from ebd.jobs import resizing

    def broken(*args, **kwargs):
        raise OSError(5, "Input/output error", "img.png")

    monkeypatch.setattr(resizing, "resize_file", broken)
    noise_png(tmp_path / "img.png")
    code, err = run_cli("resize", tmp_path / "img.png", "-o", tmp_path / "out.png",
                        "--width", "20")
    one_line_error(code, err, "input/output error", "img.png")


# --- the bounded reader ------------------------------------------------------------------

def test_a_deeply_nested_frames_manifest_is_one_line(tmp_path):
    write_project(tmp_path / "p.ebd.json")
    noise_png(tmp_path / "img.png")
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / exports_frames.MANIFEST).write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(UserError, match="nested 100000 levels deep"):
        exports_frames.earlier_frames(frames)
    code, err = run_cli("animate", tmp_path / "p.ebd.json", "-o", f"{frames}/")
    one_line_error(code, err, "nested")
    assert os.listdir(frames) == [exports_frames.MANIFEST]


def test_no_json_is_parsed_outside_the_bounded_reader():
    """``json.load``/``json.loads`` appear only in ebd.values (the bounded reader) and
    the batch module (which has its own bounded manifests)."""
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "app").rglob("*.py")
                 if p.name not in ("values.py", "batch.py")
                 and ("json.load(" in p.read_text() or "json.loads(" in p.read_text())]
    assert offenders == []


# --- any name --------------------------------------------------------------------------

_CHARS = st.one_of(st.characters(max_codepoint=0x2FF, exclude_characters="."),
                   st.sampled_from(list("\x00\n:|/%?#\udcff\ud800 \u2028")))
NAMES = st.builds(lambda prefix, body, filler, ext: prefix + body + filler + ext,
                  st.sampled_from(["", "concat:", "pipe:", "file:", "http://", "-", "~"]),
                  st.text(_CHARS, max_size=12), st.sampled_from(["", LONG]),
                  st.sampled_from([".png", ".json", ".ebd.json", ".jpg", ""]))
FUZZ_ROLES = ["image", "-o", "--mesh-out", "project"]


@pytest.fixture(scope="module")
def fuzz_folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("fuzz")
    noise_png(folder / "img.png")
    return folder


@given(role=st.sampled_from(FUZZ_ROLES), name=NAMES)
def test_any_path_either_works_or_is_one_line_and_exit_2(fuzz_folder, role, name):
    """An input that can be made at its name is made there first, so that the command
    either reads it or says in one line why not."""
    folder = Path(tempfile.mkdtemp(dir=fuzz_folder))
    shutil.copy(fuzz_folder / "img.png", folder / "img.png")
    write_project(folder / "p.ebd.json")
    path = f"{folder}/{name}"
    if role in ("image", "project"):
        try:
            if role == "image":
                shutil.copy(folder / "img.png", path)
            else:
                write_project(Path(path), str(folder / "img.png"))
        except (OSError, ValueError, UnicodeError):
            pass  # a name the system cannot hold: the command says so
    command = {
        "image": ["resize", path, "-o", folder / "out.png", "--width", "20"],
        "-o": ["resize", folder / "img.png", "-o", path, "--width", "20"],
        "--mesh-out": ["resize", folder / "img.png", "-o", folder / "out.png", "--width", "20",
                       "--mesh-out", path],
        "project": ["deform", path, "-o", folder / "out.png", "--allow-outside"],
    }[role]
    code, err = run_cli(*command)
    event(f"{role}: exit {code}")
    if code != 0:
        one_line_error(code, err)
