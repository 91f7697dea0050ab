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

A handle may carry an angle (Puppet Warp's fixed pin rotation): the triangles around its
vertex then turn by it, rigidly (:meth:`DeformSolver.with_angles`). ``lscm`` and ``mls``
have no local step and ignore angles (:attr:`DeformSolver.honours_angles`).
"""
from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from . import defaults
from .deform_local import AllowedSets, project_entries
from .fold_free import FoldFreeProblem, refine, untangle
from .limits import MAX_SCHUR_ENTRIES
from .linear import ReducedSystem, RefixedSystem, factor, schur_size
from .local_global import StopCriterion, extrapolate, iterate
from .protocol import History, SolveResult
from .trimesh import TriMesh, gradient_operators, triangle_areas, triangulate

METHODS = ("ebd", "ebd-fold-free", "ebd-paper", "arap", "arap-imh05", "lscm", "mls")

#: Weight ``mu`` of the rigidity term that ``ebd`` adds to the paper's energy.
EBD_RIGIDITY = 0.1
#: A settled solve's largest last move, in mean rest edge lengths, and its last energy
#: decrease as a share of the whole (see :meth:`DeformSolver.default_stop`).
SETTLED_MOVE = 2e-3
SETTLED_DECREASE = 1e-7
#: The methods whose definition starts from the exact LSCM of the mesh (the others are
#: solved to their isolated minimum, and start from a coarse mesh's LSCM).
EXACT_START_METHODS = ("lscm", "arap-imh05", "ebd-paper")
#: About how many vertices the coarse LSCM start's mesh has (used on meshes with at
#: least twice as many).
COARSE_START_VERTICES = 400
#: The methods with a local step, which honour handle angles.
ANGLE_METHODS = ("ebd", "ebd-fold-free", "ebd-paper", "arap", "arap-imh05")
#: The coarse LSCM start holds its handles by a penalty of this weight, relative to the
#: LSCM matrix's mean diagonal: they land within about a millionth of their targets.
COARSE_PENALTY = 1e6
#: Handles on one vertex are merged where they move it to places at most this far
#: apart (px); farther apart, they are refused (:class:`HandleConflict`).
MERGE_TOLERANCE = 1e-6


class HandleConflict(ValueError):
    """Handles that hold one mesh vertex but ask different things of it; the message names
    them by number (from 1)."""


def distinct(ids: np.ndarray) -> np.ndarray:
    """The distinct values of ``ids`` in the order they first appear."""
    ids = np.asarray(ids, dtype=np.int64)
    return ids[np.sort(np.unique(ids, return_index=True)[1])]

#: The methods whose settled map is made fold-free where it folds (solver.fold_free):
#: ``ebd-fold-free`` is ``ebd`` with that stage. It is not the default, because the stage
#: does not yet give the same map from starts that agree only to rounding (an editor's
#: factorisation and a cold one): see docs/deformation.md.
FOLD_FREE_METHODS = ("ebd-fold-free",)


def screen_rotate(vectors: np.ndarray, degrees: np.ndarray) -> np.ndarray:
    """``vectors`` (M, 2) turned by ``degrees`` (M,) counter-clockwise as seen on screen
    (y down): by the matrices ``[[cos, sin], [-sin, cos]]``."""
    theta = np.radians(degrees)
    c, s = np.cos(theta), np.sin(theta)
    x, y = vectors[:, 0], vectors[:, 1]
    return np.stack([c * x + s * y, c * y - s * x], axis=1)


def screen_angle(a, b, c, d) -> np.ndarray:
    """The angle in degrees (counter-clockwise on screen, in (-180, 180]) of the nearest
    rotation of each Jacobian ``[[a, b], [c, d]]`` (that of its similarity part)."""
    return np.degrees(np.arctan2((np.asarray(b) - c) / 2, (np.asarray(a) + d) / 2))


def check_angles(angles, handles: int) -> np.ndarray:
    """Handle angles as an (H,) float array of degrees, NaN for none (all NaN for None);
    a ValueError for a wrong count or an infinite angle."""
    if angles is None:
        return np.full(handles, np.nan)
    try:
        out = np.array(angles, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError("handle angles must be numbers (degrees)") from None
    if len(out) != handles:
        raise ValueError(f"{len(out)} handle angles for {handles} handles")
    if np.isinf(out).any():
        raise ValueError("a handle angle is infinite")
    return out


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


class ConformalStart:
    """The least-squares conformal map (LSCM) of the handle targets, as a start.

    On the solver's own mesh it is exact: the LSCM system, with the handles'
    coordinates eliminated, factored once (the methods whose definition starts from
    LSCM use it). Otherwise it is solved on a coarser mesh of the same contour, the
    handles held at their rest points' barycentric places in it by Lagrange multipliers,
    and interpolated: the methods solved to their isolated minimum (``ebd``, ``arap``)
    only need a start in its basin, and the coarse system costs a fraction of the fine
    one's factorisation (docs/deformation.md).
    """

    def __init__(self, mesh: TriMesh, coarse: TriMesh | None = None):
        self.points = mesh.points
        self.n = len(mesh.points)
        self.coarse = coarse
        on = coarse if coarse is not None else mesh
        self.Q = conformal_matrix(on.points, on.triangles)
        if coarse is None:
            # eliminate the handles' coordinates, or (with fewer than two, where LSCM is
            # not used) two far-apart vertices' so that the factored system is definite
            held = distinct(mesh.handles)
            if len(held) < 2:
                held = _two_far_vertices(mesh.points)
            self._base = ReducedSystem(self.Q, np.concatenate([held, self.n + held]))
        else:
            self._locator = TriangleLocator(coarse.points, coarse.triangles)
            self.to_fine = self._locator.rows(mesh.points)

    def with_vertices(self, held: np.ndarray) -> "ConformalStart":
        """This start with the distinct vertices ``held`` (at least two) at their targets
        (the factor is shared on the exact start's mesh)."""
        out = copy.copy(self)
        if self.coarse is None:
            fixed = np.concatenate([held, self.n + held])
            if schur_size(self._base, fixed) * 2 * self.n > MAX_SCHUR_ENTRIES:
                self._base = out._base = ReducedSystem(self.Q, fixed)
            out.system = RefixedSystem(self._base, fixed)
            return out
        rows = self._locator.rows(self.points[held])
        B = sp.block_diag([rows, rows]).tocsr()  # (2H, 2Nc): x rows, then y rows
        # held by a stiff penalty, not by constraints: handles in one coarse triangle, or
        # more handles than the coarse mesh has vertices, make constraints dependent (a
        # singular system); the penalised one is definite for two distinct points (Q's
        # null space is the similarities), and fits the handles by least squares where
        # they ask more than a coarse mesh can give
        weight = COARSE_PENALTY * float(self.Q.diagonal().mean())
        out._pull = (weight * B.T).tocsr()
        out._factor = factor(self.Q + weight * (B.T @ B), "the coarse LSCM start's system")
        # where each handle's point sits in the coarse mesh, against its vertex (0 unless
        # clamped onto the coarse mesh)
        out._located = rows @ self.coarse.points - self.points[held]
        return out

    def __call__(self, targets: np.ndarray) -> np.ndarray:
        """LSCM vertices (N, 2) for the held vertices' targets (H, 2)."""
        if self.coarse is None:
            sys_l = self.system
            z = sys_l.solve(np.zeros(2 * self.n), np.concatenate([targets[:, 0], targets[:, 1]]))
            return np.stack([z[: self.n], z[self.n:]], axis=1)
        nc = len(self.coarse.points)
        goal = targets + self._located
        z = self._factor.solve(self._pull @ np.concatenate([goal[:, 0], goal[:, 1]]))
        coarse = np.stack([z[:nc], z[nc:2 * nc]], axis=1)
        return self.to_fine @ coarse


def conformal_matrix(points: np.ndarray, triangles: np.ndarray) -> sp.csr_matrix:
    """The LSCM energy's matrix (2N, 2N) over ``[x; y]``: the area-weighted squared
    Cauchy-Riemann residuals ``|x_x - y_y|^2 + |x_y + y_x|^2``."""
    Dx, Dy = gradient_operators(points, triangles)
    A = sp.diags(triangle_areas(points, triangles))
    M1, M2 = sp.hstack([Dx, -Dy]), sp.hstack([Dy, Dx])
    return (M1.T @ A @ M1 + M2.T @ A @ M2).tocsr()


class TriangleLocator:
    """Finds the triangle of a mesh each point lies in: first by a map of the triangles'
    ids rasterised at an eighth of the mean edge, then, for the points that map does not
    place (near edges), by the triangles nearest by centroid."""

    #: The id map's cell, in mean edge lengths, and its largest side, in cells.
    CELL = 1 / 8
    MAX_SIDE = 1024

    def __init__(self, points: np.ndarray, triangles: np.ndarray):
        import cv2

        self.points, self.triangles = points, triangles
        self._corners = points[triangles]
        self._tree = cKDTree(self._corners.mean(axis=1))
        edge = float(np.linalg.norm(self._corners - np.roll(self._corners, 1, axis=1),
                                    axis=2).mean())
        self._low = points.min(axis=0)
        span = points.max(axis=0) - self._low
        self._cell = max(edge * self.CELL, float(span.max()) / self.MAX_SIDE, 1e-12)
        w, h = (np.ceil(span / self._cell).astype(int) + 1).tolist()
        self._ids = np.full((h, w), -1, dtype=np.int32)
        fixed = np.round((self._corners - self._low) / self._cell * 16).astype(np.int32)
        for t, corners in enumerate(fixed):  # pixel centres inside triangle t get t
            cv2.fillConvexPoly(self._ids, corners, int(t), lineType=cv2.LINE_8, shift=4)

    def rows(self, at: np.ndarray) -> sp.csr_matrix:
        """Sparse (M, N) rows of the barycentric coordinates of the points ``at``: each in
        the triangle the id map gives, where it lies inside it; else in the triangle it
        lies most inside among those nearest by centroid (4, then 16, then 64), clamped
        onto it (for points a rounding outside the mesh)."""
        n_t = len(self.triangles)
        cell = np.floor((at - self._low) / self._cell).astype(np.int64)
        h, w = self._ids.shape
        cell = np.clip(cell, 0, [w - 1, h - 1])
        best_t = self._ids[cell[:, 1], cell[:, 0]].astype(np.int64)
        best_w = _barycentric(self._corners[np.maximum(best_t, 0)][:, None], at)[:, 0]
        best_w[best_t < 0] = -np.inf
        best_t = np.maximum(best_t, 0)
        todo = np.flatnonzero(best_w.min(axis=1) < -1e-9)
        for k in (4, 16, 64):
            if not len(todo):
                break
            k = min(k, n_t)
            _, near = self._tree.query(at[todo], k=k)
            near = np.asarray(near).reshape(len(todo), k)
            w = _barycentric(self._corners[near], at[todo])  # (m, k, 3)
            pick = w.min(axis=-1).argmax(axis=1)
            rows = np.arange(len(todo))
            found, found_t = w[rows, pick], near[rows, pick]
            better = found.min(axis=1) > best_w[todo].min(axis=1)
            best_w[todo[better]], best_t[todo[better]] = found[better], found_t[better]
            todo = todo[best_w[todo].min(axis=1) < -1e-9]
            if k == n_t:
                break
        weights = np.clip(best_w, 0.0, None)
        weights /= weights.sum(axis=1, keepdims=True)
        return sp.csr_matrix((weights.ravel(), (np.repeat(np.arange(len(at)), 3),
                                                self.triangles[best_t].ravel())),
                             shape=(len(at), len(self.points)))


def _barycentric(tri: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (m, k, 3) of points (m, 2) in triangles (m, k, 3, 2)."""
    a = tri[..., 0, :]
    e1, e2, r = tri[..., 1, :] - a, tri[..., 2, :] - a, at[:, None, :] - a
    det = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    w1 = (r[..., 0] * e2[..., 1] - r[..., 1] * e2[..., 0]) / det
    w2 = (e1[..., 0] * r[..., 1] - e1[..., 1] * r[..., 0]) / det
    return np.stack([1 - w1 - w2, w1, w2], axis=-1)


def _two_far_vertices(points: np.ndarray) -> np.ndarray:
    """Vertex 0 and the vertex farthest from it."""
    far = int(np.argmax(np.sum((points - points[0]) ** 2, axis=1)))
    return np.array([0, far if far else len(points) - 1], dtype=np.int64)


def coarse_mesh(mesh: TriMesh) -> TriMesh | None:
    """A mesh of the same contour and holes with about ``COARSE_START_VERTICES`` vertices for the
    coarse LSCM start, or None where it would not be much smaller than ``mesh``."""
    n = len(mesh.points)
    if n < 2 * COARSE_START_VERTICES:
        return None
    # the interior term of trimesh.estimate_vertices, 0.81 vertices per max_area, inverted
    # (max_area_for_vertices inverts the whole estimate, but by a bisection of 2 ms)
    coarse = triangulate(mesh.contour, (),
                         0.81 * float(mesh.areas().sum()) / COARSE_START_VERTICES,
                         holes=mesh.holes)
    return coarse if 2 * len(coarse.points) <= n else None


class DeformSolver:
    """Precomputed deformation problem for one mesh, saliency and method.

    Everything that depends on the mesh alone (the operators, the allowed sets, the
    factored cotangent system and the LSCM start's system) is built once;
    :meth:`with_handles` gives the solver of another handle set on the same mesh
    through small Schur complements (:class:`ebd.solver.linear.RefixedSystem`), and
    :meth:`solve` takes new handle targets (a drag event) and changes only right-hand
    sides.
    """

    def __init__(self, mesh: TriMesh, saliency: np.ndarray | None = None, method: str = "ebd",
                 lambda_s: float = defaults.LAMBDA_S, lambda_r: float = defaults.LAMBDA_R,
                 eta: float = defaults.ETA, angles: np.ndarray | None = None):
        if method not in METHODS:
            raise ValueError(f"unknown deformation method {method!r} "
                             f"(choose from {', '.join(METHODS)})")
        if not 0 < lambda_s < lambda_r <= 1:
            raise ValueError("need 0 < lambda_s < lambda_r <= 1")
        if not eta > 0:
            raise ValueError("eta must be positive")
        t0 = time.perf_counter()
        self.method = method
        #: Whether handle angles steer the solve (methods with a local step).
        self.honours_angles = method in ANGLE_METHODS
        self.rest, self.triangles = mesh.points, mesh.triangles
        self.lambda_s, self.lambda_r, self.eta = float(lambda_s), float(lambda_r), float(eta)
        n_t = len(mesh.triangles)
        sal = np.zeros(n_t) if saliency is None else np.clip(np.asarray(saliency, float), 0, 1)
        if sal.shape != (n_t,):
            raise ValueError("one saliency value per triangle is required")
        self.saliency = sal
        self.area = mesh.areas()
        # the sets each method uses: rigid is lambda >= lambda_r everywhere; ebd ranks
        # the saliency within the shape and adds a rigidity term
        ranks = saliency_ranks(sal, self.area)
        self.set_lambda = {"ebd": ranks, "ebd-fold-free": ranks, "ebd-paper": sal}.get(
            method, np.ones(n_t))
        self.rigidity = EBD_RIGIDITY if method in ("ebd", "ebd-fold-free") else 0.0
        #: Whether a converged map that folds is made fold-free (solver.fold_free).
        self.unfolds = method in FOLD_FREE_METHODS
        self.Dx, self.Dy = gradient_operators(mesh.points, mesh.triangles)
        self._D = sp.vstack([self.Dx, self.Dy]).tocsr()
        self._DT_A = (self._D.T @ sp.diags(np.concatenate([self.area, self.area]))).tocsr()
        self.L = (self._DT_A @ self._D).tocsr()
        edges = np.linalg.norm(mesh.points[mesh.triangles] -
                               mesh.points[np.roll(mesh.triangles, 1, axis=1)], axis=2)
        self.edge_length = float(edges.mean())
        # the vertices' neighbours (N, N) in the mesh, for the one-rings of angled handles
        incidence = sp.csr_matrix(
            (np.ones(3 * n_t), (mesh.triangles.ravel(), np.repeat(np.arange(n_t), 3))),
            shape=(len(mesh.points), n_t))
        self._neighbours = (incidence @ incidence.T).tocsr()
        self._sets = AllowedSets.from_saliency(self.set_lambda, self.lambda_s, self.lambda_r,
                                               self.eta)
        self._base: ReducedSystem | None = None
        self._start: ConformalStart | None = None
        if method != "mls":
            # the handles eliminated, or (with none) one vertex, so that it is definite
            held = distinct(mesh.handles) if len(mesh.handles) else np.zeros(1, dtype=np.int64)
            self._base = ReducedSystem(self.L, held)
            exact = method in EXACT_START_METHODS
            self._start = ConformalStart(mesh, None if exact else coarse_mesh(mesh))
        self.system: ReducedSystem | RefixedSystem | None = None
        self._attach(mesh)
        self._set_angles(angles)
        self.precompute_time = time.perf_counter() - t0

    def with_handles(self, mesh: TriMesh, angles: np.ndarray | None = None) -> DeformSolver:
        """This solver for ``mesh``, the same mesh with another handle set
        (:meth:`ebd.solver.trimesh.TriMesh.with_handles`) and its handles' ``angles``: no
        factorisation, a Schur complement of the handles added and removed since this
        solver's first set."""
        if mesh.points is not self.rest and not np.array_equal(mesh.points, self.rest):
            raise ValueError("with_handles needs the same mesh")
        t0 = time.perf_counter()
        out = copy.copy(self)
        out._attach(mesh)
        out._set_angles(angles)
        out.precompute_time = time.perf_counter() - t0
        return out

    def with_angles(self, angles: np.ndarray | None) -> DeformSolver:
        """This solver with other handle ``angles`` (:meth:`_set_angles`): new angles for
        the same angled handles change only the fixed values; angling or freeing a handle
        changes the system by a small Schur complement, as a handle does."""
        t0 = time.perf_counter()
        out = copy.copy(self)
        out._set_angles(angles)
        out.precompute_time = time.perf_counter() - t0
        return out

    def _attach(self, mesh: TriMesh) -> None:
        """Set up the handle-dependent parts for ``mesh``'s handles (the system follows
        in :meth:`_set_angles`)."""
        self.mesh = mesh
        #: Each handle's vertex (H,); handles close together may share one.
        self.handles = np.asarray(mesh.handles, dtype=np.int64)
        #: The distinct vertices the handles hold (V,), in the order of their first handles.
        self.handle_vertices = distinct(self.handles)
        # a handle moves its vertex by its own displacement (its rest point is near it)
        self._offset = self.rest[self.handles] - mesh.handle_points
        slot = np.argsort(self.handle_vertices)
        slot = slot[np.searchsorted(self.handle_vertices[slot], self.handles)]
        self._slot = slot
        count = np.bincount(slot, minlength=len(self.handle_vertices))
        # the handles that share a vertex, each group in handle order
        self._shared = [np.flatnonzero(slot == v) for v in np.flatnonzero(count > 1)]
        # the mean over each held vertex's handles (V, H), or None where none share one
        self._merge = None if not self._shared else sp.csr_matrix(
            (1.0 / count[slot], (slot, np.arange(len(self.handles)))),
            shape=(len(self.handle_vertices), len(self.handles)))
        self._handles_lscm = (self._start.with_vertices(self.handle_vertices)
                              if self._start is not None and len(self.handle_vertices) >= 2
                              else None)

    def merged(self, values: np.ndarray) -> np.ndarray:
        """Per-handle ``values`` (H,) or (H, k) as per held vertex (:attr:`handle_vertices`):
        the mean of the handles on each."""
        values = np.asarray(values, dtype=np.float64)
        return values if self._merge is None else self._merge @ values

    def check_targets(self, targets) -> None:
        """A :class:`HandleConflict` where handles on one vertex move it to different
        places for handle ``targets`` (H, 2); handles that move it alike are merged."""
        if self._shared:
            self._check_shared(self.vertex_targets(targets), "pull it to different places")

    def _check_shared(self, values: np.ndarray, what: str) -> None:
        """A :class:`HandleConflict` naming the first two handles on one vertex whose
        ``values`` (H,) or (H, 2) differ by more than ``MERGE_TOLERANCE`` (NaN: none given,
        which agrees with any)."""
        values = values.reshape(len(self.handles), -1)
        for group in self._shared:
            given = group[~np.isnan(values[group]).any(axis=1)]
            apart = np.abs(values[given] - values[given[:1]]).max(axis=1, initial=0.0)
            if len(given) and apart.max() > MERGE_TOLERANCE:
                a, b = int(given[0]), int(given[np.argmax(apart > MERGE_TOLERANCE)])
                raise HandleConflict(f"handles {a + 1} and {b + 1} hold one mesh vertex but "
                                     f"{what}: move them apart, make them agree, or make the "
                                     "mesh finer")

    def _set_angles(self, angles: np.ndarray | None) -> None:
        """Turn the one-ring of every angled handle rigidly by its angle, and set up the
        system with those vertices fixed.

        ``angles`` (H,) are degrees counter-clockwise on screen, one per handle, NaN (or
        None for all) for a handle without one. The neighbours of an angled handle's
        vertex are held at ``target + R (rest - rest_handle)``, so the triangles around it
        are turned by exactly ``R``: the limit of an infinite weight on a rotation target
        for them, which needs no new factorisation (they are fixed as handles are, through
        :class:`ebd.solver.linear.RefixedSystem`); a target of finite weight in the local
        step left the one-ring 10 to 35 degrees short of 90 (docs/deformation.md). A
        neighbour of several angled handles takes the mean of their places for it; a
        neighbour that is itself a handle follows its own target. Methods without a local
        step (``lscm``, ``mls``) keep the angles but do not use them. Handles on one vertex
        turn it by the angle those of them with one give (a HandleConflict where they
        differ).
        """
        self.angles = check_angles(angles, len(self.handles))
        if self._shared:
            self._check_shared(self.angles, "turn it by different angles")
        given = ~np.isnan(self.angles)
        vertex_angles = np.full(len(self.handle_vertices), np.nan)
        vertex_angles[self._slot[given]] = self.angles[given]
        # ring_handle below: the angled held vertex (an index into handle_vertices)
        angled = np.flatnonzero(~np.isnan(vertex_angles))
        if not self.honours_angles:
            angled = angled[:0]
        ring_handle, ring_vertex = self._neighbours[self.handle_vertices[angled]].nonzero()
        keep = ~np.isin(ring_vertex, self.handle_vertices)
        ring_handle, ring_vertex = angled[ring_handle[keep]], ring_vertex[keep]
        #: The angled handles' neighbours held with them (E,), after the handles.
        self.ring_vertices, slot = np.unique(ring_vertex, return_inverse=True)
        share = 1.0 / np.bincount(slot, minlength=len(self.ring_vertices))[slot]
        # a neighbour's place: the mean of its handles' vertex targets plus turned offsets
        self._ring_mix = sp.csr_matrix(
            (share, (slot, ring_handle)),
            shape=(len(self.ring_vertices), len(self.handle_vertices)))
        turned = screen_rotate(
            self.rest[ring_vertex] - self.rest[self.handle_vertices[ring_handle]],
            vertex_angles[ring_handle])
        self._ring_offset = np.stack(
            [np.bincount(slot, share * turned[:, i], len(self.ring_vertices))
             for i in (0, 1)], axis=1)
        self.fixed = np.concatenate([self.handle_vertices, self.ring_vertices])
        # the exact LSCM start holds the turned neighbours too (the coarse one does not:
        # many points in one coarse triangle would pull its few vertices every way)
        self._lscm, self._lscm_fixed = self._handles_lscm, self.handle_vertices
        if len(self.ring_vertices) and self._start.coarse is None:
            self._lscm_fixed = self.fixed
            self._lscm = self._start.with_vertices(self.fixed)
        if self.system is not None and np.array_equal(self.system.fixed, self.fixed):
            return  # new angles of the same handles: the same system
        self.system = None
        if len(self.handles) and self._base is not None:
            if schur_size(self._base, self.fixed) * len(self.rest) > MAX_SCHUR_ENTRIES:
                self._base = ReducedSystem(self.L, self.fixed)  # factored afresh
            if np.array_equal(self._base.fixed, self.fixed):
                self.system = self._base
            else:
                self.system = RefixedSystem(self._base, self.fixed)
            self._DT_A_free = self._DT_A[self.system.free]

    def fixed_values(self, targets: np.ndarray) -> np.ndarray:
        """Where the fixed vertices (:attr:`fixed`: the held vertices, then the angled
        handles' neighbours) go for the handles' vertex ``targets`` (:meth:`vertex_targets`)."""
        held = self.merged(targets)
        if not len(self.ring_vertices):
            return held
        return np.concatenate([held, self._ring_mix @ held + self._ring_offset])

    def ring_means(self, values: np.ndarray) -> np.ndarray:
        """For per-handle ``values`` (H,) or (H, k), each of :attr:`ring_vertices`' mean of
        its angled held vertices' values (:meth:`merged`)."""
        return self._ring_mix @ self.merged(values)

    def vertex_targets(self, targets: np.ndarray) -> np.ndarray:
        """Where the handles' vertices go for handle ``targets`` (H, 2)."""
        return np.asarray(targets, dtype=np.float64).reshape(-1, 2) + self._offset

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
        targets ``G`` given by their ``entries``, with the handles' vertices at ``targets``
        (:meth:`vertex_targets`) and the angled handles' neighbours turned with them."""
        a, b, c, d = entries
        g = np.stack([np.concatenate([a, b]), np.concatenate([c, d])], axis=1)
        held = self.fixed_values(targets)
        f = np.empty_like(self.rest)
        f[self.system.free] = self.system.solve_free(self._DT_A_free @ g
                                                     - self.system.L_fc @ held)
        f[self.fixed] = held
        return f

    def lscm(self, targets: np.ndarray) -> np.ndarray:
        """Least-squares conformal map with the handles' vertices at ``targets`` (exact,
        or from the coarse mesh: :class:`ConformalStart`); the handles' vertices are put
        at their targets. The exact one also holds the angled handles' turned neighbours.

        With one handle it is that handle's translation (its rotation, exactly, where it
        has an angle and the start is exact), with none the identity.
        """
        rest = self.rest
        if len(self.handles) == 0:
            return rest.copy()
        if self._lscm is None:  # one held vertex
            return rest + (self.merged(targets)[0] - rest[self.handle_vertices[0]])
        held = self.fixed_values(targets)[:len(self._lscm_fixed)]
        f = self._lscm(held)
        f[self._lscm_fixed] = held
        return f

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
        within 0.06 px and 9e-7 (relative energy) of 20,000 further plain iterations.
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
        """Deform with the handles at ``targets`` (H, 2), from ``start`` (LSCM when None):
        each handle moves its vertex by ``target - rest``.

        ``interrupt`` and ``measure_last`` are :func:`ebd.solver.local_global.iterate`'s.
        """
        t0 = time.perf_counter()
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        if len(targets) != len(self.handles):
            raise ValueError(f"{len(targets)} targets for {len(self.handles)} handles")
        if not np.isfinite(targets).all():
            raise ValueError("handle targets must be finite")
        targets = self.vertex_targets(targets)
        if self._shared:
            self._check_shared(targets, "pull it to different places")
        stop = stop or self.default_stop()
        if max_iterations is not None:
            stop = dataclasses.replace(stop, max_iterations=max_iterations)
        if self.method == "mls":
            f = mls_rigid(self.rest, self.rest[self.handle_vertices], self.merged(targets))
            res = self._result(f, 0, True, [], float("nan"))
        elif self.method == "lscm" or self.system is None:
            f = self.lscm(targets) if start is None or self.method == "lscm" else start.copy()
            if len(self.handles):
                f[self.handle_vertices] = self.merged(targets)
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
        cold_stop = stop
        if start is not None and stop.rule == "relative" and stop.reference_energy == -np.inf:
            # measure the decrease from the LSCM start, as for a cold solve
            stop = dataclasses.replace(stop, reference_energy=self.local(self.lscm(targets))[1])
        u0 = (self.lscm(targets) if start is None else np.asarray(start, np.float64))
        free, held = self.system.free, self.fixed_values(targets)

        def vertices(u: np.ndarray) -> np.ndarray:
            f = np.empty_like(self.rest)
            f[free] = u.reshape(-1, 2)
            f[self.fixed] = held
            return f

        it = iterate(lambda u: self.local(vertices(u)),
                     lambda entries: self.global_step(entries, targets)[free].ravel(),
                     u0[free].ravel(), stop, accelerate, interrupt=interrupt,
                     measure_last=measure_last)
        res = self._result(vertices(it.u), it.iterations, it.converged, it.energies,
                           it.initial_energy, it.rejected)
        if self.unfolds and it.converged and res.flipped:
            if start is not None:
                # the fold-free stage starts from the cold first stage's map: warm starts
                # may settle in another of its minima, and must not pick the picture
                return self._iterate(targets, None, cold_stop, accelerate, interrupt,
                                     measure_last)
            return self._unfold(res, held, interrupt)
        if self.unfolds and it.converged:
            res.fold_free = True
        return res

    def _unfold(self, res: SolveResult, held: np.ndarray,
                interrupt: Callable[[], bool] | None) -> SolveResult:
        """A converged map that folds made fold-free (:mod:`ebd.solver.fold_free`):
        untangled from it, then refined on the method's energy with a barrier, the fixed
        vertices held. Where the untangling finds no fold-free map, the folding map is kept
        and ``fold_free`` is False; an interrupted stage gives an unconverged result."""
        held_only = np.isin(self.triangles, self.fixed).all(axis=1)
        if (triangle_areas(res.vertices, self.triangles[held_only]) < 0).any():
            res.fold_free = False  # a triangle of fixed vertices alone is flipped
            return res
        system = self.system
        problem = FoldFreeProblem(self.Dx, self.Dy, self.area, self.triangles, system.free,
                                  self.fixed, held, system.solve_free, self.edge_length)
        u0 = res.vertices[system.free]
        tangle = untangle(problem, u0, interrupt)
        res.extra["untangle_iterations"] = tangle.iterations
        if tangle.interrupted or not tangle.converged:
            res.converged = not tangle.interrupted
            res.fold_free = False
            return res
        smooth = refine(problem, tangle.u, self._energy_derivatives, 2.0 * (1.0 + self.rigidity),
                        interrupt)
        res.extra["refine_iterations"] = smooth.iterations
        out = self._result(problem.vertices(smooth.u), res.iterations,
                           smooth.converged and not smooth.interrupted, res.energies,
                           res.initial_energy, res.rejected)
        out.extra, out.fold_free = res.extra, out.flipped == 0
        return out

    def _energy_derivatives(self, J: tuple[np.ndarray, ...]
                            ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Per triangle, the energy of the Jacobians of entries ``J`` and its derivatives by
        them: ``2 (1 + mu) (J - T)`` for the local step's target ``T``."""
        entries, dist2 = project_entries(*J, self._sets, self.rigidity)
        k = 2.0 * (1.0 + self.rigidity)
        return dist2, tuple(k * (x - t) for x, t in zip(J, entries))

    def _result(self, f: np.ndarray, iterations: int, converged: bool, energies: list[float],
                initial_energy: float, rejected: int = 0) -> SolveResult:
        return SolveResult(f, self.method, iterations, converged, energies, initial_energy,
                           flipped_triangles(f, self.triangles), rejected=rejected)
