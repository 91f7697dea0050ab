"""Several objects as one solver: each object's :class:`DeformSolver` solves its own
handles alone, on threads where they are big enough, and the results are joined.

Vertices, triangles and handles are the parts' concatenated in part order (triangles
and handles offset by the vertices before them), so the renderer draws a scene as it
draws one object, in :meth:`SceneSolver.draw_order`.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .deform import DeformSolver, HandleConflict
from .depth import scene_draw_order
from .local_global import StopCriterion
from .protocol import History, SolveResult

#: Scenes whose parts have at least this many vertices in all solve them on threads (the
#: back-substitutions and numpy's work on big arrays release the GIL): as
#: ``linear.PARALLEL_UNKNOWNS``, 20,000 unknowns (10,000 vertices), where an iteration's
#: work is milliseconds against a thread's hand-off of microseconds. Not measurable on the
#: shared two-core machine the solver was written on (threads took as much CPU time as
#: wall time there: the other core was busy).
PARALLEL_VERTICES = 10_000
_pool = ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2),
                           thread_name_prefix="ebd-scene")


@dataclass
class SceneStop(StopCriterion):
    """A scene's stop rule: each part's own (``parts``). Its ``max_iterations`` and
    ``reference_energy``, where changed from :meth:`SceneSolver.default_stop`'s, apply to
    every part (a capped preview); its other fields are not used."""

    parts: tuple[StopCriterion, ...] = ()


class SceneSolver:
    """The deformation of several objects (``parts``), each solved independently.

    A request is the targets (H, 2) of every part's handles in part order; a start is the
    vertices (N, 2) of every part in part order. A scene's result is exactly the parts'
    own results joined, whatever the number of threads.
    """

    def __init__(self, parts: Sequence[DeformSolver]):
        if not len(parts):
            raise ValueError("a scene needs at least one object")
        self.parts = tuple(parts)
        methods = {part.method for part in self.parts}
        self.method = methods.pop() if len(methods) == 1 else "mixed"
        self.honours_angles = all(part.honours_angles for part in self.parts)
        counts = [len(part.rest) for part in self.parts]
        self.vertex_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.handle_offsets = np.concatenate(
            [[0], np.cumsum([len(part.handles) for part in self.parts])]).astype(np.int64)
        self.rest = np.concatenate([part.rest for part in self.parts])
        self.triangles = np.concatenate([part.triangles + offset for part, offset
                                         in zip(self.parts, self.vertex_offsets)])
        self.handles = np.concatenate([part.handles + offset for part, offset
                                       in zip(self.parts, self.vertex_offsets)])
        self.saliency = np.concatenate([part.saliency for part in self.parts])
        self.precompute_time = float(sum(part.precompute_time for part in self.parts))

    def with_parts(self, parts: Sequence[DeformSolver]) -> SceneSolver:
        """A scene of other parts (unchanged ones keep their precomputation)."""
        return SceneSolver(parts)

    def replace(self, index: int, part: DeformSolver) -> SceneSolver:
        """This scene with part ``index`` replaced by ``part``."""
        parts = list(self.parts)
        parts[index] = part
        return SceneSolver(parts)

    def with_angles(self, angles: np.ndarray | None) -> SceneSolver:
        """This scene with other handle ``angles`` (H,) in part order (None: none)."""
        split = (None,) * len(self.parts) if angles is None else self.split_handles(
            np.asarray(angles, dtype=np.float64).reshape(-1))
        parts = []
        for k, (part, a) in enumerate(zip(self.parts, split)):
            with self._named(k):
                parts.append(part.with_angles(a))
        return SceneSolver(parts)

    def state_solver(self) -> SceneSolver:
        """This scene of its parts' :meth:`DeformSolver.state_solver`: factored for their
        own handles and angles, as the command line's are."""
        parts = [part.state_solver() for part in self.parts]
        if all(new is old for new, old in zip(parts, self.parts)):
            return self
        return SceneSolver(parts)

    def split_handles(self, values: np.ndarray) -> list[np.ndarray]:
        """Per-handle ``values`` (H, ...) in part order, split per part."""
        if len(values) != self.handle_offsets[-1]:
            raise ValueError(f"{len(values)} values for {self.handle_offsets[-1]} handles")
        return np.split(values, self.handle_offsets[1:-1])

    def split_vertices(self, vertices: np.ndarray) -> list[np.ndarray]:
        """Vertices (N, 2) of the whole scene, split per part."""
        vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
        if len(vertices) != self.vertex_offsets[-1]:
            raise ValueError(f"{len(vertices)} vertices for a scene of "
                             f"{self.vertex_offsets[-1]}")
        return np.split(vertices, self.vertex_offsets[1:-1])

    def vertex_targets(self, targets: np.ndarray) -> np.ndarray:
        """Where the handles' vertices go for handle ``targets`` (H, 2)."""
        split = self.split_handles(np.asarray(targets, dtype=np.float64).reshape(-1, 2))
        return np.concatenate([part.vertex_targets(t) for part, t in zip(self.parts, split)])

    def check_targets(self, request) -> None:
        """A :class:`ebd.solver.deform.HandleConflict` naming the object and its handles
        where handles on one vertex move it to different places for ``request`` (H, 2)."""
        split = self.split_handles(np.asarray(request, dtype=np.float64).reshape(-1, 2))
        for k, (part, targets) in enumerate(zip(self.parts, split)):
            with self._named(k):
                part.check_targets(targets)

    @contextlib.contextmanager
    def _named(self, index: int):
        """Name part ``index`` in a HandleConflict's message (of a scene of several)."""
        try:
            yield
        except HandleConflict as exc:
            if len(self.parts) == 1:
                raise
            raise HandleConflict(exc.local, exc.pair, index) from None

    def draw_order(self, depths: np.ndarray) -> np.ndarray:
        """The triangles' order back to front for handle ``depths`` (H,) in part order
        (:func:`ebd.solver.depth.scene_draw_order`)."""
        return scene_draw_order(self.parts, self.split_handles(
            np.asarray(depths, dtype=np.float64).reshape(-1)))

    def default_stop(self, request=None) -> SceneStop:
        """Each part's own rule (the same for any request)."""
        own = tuple(part.default_stop() for part in self.parts)
        return SceneStop(max_iterations=max(stop.max_iterations for stop in own), parts=own)

    def predict(self, history: History, request) -> np.ndarray | None:
        """Each part's warm start from its share of ``history`` (None without any)."""
        if not history:
            return None
        split = self.split_handles(np.asarray(request, dtype=np.float64).reshape(-1, 2))
        shares = [[] for _ in self.parts]
        for targets, vertices in history:
            for share, t, v in zip(shares, self.split_handles(
                    np.asarray(targets, dtype=np.float64).reshape(-1, 2)),
                    self.split_vertices(vertices)):
                share.append((t, v))
        guesses = [part.predict(share, t) for part, share, t in zip(self.parts, shares, split)]
        return None if any(g is None for g in guesses) else np.concatenate(guesses)

    def _part_stops(self, stop: StopCriterion | None) -> list[StopCriterion | None]:
        """The rule each part stops by (None: its own)."""
        if stop is None:
            return [None] * len(self.parts)
        if not isinstance(stop, SceneStop):
            return [stop] * len(self.parts)
        if len(stop.parts) != len(self.parts):
            raise ValueError(f"a stop rule of {len(stop.parts)} parts for a scene of "
                             f"{len(self.parts)}")
        changes = {}
        if stop.max_iterations != max(own.max_iterations for own in stop.parts):
            changes["max_iterations"] = stop.max_iterations
        if stop.reference_energy != -np.inf:
            changes["reference_energy"] = stop.reference_energy
        return [dataclasses.replace(own, **changes) for own in stop.parts]

    def solve(self, request, start: np.ndarray | None = None, *,
              stop: StopCriterion | None = None, max_iterations: int | None = None,
              accelerate: bool = True, interrupt: Callable[[], bool] | None = None,
              measure_last: bool = True) -> SolveResult:
        """Solve every part for its handles' share of ``request`` (H, 2), from its share of
        ``start`` (its own start when None), each by its own default rule unless ``stop``
        is given (a :class:`SceneStop` keeps each part's own; another rule applies to every
        part); ``interrupt`` is asked by every part."""
        t0 = time.perf_counter()
        split = self.split_handles(np.asarray(request, dtype=np.float64).reshape(-1, 2))
        starts = [None] * len(self.parts) if start is None else self.split_vertices(start)
        stops = self._part_stops(stop)

        def one(k: int) -> SolveResult:
            with self._named(k):
                return self.parts[k].solve(split[k], starts[k], stop=stops[k],
                                           max_iterations=max_iterations,
                                           accelerate=accelerate, interrupt=interrupt,
                                           measure_last=measure_last)

        if len(self.parts) > 1 and len(self.rest) >= PARALLEL_VERTICES:
            results = list(_pool.map(one, range(len(self.parts))))
        else:
            results = [one(k) for k in range(len(self.parts))]
        out = join_results(results, self.method)
        out.solve_time = time.perf_counter() - t0
        return out


def join_results(results: Sequence[SolveResult], method: str) -> SolveResult:
    """One result of the parts' ``results``: vertices concatenated, the most iterations,
    converged when all are, energies per iteration summed over the parts that record any
    (a part that finished sooner counts with its last), folds and rejections summed, and
    the parts' own results in ``extra["parts"]``; fold-free where every part is, not where
    one part is not."""
    recorded = [res.energies for res in results if res.energies]
    longest = max((len(e) for e in recorded), default=0)
    energies = [float(sum(e[min(i, len(e) - 1)] for e in recorded)) for i in range(longest)]
    return SolveResult(np.concatenate([res.vertices for res in results]), method,
                       max(res.iterations for res in results),
                       all(res.converged for res in results), energies,
                       float(sum(res.initial_energy for res in results)),
                       sum(res.flipped for res in results),
                       rejected=sum(res.rejected for res in results),
                       extra={"parts": list(results)}, fold_free=_fold_free(results))


def _fold_free(results: Sequence[SolveResult]) -> bool | None:
    flags = [res.fold_free for res in results]
    if False in flags:
        return False
    return True if all(flags) else None
