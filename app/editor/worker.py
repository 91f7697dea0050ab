"""The solver thread: owns the solver state, keeps only the newest request.

The GUI thread posts a *problem* (:mod:`ebd.model`: a new mesh or parameters, prepared
here) or a *target*, the protocol's request (new handle targets or a new output size:
right-hand sides only). The thread knows no kind of problem: it drives any prepared
solver through :mod:`ebd.solver.protocol`.
A newer target replaces one still waiting, which is counted as dropped, never
queued. Each target gets one iteration from a start extrapolated from the last
two solutions, sent back at once; once the GUI says that frame is on screen,
the event's remaining iterations run (giving way to a newer target, and starting
only soon enough after the event to end before the next one) and improve
the next start without costing a second draw while the mouse moves. No solve
starts while a frame is being drawn: with software OpenGL both need the CPU,
and overlapping them slows each down (a 5 ms iteration took 16 ms). Warm starts
only make the preview fast: once the mouse rests, the request is solved again
from the problem's own start (LSCM, the coarse-to-fine resize) to the command
line's rule, so the settled picture is the one ``ebd deform`` or ``ebd resize``
gives for the same state, whatever path led there. Errors reach the GUI as a
message.
"""
from __future__ import annotations

import dataclasses
import threading
import time
import traceback
from dataclasses import dataclass, field

import numpy as np
from PySide6.QtCore import QObject, QThread, Signal

from ebd.errors import UserError
from ebd.model.prepare import Prepared, prepare
from ebd.model.problems import ResizeProblem, SceneProblem
from ebd.solver.trimesh import triangle_areas

#: Iterations run for each target before its frame is sent.
ITERATIONS_PER_EVENT = 4
#: Seconds without a new target before the settling solve starts.
REFINE_DELAY = 0.05
#: Longest wait, in seconds, for the GUI to show the last frame sent before solving on.
SHOW_TIMEOUT = 0.05
#: An event's remaining iterations start only within this many seconds of its posting,
#: so that they end before a 60 Hz mouse's next event instead of delaying it.
REST_WINDOW = 0.012


@dataclass
class MeshReady:
    """A new mesh: what the canvas uploads before frames for it arrive."""

    generation: int
    kind: str  # "triangle" or "quad"
    rest: np.ndarray
    triangles: np.ndarray
    saliency: np.ndarray  # per triangle (deform) or per quad (resize)
    handles: np.ndarray
    prepared: Prepared  # the problem in full-resolution image pixels (for exports)
    precompute_ms: float = 0.0


@dataclass
class Frame:
    """Deformed vertices for one request; ``converged`` once the solver is done with it
    (the picture is final)."""

    generation: int
    seq: int
    vertices: np.ndarray
    iterations: int
    converged: bool
    energies: list[float] = field(default_factory=list)
    solve_ms: float = 0.0
    flipped: np.ndarray | None = None  # indices of flipped elements
    output_size: tuple[int, int] | None = None
    fold_free: bool | None = None  # False: no fold-free map reaches the handles
    #: The objects (indices) a settled picture draws partly over themselves (outlines
    #: that cross, where nothing is flipped).
    overlapping: tuple[int, ...] = ()


class _Signals(QObject):
    mesh_ready = Signal(object)
    frame = Signal(object)
    failed = Signal(str)
    poses = Signal(int, object)  # generation, {key: vertices}
    settling = Signal(int)  # generation: a settled solve began (its frame ends it)


class SolverWorker(QThread):
    """The solver thread of docs/design.md's "The editor's threads"."""

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.signals = _Signals()
        self._cond = threading.Condition()
        self._setup: tuple[SceneProblem | ResizeProblem, object] | None = None
        self._target: tuple[int, object] | None = None
        self._poses: dict | None = None
        self._shown_seq = 0
        self._sent_seq = 0  # the request of the last frame sent
        self._stopping = False
        self._generation = 0
        self._seq = 0
        self.dropped = 0
        self.solved = 0
        # state owned by the thread
        self._prepared: Prepared | None = None
        self._triangles: np.ndarray | None = None  # as drawn (MeshReady.triangles)
        self._current: tuple[int, object] | None = None
        self._vertices: np.ndarray | None = None
        self._converged = True
        self._energies: list[float] = []
        self._iterations = 0
        self._last_target = 0.0
        self._history: list = []  # the last two (request, solution), for warm starts
        self._unshown: Frame | None = None  # a better frame than the one on screen
        self._spare: Prepared | None = None  # the last problem, where a new one failed
        self._unsent: MeshReady | None = None  # a mesh to send with its first frame

    # --- GUI thread -----------------------------------------------------------
    def post_setup(self, problem: SceneProblem | ResizeProblem, request) -> int:
        """Ask for a new precompute, then a settled solve of ``request``; returns its
        generation number."""
        with self._cond:
            self._generation += 1
            self._setup = (problem, request)
            self._target = None
            self._poses = None  # asked of the last problem: its handles may not be these
            self._cond.notify()
            return self._generation

    def post_target(self, value) -> int:
        """Post handle targets (H, 2) or an output size (W, H); returns its sequence number."""
        with self._cond:
            self._seq += 1
            if self._target is not None:
                self.dropped += 1
            self._target = (self._seq, value)
            self._last_target = time.perf_counter()
            self._cond.notify()
            return self._seq

    def frame_shown(self, seq: int) -> None:
        """Tell the thread that the frame for request ``seq`` is on screen."""
        with self._cond:
            self._shown_seq = max(self._shown_seq, seq)
            self._cond.notify()

    def post_poses(self, poses: dict) -> None:
        """Ask for the deformed vertices of some poses ({key: (targets (H, 2), angles (H,)
        or None)}: :meth:`ebd.project.timeline.Animation.request`), solved when nothing
        else waits (the timeline's onion skin and playback)."""
        with self._cond:
            self._poses = dict(poses)
            self._cond.notify()

    def stop(self) -> None:
        """End the thread and wait for it."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self.wait()
        self._prepared = self._vertices = None  # free the factorisations now

    def _pending(self) -> bool:
        return self._setup is not None or self._target is not None or self._stopping

    # --- solver thread ----------------------------------------------------------
    def run(self) -> None:  # noqa: D401 - QThread API
        while True:
            with self._cond:
                while not self._pending():
                    if self._converged:
                        if self._poses is not None and self._prepared is not None:
                            break
                        self._cond.wait()
                        continue
                    # refine only once the mouse has rested: while it moves, the CPU
                    # is better spent drawing the frames
                    quiet = self._last_target + REFINE_DELAY - time.perf_counter()
                    if quiet <= 0:
                        break
                    self._cond.wait(quiet)
                if self._stopping:
                    return
                setup, self._setup = self._setup, None
                target, self._target = self._target, None
                posted = self._last_target
                poses = None
                if setup is None and target is None and self._converged:
                    poses, self._poses = self._poses, None
                generation = self._generation
            try:
                if setup is not None:
                    self._build(setup, generation)
                if target is not None:
                    self._solve_target(target, generation, posted)
                elif setup is None and not self._converged:
                    self._refine(generation)
                elif poses is not None:
                    self._solve_poses(poses, generation)
            except Exception as exc:  # an error must reach the status bar, not kill the editor
                self._converged = True
                if not isinstance(exc, UserError):  # a user's error needs no traceback
                    traceback.print_exc()
                self.signals.failed.emit(first_line(exc))

    def _build(self, setup, generation: int) -> None:
        t0 = time.perf_counter()
        # its mesh and factorisation serve new handles (kept where this setup fails)
        previous = self._spare = self._prepared or self._spare
        self._prepared = self._vertices = self._unsent = None
        self._history = []
        self._converged = True
        problem, request = setup
        if not problem.ready:  # a contour still being drawn: nothing to solve yet
            return
        prepared = prepare(problem, previous)
        solver = prepared.solver
        triangles = prepared.drawn_triangles  # back to front, by the handles' depths
        ready = MeshReady(generation, prepared.kind, solver.rest, triangles,
                          prepared.drawn_saliency, prepared.handles, prepared)
        self._triangles = triangles
        self._prepared, self._spare = prepared, None
        ready.precompute_ms = (time.perf_counter() - t0) * 1e3
        self._current = (0, request)
        try:
            prepared.check_request(request)
        except UserError:
            # the canvas keeps the last good picture until a request of this problem solves
            self._unsent = ready
            raise
        self.signals.mesh_ready.emit(ready)
        self._settle(generation)

    def _solve_target(self, target, generation: int, posted: float) -> None:
        if self._prepared is None:
            return
        self._current = target
        self._energies, self._iterations = [], 0
        self._unshown = None
        seq, value = target
        # the first iteration already puts the handles (or the borders) where they were
        # asked: show it at once, then the rest of the event's iterations once it is drawn
        self._await_drawn()
        first = self._solve_once(value, self._warm_start(value), 1, measure_last=False)
        self._accept(first, generation, seq, final=False)
        self._await_drawn()
        if ITERATIONS_PER_EVENT > 1 and not self._pending():
            late = posted + REST_WINDOW

            def give_way() -> bool:
                return self._pending() or time.perf_counter() > late
            rest = self._solve_once(value, self._vertices, ITERATIONS_PER_EVENT - 1,
                                    interrupt=give_way)
            if rest.iterations:  # kept for the next start; shown if the settle gives way
                self._accept(rest, generation, seq, final=False, emit=False)

    def _await_drawn(self) -> None:
        """Wait (at most SHOW_TIMEOUT) until the last frame sent is on screen."""
        deadline = time.perf_counter() + SHOW_TIMEOUT
        with self._cond:
            while self._shown_seq < self._sent_seq and not self._stopping:
                left = deadline - time.perf_counter()
                if left <= 0:
                    break
                self._cond.wait(left)

    def _warm_start(self, value):
        """Extrapolated from the last two results (a drag or a slider moves smoothly)."""
        if not self._history:
            return self._vertices
        return self._prepared.solver.predict(self._history, value)

    def _solve_once(self, value, start, iterations: int | None, interrupt=None,
                    measure_last: bool = True):
        """One solve from ``start`` (the problem's own start when None): capped at
        ``iterations`` (a preview), or by the command line's rule (``None``)."""
        stop = self._prepared.solver.default_stop(value)
        if iterations is not None:  # no reference energy needed for a capped solve
            stop = dataclasses.replace(stop, max_iterations=iterations, reference_energy=np.inf)
        return self._prepared.solve(value, start=start, stop=stop, interrupt=interrupt,
                                    measure_last=measure_last)

    def _refine(self, generation: int) -> None:
        if self._unshown is not None:  # the event's last iterations, not drawn yet
            self._send(self._unshown)
            self._unshown = None
        self._settle(generation, interrupt=self._pending)

    def _settle(self, generation: int, interrupt=None) -> None:
        """Solve the current request from the problem's own start, as the command line
        does; the result is the state's final picture unless a newer request came."""
        seq, value = self._current
        self.signals.settling.emit(generation)
        res = self._solve_once(value, None, None, interrupt=interrupt)
        if interrupt is not None and interrupt():
            return  # gave way: the newer request follows, and settles in its turn
        self._energies, self._iterations = [], 0
        self._accept(res, generation, seq, final=True)

    def _solve_poses(self, poses: dict, generation: int) -> None:
        if self._prepared is None:
            return
        out = {}
        for key, (targets, angles) in poses.items():
            res = None
            if not self._pending():  # a newer request cuts a long (fold-free) solve short
                res = self._prepared.solve(targets, angles, interrupt=self._pending)
            if self._pending():
                with self._cond:  # give way, and ask again afterwards (not of a new setup)
                    if self._poses is None and generation == self._generation:
                        self._poses = poses
                return
            out[key] = res.vertices
        self.signals.poses.emit(generation, out)

    def _accept(self, res, generation: int, seq: int, final: bool, emit: bool = True) -> None:
        """Take a solve's result as the current solution, and send its frame (or keep it
        for later when not ``emit``); ``final`` marks the settled picture."""
        vertices = res.vertices
        size = None if res.output_size is None else tuple(int(round(v))
                                                            for v in res.output_size)
        # which are flipped, where the solver counted any (rest triangles are positive in the
        # y-down frame: negative ones are flipped)
        flipped = (np.flatnonzero(triangle_areas(vertices, self._triangles) < 0)
                   if res.flipped else np.empty(0, np.int64))
        self._vertices = vertices
        request = np.asarray(self._current[1], float)
        if self._history and np.array_equal(self._history[-1][0], request):
            self._history[-1] = (request, vertices)  # a better solution for the same request
        else:
            self._history = (self._history + [(request, vertices)])[-2:]
        self._converged = final
        if len(self._energies) < self._iterations:  # the last result went unmeasured
            self._energies.append(res.initial_energy)
        self._energies += list(res.energies)
        self._iterations += res.iterations
        self.solved += 1
        overlapping = (tuple(self._prepared.overlapping(vertices))
                       if final and not len(flipped) and self._prepared is not None else ())
        frame = Frame(generation, seq, vertices.copy(), self._iterations, self._converged,
                      list(self._energies), res.solve_time * 1e3, flipped, size,
                      res.fold_free, overlapping)
        if emit:
            self._send(frame)
        else:
            self._unshown = frame

    def _send(self, frame: Frame) -> None:
        if self._unsent is not None:  # the mesh this frame belongs to, held back till now
            self.signals.mesh_ready.emit(self._unsent)
            self._unsent = None
        with self._cond:
            self._sent_seq = frame.seq
        self.signals.frame.emit(frame)


def first_line(exc: Exception) -> str:
    """An exception as one line for the status bar or a message box."""
    text = str(exc) or type(exc).__name__
    return text.splitlines()[0]
