"""Temporal coherence for resizing a video, one shot at a time (docs/temporal.md).

Frame ``t`` of a shot minimises ``E_t(f) + w_t sum_v m_v |f_v - f_{t-1, v}|^2``: the
resize energy of its (smoothed) saliency plus a temporal term towards the previous
frame's grid, ``m_v`` the number of quads at vertex ``v`` (a lumped mass: each quad
gives its four corners a quarter of its area, in units of a quarter cell). The term
adds ``w_t M`` to the global step's two systems, which stay the same for the whole
shot (the grid and its fixed borders do not change), so they are set up once a shot;
the grid Laplacian's Kronecker structure keeps ``M`` diagonal too
(:meth:`ebd.solver.linear.KroneckerSystem.shifted`). The per-quad saliency is an
exponential moving average within the shot. The first frame of a shot is solved as a
single image is, so a cut starts afresh.
"""
from __future__ import annotations

import numpy as np

from .protocol import SolveResult
from .resize import ResizeSolver


class ShotResizer:
    """Resizes the frames of one shot, in order, to one output ``size``.

    The first frame is :meth:`first`: its own solver's cold solve, the same as a single
    image's. Each later frame (:meth:`next`) has its per-quad saliency blended into the
    running average, ``s = smoothing * s + (1 - smoothing) * s_t``, and is solved from
    the previous frame's grid with the temporal term towards it; ``weight`` 0 and
    ``smoothing`` 0 solve every frame on its own (from the previous grid, to the same
    stopping rule). A frame's grid is a function of its shot's frames up to it.
    """

    def __init__(self, solver: ResizeSolver, size: tuple[int, int], weight: float,
                 smoothing: float, max_iterations: int | None = None):
        if not 0.0 <= smoothing < 1.0:
            raise ValueError("the saliency smoothing must be from 0 to below 1")
        self.size, self.smoothing, self.max_iterations = size, float(smoothing), max_iterations
        self._first = solver
        temporal = weight > 0.0 and solver.method == "ebd"
        self._solver = solver.with_temporal(weight) if temporal else solver
        self._saliency = solver.saliency
        self._previous: np.ndarray | None = None

    def first(self) -> SolveResult:
        """The shot's first frame, solved as a single image."""
        if self._previous is not None:
            raise ValueError("the shot's first frame is solved already")
        return self._keep(self._first.solve(self.size, max_iterations=self.max_iterations))

    def next(self, saliency: np.ndarray) -> SolveResult:
        """The next frame, of per-quad ``saliency`` (the solver's grid's)."""
        if self._previous is None:
            raise ValueError("the shot's first frame comes first")
        self._saliency = self.smoothing * self._saliency + (1.0 - self.smoothing) * saliency
        solver = self._solver.with_saliency(self._saliency)
        anchor = self._previous if solver.temporal_weight > 0.0 else None
        return self._keep(solver.solve(self.size, self._previous, anchor=anchor,
                                       max_iterations=self.max_iterations))

    def _keep(self, result: SolveResult) -> SolveResult:
        self._previous = result.vertices
        return result


class Jitter:
    """The mean frame-to-frame acceleration of the grid's vertices, within shots:
    the mean over frames ``t`` with both neighbours in their shot, and over vertices,
    of ``|V_{t+1} - 2 V_t + V_{t-1}|`` (px per frame squared)."""

    def __init__(self) -> None:
        self.total, self.count = 0.0, 0
        self._last: list[np.ndarray] = []

    def add(self, vertices: np.ndarray, new_shot: bool = False) -> None:
        """Count the next frame's grid; ``new_shot``: it starts a shot."""
        if new_shot:
            self._last = []
        self._last = (self._last + [np.asarray(vertices, dtype=np.float64)])[-3:]
        if len(self._last) == 3:
            before, now, after = self._last
            accel = np.linalg.norm(after - 2.0 * now + before, axis=1)
            self.total += float(accel.sum())
            self.count += len(accel)

    @property
    def value(self) -> float:
        """The mean so far (NaN before any shot has three frames)."""
        return self.total / self.count if self.count else float("nan")
