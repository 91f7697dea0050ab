"""Optimized Scale-and-Stretch (Wang, Tai, Sorkine, Lee 2008), a resizing baseline.

On the same quad grid as ``ebd``, the energy is

    D(V') = sum_q w_q sum_{(i,j) in q} |(v'_i - v'_j) - s_q (v_i - v_j)|^2      (quad scaling)
          + sum_{(i,j) grid edges}     |(v'_i - v'_j) - l_ij (v_i - v_j)|^2    (line bending)

with ``s_q`` each quad's best uniform scale and ``l_ij = |v'_i - v'_j| / |v_i - v_j|``,
``w_q`` the quad's significance (here the project's saliency, clamped to
[0.1, 1] as the paper does), border vertices sliding along the target's
borders. It is iterated as published: compute ``s`` and ``l`` from the current
grid, solve the two linear systems (x and y, each factored once), until no
vertex moves more than 0.5 px. Each half-step minimises the energy over its
own variables, so the energy never increases.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np
import scipy.sparse as sp

from .grid import QuadGrid
from .linear import ReducedSystem
from .local_global import StopCriterion, iterate
from .protocol import History, SolveResult
from .resize_grid import QuadCorners, predict_grid

#: The paper's lower bound on significance, so that no quad is free to collapse.
MIN_SIGNIFICANCE = 0.1


class OSSSolver:
    """Precomputed OSS problem for one grid and significance map."""

    method = "oss"

    def __init__(self, grid: QuadGrid, saliency: np.ndarray):
        t0 = time.perf_counter()
        self.grid = grid
        self.rest, self.triangles = grid.rest, grid.triangles()
        self.corners = QuadCorners(grid.quads, grid.rest)
        self.saliency = np.clip(np.asarray(saliency, dtype=np.float64), 0.0, 1.0)
        if self.saliency.shape != (len(grid.quads),):
            raise ValueError("one saliency value per quad is required")
        self.weights = np.maximum(self.saliency, MIN_SIGNIFICANCE)
        n, quads = len(grid.rest), grid.quads
        # the four edges of every quad (shared edges twice), and every grid edge once
        quad_edges = np.stack([quads, np.roll(quads, -1, axis=1)], axis=2).reshape(-1, 2)
        unique = np.unique(np.sort(quad_edges, axis=1), axis=0)
        self.Bq, self.Bu = _difference(quad_edges, n), _difference(unique, n)
        self.dq, self.du = self.Bq @ grid.rest, self.Bu @ grid.rest
        self.quad_of_edge = np.repeat(np.arange(len(quads)), 4)
        self.dq2 = np.bincount(self.quad_of_edge, np.sum(self.dq ** 2, axis=1), len(quads))
        self.du_len = np.linalg.norm(self.du, axis=1)
        we = np.repeat(self.weights, 4)
        self.BqT_W = (self.Bq.T @ sp.diags(we)).tocsr()
        self.BuT = self.Bu.T.tocsr()
        L = (self.BqT_W @ self.Bq + self.BuT @ self.Bu).tocsr()
        borders = grid.border_vertices()
        self._left, self._top = borders["left"], borders["top"]
        self.fixed_x = np.concatenate([borders["left"], borders["right"]])
        self.fixed_y = np.concatenate([borders["top"], borders["bottom"]])
        self.sys_x = ReducedSystem(L, self.fixed_x)
        self.sys_y = ReducedSystem(L, self.fixed_y)
        self.precompute_time = time.perf_counter() - t0

    def uniform(self, size) -> np.ndarray:
        """The uniformly scaled grid for an output ``size``."""
        return self.grid.rest * np.array([size[0] / self.grid.width, size[1] / self.grid.height])

    def default_stop(self, size) -> StopCriterion:
        """As published: no vertex moved more than 0.5 px."""
        return StopCriterion("paper", 0.5, 1.0, 200)

    def local(self, f: np.ndarray):
        """The best ``s_q`` and ``l_ij`` for grid ``f``, and the energy there."""
        dq, du = self.Bq @ f, self.Bu @ f
        s = np.bincount(self.quad_of_edge, np.sum(dq * self.dq, axis=1), len(self.weights))
        s /= self.dq2
        lengths = np.linalg.norm(du, axis=1)
        l_ratio = lengths / self.du_len
        rq = dq - s[self.quad_of_edge, None] * self.dq
        ru = du - l_ratio[:, None] * self.du
        energy = float(np.sum(np.repeat(self.weights, 4) * np.sum(rq ** 2, axis=1))
                       + np.sum(ru ** 2))
        return (s, l_ratio), energy

    def global_step(self, s: np.ndarray, l_ratio: np.ndarray, out_w: float,
                    out_h: float) -> np.ndarray:
        """The grid minimising the energy for given ``s`` and ``l``, borders on the target."""
        target_q = s[self.quad_of_edge, None] * self.dq
        target_u = l_ratio[:, None] * self.du
        b = self.BqT_W @ target_q + self.BuT @ target_u
        x = self.sys_x.solve(b[:, 0], self._border_values(self._left, out_w))
        y = self.sys_y.solve(b[:, 1], self._border_values(self._top, out_h))
        return np.stack([x, y], axis=1)

    @staticmethod
    def _border_values(low: np.ndarray, size: float) -> np.ndarray:
        return np.concatenate([np.zeros(len(low)), np.full(len(low), float(size))])

    def solve(self, size, start: np.ndarray | None = None, *,
              stop: StopCriterion | None = None, max_iterations: int | None = None,
              accelerate: bool = False, interrupt: Callable[[], bool] | None = None,
              measure_last: bool = True) -> SolveResult:
        """Resize to ``size`` = (width, height), from ``start`` or the uniform scaling.

        OSS is iterated as published, plainly: ``accelerate`` and ``measure_last`` are
        the protocol's and change nothing here.
        """
        out_w, out_h = size
        if not (out_w > 0 and out_h > 0):
            raise ValueError("the target size must be positive")
        t0 = time.perf_counter()
        stop = stop or self.default_stop(size)
        if max_iterations is not None:
            stop = dataclasses.replace(stop, max_iterations=max_iterations)
        start = self.uniform(size) if start is None else np.asarray(start, np.float64)

        def local(u):
            return self.local(u.reshape(-1, 2))

        def global_step(state):
            return self.global_step(*state, out_w, out_h).ravel()

        it = iterate(local, global_step, start.ravel(), stop, accelerate=False,
                     interrupt=interrupt)
        f = it.u.reshape(-1, 2)
        res = SolveResult(f, "oss", it.iterations, it.converged, it.energies,
                          it.initial_energy, self.corners.foldovers(f), size,
                          extra={"coarse_iterations": 0})
        res.solve_time = time.perf_counter() - t0
        return res

    def predict(self, history: History, size) -> np.ndarray | None:
        """A warm start for ``size`` along a slider
        (:func:`ebd.solver.resize_grid.predict_grid`)."""
        return predict_grid(history, size) if history else None


def _difference(edges: np.ndarray, n: int) -> sp.csr_matrix:
    """Sparse operator taking vertex positions to edge vectors ``v_j - v_i``."""
    rows = np.repeat(np.arange(len(edges)), 2)
    vals = np.tile([-1.0, 1.0], len(edges))
    return sp.csr_matrix((vals, (rows, edges.ravel())), shape=(len(edges), n))
