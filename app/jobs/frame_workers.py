"""An animation's frames solved ahead on worker processes and handed on in frame order,
so that drawing and writing frames here overlaps their solves.

Each worker (:mod:`ebd.jobs.solving_process`) receives the prepared solver once, pickled
(:class:`ebd.solver.linear.Factor` factors its matrices again there: the same factors),
and then the targets of the frames dealt to it, round-robin. It runs the same code on the
same numbers as a solve here, so each frame is the same :class:`FrameResult` to the bit,
and an export is byte for byte the serial one's (tests/test_frame_workers.py).
"""
from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
import threading
from collections import deque
from typing import Callable, Iterator

import numpy as np

from ebd.errors import UserError
from ebd.exports.frames import child_setup, signals_held
from ebd.jobs.solving_process import receive, send, send_pickled
from ebd.solver.animation import FrameResult, frame_result, frame_targets
from ebd.solver.deform import HandleConflict
from ebd.solver.linear import SingularSystemError

#: Fewer vertex-frames to solve than this are solved here: starting a worker (a Python
#: with numpy and scipy) costs about as much as solving 20 frames of 5,000 vertices.
PARALLEL_WORK = 100_000
#: At most this many workers (each holds its own copy of the solver).
MAX_WORKERS = 4
#: Solves dealt to each worker ahead of the frame being handed on.
AHEAD = 2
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


def worker_count(frames: int, vertices: int) -> int:
    """How many workers best solve ``frames`` of a mesh of ``vertices``: none (solve
    here) for little work or a frozen application (no Python to start), else one per CPU
    but the one that draws and writes the frames, at least one."""
    if frames * vertices < PARALLEL_WORK or getattr(sys, "frozen", False):
        return 0
    return max(1, min(available_cpus() - 1, frames, MAX_WORKERS))


class FrameWorkers:
    """``count`` worker processes solving frames of ``solver`` (a deformation or scene
    solver), started at once: they load while this process gets on with other work.
    Each dies with this process (on Linux, even by SIGKILL) and runs in its own session,
    so that a terminal's Ctrl+C reaches only this process, whose :meth:`close` ends them.
    """

    def __init__(self, solver, count: int):
        if count < 1:
            raise ValueError("a pool of frame workers needs at least one")
        self._processes: list[subprocess.Popen] = []
        #: Each worker's thread sending it the solver (while it starts) and its failure.
        self._loading: dict[subprocess.Popen, tuple[threading.Thread, list]] = {}
        payload = pickle.dumps(solver, pickle.HIGHEST_PROTOCOL)
        try:
            for _ in range(count):
                with signals_held():
                    proc = subprocess.Popen(
                        [sys.executable, "-I", "-c", _START,
                         *(path for path in sys.path if os.path.isabs(path))],
                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                        start_new_session=True, preexec_fn=child_setup())
                    self._processes.append(proc)
                failed: list[BaseException] = []
                thread = threading.Thread(target=self._load, args=(proc, payload, failed),
                                          name="ebd-frame-worker-load", daemon=True)
                thread.start()
                self._loading[proc] = thread, failed
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _load(proc: subprocess.Popen, payload: bytes, failed: list) -> None:
        try:
            send_pickled(proc.stdin, payload)
        except OSError as exc:  # a worker that died: the first request says so
            failed.append(exc)

    def __enter__(self) -> FrameWorkers:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def count(self) -> int:
        """The number of workers."""
        return len(self._processes)

    def solve_frames(self, targets_at: Callable[[int], np.ndarray],
                     frames: range) -> Iterator[FrameResult]:
        """:func:`ebd.solver.animation.solve_frames` of this solver, on the workers: each
        frame from its own targets, a held pose reusing the frame before's, in order.
        Left before its end, it ends the workers."""
        if not self._processes:
            raise RuntimeError("these frame workers are closed")
        dealt: deque[tuple[int, np.ndarray, subprocess.Popen | None]] = deque()
        todo = frame_targets(targets_at, frames)
        turn, res = 0, None
        window = AHEAD * len(self._processes)
        try:
            while True:
                for f, targets, new in todo:
                    proc = None
                    if new:
                        proc = self._processes[turn % len(self._processes)]
                        turn += 1
                        self._write(proc, targets)
                    dealt.append((f, targets, proc))
                    if len(dealt) >= window:
                        break
                if not dealt:
                    return
                f, targets, proc = dealt.popleft()
                if proc is not None:
                    res = self._result(proc)
                yield frame_result(f, targets, res)
        except BaseException:  # an error, a cancel or a caller gone: replies may be pending
            self.close()
            raise

    def _write(self, proc: subprocess.Popen, targets: np.ndarray) -> None:
        """Send ``proc`` one frame's ``targets``, once it holds the solver."""
        loading = self._loading.pop(proc, None)
        if loading is not None:
            loading[0].join()
            if loading[1]:
                raise self._ended(proc) from None
        try:
            send(proc.stdin, targets)
        except OSError:  # a broken pipe: the worker has died
            raise self._ended(proc) from None

    def _result(self, proc: subprocess.Popen):
        """The next solve result from ``proc``; its error raised here as a solve here
        would raise it (through :meth:`ebd.model.prepare.Prepared.solve`)."""
        try:
            kind, value = receive(proc.stdout)
        except EOFError:
            raise self._ended(proc) from None
        if kind == "done":
            return value
        if isinstance(value, (HandleConflict, SingularSystemError)):
            raise UserError(str(value)) from None
        raise value

    @staticmethod
    def _ended(proc: subprocess.Popen) -> ChildProcessError:
        return ChildProcessError(f"a frame solver process ended unexpectedly (exit status "
                                 f"{proc.wait()})")

    def close(self) -> None:
        """End the workers: at once (a worker may be mid-solve) and waited for."""
        for proc in self._processes:
            with contextlib.suppress(OSError):
                proc.kill()
            proc.wait()
            loading = self._loading.pop(proc, None)
            if loading is not None:
                loading[0].join()  # its pipe is broken now
            for stream in (proc.stdin, proc.stdout):
                with contextlib.suppress(OSError):
                    stream.close()
        self._processes = []
