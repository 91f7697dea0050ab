"""Content-aware resizing on a quad grid (Section 3 of the paper).

Methods:

* ``ebd``: saliency enters the allowed sets G_axis(psi(lambda)) (Section 3.1.3),
  minimised by the local-global iteration, Anderson-accelerated by default.
* ``ebd-global``: the "natural but problematic" formulation (Section 3.1.2):
  isotropic scalings s_q I allowed everywhere, saliency as a weight
  ``lambda_q + floor`` of each quad's energy; one weighted least-squares solve.
* ``uniform``: plain scaling.

Protection (``ebd``): a quad's protect weight ``w`` blends its allowed set towards the
uniform scalings, its keep-size weight ``k`` towards the identity
(:func:`ebd.solver.resize_local.protected_step`), and both make its energy up to
``PROTECT_WEIGHT`` times heavier, so that a protected region keeps its aspect and a
kept one its size. The weighted grid Laplacian is no Kronecker sum: those systems are
factored (:class:`ebd.solver.linear.ReducedSystem`). ``amount`` blends the vertices
with the uniform scaling's.

Video (:mod:`ebd.solver.temporal`): :meth:`ResizeSolver.with_temporal` adds the temporal
term ``w_t sum_v m_v |f_v - a_v|^2`` towards an ``anchor`` grid (the previous frame's) to
the energy, ``w_t M`` to both global systems (docs/temporal.md).
"""
from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from . import defaults
from .grid import QuadGrid, check_grid
from .linear import ReducedSystem, solve_pair
from .local_global import IterationResult, StopCriterion, iterate
from .oss import OSSSolver
from .protocol import History, SolveResult
from .resize_grid import GridOperators, grid_operators, predict_grid, weighted_rows
from .resize_local import anisotropy_bound, gamma_objective, local_step, protected_step
from .saliency import grid_means
from .temporal_term import temporal_system, vertex_mass

#: Grid-based resizing methods (``oss`` lives in :mod:`ebd.solver.oss`).
METHODS = ("ebd", "ebd-global", "uniform", "oss")
_OWN_METHODS = ("ebd", "ebd-global", "uniform")
#: Weight of a quad of zero saliency in ``ebd-global`` (keeps the system definite).
GLOBAL_WEIGHT_FLOOR = 0.05
#: How much heavier a fully protected (or kept) quad's energy is than another's. With
#: the similarity set alone (weight 1) a region protected on a photograph widened 1.5x
#: still came out 7.5% wider than tall, 21% at 2x; 10 gave 1-3% there but 7% on a
#: detailed (noise) background; 100 keeps it under 1% on both (docs/design.md).
PROTECT_WEIGHT = 100.0


@dataclass(frozen=True)
class _Target:
    """What the local and global steps towards one output size share: the border's fixed
    coordinates, their part of the global step's right-hand sides, and each quad's
    largest allowed anisotropy (for ``wide``, ``r >= 1``, or its inverse)."""

    fixed_x: np.ndarray
    fixed_y: np.ndarray
    rhs_x: np.ndarray
    rhs_y: np.ndarray
    psi: np.ndarray
    wide: bool
    #: the temporal term's anchor (the previous frame's grid, unblended), or None
    anchor: np.ndarray | None = None



class ResizeSolver:
    """Precomputed resizing problem for one grid, saliency and method.

    Everything that does not depend on the target size (edge operators, the
    two factored SPD systems) is built here; :meth:`solve` only changes
    right-hand sides, so an aspect slider can call it per step.
    """

    def __init__(self, grid: QuadGrid, saliency: np.ndarray, method: str = "ebd",
                 gamma: float = defaults.GAMMA, beta: float = defaults.BETA,
                 coarse: "ResizeSolver | None" = None, protect: np.ndarray | None = None,
                 keep: np.ndarray | None = None, amount: float = 1.0,
                 operators: GridOperators | None = None):
        if method not in _OWN_METHODS:
            raise ValueError(f"unknown resize method {method!r} "
                             f"(choose from {', '.join(_OWN_METHODS)})")
        saliency = np.asarray(saliency, dtype=np.float64)
        if saliency.shape != (len(grid.quads),):
            raise ValueError("one saliency value per quad is required")
        if gamma < 1.0:
            raise ValueError("gamma must be at least 1")
        if beta < 0.0:
            raise ValueError("beta must be non-negative")
        if not 0.0 <= amount <= 1.0:
            raise ValueError("the amount must be from 0 to 1")
        self.protect = _quad_weights(protect, len(grid.quads), "protect")
        self.keep = _quad_weights(keep, len(grid.quads), "keep-size")
        if self.keep.any() and method != "ebd":
            raise ValueError("keep-size regions need the ebd method")
        self.amount = float(amount)
        #: each quad's weight in the energy: heavier where protected or kept
        self.quad_weight = 1.0 + (PROTECT_WEIGHT - 1.0) * np.maximum(self.protect, self.keep)
        self.weighted = bool((self.quad_weight != 1.0).any())
        t0 = time.perf_counter()
        ops = operators if operators is not None else GridOperators(grid)
        if ops.grid is not grid:
            raise ValueError("the operators are another grid's")
        self.grid, self.method = grid, method
        self.rest, self.triangles, self.corners = grid.rest, ops.triangles, ops.corners
        self.saliency = np.clip(saliency, 0.0, 1.0)
        self.temporal_weight = 0.0
        self.gamma, self.beta = float(gamma), float(beta)
        self.coarse = coarse
        self.edges, self.B, self.BT, self.d_rest = ops.edges, ops.B, ops.BT, ops.d_rest
        self.D1, self.D2 = ops.D1, ops.D2
        self.Px, self.Py, self.PxT, self.PyT = ops.Px, ops.Py, ops.PxT, ops.PyT
        self.fixed_x, self.fixed_y = ops.fixed_x, ops.fixed_y
        self._left, self._top = ops.left, ops.top
        self.L = ops.L
        if method == "ebd" and self.weighted:
            # sum over quads of weight * |B_q f|^2 = f' L_w f: factored, no Kronecker sum
            self.L = (self.BT @ sp.diags(np.repeat(self.quad_weight, 4)) @ self.B).tocsr()
            self.sys_x = ReducedSystem(self.L, self.fixed_x)
            self.sys_y = ReducedSystem(self.L, self.fixed_y)
            self._PxT_free = weighted_rows(self.PxT, self.quad_weight, self.sys_x.free)
            self._PyT_free = weighted_rows(self.PyT, self.quad_weight, self.sys_y.free)
        elif method == "ebd":
            self.sys_x, self.sys_y = ops.sys_x, ops.sys_y
            self._PxT_free, self._PyT_free = ops.PxT_free, ops.PyT_free
        elif method == "ebd-global":
            self._build_global()
        self.precompute_time = time.perf_counter() - t0

    # --- ebd-global: one weighted linear least-squares problem -----------------
    def _build_global(self) -> None:
        """Assemble the weighted energy with the per-quad isotropic scale eliminated."""
        grid, n = self.grid, len(self.grid.rest)
        n_q = len(grid.quads)
        w = (self.saliency + GLOBAL_WEIGHT_FLOOR) * self.quad_weight
        self.weights = w
        we = np.repeat(w, 4)
        Wb = sp.diags(we) @ self.B
        L = (self.BT @ Wb).tocsr()
        # the -v v^T / D term per quad, v = [B^T dx ; B^T dy] restricted to the quad
        D = self.D1 + self.D2
        v = sp.csr_matrix(
            (np.concatenate([self.d_rest[:, 0], self.d_rest[:, 1]]),
             (np.tile(np.repeat(np.arange(n_q), 4), 2), np.arange(2 * len(self.edges)))),
            shape=(n_q, 2 * len(self.edges)))
        Bblk = sp.block_diag([self.B, self.B]).tocsr()
        V = v @ Bblk  # (Q, 2N): row q is v_q^T
        Q = sp.block_diag([L, L]) - V.T @ sp.diags(w / D) @ V
        self._V, self._D = V, D
        fixed = np.concatenate([self.fixed_x, n + self.fixed_y])
        self.sys_xy = ReducedSystem(Q.tocsr(), fixed)

    # --- video: another frame's saliency, the temporal term ----------------------
    def with_saliency(self, saliency: np.ndarray) -> ResizeSolver:
        """This solver (its grid and systems shared) with another per-quad ``saliency``;
        the coarse levels keep theirs (they only give a solve without a start its start)."""
        saliency = np.asarray(saliency, dtype=np.float64)
        if saliency.shape != self.saliency.shape:
            raise ValueError("one saliency value per quad is required")
        out = copy.copy(self)
        out.saliency = np.clip(saliency, 0.0, 1.0)
        return out

    def with_temporal(self, weight: float) -> ResizeSolver:
        """This solver with the temporal term ``weight * sum_v m_v |f_v - a_v|^2`` in its
        energy, ``m_v`` the number of quads at vertex ``v``, towards the ``anchor`` of
        :meth:`solve`; its global systems get ``weight * M`` (:func:`temporal_system`)."""
        if self.method != "ebd":
            raise ValueError("the temporal term needs the ebd method")
        if not weight >= 0.0:
            raise ValueError("the temporal weight must be non-negative")
        out = copy.copy(self)
        out.temporal_weight = float(weight)
        out.mass = vertex_mass(self.grid)
        out.sys_x = temporal_system(self.sys_x, out.mass, weight)
        out.sys_y = temporal_system(self.sys_y, out.mass, weight)
        return out

    # --- shared pieces ------------------------------------------------------
    def uniform(self, size) -> np.ndarray:
        """The uniformly scaled grid for an output ``size``."""
        return self.grid.rest * np.array([size[0] / self.grid.width, size[1] / self.grid.height])

    def _split(self, positions: np.ndarray) -> np.ndarray:
        return np.concatenate([positions[self.sys_x.free, 0], positions[self.sys_y.free, 1]])

    def _merge(self, u: np.ndarray, target: _Target) -> np.ndarray:
        f = np.empty_like(self.grid.rest)
        nfx = len(self.sys_x.free)
        f[self.sys_x.free, 0] = u[:nfx]
        f[self.sys_y.free, 1] = u[nfx:]
        f[self.fixed_x, 0] = target.fixed_x
        f[self.fixed_y, 1] = target.fixed_y
        return f

    def _target(self, size, anchor: np.ndarray | None = None) -> _Target:
        """What every iteration towards an output ``size`` (and ``anchor``) shares."""
        fixed_x, fixed_y = self._fixed_x_values(size[0]), self._fixed_y_values(size[1])
        r = (size[0] / self.grid.width) / (size[1] / self.grid.height)
        if anchor is not None and not self.temporal_weight > 0.0:
            raise ValueError("an anchor needs a temporal weight (with_temporal)")
        return _Target(fixed_x, fixed_y, self.sys_x.L_fc @ fixed_x, self.sys_y.L_fc @ fixed_y,
                       anisotropy_bound(self.saliency, r, self.gamma, self.beta), r >= 1.0,
                       None if anchor is None else np.asarray(anchor, dtype=np.float64))

    def _fixed_x_values(self, out_w: float) -> np.ndarray:
        return np.concatenate([np.zeros(len(self._left)), np.full(len(self._left), float(out_w))])

    def _fixed_y_values(self, out_h: float) -> np.ndarray:
        return np.concatenate([np.zeros(len(self._top)), np.full(len(self._top), float(out_h))])

    def solve(self, size, start: np.ndarray | None = None, *,
              stop: StopCriterion | None = None, max_iterations: int | None = None,
              accelerate: bool = True, interrupt: Callable[[], bool] | None = None,
              measure_last: bool = True, anchor: np.ndarray | None = None) -> SolveResult:
        """Resize to ``size`` = (width, height) pixels.

        Starts from ``start`` if given, else from the coarser level's solution
        (interpolated), else from the uniform scaling. ``interrupt`` and
        ``measure_last`` are :func:`ebd.solver.local_global.iterate`'s. ``anchor`` (a
        grid for ``size``, blended by the amount like the result) is the temporal term's
        (:meth:`with_temporal`).
        """
        out_w, out_h = size
        if not (out_w > 0 and out_h > 0):
            raise ValueError("the target size must be positive")
        t0 = time.perf_counter()
        stop = stop or self.default_stop(size)
        if max_iterations is not None:
            stop = dataclasses.replace(stop, max_iterations=max_iterations)
        coarse_iterations = 0
        uniform = self.uniform(size)
        if self.amount == 0.0 or self.method == "uniform":
            res = SolveResult(uniform, self.method, 0, True, [0.0], 0.0, 0, size)
            res.solve_time = time.perf_counter() - t0
            res.extra["coarse_iterations"] = 0
            return res
        if anchor is not None:
            anchor = self._unblended(anchor, uniform)
        if start is not None:
            start = self._unblended(start, uniform)
        elif self.coarse is not None and self.method == "ebd":
            coarse = self.coarse.solve(size, accelerate=accelerate)
            coarse_iterations = coarse.iterations + coarse.extra["coarse_iterations"]
            start = self.coarse.interpolate(coarse.vertices, self.grid.rest)
        else:
            start = uniform
        if self.method == "ebd-global":
            res = self._solve_global(out_w, out_h)
        else:
            res = self._solve_ebd(size, self._target(size, anchor), start, accelerate, stop,
                                  interrupt, measure_last)
        if self.amount < 1.0:
            res.vertices = (1.0 - self.amount) * uniform + self.amount * res.vertices
            res.flipped = self.corners.foldovers(res.vertices)
        res.solve_time = time.perf_counter() - t0
        res.extra["coarse_iterations"] = coarse_iterations
        return res

    def _unblended(self, grid: np.ndarray, uniform: np.ndarray) -> np.ndarray:
        """A grid of the result's blend with the uniform scaling, unblended (exact: the
        uniform grid is known)."""
        return (np.asarray(grid, dtype=np.float64) - (1.0 - self.amount) * uniform
                ) / self.amount

    def predict(self, history: History, size) -> np.ndarray | None:
        """A warm start for ``size`` along a slider (:func:`predict_grid`)."""
        return predict_grid(history, size) if history else None

    def interpolate(self, deformed: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Evaluate this grid's piecewise-bilinear deformation at rest ``points`` (inside
        the grid)."""
        xs, ys = self.grid.xs, self.grid.ys
        col = np.clip(np.searchsorted(xs, points[:, 0], side="right") - 1, 0, len(xs) - 2)
        row = np.clip(np.searchsorted(ys, points[:, 1], side="right") - 1, 0, len(ys) - 2)
        tx = ((points[:, 0] - xs[col]) / (xs[col + 1] - xs[col]))[:, None]
        ty = ((points[:, 1] - ys[row]) / (ys[row + 1] - ys[row]))[:, None]
        corner = row * len(xs) + col
        top = deformed[corner] * (1 - tx) + deformed[corner + 1] * tx
        bottom = deformed[corner + len(xs)] * (1 - tx) + deformed[corner + len(xs) + 1] * tx
        return top * (1 - ty) + bottom * ty

    def default_stop(self, size) -> StopCriterion:
        """Scale-independent rule: moves under 0.3% of the deformed cell size."""
        sx, sy = size[0] / self.grid.width, size[1] / self.grid.height
        cell = float(np.mean(np.diff(self.grid.xs)))
        return StopCriterion("relative", 3e-3, cell * np.sqrt(sx * sy), 100)

    def local(self, f: np.ndarray, size) -> tuple[tuple[np.ndarray, np.ndarray], float]:
        """Local step (Theorem 2) at grid ``f`` for an output ``size``: the per-quad
        scalings ``(a, b)`` and the energy of ``f``."""
        return self._local(f, self._target(size))

    def _local(self, f: np.ndarray, target: _Target
               ) -> tuple[tuple[np.ndarray, np.ndarray], float]:
        E1, E2 = self.Px @ f[:, 0], self.Py @ f[:, 1]
        if self.weighted:
            (a, b), gam = protected_step(self.D1, E1, self.D2, E2, target.psi, target.wide,
                                         self.protect, self.keep)
            gam = gam * self.quad_weight
        else:
            a, b = local_step(self.D1, E1, self.D2, E2, target.psi, target.wide)
            gam = gamma_objective(a, b, self.D1, E1, self.D2, E2)
        # sum over edges of |df - diag(a, b) d|^2, expanded per quad (sum |df|^2 = f'Lf,
        # each quad's edges weighted by its quad_weight)
        energy = float(np.einsum("ij,ij->", f, self.L @ f) + gam.sum())
        if target.anchor is not None:  # the fixed borders equal the anchor's: they add 0
            energy += self.temporal_weight * float(self.mass @ ((f - target.anchor) ** 2).sum(1))
        return (a, b), energy

    def global_step(self, scalings: tuple[np.ndarray, np.ndarray], size,
                    anchor: np.ndarray | None = None) -> np.ndarray:
        """Global step: the grid minimising the energy for per-quad ``scalings``, with
        its borders on the output ``size`` (and the temporal term towards ``anchor``)."""
        target = self._target(size, anchor)
        return self._merge(self._global(scalings, target), target)

    def _global(self, scalings: tuple[np.ndarray, np.ndarray], target: _Target) -> np.ndarray:
        """The global step's free coordinates."""
        a, b = scalings
        rhs_x, rhs_y = self._PxT_free @ a - target.rhs_x, self._PyT_free @ b - target.rhs_y
        if target.anchor is not None:  # w M a, of (L + w M) f = P^T g - L_fc fixed + w M a
            fx, fy, w = self.sys_x.free, self.sys_y.free, self.temporal_weight
            rhs_x = rhs_x + w * self.mass[fx] * target.anchor[fx, 0]
            rhs_y = rhs_y + w * self.mass[fy] * target.anchor[fy, 1]
        return np.concatenate(solve_pair(self.sys_x, rhs_x, self.sys_y, rhs_y))

    def _solve_ebd(self, size, target: _Target, start, accelerate, stop, interrupt,
                   measure_last) -> SolveResult:
        def local(u):
            return self._local(self._merge(u, target), target)

        def global_step(scalings):
            return self._global(scalings, target)

        if stop.rule == "relative" and stop.reference_energy == float("-inf"):
            uniform_energy = local(self._split(self.uniform(size)))[1]
            stop = dataclasses.replace(stop, reference_energy=uniform_energy)
        it: IterationResult = iterate(local, global_step, self._split(start), stop, accelerate,
                                      interrupt=interrupt, measure_last=measure_last)
        f = self._merge(it.u, target)
        return SolveResult(f, "ebd", it.iterations, it.converged, it.energies,
                           it.initial_energy, self.corners.foldovers(f), size, it.rejected,
                           extra={"scales": it.state})

    def _global_energy(self, positions: np.ndarray) -> tuple[np.ndarray, float]:
        """Best per-quad isotropic scales and the weighted energy of ``ebd-global``."""
        s = (self._V @ np.concatenate([positions[:, 0], positions[:, 1]])) / self._D
        resid = self.B @ positions - np.repeat(s, 4)[:, None] * self.d_rest
        return s, float(np.sum(np.repeat(self.weights, 4) * np.sum(resid ** 2, axis=1)))

    def _solve_global(self, out_w, out_h) -> SolveResult:
        n = len(self.grid.rest)
        fixed_vals = np.concatenate([self._fixed_x_values(out_w), self._fixed_y_values(out_h)])
        z = self.sys_xy.solve(np.zeros(2 * n), fixed_vals)
        f = np.stack([z[:n], z[n:]], axis=1)
        s, energy = self._global_energy(f)
        _, e0 = self._global_energy(self.uniform((out_w, out_h)))
        return SolveResult(f, "ebd-global", 1, True, [energy], e0, self.corners.foldovers(f),
                           (out_w, out_h), extra={"scales": (s, s)})


def _quad_weights(values: np.ndarray | None, count: int, name: str) -> np.ndarray:
    """Per-quad weights in [0, 1] (zeros for None)."""
    if values is None:
        return np.zeros(count)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (count,):
        raise ValueError(f"one {name} weight per quad is required")
    if not np.all((values >= 0.0) & (values <= 1.0)):  # NaN fails too
        raise ValueError(f"{name} weights must be from 0 to 1")
    return values


def build_resize_solver(saliency_pixels: np.ndarray, cell: float = defaults.CELL,
                        method: str = defaults.RESIZE_METHOD, gamma: float = defaults.GAMMA,
                        beta: float = defaults.BETA, coarse_levels: int | None = None,
                        protect: np.ndarray | None = None, keep: np.ndarray | None = None,
                        amount: float = 1.0) -> ResizeSolver | OSSSolver:
    """Grid, per-quad saliency and solver for an image's per-pixel lambda map.

    For ``ebd`` a pyramid of grids with cells 2x, 4x, ... larger is built
    (``coarse_levels`` of them; by default until the coarsest has about 8 cells
    across its shorter side): each solve starts from the solution one level
    coarser, interpolated, which removes most of the smooth error that plain
    local-global iterations are slow to remove. Every level's cell means come from
    one integral image of the map. ``protect`` and ``keep`` are per-pixel weights in
    [0, 1] (:class:`ResizeSolver` gets each quad's mean); ``amount`` is the finest
    level's (the coarse levels only give it a start). The grids' operators come from
    :func:`grid_operators`, shared with the process's earlier images of this size.
    """
    height, width = saliency_pixels.shape
    check_grid(width, height, cell)
    if coarse_levels is None:
        coarse_levels = 0
        while min(width, height) / (cell * 2 ** (coarse_levels + 1)) >= 8:
            coarse_levels += 1
    if method != "ebd":
        coarse_levels = 0
    operators = [grid_operators(width, height, cell * 2 ** level)
                 for level in range(coarse_levels, -1, -1)]
    grids = [ops.grid for ops in operators]
    lines = [(g.xs, g.ys) for g in grids]
    means = grid_means(saliency_pixels, lines)
    if method == "oss":
        return OSSSolver(grids[-1], means[-1])
    protects, keeps = ([None] * len(grids) if m is None else grid_means(m, lines)
                       for m in (protect, keep))
    solver = None
    for level, grid in enumerate(grids):
        finest = level == len(grids) - 1
        solver = ResizeSolver(grid, means[level], method, gamma, beta, coarse=solver,
                              protect=_clip01(protects[level]), keep=_clip01(keeps[level]),
                              amount=amount if finest else 1.0, operators=operators[level])
    return solver


def _clip01(values: np.ndarray | None) -> np.ndarray | None:
    """Cell means of a [0, 1] map, with float32 rounding clipped back into [0, 1]."""
    return None if values is None else np.clip(values, 0.0, 1.0)
