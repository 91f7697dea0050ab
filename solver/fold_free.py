"""Fold-free settling: where a settled map folds, untangle it, then refine it without folds.

Two stages over the free vertices, the fixed ones (handles, angled handles' one-rings)
held exactly:

1. **Untangling** (Garanzha, Kaporin, Kudryavtseva, Protais, Ray, Sokolov: "Foldover-free
   maps in 50 lines of code", 2021): the energy ``sum A ((1 - theta) |J|^2 + theta (det^2 +
   1)) / chi(det, eps)`` with ``chi(D, eps) = (D + sqrt(eps^2 + D^2)) / 2``, minimised for
   a decreasing ``eps`` from the folding map, until no triangle is flipped.
2. **Refinement**: the method's own energy plus a barrier ``w sum A (s / det - 1)^2`` on the
   triangles with ``det < s`` (zero elsewhere, so the picture only changes near the folds),
   minimised by Newton steps that never cross a flip (the largest flip-free step of
   Smith and Schaefer 2015).

The untangling uses L-BFGS preconditioned by the mesh's factored cotangent system; the
refinement, projected Newton on the energy's analytic Hessian. Everything is a
deterministic function of the folding map it starts from.

Where a pin's turn folds a map that untangling cannot unfold, :func:`swirl` gives another
start: the map with the pins unturned, twisted about each pin by its angle. Where that
folds too, or no pin turns, :func:`continue_from_rest` reaches one along a path from the
rest mesh that never folds.
"""
from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.sparse as sp

from .linear import Factor
from .pin_angles import screen_rotate

#: Garanzha et al.'s weight of the area term against the shape term.
UNTANGLE_THETA = 1.0 / 128.0
#: The untangling's outer (``eps``) steps, L-BFGS iterations in each, and in all: past
#: them no fold-free map is taken to reach the handles.
UNTANGLE_ROUNDS = 40
UNTANGLE_ITERATIONS = 100
UNTANGLE_WORK = 600
#: The untangling's iterations in all on a part of the mesh, before a larger part is tried
#: (where one was found on the benchmark's gestures, it took 2-21).
PART_UNTANGLE_WORK = 30
#: The barrier's threshold ``s`` on ``det J`` and its weight ``w`` against the energy.
BARRIER_DET = 0.1
BARRIER_WEIGHT = 1.0
#: The refinement stops when no vertex moved more than this many mean rest edge lengths
#: and the last decrease is under ``REFINE_DECREASE`` of the whole, or after
#: ``REFINE_ITERATIONS`` iterations (unconverged, fold-free).
REFINE_MOVE = 1e-3
REFINE_DECREASE = 1e-8
REFINE_ITERATIONS = 400
#: The refinement's Newton system is damped by this many times the cotangent system (the
#: energy is flat inside a triangle's allowed set).
REFINE_DAMPING = 1e-3
#: Past iterations L-BFGS keeps.
MEMORY = 8
#: The continuation from the rest mesh (:func:`continue_from_rest`): at most this many
#: tries of a step along the fixed vertices' path, the refinement's iterations after each
#: step taken; it gives up where a step would be under ``CONTINUE_LEAST`` of the path, or
#: the last ``CONTINUE_WINDOW`` tries went less than ``CONTINUE_PROGRESS`` of the way that
#: was left (on the twisted ellipse at 1,703-7,568 vertices: 66-87 tries, steps of at
#: least 0.01; on a ring of 24 handles turned inside 24 held ones, 308 tries).
CONTINUE_STEPS = 500
CONTINUE_REFINE = 5
CONTINUE_LEAST = 1e-4
CONTINUE_WINDOW = 50
CONTINUE_PROGRESS = 0.05
#: Each step moves the fixed vertices at most this fraction of the way to the first flip.
CONTINUE_REACH = 0.5


def chi(d: np.ndarray, eps: float) -> np.ndarray:
    """Garanzha et al.'s regularised ``max(d, 0)``: ``(d + sqrt(eps^2 + d^2)) / 2``,
    computed without cancellation for negative ``d``."""
    r = np.sqrt(eps * eps + d * d)
    return np.where(d >= 0, 0.5 * (d + r), 0.5 * eps * eps / np.maximum(r - d, 1e-300))


def untangling_energy(a, b, c, d, eps: float, theta: float = UNTANGLE_THETA):
    """Per triangle, the untangling energy of ``J = [[a, b], [c, d]]`` and its derivatives
    by ``(a, b, c, d)``."""
    det = a * d - b * c
    ch = chi(det, eps)
    dch = ch / np.sqrt(eps * eps + det * det)  # d chi / d det
    norm = a * a + b * b + c * c + d * d
    num = (1 - theta) * norm + theta * (det * det + 1)
    e = num / ch
    # d e / d det, and d e / d J = (2 (1 - theta) J + g_det cof J) / chi
    g_det = 2 * theta * det / ch - num * dch / (ch * ch)
    k = 2 * (1 - theta) / ch
    return e, (k * a + g_det * d, k * b - g_det * c, k * c - g_det * b, k * d + g_det * a)


def barrier(det: np.ndarray, s: float = BARRIER_DET):
    """``(s / det - 1)^2`` where ``0 < det < s`` (0 above, inf at or below 0) and its first
    and second derivatives by ``det``."""
    low = det < s
    safe = np.where(det > 0, det, 1.0)
    q = np.where(low, s / safe - 1, 0.0)
    e = np.where(det > 0, q * q, np.inf)
    first = np.where(low, -2 * q * s / (safe * safe), 0.0)
    second = np.where(low, 2 * s * (3 * s - 2 * safe) / safe ** 4, 0.0)
    return e, first, second


def barrier_hessians(a, b, c, d, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The barrier's Hessians (T, 4, 4) by ``(a, b, c, d)``, each made positive
    semi-definite (its negative eigenvalues set to 0), from its derivatives by ``det``."""
    grad = np.stack([d, -c, -b, a], axis=1)
    H = second[:, None, None] * grad[:, :, None] * grad[:, None, :]
    H[:, 0, 3] += first
    H[:, 3, 0] += first
    H[:, 1, 2] -= first
    H[:, 2, 1] -= first
    w, v = np.linalg.eigh(H)
    return np.einsum("tij,tj,tkj->tik", v, np.maximum(w, 0.0), v)


def largest_flip_free_step(f: np.ndarray, p: np.ndarray, triangles: np.ndarray) -> float:
    """The smallest ``t > 0`` at which a triangle of vertices ``f + t p`` has zero area
    (inf where none does): Smith and Schaefer's bound on a step that folds nothing."""
    i, j, k = triangles.T
    e1, e2, d1, d2 = f[j] - f[i], f[k] - f[i], p[j] - p[i], p[k] - p[i]

    def cross(u, v):
        return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

    qa, qb, qc = cross(d1, d2), cross(e1, d2) + cross(d1, e2), cross(e1, e2)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = qb * qb - 4 * qa * qc
        root = np.sqrt(np.maximum(disc, 0))
        # the two roots in a stable form; a linear one where qa vanishes
        q = -0.5 * (qb + np.copysign(root, qb))
        t1, t2 = q / qa, qc / q
        lin = -qc / qb
    ts = np.stack([np.where(np.abs(qa) > 1e-300, t1, lin),
                   np.where(np.abs(qa) > 1e-300, t2, lin)], axis=1)
    ts[(disc < 0)[:, None] & (np.abs(qa) > 1e-300)[:, None] | ~np.isfinite(ts) | (ts <= 0)] = np.inf
    return float(ts.min(initial=np.inf))


def swirl(vertices: np.ndarray, center: np.ndarray, degrees: float, inner: float,
          outer: float) -> np.ndarray:
    """``vertices`` (N, 2) turned about ``center`` by ``degrees`` (counter-clockwise on
    screen) within ``inner`` of it, not at all past ``outer``, and by a cosine ramp of the
    distance in between: a twist whose continuous map keeps every area (in polar
    coordinates it only shears the angle by the radius), so it turns a pin without a fold."""
    offset = vertices - center
    r = np.hypot(offset[:, 0], offset[:, 1])
    ramp = np.clip((r - inner) / (outer - inner), 0.0, 1.0)
    turned = center + screen_rotate(offset, degrees * 0.5 * (1.0 + np.cos(np.pi * ramp)))
    return np.where((ramp < 1.0)[:, None], turned, vertices)


@dataclass
class Outcome:
    """How a fold-free stage went."""

    u: np.ndarray
    iterations: int
    converged: bool
    interrupted: bool = False


class FoldFreeProblem:
    """The free vertices' part of a mesh map, with its fixed vertices held at ``held``.

    ``Dx``, ``Dy`` are the rest mesh's gradient operators (T, N), ``area`` its triangle
    areas, ``precondition`` solves the free vertices' cotangent system for (F, 2)
    right-hand sides.
    """

    def __init__(self, Dx: sp.csr_matrix, Dy: sp.csr_matrix, area: np.ndarray,
                 triangles: np.ndarray, free: np.ndarray, fixed: np.ndarray, held: np.ndarray,
                 precondition: Callable[[np.ndarray], np.ndarray], edge_length: float):
        self.area, self.triangles, self.free, self.fixed = area, triangles, free, fixed
        self.held = held
        self.precondition, self.edge_length = precondition, edge_length
        self.n = Dx.shape[1]
        self._Dx, self._Dy = Dx[:, free].tocsr(), Dy[:, free].tocsr()
        self._DxT, self._DyT = self._Dx.T.tocsr(), self._Dy.T.tocsr()
        # the fixed vertices' constant part of every Jacobian
        self._Dx_fixed, self._Dy_fixed = Dx[:, fixed].tocsr(), Dy[:, fixed].tocsr()
        self._Jx, self._Jy = self._Dx_fixed @ held, self._Dy_fixed @ held
        self._operators = Dx, Dy
        self._newton: list[NewtonSystem] = []  # built at its first use, shared by copies

    def newton_system(self) -> "NewtonSystem":
        """The free coordinates' :class:`NewtonSystem`, the same for every
        :meth:`with_held` copy."""
        if not self._newton:
            self._newton.append(NewtonSystem(*self._operators, self.triangles, self.free))
        return self._newton[0]

    def with_held(self, held: np.ndarray) -> "FoldFreeProblem":
        """The same problem with the fixed vertices held at ``held`` instead."""
        out = copy.copy(self)
        out.held = held
        out._Jx, out._Jy = self._Dx_fixed @ held, self._Dy_fixed @ held
        return out

    def vertices(self, u: np.ndarray) -> np.ndarray:
        """All vertices (N, 2) for the free ones ``u`` (F, 2)."""
        f = np.empty((self.n, 2))
        f[self.free], f[self.fixed] = u, self.held
        return f

    def jacobians(self, u: np.ndarray):
        """The entries ``(a, b, c, d)`` of every triangle's ``[[a, b], [c, d]]``."""
        gx, gy = self._Dx @ u + self._Jx, self._Dy @ u + self._Jy
        return gx[:, 0], gy[:, 0], gx[:, 1], gy[:, 1]

    def pull_back(self, da, db, dc, dd) -> np.ndarray:
        """The gradient (F, 2) of ``sum A e`` from the derivatives of ``e`` by the entries."""
        A = self.area
        return np.stack([self._DxT @ (A * da) + self._DyT @ (A * db),
                         self._DxT @ (A * dc) + self._DyT @ (A * dd)], axis=1)

    def flip_free_step(self, u: np.ndarray, p: np.ndarray) -> float:
        """:func:`largest_flip_free_step` of the free vertices' direction ``p``."""
        full = np.zeros((self.n, 2))
        full[self.free] = p
        return largest_flip_free_step(self.vertices(u), full, self.triangles)


class NewtonSystem:
    """The free coordinates' Hessian ``K^T W K`` (2F, 2F) for per-triangle weights ``W``
    (T, 4, 4) by ``(a, b, c, d)``, assembled into one sparsity pattern and factored by
    QDLDL, whose ordering and symbolic factorisation are kept from one set of weights to
    the next."""

    def __init__(self, Dx: sp.spmatrix, Dy: sp.spmatrix, triangles: np.ndarray,
                 free: np.ndarray):
        rows = np.arange(len(triangles))
        # (T, 3): each corner's coefficient
        dx, dy = (np.stack([np.asarray(D.tocsr()[rows, corner]).ravel()
                            for corner in triangles.T], axis=1) for D in (Dx, Dy))
        zero = np.zeros_like(dx)
        # (T, 4, 6): the entries (a, b, c, d) from the corners' (x, x, x, y, y, y)
        self._B = np.stack([np.concatenate(p, 1) for p in
                            ((dx, zero), (dy, zero), (zero, dx), (zero, dy))], axis=1)
        slot = np.full(Dx.shape[1], -1)
        slot[free] = np.arange(len(free))
        corner = slot[triangles]
        self.f = f = len(free)
        index = np.concatenate([corner, np.where(corner >= 0, corner + f, -1)], axis=1)
        r, c = np.broadcast_arrays(index[:, :, None], index[:, None, :])
        self._kept = (r >= 0) & (c >= 0) & (r <= c)  # (T, 6, 6): the upper triangle's
        n = 2 * f
        keys = c[self._kept].astype(np.int64) * n + r[self._kept]  # column-major
        unique, self._place = np.unique(keys, return_inverse=True)
        self._rows, cols = unique % n, unique // n
        self._indptr = np.searchsorted(cols, np.arange(n + 1))
        self._n, self._solver = n, None

    def solver(self, weights: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """Solves (F, 2) right-hand sides with the Hessian of ``weights``, until the next
        call (which refactors the same QDLDL object)."""
        local = self._B.transpose(0, 2, 1) @ (weights @ self._B)
        data = np.bincount(self._place, local[self._kept], len(self._rows))
        H = sp.csc_matrix((data, self._rows, self._indptr), shape=(self._n, self._n))
        if self._solver is None:
            self._solver = qdldl.Solver(H, upper=True)
        else:
            self._solver.update(H, upper=True)
        z_solver, f = self._solver, self.f

        def solve(rhs: np.ndarray) -> np.ndarray:
            z = z_solver.solve(np.concatenate([rhs[:, 0], rhs[:, 1]]))
            return np.stack([z[:f], z[f:]], axis=1)
        return solve


def lbfgs(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], u0: np.ndarray,
          problem: FoldFreeProblem, max_iterations: int, move_tol: float, decrease_tol: float,
          keep_orientation: bool = False, interrupt: Callable[[], bool] | None = None,
          stop_when: Callable[[np.ndarray], bool] | None = None,
          preconditioner_at: Callable[[np.ndarray], Callable] | None = None,
          memory: int = MEMORY) -> Outcome:
    """Minimise ``fun`` (energy and gradient of (F, 2) free vertices) from ``u0`` by L-BFGS
    with the cotangent system as its initial inverse Hessian (or, with
    ``preconditioner_at``, the solver it gives at each iterate, unscaled) and a backtracking
    (Armijo) line search; with ``keep_orientation``, steps stay below the largest flip-free
    one. It keeps ``memory`` past iterations: with none, and a Hessian's solver as the
    preconditioner, each step is Newton's.

    Stops when no vertex moved more than ``move_tol`` and the last decrease is at most
    ``decrease_tol`` of the whole, when ``stop_when(u)``, or after ``max_iterations``.
    """
    u = np.array(u0, dtype=np.float64)
    e, g = fun(u)
    e0 = e
    s_list: list[np.ndarray] = []
    y_list: list[np.ndarray] = []
    gamma = 0.5
    for k in range(1, max_iterations + 1):
        if interrupt is not None and interrupt():
            return Outcome(u, k - 1, False, True)
        precondition = problem.precondition
        if preconditioner_at is not None:
            precondition, gamma = preconditioner_at(u), 1.0
        # two-loop recursion, the preconditioner in the middle
        q = g.copy()
        alphas = []
        for s, y in zip(reversed(s_list), reversed(y_list)):
            rho = 1.0 / np.vdot(y, s)
            alpha = rho * np.vdot(s, q)
            q -= alpha * y
            alphas.append((rho, alpha))
        r = gamma * precondition(q)
        for (s, y), (rho, alpha) in zip(zip(s_list, y_list), reversed(alphas)):
            r += (alpha - rho * np.vdot(y, r)) * s
        p = -r
        slope = float(np.vdot(g, p))
        if not slope < 0:  # not a descent direction: restart from the preconditioned gradient
            s_list.clear()
            y_list.clear()
            p = -gamma * precondition(g)
            slope = float(np.vdot(g, p))
            if not slope < 0:
                return Outcome(u, k - 1, True)
        t = 1.0
        if keep_orientation:
            t = min(1.0, 0.9 * problem.flip_free_step(u, p))
        for _ in range(60):
            u_new = u + t * p
            e_new, g_new = fun(u_new)
            if e_new <= e + 1e-4 * t * slope:
                break
            t *= 0.5
        else:
            return Outcome(u, k - 1, True)  # no decrease along a descent direction: done
        s, y = u_new - u, g_new - g
        move = float(np.abs(s).max(initial=0.0))
        decrease = e - e_new
        u, e, g = u_new, e_new, g_new
        sy = float(np.vdot(s, y))
        if sy > 1e-12 * float(np.vdot(y, y)):
            s_list.append(s)
            y_list.append(y)
            if len(s_list) > memory:
                s_list.pop(0)
                y_list.pop(0)
            if preconditioner_at is None:
                gamma = sy / float(np.vdot(y, precondition(y)))
        if stop_when is not None and stop_when(u):
            return Outcome(u, k, True)
        if move <= move_tol and decrease <= decrease_tol * max(e0 - e, 0.0):
            return Outcome(u, k, True)
    return Outcome(u, max_iterations, False)


def untangle(problem: FoldFreeProblem, u0: np.ndarray,
             interrupt: Callable[[], bool] | None = None, work: int = UNTANGLE_WORK
             ) -> Outcome:
    """Garanzha et al.'s untangling from ``u0``: rounds of L-BFGS on the untangling energy,
    ``eps`` lowered after each as in their paper, until no triangle is flipped (converged)
    or the rounds or ``work`` iterations in all run out."""
    u = np.array(u0, dtype=np.float64)

    def det_of(v):
        a, b, c, d = problem.jacobians(v)
        return a * d - b * c

    mindet = float(det_of(u).min())
    if mindet > 0:
        return Outcome(u, 0, True)
    eps = float(np.sqrt(1e-12 + 0.04 * min(mindet, 0.0) ** 2))
    total = problem.area.sum()

    def energy(v, eps_now):
        e, de = untangling_energy(*problem.jacobians(v), eps_now)
        return float(problem.area @ e) / total, problem.pull_back(*de) / total

    iterations = 0
    e_prev = energy(u, eps)[0]
    for _ in range(UNTANGLE_ROUNDS):
        budget = min(UNTANGLE_ITERATIONS, work - iterations)
        if budget <= 0:
            break
        out = lbfgs(lambda v, eps_now=eps: energy(v, eps_now), u, problem, budget,
                    1e-3 * problem.edge_length, 1e-6, interrupt=interrupt,
                    stop_when=lambda v: bool(det_of(v).min() > 0))
        u, iterations = out.u, iterations + out.iterations
        if out.interrupted:
            return Outcome(u, iterations, False, True)
        mindet = float(det_of(u).min())
        if mindet > 0:
            return Outcome(u, iterations, True)
        e_now = energy(u, eps)[0]
        sigma = max(1.0 - e_now / e_prev, 0.1)
        mu = (1 - sigma) * float(chi(np.array(mindet), eps))
        eps = 2 * np.sqrt(mu * (mu - mindet)) if mindet < mu else 1e-10
        e_prev = energy(u, eps)[0]
    return Outcome(u, iterations, False)


def refine(problem: FoldFreeProblem, u0: np.ndarray,
           energy: Callable[[tuple[np.ndarray, ...]], tuple[np.ndarray, tuple[np.ndarray, ...]]],
           hessians: Callable[[tuple[np.ndarray, ...]], np.ndarray],
           interrupt: Callable[[], bool] | None = None,
           max_iterations: int = REFINE_ITERATIONS) -> Outcome:
    """Minimise ``sum A (energy(J) + w barrier(det J))`` from the fold-free ``u0`` without
    ever folding, for at most ``max_iterations``; ``energy`` gives per triangle the energy
    and its derivatives by the entries of ``J``, ``hessians`` its Hessians by them (positive
    semi-definite). Projected Newton: each step solves the sum of the triangles' Hessians
    (the barrier's too, made positive semi-definite), damped by ``REFINE_DAMPING`` times
    the cotangent system, and stays below the largest flip-free step, with a backtracking
    (Armijo) line search. Stops as :func:`lbfgs` does."""
    if not len(problem.free):
        return Outcome(np.array(u0, dtype=np.float64), 0, True)
    total = problem.area.sum()

    def fun(v):
        a, b, c, d = problem.jacobians(v)
        e, (da, db, dc, dd) = energy((a, b, c, d))
        bar, first, _ = barrier(a * d - b * c)
        e = e + BARRIER_WEIGHT * bar
        first = BARRIER_WEIGHT * first
        grad = problem.pull_back(da + first * d, db - first * c, dc - first * b, dd + first * a)
        return float(problem.area @ e) / total, grad / total

    system = problem.newton_system()

    def newton_solver(v):
        a, b, c, d = J = problem.jacobians(v)
        det = a * d - b * c
        active = np.flatnonzero(det < BARRIER_DET)
        _, first, second = barrier(det[active])
        H = hessians(J)
        H[active] += BARRIER_WEIGHT * barrier_hessians(a[active], b[active], c[active],
                                                       d[active], first, second)
        H[:, np.arange(4), np.arange(4)] += REFINE_DAMPING
        return system.solver(H * (problem.area / total)[:, None, None])

    return lbfgs(fun, u0, problem, max_iterations, REFINE_MOVE * problem.edge_length,
                 REFINE_DECREASE, keep_orientation=True, interrupt=interrupt,
                 preconditioner_at=newton_solver, memory=0)


def biharmonic_matrix(L: sp.spmatrix, area: np.ndarray, triangles: np.ndarray
                      ) -> sp.csr_matrix:
    """The biharmonic energy's matrix ``L M^-1 L`` (``L`` the cotangent system, ``M`` the
    lumped vertex areas: a third of each triangle's ``area``)."""
    mass = np.bincount(triangles.ravel(), np.repeat(area / 3.0, 3), L.shape[0])
    return (L @ sp.diags(1.0 / mass) @ L).tocsr()


def biharmonic_extension(B: sp.csr_matrix, free: np.ndarray, fixed: np.ndarray
                         ) -> Callable[[np.ndarray], np.ndarray]:
    """For a move (K, 2) of the ``fixed`` vertices, the ``free`` vertices' move (F, 2) of
    least biharmonic energy ``u^T B u`` (:func:`biharmonic_matrix`): smooth even at a
    single moved vertex, where the harmonic one bends sharply."""
    rows = B[free]
    factor = Factor(rows[:, free], "the free vertices' biharmonic system")
    coupling = rows[:, fixed].tocsr()

    def extend(move: np.ndarray) -> np.ndarray:
        b = -(coupling @ move)
        return np.stack([factor.solve(np.ascontiguousarray(c)) for c in b.T], axis=1)
    return extend


def continue_from_rest(problem: FoldFreeProblem, rest: np.ndarray,
                       held_at: Callable[[float], np.ndarray],
                       extensions: Sequence[Callable[[np.ndarray], np.ndarray]],
                       energy: Callable[[tuple[np.ndarray, ...]],
                                        tuple[np.ndarray, tuple[np.ndarray, ...]]],
                       hessians: Callable[[tuple[np.ndarray, ...]], np.ndarray],
                       interrupt: Callable[[], bool] | None = None
                       ) -> Outcome:
    """A fold-free map with the fixed vertices at ``held_at(1)``, reached from the rest
    mesh (``rest``, (N, 2)) along their path ``held_at(t)``, t from 0 to 1, without ever
    folding. Each step moves the fixed vertices along the path and the free ones by one
    of the ``extensions`` of their move (smooth extensions to the free vertices, (F, 2)):
    the one that goes farthest before a flip (the first of equals), no more than
    :data:`CONTINUE_REACH` of the way to that flip; then the map is refined
    (:func:`refine`, :data:`CONTINUE_REFINE` iterations) with them held there, which makes
    room for the next step. Unconverged where the tries run out (:data:`CONTINUE_STEPS`),
    a step shrinks below :data:`CONTINUE_LEAST` of the path, or the path stalls
    (:data:`CONTINUE_WINDOW`). A function of its arguments alone."""
    u, now = rest[problem.free].copy(), rest[problem.fixed].copy()
    held_now = problem.with_held(now)  # the problem with the fixed vertices where they are
    t, dt, iterations = 0.0, 1.0, 0
    reached = [0.0]  # t before each try
    for _ in range(CONTINUE_STEPS):
        if interrupt is not None and interrupt():
            return Outcome(u, iterations, False, True)
        before = reached[max(len(reached) - CONTINUE_WINDOW, 0)]
        if len(reached) > CONTINUE_WINDOW and t - before < CONTINUE_PROGRESS * (1.0 - before):
            return Outcome(u, iterations, False)  # stalled
        reached.append(t)
        t_next = min(1.0, t + dt)
        target = held_at(t_next)
        move = target - now
        f = held_now.vertices(u)
        bound, full = -1.0, None
        for extend in extensions:
            candidate = np.zeros_like(rest)
            candidate[problem.fixed], candidate[problem.free] = move, extend(move)
            reach = largest_flip_free_step(f, candidate, problem.triangles)
            if reach > bound:
                bound, full = reach, candidate
        if bound * CONTINUE_REACH < 1.0:  # too far: a step the bound allows, nearly
            dt = (t_next - t) * 0.9 * bound * CONTINUE_REACH
            if dt < CONTINUE_LEAST:
                return Outcome(u, iterations, False)
            continue
        u, now, t = u + full[problem.free], target, t_next
        held_now = problem.with_held(now)
        out = refine(held_now, u, energy, hessians, interrupt, CONTINUE_REFINE)
        u, iterations = out.u, iterations + out.iterations
        if out.interrupted:
            return Outcome(u, iterations, False, True)
        if t >= 1.0:
            return Outcome(u, iterations, True)
        dt *= 1.5
    return Outcome(u, iterations, False)
