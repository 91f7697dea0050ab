"""Image-sensitive shape deformation on a triangle mesh (Section 4 of the paper).

Methods:

* ``ebd`` (the default): the paper's energy made well posed. The allowed sets of
  Section 4.1 are chosen by each triangle's saliency rank within the shape, and a
  rigidity term ``mu ||J - R||^2`` (``R`` the nearest rotation) is added, so that
  the minimiser is isolated and detailed parts stay the most rigid
  (docs/deformation.md gives the reasons and the measurements).
* ``ebd-paper``: the paper's exact energy (Section 4.1), local-global from LSCM.
* ``arap``: rigid sets everywhere, iterated to convergence.
* ``arap-imh05``: LSCM, then one rigid local-global iteration [IMH05].
* ``lscm``: as-similar-as-possible, the initialisation.
* ``mls``: rigid moving least squares [SMW06] evaluated at the vertices.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np
import scipy.sparse as sp

from . import defaults
from .deform_local import AllowedSets, project_entries
from .linear import ReducedSystem
from .local_global import StopCriterion, extrapolate, iterate
from .protocol import History, SolveResult
from .trimesh import TriMesh, gradient_operators, triangle_areas

METHODS = ("ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls")

#: Weight ``mu`` of the rigidity term that ``ebd`` adds to the paper's energy.
EBD_RIGIDITY = 0.1
#: A settled solve's largest last move, in mean rest edge lengths, and its last energy
#: decrease as a share of the whole (see :meth:`DeformSolver.default_stop`).
SETTLED_MOVE = 2e-3
SETTLED_DECREASE = 1e-7


def saliency_ranks(saliency: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Each triangle's area-weighted mid-rank in the shape's own saliency, in (0, 1):
    the share of the shape's area less salient than it, plus half its ties."""
    values, inverse = np.unique(saliency, return_inverse=True)
    weight = np.bincount(inverse, weights=area, minlength=len(values))
    below = np.concatenate([[0.0], np.cumsum(weight)[:-1]])
    return (below + 0.5 * weight)[inverse] / weight.sum()


def flipped_triangles(points: np.ndarray, triangles: np.ndarray) -> int:
    """Number of triangles with negative signed area (rest triangles are positive)."""
    return int(np.count_nonzero(triangle_areas(points, triangles) < 0))


def mls_rigid(points: np.ndarray, rest_handles: np.ndarray, target_handles: np.ndarray,
              alpha: float = 1.0) -> np.ndarray:
    """Rigid moving least squares (Schaefer, McPhail, Warren 2006) at ``points``."""
    p, q = np.asarray(rest_handles, float), np.asarray(target_handles, float)
    if len(p) == 0:
        return points.copy()
    if len(p) == 1:
        return points + (q[0] - p[0])
    v = points[:, None, :]
    d2 = np.sum((v - p[None]) ** 2, axis=2)
    exact = d2 <= 1e-18
    with np.errstate(divide="ignore"):
        w = 1.0 / np.maximum(d2, 1e-300) ** alpha
    pc = p[:, 0] + 1j * p[:, 1]
    qc = q[:, 0] + 1j * q[:, 1]
    vc = points[:, 0] + 1j * points[:, 1]
    wsum = w.sum(axis=1)
    p_star = (w * pc).sum(axis=1) / wsum
    q_star = (w * qc).sum(axis=1) / wsum
    mu = (w * (qc[None] - q_star[:, None]) * np.conj(pc[None] - p_star[:, None])).sum(axis=1)
    rot = np.where(np.abs(mu) > 0, mu / np.where(np.abs(mu) > 0, np.abs(mu), 1.0), 1.0)
    out = rot * (vc - p_star) + q_star
    res = np.stack([out.real, out.imag], axis=1)
    hit = exact.any(axis=1)
    res[hit] = q[exact[hit].argmax(axis=1)]
    return res


class DeformSolver:
    """Precomputed deformation problem for one mesh, handle set, saliency and method.

    The cotangent system and the LSCM system, each with the handle rows
    eliminated, are factored here once; :meth:`solve` takes new handle targets
    (a drag event) and changes only right-hand sides.
    """

    def __init__(self, mesh: TriMesh, saliency: np.ndarray | None = None, method: str = "ebd",
                 lambda_s: float = defaults.LAMBDA_S, lambda_r: float = defaults.LAMBDA_R,
                 eta: float = defaults.ETA):
        if method not in METHODS:
            raise ValueError(f"unknown deformation method {method!r} "
                             f"(choose from {', '.join(METHODS)})")
        if not 0 < lambda_s < lambda_r <= 1:
            raise ValueError("need 0 < lambda_s < lambda_r <= 1")
        if not eta > 0:
            raise ValueError("eta must be positive")
        t0 = time.perf_counter()
        self.mesh, self.method = mesh, method
        self.rest, self.triangles = mesh.points, mesh.triangles
        self.lambda_s, self.lambda_r, self.eta = float(lambda_s), float(lambda_r), float(eta)
        n_t = len(mesh.triangles)
        sal = np.zeros(n_t) if saliency is None else np.clip(np.asarray(saliency, float), 0, 1)
        if sal.shape != (n_t,):
            raise ValueError("one saliency value per triangle is required")
        self.saliency = sal
        self.handles = np.asarray(mesh.handles, dtype=np.int64)
        n = len(mesh.points)
        self.area = mesh.areas()
        # the sets each method uses: rigid is lambda >= lambda_r everywhere; ebd ranks
        # the saliency within the shape and adds a rigidity term
        self.set_lambda = {"ebd": saliency_ranks(sal, self.area), "ebd-paper": sal}.get(
            method, np.ones(n_t))
        self.rigidity = EBD_RIGIDITY if method == "ebd" else 0.0
        self.Dx, self.Dy = gradient_operators(mesh.points, mesh.triangles)
        A = sp.diags(self.area)
        self.DxT_A, self.DyT_A = (self.Dx.T @ A).tocsr(), (self.Dy.T @ A).tocsr()
        self.L = (self.DxT_A @ self.Dx + self.DyT_A @ self.Dy).tocsr()
        edges = np.linalg.norm(mesh.points[mesh.triangles] -
                               mesh.points[np.roll(mesh.triangles, 1, axis=1)], axis=2)
        self.edge_length = float(edges.mean())
        self.system = ReducedSystem(self.L, self.handles) if len(self.handles) else None
        self._sets = AllowedSets.from_saliency(self.set_lambda, self.lambda_s, self.lambda_r,
                                               self.eta)
        self._D = sp.vstack([self.Dx, self.Dy]).tocsr()
        if self.system is not None:
            self._DT_A_free = sp.hstack([self.DxT_A, self.DyT_A]).tocsr()[self.system.free]
        self.lscm_system = None
        if len(self.handles) >= 2 and method != "mls":
            M1 = sp.hstack([self.Dx, -self.Dy])
            M2 = sp.hstack([self.Dy, self.Dx])
            Q = (M1.T @ A @ M1 + M2.T @ A @ M2).tocsr()
            self.lscm_system = ReducedSystem(Q, np.concatenate([self.handles, n + self.handles]))
            # LSCM is linear in the targets: one column per handle coordinate
            sys_l = self.lscm_system
            k = len(sys_l.fixed)
            basis = np.zeros((2 * n, k))
            basis[sys_l.free] = sys_l.solve_free(-(sys_l.L_fc @ np.eye(k)))
            basis[sys_l.fixed, np.arange(k)] = 1.0
            self._lscm_basis = basis
        self.precompute_time = time.perf_counter() - t0

    # --- pieces ---------------------------------------------------------------
    def local(self, f: np.ndarray) -> tuple[tuple[np.ndarray, ...], float]:
        """Local step at vertices ``f``: the global step's per-triangle targets as entries
        ``(a, b, c, d)`` of ``[[a, b], [c, d]]``, and the energy of ``f``."""
        g = self._D @ f  # rows: d f / dx of every triangle, then d f / dy
        n_t = len(self.area)
        gx, gy = g[:n_t], g[n_t:]
        entries, dist2 = project_entries(gx[:, 0], gy[:, 0], gx[:, 1], gy[:, 1], self._sets,
                                         self.rigidity)
        return entries, float(self.area @ dist2)

    def global_step(self, entries: tuple[np.ndarray, ...], targets: np.ndarray) -> np.ndarray:
        """Global step: the vertices minimising ``sum A ||J - G||^2`` for the per-triangle
        targets ``G`` given by their ``entries``, with the handles at ``targets``."""
        a, b, c, d = entries
        g = np.stack([np.concatenate([a, b]), np.concatenate([c, d])], axis=1)
        f = np.empty_like(self.rest)
        f[self.system.free] = self.system.solve_free(self._DT_A_free @ g
                                                     - self.system.L_fc @ targets)
        f[self.handles] = targets
        return f

    def lscm(self, targets: np.ndarray) -> np.ndarray:
        """Least-squares conformal map under the handle constraints.

        With one handle it is that handle's translation, with none the identity.
        """
        rest = self.rest
        if len(self.handles) == 0:
            return rest.copy()
        if len(self.handles) == 1:
            return rest + (targets[0] - rest[self.handles[0]])
        n = len(rest)
        z = self._lscm_basis @ np.concatenate([targets[:, 0], targets[:, 1]])
        return np.stack([z[:n], z[n:]], axis=1)

    def predict(self, history: History, targets: np.ndarray) -> np.ndarray | None:
        """A warm start for ``targets`` from the last ``[(targets, vertices), ...]`` of a
        drag: the last two extrapolated along the handles' motion, else the last one
        (None without history)."""
        if not history:
            return None
        guess = extrapolate(history, targets)
        return history[-1][1] if guess is None else guess[0]

    def default_stop(self, targets: np.ndarray | None = None) -> StopCriterion:
        """Scale-independent rule, relative to the mean rest edge length (the same for
        any ``targets``).

        Well-posed energies (``ebd``, ``arap``) are solved to their minimum: moves under
        0.2% of an edge and a last decrease under 1e-7 of the whole, which measured
        within 0.03 px and 4e-7 (relative energy) of 20,000 further plain iterations.
        The paper's energy has flat valleys where no such rule can tell how far the
        minimum is: it stops at moves under 2% and a last decrease under 1e-4.
        """
        if self.method == "ebd-paper":
            return StopCriterion("relative", 2e-2, self.edge_length, 200, 1e-4)
        return StopCriterion("relative", SETTLED_MOVE, self.edge_length, 2000, SETTLED_DECREASE)

    # --- solving ----------------------------------------------------------------
    def solve(self, targets, start: np.ndarray | None = None, *,
              stop: StopCriterion | None = None, max_iterations: int | None = None,
              accelerate: bool = True, interrupt: Callable[[], bool] | None = None,
              measure_last: bool = True) -> SolveResult:
        """Deform with the handles at ``targets`` (H, 2), from ``start`` (LSCM when None).

        ``interrupt`` and ``measure_last`` are :func:`ebd.solver.local_global.iterate`'s.
        """
        t0 = time.perf_counter()
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        if len(targets) != len(self.handles):
            raise ValueError(f"{len(targets)} targets for {len(self.handles)} handles")
        if not np.isfinite(targets).all():
            raise ValueError("handle targets must be finite")
        stop = stop or self.default_stop()
        if max_iterations is not None:
            stop = dataclasses.replace(stop, max_iterations=max_iterations)
        if self.method == "mls":
            f = mls_rigid(self.rest, self.rest[self.handles], targets)
            res = self._result(f, 0, True, [], float("nan"))
        elif self.method == "lscm" or self.system is None:
            f = self.lscm(targets) if start is None or self.method == "lscm" else start.copy()
            if len(self.handles):
                f[self.handles] = targets
            _, e = self.local(f)
            res = self._result(f, 0, True, [e], e)
        else:
            res = self._iterate(targets, start, stop, accelerate, interrupt, measure_last)
        res.solve_time = time.perf_counter() - t0
        return res

    def _iterate(self, targets, start, stop, accelerate, interrupt, measure_last) -> SolveResult:
        """Local-global iterations with the handles at ``targets``."""
        if self.method == "arap-imh05":
            stop = StopCriterion("paper", 0.0, 1.0, 1)
            accelerate = False
        if start is not None and stop.rule == "relative" and stop.reference_energy == -np.inf:
            # measure the decrease from the LSCM start, as for a cold solve
            stop = dataclasses.replace(stop, reference_energy=self.local(self.lscm(targets))[1])
        u0 = (self.lscm(targets) if start is None else np.asarray(start, np.float64))
        free = self.system.free

        def vertices(u: np.ndarray) -> np.ndarray:
            f = np.empty_like(self.rest)
            f[free] = u.reshape(-1, 2)
            f[self.handles] = targets
            return f

        it = iterate(lambda u: self.local(vertices(u)),
                     lambda entries: self.global_step(entries, targets)[free].ravel(),
                     u0[free].ravel(), stop, accelerate, interrupt=interrupt,
                     measure_last=measure_last)
        return self._result(vertices(it.u), it.iterations, it.converged, it.energies,
                            it.initial_energy, it.rejected)

    def _result(self, f: np.ndarray, iterations: int, converged: bool, energies: list[float],
                initial_energy: float, rejected: int = 0) -> SolveResult:
        return SolveResult(f, self.method, iterations, converged, energies, initial_energy,
                           flipped_triangles(f, self.triangles), rejected=rejected)
