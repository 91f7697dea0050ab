"""The editor's solver thread on its own: frames, acknowledgements, stale requests."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from PIL import Image
from PySide6.QtWidgets import QApplication

from ebd.editor import worker as worker_module
from ebd.editor.worker import SolverWorker
from ebd.model.prepare import prepare
from ebd.model.problems import DeformProblem

from .conftest import ROOT

REST = np.array([[60.0, 100.0], [240.0, 100.0]])


class WatchedCondition(threading.Condition):
    """The thread's condition, counting the waits on it begun (``waits``) and not yet
    over (``waiting``): a new wait, and no frame, shows the thread parked, not busy."""

    def __init__(self):
        super().__init__()
        self.waits = self.waiting = 0

    def wait(self, timeout: float | None = None) -> bool:
        self.waits += 1  # the lock is held here, and again after the wait
        self.waiting += 1
        try:
            return super().wait(timeout)
        finally:
            self.waiting -= 1


def recording_worker(monkeypatch, show_timeout: float) -> SolverWorker:
    """A started solver thread whose frames are kept in its ``frames`` list."""
    monkeypatch.setattr(worker_module, "SHOW_TIMEOUT", show_timeout)
    w = SolverWorker()
    w._cond = WatchedCondition()  # before the thread starts: it waits on this one
    w.frames = []
    w.signals.frame.connect(w.frames.append)
    w.start()
    return w


@pytest.fixture
def worker(qtbot, monkeypatch):
    # long enough that only an acknowledgement can release the thread within a test
    w = recording_worker(monkeypatch, 5.0)
    frames = w.frames
    image = np.asarray(Image.open(ROOT / "assets" / "coffee.jpg").convert("RGB").resize((300, 200)))
    contour = np.array([[40.0, 60.0], [260.0, 60.0], [260.0, 140.0], [40.0, 140.0]])
    w.post_setup(DeformProblem(image, contour, REST, 40.0), REST.copy())
    qtbot.waitUntil(lambda: any(f.seq == 0 for f in frames), timeout=10000)
    w.frame_shown(0)
    yield w
    w.stop()


def frames_for(w: SolverWorker, seq: int) -> list:
    return [f for f in w.frames if f.seq == seq]


def post_while_parked(w: SolverWorker, qtbot, post) -> None:
    """Call ``post`` while the thread waits, and wait until it has woken on it, looked, and
    waits again: whatever it would do without an acknowledgement, it has done."""
    qtbot.waitUntil(lambda: w._cond.waiting == 1, timeout=5000)
    before = w._cond.waits
    post()
    qtbot.waitUntil(lambda: w._cond.waits > before and w._cond.waiting == 1, timeout=5000)
    QApplication.processEvents()  # the frames it sent before it waited


def test_no_solve_starts_before_the_last_frame_is_shown(worker, qtbot):
    w = worker
    qtbot.waitUntil(lambda: w.frames[-1].converged, timeout=10000)  # the cold start settled
    w.frame_shown(w.frames[-1].seq)
    first = w.post_target(REST + [[0, 0], [10, -5]])
    qtbot.waitUntil(lambda: bool(frames_for(w, first)), timeout=5000)
    posted = []
    # the first frame is "being drawn" (not acknowledged): the thread must not solve on
    post_while_parked(w, qtbot, lambda: posted.append(w.post_target(REST + [[0, 0], [20, -10]])))
    [second] = posted
    assert not frames_for(w, second)
    assert len(frames_for(w, first)) == 1  # the remaining iterations send no second frame
    w.frame_shown(first)
    qtbot.waitUntil(lambda: bool(frames_for(w, second)), timeout=5000)
    shown = frames_for(w, second)[0]
    vertex = w._prepared.handles[1]  # moved by its handle's displacement
    moved = w._prepared.mesh.points[vertex] + [20, -10]
    assert np.abs(shown.vertices[vertex] - moved).max() < 1e-9
    assert not shown.converged
    # once nothing newer comes, the event's later iterations and the refinement follow,
    # ending in a converged frame for the same request
    w.frame_shown(second)
    qtbot.waitUntil(lambda: frames_for(w, second)[-1].converged, timeout=10000)
    last = frames_for(w, second)[-1]
    assert last.converged and last.iterations > shown.iterations
    energies = np.asarray(last.energies)
    assert len(energies) == last.iterations and np.all(np.diff(energies) <= 1e-9 * energies[0])


def test_a_newer_request_replaces_a_waiting_one(worker, qtbot):
    w = worker
    qtbot.waitUntil(lambda: w.frames[-1].converged, timeout=10000)
    w.frame_shown(w.frames[-1].seq)
    first = w.post_target(REST + [[0, 0], [5, 0]])
    qtbot.waitUntil(lambda: bool(frames_for(w, first)), timeout=5000)
    dropped = w.dropped
    later = []
    post_while_parked(w, qtbot, lambda: later.extend(w.post_target(REST + [[0, 0], [5 + k, 0]])
                                                     for k in range(1, 6)))
    w.frame_shown(first)
    qtbot.waitUntil(lambda: bool(frames_for(w, later[-1])), timeout=5000)
    assert w.dropped - dropped == 4
    assert not any(frames_for(w, s) for s in later[:-1])


def test_the_settled_picture_is_fold_free_and_the_command_lines(qtbot, monkeypatch):
    """A bar held at its left end, its right end pinned and turned 180 degrees, the handles
    added one at a time (the last through a Schur complement): the previews never run the
    fold-free stage, and the settled frame is fold-free and, to the bit, a cold solve of
    the same state, which did unfold."""
    w = recording_worker(monkeypatch, 0.05)
    image = np.asarray(Image.open(ROOT / "assets" / "coffee.jpg").convert("RGB").resize((600, 600)))
    bar = np.array([[100.0, 270.0], [500.0, 270.0], [500.0, 330.0], [100.0, 330.0]])
    rest = np.array([[102.0, 272.0], [102.0, 328.0], [497.0, 300.0]])
    angles = np.array([np.nan, np.nan, 180.0])
    for k in (2, 3):
        problem = DeformProblem(image, bar, rest[:k], 80.0, angles=angles[:k])
        generation = w.post_setup(problem, rest[:k].copy())
        qtbot.waitUntil(lambda g=generation: bool(w.frames) and w.frames[-1].generation == g
                        and w.frames[-1].converged, timeout=20000)
    assert w._prepared.solver.from_state is False  # the handle was added, not refactored
    settled_before = len(w.frames)
    for dx in (2.0, 4.0, 6.0, 4.0, 0.0):
        seq = w.post_target(rest + [[0, 0], [0, 0], [dx, 0]])
        qtbot.waitUntil(lambda seq=seq: bool(frames_for(w, seq)), timeout=10000)
        w.frame_shown(seq)
    qtbot.waitUntil(lambda: frames_for(w, seq)[-1].converged, timeout=20000)
    previews = [f for f in w.frames[settled_before:] if not f.converged]
    assert previews and all(f.fold_free is None for f in previews)
    last = frames_for(w, seq)[-1]
    cold = prepare(problem).solve(rest.copy())
    assert "refine_iterations" in cold.extra and cold.fold_free is True
    assert last.fold_free is True and len(last.flipped) == 0
    assert np.array_equal(last.vertices, cold.vertices)
    w.stop()


def test_a_pose_solve_gives_way_to_a_newer_request(qtbot):
    """The poses (onion skin, playback) solve with the thread's interrupt: a request that
    arrives during one (a fold-free settle can take seconds) cuts it short, nothing is
    sent, and the poses are asked again afterwards."""
    w = SolverWorker()
    calls = []

    class Prepared:
        def solve(self, targets, angles=None, interrupt=None):
            calls.append(interrupt)
            w._target = ("a drag", targets)  # the newer request, mid-solve
            assert interrupt()
            return type("Result", (), {"vertices": np.zeros((3, 2))})()
    w._prepared = Prepared()
    sent = []
    w.signals.poses.connect(lambda generation, out: sent.append(out))
    poses = {"frame 3": (REST, None), "frame 4": (REST + 1, None)}
    w._solve_poses(poses, 0)
    QApplication.processEvents()
    assert len(calls) == 1 and calls[0] is not None and not sent
    assert w._poses == poses
