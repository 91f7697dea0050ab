"""Frames solved ahead on worker processes: the same frames to the bit, the same files byte
for byte as the serial export, and workers that end with the export."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ebd.errors import UserError
from ebd.exports.frames import FrameWriter
from ebd.jobs import animating, deforming, frame_workers
from ebd.jobs.frame_workers import FrameWorkers
from ebd.project import timeline
from ebd.project.document import load_project
from ebd.solver import deform

from .conftest import ROOT, run_cli, wait_for
from .test_outputs import children, gone


def two_objects(folder: Path, frames: int = 8) -> Path:
    """Two noisy squares with two handles each, bent and back, the bend held two frames."""
    rng = np.random.default_rng(1)
    Image.fromarray(rng.integers(0, 255, (48, 96, 3), dtype=np.uint8)).save(folder / "img.png")
    left, right = [[12, 24], [36, 24]], [[60, 24], [84, 24]]
    bends = {tuple(left[1]): [38, 16], tuple(right[1]): [86, 30]}

    def square(contour, handles):
        bent = [bends.get(tuple(h), h) for h in handles]
        return {"contour": contour, "mesh": {"max_area": 30},
                "handles": [{"rest": h, "target": h} for h in handles],
                "keyframes": [{"frame": 0, "targets": handles}, {"frame": 3, "targets": bent},
                              {"frame": 5, "targets": bent},
                              {"frame": frames - 1, "targets": handles}]}
    doc = {"image": "img.png",
           "objects": [square([[6, 8], [42, 8], [42, 40], [6, 40]], left),
                       square([[54, 8], [90, 8], [90, 40], [54, 40]], right)],
           "animation": {"fps": 12, "frames": frames, "interpolation": "linear"}}
    path = folder / "two.ebd.json"
    path.write_text(json.dumps(doc))
    return path


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_workers_give_the_serial_frames_and_files_byte_for_byte(tmp_path):
    project = load_project(two_objects(tmp_path))
    anim = timeline.project_animation(project)
    job = deforming.prepare_project(project)
    assert len(job.prepared.parts) == 2  # a scene: both objects' solvers travel
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    serial.mkdir()
    parallel.mkdir()
    here = list(animating.frames_solved(job, anim))
    with FrameWorkers(job.prepared.solver, 2) as workers:
        workers.begin(anim.request, range(2, 5))  # dealt for other frames: their replies go
        ahead = list(animating.frames_solved(job, anim, workers=workers))
        renderers = {background: animating.frame_renderer(job, None, background)
                     for background in ("original", "transparent")}
        for name in ("out.gif", "out.mp4", "frames/"):
            render = renderers["transparent" if name == "frames/" else "original"]
            for folder, used in ((serial, None), (parallel, workers)):
                mesh = animating.MeshAnimationWriter(folder / f"{name.strip('/')}.json", job,
                                                     anim)
                done = animating.write_frames(job, anim, FrameWriter(folder / name, anim.fps),
                                              render, mesh=mesh, workers=used)
                assert done.count == anim.frames
    assert [r.frame for r in ahead] == list(range(anim.frames))
    for a, b in zip(here, ahead):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.targets, b.targets)
        assert (a.iterations, a.converged, a.flipped, a.fold_free) == (
            b.iterations, b.converged, b.flipped, b.fold_free)
    assert ahead[4].vertices is ahead[3].vertices  # the held pose is not solved again
    assert len(files(serial)) == 2 + 3 + anim.frames + 1  # GIF, MP4, meshes, PNGs, manifest
    assert files(serial) == files(parallel)


def test_frames_solved_here_while_the_worker_is_busy_are_the_serial_frames(tmp_path,
                                                                             monkeypatch):
    """Where the next frame's solve is not back yet, this process solves a later frame
    itself: the frames are the serial ones to the bit, in order, and an error in a frame
    solved here ahead of its turn names that frame, at its turn."""
    project = load_project(two_objects(tmp_path, frames=3 * frame_workers.AHEAD))
    anim = timeline.project_animation(project)
    job = deforming.prepare_project(project)
    here = list(animating.frames_solved(job, anim))
    solved_here = []
    solve_posed = frame_workers.solve_posed

    def spied(solver, targets, angles):
        solved_here.append(targets)
        return solve_posed(solver, targets, angles)
    monkeypatch.setattr(frame_workers, "solve_posed", spied)
    with FrameWorkers(job.prepared.solver, 1) as workers:
        monkeypatch.setattr(workers._workers[0], "ready", lambda: False)  # busy
        ahead = list(animating.frames_solved(job, anim, workers=workers))
    assert len(solved_here) >= frame_workers.AHEAD  # the frames past the worker's window
    assert [r.frame for r in ahead] == list(range(anim.frames))
    for a, b in zip(here, ahead):
        assert np.array_equal(a.vertices, b.vertices)
        assert (a.iterations, a.converged, a.flipped) == (b.iterations, b.converged, b.flipped)
    bad = here[frame_workers.AHEAD + 4].targets

    def refusing(solver, targets, angles):
        if np.array_equal(targets, bad):
            raise deform.HandleConflict("handles 1 and 2 pull one vertex apart")
        return solve_posed(solver, targets, angles)
    monkeypatch.setattr(frame_workers, "solve_posed", refusing)
    with FrameWorkers(job.prepared.solver, 1) as workers:
        monkeypatch.setattr(workers._workers[0], "ready", lambda: False)
        with pytest.raises(UserError, match=f"^frame {frame_workers.AHEAD + 4}: handles 1"):
            list(animating.frames_solved(job, anim, workers=workers))

    def failing(solver, targets, angles):  # any error: at its frame's turn, as serially
        if np.array_equal(targets, bad):
            raise ValueError("handle targets must be finite")
        return solve_posed(solver, targets, angles)
    monkeypatch.setattr(frame_workers, "solve_posed", failing)
    handed = []
    with FrameWorkers(job.prepared.solver, 1) as workers:
        monkeypatch.setattr(workers._workers[0], "ready", lambda: False)
        with pytest.raises(ValueError, match="finite"):
            for res in animating.frames_solved(job, anim, workers=workers):
                handed.append(res.frame)
    assert handed == list(range(frame_workers.AHEAD + 4))


def test_the_command_line_on_workers_writes_what_it_writes_alone(tmp_path, monkeypatch):
    project = two_objects(tmp_path, frames=7)
    # a working folder whose modules a worker must not import
    (tmp_path / "numpy.py").write_text("raise SystemExit('the working folder was imported')")
    (tmp_path / "ebd").mkdir()
    (tmp_path / "ebd" / "__init__.py").write_text("raise SystemExit('this is not ebd')")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend("")
    outputs = {}
    for count in (0, 1):
        monkeypatch.setattr(animating, "worker_count", lambda frames, vertices, n=count: n)
        out = tmp_path / f"out{count}"
        out.mkdir()
        code, err = run_cli("animate", project, "-o", out / "a.gif", "--mesh-out",
                            out / "m.json")
        assert code == 0, err
        outputs[count] = files(out)
    assert outputs[0] == outputs[1] and len(outputs[0]) == 2


def test_a_cancel_or_a_dead_worker_ends_the_workers(tmp_path):
    project = load_project(two_objects(tmp_path))
    anim = timeline.project_animation(project)
    job = deforming.prepare_project(project)
    workers = FrameWorkers(job.prepared.solver, 2)
    processes = [worker.proc for worker in workers._workers]
    writer = FrameWriter(tmp_path / "out.gif", anim.fps)
    with pytest.raises(KeyboardInterrupt):
        animating.write_frames(job, anim, writer, animating.frame_renderer(job, None, "original"),
                               lambda done, total, res: done < 2, workers=workers)
    assert workers.count == 0 and all(p.returncode is not None for p in processes)
    assert sorted(os.listdir(tmp_path)) == ["img.png", "two.ebd.json"]
    with pytest.raises(RuntimeError, match="closed"):
        next(workers.solve_frames(anim.request, range(anim.frames)))
    with FrameWorkers(job.prepared.solver, 1) as workers:
        workers._workers[0].proc.kill()
        with pytest.raises(ChildProcessError, match="ended unexpectedly"):
            list(workers.solve_frames(anim.request, range(anim.frames)))
        assert workers.count == 0


def test_worker_count_leaves_a_cpu_for_drawing_and_skips_little_work(monkeypatch):
    monkeypatch.setattr(frame_workers, "available_cpus", lambda: 2)
    assert frame_workers.worker_count(10, 100) == 0  # starting one costs more
    assert frame_workers.worker_count(48, 5000) == 1
    monkeypatch.setattr(frame_workers, "available_cpus", lambda: 1)
    assert frame_workers.worker_count(48, 5000) == 1
    monkeypatch.setattr(frame_workers, "available_cpus", lambda: 64)
    assert frame_workers.worker_count(48, 5000) == frame_workers.MAX_WORKERS
    assert frame_workers.worker_count(2, 60_000) == 2  # no more workers than frames
    monkeypatch.setattr(sys, "frozen", True, raising=False)
    assert frame_workers.worker_count(48, 5000) == 0  # no Python to start


def test_workers_take_at_most_half_the_available_memory(tmp_path, monkeypatch):
    each = frame_workers.WORKER_BYTES + 3 * 10 ** 6
    monkeypatch.setattr(frame_workers, "available_memory", lambda: 5 * each)
    assert frame_workers.affordable_workers(4, 10 ** 6) == 2
    assert frame_workers.affordable_workers(1, 10 ** 6) == 1
    monkeypatch.setattr(frame_workers, "available_memory", lambda: each)
    assert frame_workers.affordable_workers(4, 10 ** 6) == 0
    project = load_project(two_objects(tmp_path))
    anim = timeline.project_animation(project)
    job = deforming.prepare_project(project)
    monkeypatch.setattr(animating, "worker_count", lambda frames, vertices: 2)
    with animating.start_workers(job, anim) as workers:
        assert workers is None  # none fits: the frames are solved here


def solver_processes(pid: int) -> list[int]:
    found = []
    for child in children(pid):
        try:
            if b"ebd.jobs.solving_process" in Path(f"/proc/{child}/cmdline").read_bytes():
                found.append(child)
        except OSError:
            continue
    return found


@pytest.mark.skipif(sys.platform != "linux", reason="signals, /proc and PR_SET_PDEATHSIG")
def test_workers_die_with_a_killed_export(tmp_path):
    project = two_objects(tmp_path, frames=3000)
    proc = subprocess.Popen([sys.executable, "-m", "ebd.cli", "animate", str(project), "-o",
                             str(tmp_path / "frames/")], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        workers = wait_for(lambda: solver_processes(proc.pid), "the frame workers")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
    for pid in workers:
        wait_for(lambda pid=pid: gone(pid), "a worker to die with its parent", timeout=10)


def test_a_png_frame_that_fails_on_its_thread_fails_the_export_and_leaves_nothing(
        tmp_path, monkeypatch):
    saved, save = [], Image.Image.save

    def full_disk(image, path, *args, **kwargs):
        if saved:
            raise OSError(28, "No space left on device")
        saved.append(path)
        save(image, path, *args, **kwargs)
    monkeypatch.setattr(Image.Image, "save", full_disk)
    writer = FrameWriter(tmp_path / "frames/", 12)
    frame = np.zeros((8, 8, 4), np.uint8)
    writer.add(frame)
    writer.add(frame)  # the first is written meanwhile
    with pytest.raises(UserError, match="No space left"):
        writer.add(frame)  # the second's error, raised here
    writer.abort()
    assert len(saved) == 1 and os.listdir(tmp_path) == []


def pinned_scene(folder: Path, frames: int = 8) -> Path:
    """:func:`two_objects` with the right square's first handle pinned and its angle keyed
    (0, 60 held two frames, then -30), its targets still."""
    path = two_objects(folder, frames)
    doc = json.loads(path.read_text())
    right = doc["objects"][1]
    right["handles"][0]["angle"] = 0.0
    del right["keyframes"]
    right["keys"] = [{"channel": "pin", "handle": 0, "frame": f, "value": v}
                     for f, v in ((0, 0.0), (3, 60.0), (5, 60.0), (frames - 1, -30.0))]
    path.write_text(json.dumps(doc))
    return path


def test_frames_of_turning_pins_equal_their_stills_here_and_on_workers(tmp_path):
    """Each frame of keys that turn a pin equals, to the bit, the solve of a project
    prepared with that frame's angle (what ``ebd deform`` of it does), here and on a
    worker; a held pose (frames 3 to 5) is solved once."""
    path = pinned_scene(tmp_path)
    project = load_project(path)
    anim = timeline.project_animation(project)
    assert anim.turns_pins
    job = deforming.prepare_project(project)
    frames = range(anim.frames)
    here = list(animating.frames_solved(job, anim))
    with FrameWorkers(job.prepared.solver, 1) as workers:
        there = list(workers.solve_frames(anim.request, frames))
    doc = json.loads(path.read_text())
    for f in frames:
        angle = anim.angles(f)[len(doc["objects"][0]["handles"])]
        assert np.array_equal(here[f].vertices, there[f].vertices), f
        doc["objects"][1]["handles"][0]["angle"] = float(angle)
        still = tmp_path / "still.ebd.json"
        still.write_text(json.dumps(doc))
        fresh = deforming.prepare_project(load_project(still)).prepared
        assert np.array_equal(fresh.solve(anim.targets(f)).vertices, here[f].vertices), f
    assert here[4].vertices is here[3].vertices  # held: reused
    assert not np.array_equal(here[3].vertices, here[0].vertices)
