"""The start of a deformation solve: the least-squares conformal map (LSCM) of the handle
targets, exact on the solver's mesh or solved on a coarse mesh of the same contour and
interpolated (docs/deformation.md)."""
from __future__ import annotations

import copy

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .limits import MAX_SCHUR_ENTRIES
from .linear import Factor, ReducedSystem, RefixedSystem, schur_size
from .trimesh import TriMesh, gradient_operators, triangle_areas, triangulate

#: About how many vertices the coarse LSCM start's mesh has (used on meshes with at
#: least twice as many).
COARSE_START_VERTICES = 400
#: The coarse LSCM start holds its handles by a penalty of this weight, relative to the
#: LSCM matrix's mean diagonal: they land within about a millionth of their targets.
COARSE_PENALTY = 1e6


def distinct(ids: np.ndarray) -> np.ndarray:
    """The distinct values of ``ids`` in the order they first appear."""
    ids = np.asarray(ids, dtype=np.int64)
    return ids[np.sort(np.unique(ids, return_index=True)[1])]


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
        out._factor = Factor(self.Q + weight * (B.T @ B), "the coarse LSCM start's system")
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
