"""Outputs never lose a user's files: frames folders, writer failures, one path for two
outputs, signals, frame rates and permissions."""
from __future__ import annotations

import errno
import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import GifImagePlugin, Image

from ebd.exports import frames as exports_frames
from ebd.project import timeline

from .conftest import ROOT, one_line_error, run_cli, wait_for

ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def small_project(folder: Path, frames: int = 3, name: str = "p.ebd.json") -> Path:
    """A 48x32 noise image and a rectangle with two handles, animated over ``frames``."""
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (32, 48, 3), dtype=np.uint8)).save(folder / "img.png")
    doc = {"image": "img.png", "contour": [[8, 8], [40, 8], [40, 24], [8, 24]],
           "handles": [{"rest": [12, 16], "target": [12, 16]},
                       {"rest": [36, 16], "target": [38, 12]}],
           "mesh": {"max_area": 30},
           "animation": {"fps": 12, "frames": frames, "keyframes": [
               {"frame": 0, "targets": [[12, 16], [36, 16]]},
               {"frame": frames - 1, "targets": [[12, 16], [38, 12]]}]}}
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included) with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".part"))


# --- the frames folder ---------------------------------------------------------------------

@pytest.mark.parametrize("target", [".", "./", "..", "/", "FOLDER/", "FOLDER"])
def test_frames_export_refuses_a_folder_that_holds_other_files(tmp_path, monkeypatch, target):
    work = tmp_path / "work"
    work.mkdir()
    project = small_project(work)
    (tmp_path / "sentinel.txt").write_text("keep me")
    (work / "own").mkdir()
    (work / "own" / "frame_00000.png").write_bytes(b"a user's own frame")  # no manifest
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    out = target.replace("FOLDER", str(work / "own"))
    code, err = run_cli("animate", project, "-o", out)
    line = one_line_error(code, err)  # the folder holds the project, or another file
    assert ("holds the project" in line
            or "cannot write frames into" in line and "no earlier frames export wrote" in line)
    assert snapshot(tmp_path) == before
    assert temporaries(tmp_path) == temporaries(work) == []


def test_frames_export_replaces_only_its_own_frames(tmp_path):
    project = small_project(tmp_path, frames=3)
    out = tmp_path / "frames"
    out.mkdir()  # an empty folder is accepted
    assert run_cli("animate", project, "-o", out)[0] == 0
    assert sorted(os.listdir(out)) == [exports_frames.MANIFEST, "frame_00000.png",
                                       "frame_00001.png", "frame_00002.png"]
    first = (out / "frame_00000.png").read_bytes()
    shorter = small_project(tmp_path, frames=2, name="short.ebd.json")
    code, err = run_cli("animate", shorter, "-o", f"{out}/", "--size", "24x16")
    assert code == 0, err
    assert sorted(os.listdir(out)) == [exports_frames.MANIFEST, "frame_00000.png",
                                       "frame_00001.png"]
    assert (out / "frame_00000.png").read_bytes() != first
    assert Image.open(out / "frame_00001.png").size == (24, 16)
    (out / "notes.txt").write_text("mine")
    before = snapshot(out)
    one_line_error(*run_cli("animate", project, "-o", out), "'notes.txt'")
    assert snapshot(out) == before
    assert temporaries(tmp_path) == []


def test_editor_frames_export_goes_through_the_same_checks(tmp_path):
    from ebd.editor.exporter import export_animation

    (tmp_path / "sentinel.txt").write_text("keep me")
    message, _ = export_animation(None, tmp_path, timeline.Animation(), None)
    assert message is not None and "cannot write frames into" in message
    assert sorted(os.listdir(tmp_path)) == ["sentinel.txt"]


# --- writer failures -----------------------------------------------------------------------

@pytest.mark.parametrize("args", [("deform", "old.png"), ("animate", "old.gif"),
                                  ("animate", "old/")])
def test_a_full_disk_is_one_line_and_keeps_the_old_output(tmp_path, monkeypatch, args):
    project = small_project(tmp_path)
    command, name = args
    old = tmp_path / name
    if name.endswith("/"):
        run_cli("animate", project, "-o", old)
    else:
        old.write_bytes(b"previous")
    before = snapshot(tmp_path)

    def full(self, fp, *a, **k):
        Path(fp).write_bytes(b"partial")
        raise ENOSPC

    def full_stream(*a, **k):  # a GIF is written a frame at a time by Pillow's getdata
        raise ENOSPC

    monkeypatch.setattr(Image.Image, "save", full)
    monkeypatch.setattr(GifImagePlugin, "getdata", full_stream)
    one_line_error(*run_cli(command, project, "-o", old), "no space left")
    assert snapshot(tmp_path) == before


def fake_ffmpeg(folder: Path, body: str) -> Path:
    exe = folder / "fake-ffmpeg"
    exe.write_text(f"#!/bin/sh\n{body}\n")
    exe.chmod(0o755)
    return exe


@pytest.mark.skipif(os.name != "posix", reason="a shell script as ffmpeg")
@pytest.mark.parametrize("body, words", [
    # the case seen on a full disk: ffmpeg reports the error and still exits 0
    ('cat > /dev/null; echo "[out#0/mp4] Error writing trailer: No space left on device" >&2',
     "error writing trailer"),
    ('cat > /dev/null; exit 1', "exit status 1"),
    ('exec 0<&-; echo "Conversion failed!" >&2; exit 1', "conversion failed"),  # broken pipe
])
def test_every_ffmpeg_failure_is_an_error_and_keeps_the_old_video(tmp_path, monkeypatch, body,
                                                                  words):
    project = small_project(tmp_path)
    old = tmp_path / "old.mp4"
    old.write_bytes(b"previous video")
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(fake_ffmpeg(tmp_path, body)))
    before = snapshot(tmp_path)
    one_line_error(*run_cli("animate", project, "-o", old, "--size", "480x320"), words)
    assert snapshot(tmp_path) == before


# --- two outputs on one path ---------------------------------------------------------------

def test_two_outputs_on_one_path_are_refused_before_any_work(tmp_path):
    (tmp_path / "sub").mkdir()
    x = tmp_path / "x.png"
    x.write_bytes(b"old")
    (tmp_path / "link.json").symlink_to(x)
    os.link(x, tmp_path / "hard.json")
    missing = tmp_path / "missing.png"  # the inputs are never read: outputs are checked first
    cases = [
        ("resize", missing, "--width", "10", "-o", x, "--mesh-out", x),
        ("resize", missing, "--width", "10", "-o", x, "--report", f"{tmp_path}/sub/../x.png"),
        ("deform", missing, "-o", x, "--mesh-out", tmp_path / "link.json"),
        ("deform", missing, "-o", x, "--report", tmp_path / "hard.json"),
        ("compare", missing, "-o", x, "--table", x),
        ("compare", missing, "-o", x, "--csv", tmp_path / "link.json"),
        ("animate", missing, "-o", tmp_path / "a.gif", "--mesh-out", tmp_path / "a.gif"),
        ("animate", missing, "-o", f"{tmp_path}/f/", "--mesh-out", f"{tmp_path}/f/m.json"),
    ]
    for args in cases:
        code, err = run_cli(*args)
        one_line_error(code, err, "give each output its own path")
    assert x.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["hard.json", "link.json", "sub", "x.png"]


# --- signals -------------------------------------------------------------------------------

def start_animate(tmp_path: Path, out: Path, env: dict | None = None) -> subprocess.Popen:
    """``ebd animate`` of a long animation, as a separate process, writing from its first
    frame on (on the image's canvas: a fit canvas, PNG frames' default, solves every frame
    before it writes one)."""
    project = small_project(tmp_path, frames=2000, name="long.ebd.json")
    command = [sys.executable, "-m", "ebd.cli", "animate", str(project), "-o", str(out),
               "--size", "96x64", "--canvas", "image"]
    return subprocess.Popen(command, cwd=ROOT, env={**os.environ, **(env or {})},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def partial_frames(folder: Path) -> bool:
    return any(p.is_dir() and any(p.iterdir()) for p in folder.glob(".frames.ebd-*.part"))


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat_file.parent.name))
    return found


def ffmpeg_children(pid: int) -> list[int]:
    """The children of ``pid`` that run ffmpeg (or the fake one, or the ``sleep`` it
    execs): not the other processes a start-up spawns (ctypes' ``ldconfig`` looking for
    libEGL)."""
    found = []
    for child in children(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"ffmpeg" in cmdline or cmdline.startswith(b"sleep"):
            found.append(child)
    return found


def gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


@pytest.mark.skipif(sys.platform != "linux", reason="signals and /proc")
@pytest.mark.parametrize("name", ["frames/", "out.mp4"])
def test_sigterm_cleans_up_like_ctrl_c(tmp_path, name):
    out = tmp_path / name
    proc = start_animate(tmp_path, out)
    try:
        if name == "frames/":
            wait_for(lambda: partial_frames(tmp_path), "frames in the temporary folder")
        else:
            wait_for(lambda: ffmpeg_children(proc.pid), "ffmpeg")
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert b"Traceback" not in err and err.decode().strip().endswith("ebd: terminated")
    assert sorted(os.listdir(tmp_path)) == ["img.png", "long.ebd.json"]


class _SignalsWhenCollected:
    """An object whose ``__del__`` receives a signal: its interrupt, raised in the
    ``__del__``, is one Python drops (as a GL object's collection mid-frame did)."""

    def __init__(self, signum: int, ran: list):
        self.signum, self.ran = signum, ran

    def __del__(self):
        self.ran.append(self.signum)
        signal.raise_signal(self.signum)


@pytest.mark.parametrize("signum, code, words", [(signal.SIGTERM, 143, "ebd: terminated"),
                                                 (signal.SIGINT, 130, "ebd: interrupted")])
def test_a_signal_dropped_in_a_destructor_still_stops_the_export(tmp_path, monkeypatch, signum,
                                                                 code, words):
    from ebd.jobs import animating

    solve = animating.solve_frames

    def solve_with_a_signal_at_frame_2(solve_one, request, frames):
        for i, res in enumerate(solve(solve_one, request, frames)):
            if i == 2:
                _SignalsWhenCollected(signum, ran)  # collected at once: dropped there
            yield res

    ran, printed = [], []
    monkeypatch.setattr(animating, "solve_frames", solve_with_a_signal_at_frame_2)
    monkeypatch.setattr(sys, "unraisablehook", lambda u: printed.append(u.exc_type))
    project = small_project(tmp_path, frames=40)
    got, err = run_cli("animate", project, "-o", tmp_path / "out.gif")
    assert ran == [signum] and printed == []  # dropped in the __del__, and not printed
    assert got == code and err.strip().endswith(words), err
    assert "Traceback" not in err and "Exception ignored" not in err
    assert sorted(os.listdir(tmp_path)) == ["img.png", "p.ebd.json"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.parametrize("out", ["out.gif", "frames/"])
def test_a_second_signal_during_the_cleanup_leaves_nothing(tmp_path, monkeypatch, out):
    """SIGTERM, then Ctrl+C while the first's cleanup runs: the cleanup ends, nothing is
    left, and the exit code is the first signal's."""
    from ebd.exports import frames
    from ebd.jobs import animating

    solve, abort = animating.solve_frames, frames.FrameWriter.abort

    def solve_with_a_signal_at_frame_2(solve_one, request, frames_):
        for i, res in enumerate(solve(solve_one, request, frames_)):
            if i == 2:
                signal.raise_signal(signal.SIGTERM)
            yield res

    def abort_with_a_second_signal(writer):
        signal.raise_signal(signal.SIGINT)
        abort(writer)

    monkeypatch.setattr(animating, "solve_frames", solve_with_a_signal_at_frame_2)
    monkeypatch.setattr(frames.FrameWriter, "abort", abort_with_a_second_signal)
    project = small_project(tmp_path, frames=40)
    got, err = run_cli("animate", project, "-o", tmp_path / out)
    assert got == 143 and err.strip().endswith("ebd: terminated"), err
    assert sorted(os.listdir(tmp_path)) == ["img.png", "p.ebd.json"]


@pytest.mark.parametrize("out", ["out.gif", "frames/", "out.gltf"])
def test_a_signal_while_the_outputs_are_put_in_place_lets_them_end_whole(
        tmp_path, monkeypatch, out):
    """SIGTERM as the first output is moved over its target: the command ends as it would
    have (its side file written, what it wrote recorded, so the same export again
    replaces them), exits 0 and says the signal came too late; nothing half replaced."""
    def with_a_signal(real):
        def moved(*args, **kwargs):
            signal.raise_signal(signal.SIGTERM)
            return real(*args, **kwargs)
        return moved

    for name in ("replace", "rename"):  # every move of an output over its target
        monkeypatch.setattr(os, name, with_a_signal(getattr(os, name)))
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    project = small_project(tmp_path, frames=5)
    got, err = run_cli("animate", project, "-o", tmp_path / out)
    assert got == 0 and err.strip().endswith("too late to stop: they are complete"), err
    assert temporaries(tmp_path) == [] and (tmp_path / out).exists()
    if out == "out.gltf":
        assert (tmp_path / "out.bin").is_file()
    if out == "frames/":
        assert len(list((tmp_path / out).glob("*.png"))) == 5
    else:
        assert run_cli("animate", project, "-o", tmp_path / out)[0] == 0  # its record kept


def test_a_signal_dropped_after_the_last_frame_is_said(tmp_path, monkeypatch):
    """An interrupt dropped in a destructor after the last frame's check: the export ends
    whole, exit 0, and the signal's coming too late is said, not passed over."""
    from ebd.exports import frames

    commit, ran = frames.FrameWriter.commit, []

    def commit_after_a_dropped_signal(writer):
        _SignalsWhenCollected(signal.SIGTERM, ran)
        commit(writer)

    monkeypatch.setattr(frames.FrameWriter, "commit", commit_after_a_dropped_signal)
    got, err = run_cli("animate", small_project(tmp_path, frames=5), "-o", tmp_path / "a.gif")
    assert ran == [signal.SIGTERM] and got == 0 and "too late to stop" in err, err
    assert Image.open(tmp_path / "a.gif").n_frames == 5


@pytest.mark.skipif(sys.platform != "linux", reason="signals, /proc and PR_SET_PDEATHSIG")
@pytest.mark.parametrize("name", ["frames/", "out.mp4"])
def test_sigkill_leftovers_go_at_the_next_write_and_ffmpeg_dies_too(tmp_path, name):
    out = tmp_path / name
    # an ffmpeg that would outlive its parent if nothing killed it
    env = {"IMAGEIO_FFMPEG_EXE": str(fake_ffmpeg(tmp_path, "exec sleep 60"))}
    proc = start_animate(tmp_path, out, env)
    try:
        if name == "frames/":
            wait_for(lambda: partial_frames(tmp_path), "frames in the temporary folder")
        else:
            child = wait_for(lambda: ffmpeg_children(proc.pid), "ffmpeg")[0]
        proc.kill()
        proc.wait(timeout=30)
    finally:
        proc.kill()
    if name == "out.mp4":
        wait_for(lambda: gone(child), "ffmpeg to die with its parent", timeout=10)
    assert len(temporaries(tmp_path)) == 1  # the debris a SIGKILL leaves
    code, err = run_cli("animate", small_project(tmp_path), "-o", out)
    assert code == 0, err
    assert temporaries(tmp_path) == []
    assert out.exists()


# --- frame rates ---------------------------------------------------------------------------

def test_bad_frame_rates_are_refused(tmp_path):
    project = small_project(tmp_path)
    for out, fps in [("a.gif", "0"), ("a.gif", "-5"), ("a.gif", "0.001"), ("a.gif", "60"),
                     ("a.mp4", "-5"), ("a.mp4", "1e-9"), ("a.mp4", "1e308"), ("a.mp4", "241"),
                     ("f/", "0")]:
        code, err = run_cli("animate", project, "-o", tmp_path / out, "--fps", fps)
        one_line_error(code, err, "fps is outside")
    for fps in ("nan", "inf"):
        one_line_error(*run_cli("animate", project, "-o", tmp_path / "a.mp4", "--fps", fps),
                       "finite")
    doc = json.loads(project.read_text())
    doc["animation"]["fps"] = 0.001
    project.write_text(json.dumps(doc))
    one_line_error(*run_cli("animate", project, "-o", tmp_path / "a.gif"), "animation.fps")
    assert sorted(os.listdir(tmp_path)) == ["img.png", "p.ebd.json"]


def test_slowest_gif_rate_is_written_exactly(tmp_path):
    out = tmp_path / "slow.gif"
    code, err = run_cli("animate", small_project(tmp_path, frames=2), "-o", out, "--fps", "0.1")
    assert code == 0, err
    assert Image.open(out).info["duration"] == 10000


# --- permissions ---------------------------------------------------------------------------

def test_a_replaced_file_gets_the_umask_mode_not_the_old_one(tmp_path):
    project = small_project(tmp_path)
    outs = [tmp_path / "o.png", tmp_path / "m.json", tmp_path / "a.gif"]
    for out in outs:
        out.write_bytes(b"old")
        out.chmod(0o4777)  # setuid, world-writable
    assert run_cli("deform", project, "-o", outs[0], "--mesh-out", outs[1])[0] == 0
    assert run_cli("animate", project, "-o", outs[2])[0] == 0
    umask = os.umask(0)
    os.umask(umask)
    for out in outs:
        assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask, out


def test_a_zombie_writer_is_dead_and_its_leftovers_go(tmp_path):
    """A killed writer that nobody reaped (an orphan where nothing reaps) is no live
    writer: the temporary file it left is removed, as is a whole folder's in one pass."""
    from ebd.io import files

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        # until it has exited, left unreaped (WNOWAIT): a zombie
        os.waitid(os.P_PID, child.pid, os.WEXITED | os.WNOWAIT)
        assert files._zombie(child.pid) and not files._alive(child.pid)
        (tmp_path / "sub").mkdir()
        left = [tmp_path / f".a.png.ebd-{child.pid}-x1y2.part",
                tmp_path / "sub" / f".b.png.ebd-{child.pid}-x3y4.part"]
        mine = tmp_path / f".c.png.ebd-{os.getpid()}-x5y6.part"  # a live writer's
        for path in left + [mine]:
            path.write_bytes(b"partial")
        files.remove_folder_leftovers(tmp_path)
        assert not any(p.exists() for p in left) and mine.exists()
    finally:
        child.wait()


@pytest.mark.parametrize("length", [229, 236, 251])
def test_names_up_to_the_systems_limit_are_written_and_their_leftovers_go(tmp_path, length):
    """A name of up to 255 bytes is written (the temporary name beside it had made 230 or
    more a "File name too long"); a killed writer's temporary file of that name is
    removed at the next write, and a leftover of another name is kept."""
    from ebd.io import files

    src = ROOT / "assets" / "rocket-bend.ebd.json"
    doc = json.loads(src.read_text())
    doc["image"] = str(ROOT / "assets" / "rocket.jpg")
    (tmp_path / "p.ebd.json").write_text(json.dumps(doc))
    out = tmp_path / ("a" * ((length - 4) % 2) + "é" * ((length - 4) // 2) + ".png")
    assert len(os.fsencode(out.name)) == length
    tmp = files.temp_path(out)
    assert len(os.fsencode(tmp.name)) <= 255
    dead = tmp.with_name(tmp.name.replace(f"-{os.getpid()}-", "-999999999-"))
    tmp.rename(dead)
    other = tmp_path / ".other.png.ebd-999999999-abc.part"
    other.write_bytes(b"")
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", out, "--allow-outside")
    assert code == 0, err
    assert Image.open(out).size == Image.open(ROOT / "assets" / "rocket.jpg").size
    assert not dead.exists() and other.exists()
