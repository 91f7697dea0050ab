"""An animation's frames solved ahead on worker processes and handed on in frame order,
so that drawing and writing frames here overlaps their solves; while the next frame's
solve is not back, this process solves a later frame itself rather than wait.

Each worker (:mod:`ebd.jobs.solving_process`) receives the prepared solver once, pickled
(:class:`ebd.solver.linear.Factor` factors its matrices again there: the same factors),
and then the targets (and angles) of the frames dealt to it, round-robin. It runs the same
code on the same numbers as a solve here, so each frame is the same :class:`FrameResult`
to the bit, wherever it was solved, and an export is byte for byte the serial one's
(tests/test_frame_workers.py).
"""
from __future__ import annotations

import contextlib
import os
import pickle
import queue
import subprocess
import sys
import threading
from collections import deque
from typing import Callable, Iterator

import numpy as np

from ebd.errors import UserError
from ebd.exports.frames import child_setup, signals_held
from ebd.jobs.solving_process import receive, send, send_pickled
from ebd.render.platform import available_memory
from ebd.solver.animation import FrameResult, Request, frame_result, frame_targets, solve_posed
from ebd.solver.linear import SingularSystemError

#: Fewer vertex-frames to solve than this are solved here: starting a worker (a Python
#: with numpy and scipy) costs about as much as solving 20 frames of 5,000 vertices.
PARALLEL_WORK = 100_000
#: At most this many workers (each holds its own copy of the solver).
MAX_WORKERS = 4
#: A worker's memory beside its solver: a Python with numpy and scipy (65 MB measured);
#: with the solver it holds about three times the solver's pickle (88 MB at 5,000
#: vertices, 133 MB at 20,000). Workers take at most half the memory available.
WORKER_BYTES = 80 * 2 ** 20
#: Frames dealt to each worker ahead of the one handed on (their results are banked
#: here: a few vertex arrays).
AHEAD = 16
#: A worker's program: isolated (no user site, no environment, and none of the working
#: folder's modules, which ``python -m`` would import first), on this process's own
#: module path (its absolute folders), given after it.
_START = ("import sys; sys.path[:] = sys.argv[1:]; "
          "from ebd.jobs.solving_process import main; main()")


def available_cpus() -> int:
    """The CPUs this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def affordable_workers(count: int, solver_bytes: int) -> int:
    """At most ``count`` workers, as many as half the available memory holds (each
    :data:`WORKER_BYTES` and three times its solver's pickle of ``solver_bytes``)."""
    available = available_memory()
    if available is None:
        return count
    return max(0, min(count, available // 2 // (WORKER_BYTES + 3 * solver_bytes)))


def worker_count(frames: int, vertices: int) -> int:
    """How many workers best solve ``frames`` of a mesh of ``vertices``: none (solve
    here) for little work or a frozen application (no Python to start), else one per CPU
    but the one that draws and writes the frames, at least one."""
    if frames * vertices < PARALLEL_WORK or getattr(sys, "frozen", False):
        return 0
    return max(1, min(available_cpus() - 1, frames, MAX_WORKERS))


def raise_as_here(exc: BaseException):
    """Raise a frame's solve error as the solver raised it, a singular system as
    :meth:`ebd.model.prepare.Prepared.solve` does, as a UserError (a HandleConflict is
    worded by the prepared problem: :meth:`~ebd.model.prepare.Prepared.refusal`)."""
    if isinstance(exc, SingularSystemError):
        raise UserError(str(exc)) from None
    raise exc


class _Worker:
    """One worker process and its two threads: one sends it the solver and then each
    request queued for it, the other banks its replies, so that neither this process
    nor the worker waits on a full pipe."""

    def __init__(self, payload: bytes):
        with signals_held():
            self.proc = subprocess.Popen(
                [sys.executable, "-I", "-c", _START,
                 *(path for path in sys.path if os.path.isabs(path))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                start_new_session=True, preexec_fn=child_setup())
        self.requests: queue.SimpleQueue = queue.SimpleQueue()
        self.replies: queue.SimpleQueue = queue.SimpleQueue()
        self._threads = [threading.Thread(target=self._send, args=(payload,), daemon=True,
                                          name="ebd-frame-worker-send"),
                         threading.Thread(target=self._receive, daemon=True,
                                          name="ebd-frame-worker-receive")]
        for thread in self._threads:
            thread.start()

    def _send(self, payload: bytes) -> None:
        try:
            send_pickled(self.proc.stdin, payload)
            while (targets := self.requests.get()) is not None:
                send(self.proc.stdin, targets)
        except OSError:  # the worker died: its replies end, which says so
            pass

    def _receive(self) -> None:
        while True:
            try:
                reply = receive(self.proc.stdout)
            except (EOFError, OSError):
                self.replies.put(None)
                return
            self.replies.put(reply)

    def ready(self) -> bool:
        """Whether the next reply is in (:meth:`result` takes it without waiting)."""
        return not self.replies.empty()

    def result(self):
        """The next solve result; the worker's error raised here as a solve here would
        raise it (through :meth:`ebd.model.prepare.Prepared.solve`)."""
        reply = self.replies.get()
        if reply is None:
            raise ChildProcessError(f"a frame solver process ended unexpectedly (exit "
                                    f"status {self.proc.wait()})")
        kind, value = reply
        if kind == "done":
            return value
        raise_as_here(value)

    def close(self) -> None:
        """Kill the process, at once (it may be mid-solve), and wait for it and its
        threads."""
        with contextlib.suppress(OSError):
            self.proc.kill()
        self.proc.wait()
        self.requests.put(None)
        for thread in self._threads:
            thread.join()
        for stream in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(OSError):
                stream.close()


class FrameWorkers:
    """``count`` worker processes (fewer where memory is short: :func:`affordable_workers`;
    a MemoryError where none fits) solving frames of ``solver`` (a deformation or scene
    solver), started at once: they load while this process gets on with other work, and
    with :meth:`begin` they solve the first frames meanwhile. Each dies with this process
    (on Linux, even by SIGKILL) and runs in its own session, so that a terminal's Ctrl+C
    reaches only this process, whose :meth:`close` ends them.
    """

    def __init__(self, solver, count: int):
        if count < 1:
            raise ValueError("a pool of frame workers needs at least one")
        self._workers: list[_Worker] = []
        self._run: _Run | None = None
        self._solver = solver
        payload = pickle.dumps(solver, pickle.HIGHEST_PROTOCOL)
        count = affordable_workers(count, len(payload))
        if count < 1:
            raise MemoryError("no memory for a frame worker")
        try:
            for _ in range(count):
                self._workers.append(_Worker(payload))
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> FrameWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def count(self) -> int:
        """The number of workers (none once closed)."""
        return len(self._workers)

    def begin(self, request_at: Callable[[int], Request], frames: range) -> None:
        """Deal the first frames of a :meth:`solve_frames` of ``request_at`` and
        ``frames`` now, so that they are solved while this process does other work."""
        if not self._workers:
            raise RuntimeError("these frame workers are closed")
        self._run = _Run(self._workers, request_at, frames,
                         lambda targets, angles: solve_posed(self._solver, targets, angles))
        self._run.deal()

    def solve_frames(self, request_at: Callable[[int], Request],
                     frames: range) -> Iterator[FrameResult]:
        """:func:`ebd.solver.animation.solve_frames` of this solver, on the workers: each
        frame from its own request, a held pose reusing the frame before's, in order (the
        run :meth:`begin` dealt, if it is of the same requests and frames). Left before its
        end, it ends the workers."""
        run, self._run = self._run, None
        if run is not None and (run.request_at, run.frames) != (request_at, frames):
            run.discard()  # begun for other frames
            run = None
        if run is None:
            self.begin(request_at, frames)
            run, self._run = self._run, None
        try:
            yield from run.results()
        except BaseException:  # an error, a cancel or a caller gone: replies may be pending
            self.close()
            raise

    def close(self) -> None:
        """End the workers."""
        for worker in self._workers:
            worker.close()
        self._workers, self._run = [], None


class _Done:
    """A frame solved here ahead of its turn (as a worker solves it): its result, or the
    error its solve raised, raised at its turn as a worker's is (so that the error names
    that frame)."""

    def __init__(self, solve: Callable[[], object]):
        self.value, self.error = None, None
        try:
            self.value = solve()
        except Exception as exc:  # noqa: BLE001 - raised at its turn, as a worker's is
            self.error = exc

    def result(self):
        if self.error is not None:
            raise_as_here(self.error)
        return self.value


class _Run:
    """One pass over an animation's frames on some workers: the frames dealt round-robin
    (a held pose to none), at most :data:`AHEAD` per worker ahead of the one handed on;
    while the worker of the next frame has not replied, the next frame not yet dealt is
    solved here (``solve_here``), up to as many again ahead."""

    def __init__(self, workers: list[_Worker], request_at: Callable[[int], Request],
                 frames: range, solve_here: Callable[[np.ndarray, np.ndarray | None], object]):
        self.workers, self.request_at, self.frames = workers, request_at, frames
        self.solve_here = solve_here
        self._todo = frame_targets(request_at, frames)
        self._dealt: deque[tuple[int, np.ndarray, _Worker | _Done | None]] = deque()
        self._turn = 0

    def deal(self) -> None:
        """Deal frames until the window is full or none are left."""
        if len(self._dealt) >= AHEAD * len(self.workers):
            return
        for f, targets, angles, new in self._todo:
            worker = None
            if new:
                worker = self.workers[self._turn % len(self.workers)]
                self._turn += 1
                worker.requests.put((targets, angles))
            self._dealt.append((f, targets, worker))
            if len(self._dealt) >= AHEAD * len(self.workers):
                return

    def solve_ahead(self) -> bool:
        """Solve the next frame not yet dealt here (a held pose: take it as it is); False
        where none is left or as many as the workers' window are waiting."""
        if len(self._dealt) >= 2 * AHEAD * len(self.workers):
            return False
        for f, targets, angles, new in self._todo:
            self._dealt.append((f, targets, _Done(lambda: self.solve_here(targets, angles))
                                if new else None))
            return True
        return False

    def discard(self) -> None:
        """Take the replies to the frames dealt, and drop them."""
        for _, _, source in self._dealt:
            if isinstance(source, _Worker):
                with contextlib.suppress(Exception):
                    source.result()
        self._dealt.clear()

    def results(self) -> Iterator[FrameResult]:
        res = None
        while True:
            self.deal()
            if not self._dealt:
                return
            source = self._dealt[0][2]
            if isinstance(source, _Worker) and not source.ready() and self.solve_ahead():
                continue  # solved a later frame while this one's solve is not back
            f, targets, source = self._dealt.popleft()
            if source is not None:
                res = source.result()
            yield frame_result(f, targets, res)
