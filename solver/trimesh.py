"""Triangle meshes of a drawn contour (Shewchuk's Triangle via the ``triangle`` package)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import triangle as tr

#: Meshes larger than this are refused (the editor must stay interactive).
MAX_TRIANGLES = 200_000


class ContourError(ValueError):
    """A contour or handle set that cannot be meshed; the message names the problem."""


@dataclass(frozen=True)
class TriMesh:
    """A triangulated shape: ``points`` (N, 2), ``triangles`` (T, 3), ``handles`` (vertex ids)."""

    points: np.ndarray
    triangles: np.ndarray
    handles: np.ndarray
    contour: np.ndarray

    def areas(self) -> np.ndarray:
        """Signed areas of the rest triangles (all positive)."""
        return triangle_areas(self.points, self.triangles)


def triangle_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed areas (T,) in the x-right, y-down frame's orientation of the mesh."""
    # gathers per coordinate: 6x faster than indexing (T, 3, 2) corner arrays
    x, y = points[:, 0], points[:, 1]
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    xa, ya = x[a], y[a]
    return 0.5 * ((x[b] - xa) * (y[c] - ya) - (y[b] - ya) * (x[c] - xa))


def polygon_area(poly: np.ndarray) -> float:
    """Signed shoelace area of a closed polygon (N, 2)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _segments_cross(p1, p2, q1, q2) -> np.ndarray:
    """Whether segments p1p2 and q1q2 intersect (broadcast over arrays of points)."""
    def orient(a, b, c):
        return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                       - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))

    def on_segment(a, b, c):
        return ((np.minimum(a[..., 0], b[..., 0]) <= c[..., 0]) & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]))
                & (np.minimum(a[..., 1], b[..., 1]) <= c[..., 1]) & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1])))

    o1, o2 = orient(p1, p2, q1), orient(p1, p2, q2)
    o3, o4 = orient(q1, q2, p1), orient(q1, q2, p2)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touching = (((o1 == 0) & on_segment(p1, p2, q1)) | ((o2 == 0) & on_segment(p1, p2, q2))
                | ((o3 == 0) & on_segment(q1, q2, p1)) | ((o4 == 0) & on_segment(q1, q2, p2)))
    return proper | touching


def validate_contour(contour) -> np.ndarray:
    """A contour as an (N, 2) float array, or a ContourError naming what is wrong.

    Checks: at least 3 points, finite, no repeated consecutive point, non-zero
    area, no self-intersection.
    """
    try:
        poly = np.asarray(contour, dtype=np.float64)
    except (TypeError, ValueError):
        raise ContourError("the contour must be a list of [x, y] points") from None
    if poly.ndim != 2 or poly.shape[1] != 2:
        raise ContourError("the contour must be a list of [x, y] points")
    if len(poly) > 1 and np.all(poly[0] == poly[-1]):
        poly = poly[:-1]
    if len(poly) < 3:
        raise ContourError(f"the contour has {len(poly)} points; at least 3 are needed")
    if not np.isfinite(poly).all():
        raise ContourError("the contour contains NaN or infinite coordinates")
    if np.any(np.all(poly == np.roll(poly, -1, axis=0), axis=1)):
        raise ContourError("the contour repeats a point")
    scale = max(np.ptp(poly[:, 0]), np.ptp(poly[:, 1]), 1e-12)
    if abs(polygon_area(poly)) <= 1e-9 * scale * scale:
        raise ContourError("the contour encloses no area")
    n = len(poly)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # adjacent through the closing edge
    i, j = i[keep], j[keep]
    a1, a2 = poly[i], poly[(i + 1) % n]
    b1, b2 = poly[j], poly[(j + 1) % n]
    if np.any(_segments_cross(a1, a2, b1, b2)):
        raise ContourError("the contour intersects itself")
    return poly


def point_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of (M, 2) points against a polygon (N, 2)."""
    x, y = points[:, 0:1], points[:, 1:2]
    x1, y1 = poly[None, :, 0], poly[None, :, 1]
    x2, y2 = np.roll(poly, -1, axis=0)[None, :, 0], np.roll(poly, -1, axis=0)[None, :, 1]
    crosses = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return np.count_nonzero(crosses & (x < xint), axis=1) % 2 == 1


def distance_to_segments(points: np.ndarray, poly: np.ndarray):
    """Distance of each point to the polygon's edges, and the nearest edge index."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("mnd,nd->mn", points[:, None] - a[None], ab)
                / np.maximum(np.einsum("nd,nd->n", ab, ab), 1e-300), 0, 1)
    nearest = a[None] + t[..., None] * ab[None]
    d = np.linalg.norm(points[:, None] - nearest, axis=2)
    return d.min(axis=1), d.argmin(axis=1)


def triangulate(contour, handles=(), max_area: float | None = None,
                min_angle: float = 30.0, on_edge_tol: float = 1e-6) -> TriMesh:
    """Quality-triangulate the contour's interior with the handle points as vertices.

    A handle on a contour vertex uses that vertex; one on a contour edge is
    inserted into the contour; one inside becomes an interior vertex. Raises
    ContourError for a handle outside the shape, two handles at one point, or
    a ``max_area`` that would give more than ``MAX_TRIANGLES`` triangles.
    """
    poly = validate_contour(contour)
    hp = np.asarray(handles, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(hp).all():
        raise ContourError("a handle has NaN or infinite coordinates")
    if len(hp) > 1:
        d = np.linalg.norm(hp[:, None] - hp[None], axis=2) + np.eye(len(hp)) * 1e300
        if d.min() <= on_edge_tol:
            i, j = np.unravel_index(d.argmin(), d.shape)
            raise ContourError(f"handles {i + 1} and {j + 1} are at the same point")
    area = abs(polygon_area(poly))
    if max_area is not None:
        if not (np.isfinite(max_area) and max_area > 0):
            raise ContourError("the maximum triangle area must be a positive number")
        if area / max_area * 2.2 > MAX_TRIANGLES:
            raise ContourError(f"a maximum triangle area of {max_area:g} px^2 would give over "
                               f"{MAX_TRIANGLES} triangles; choose a larger one")
    # place handles: on a vertex, on an edge (inserted) or inside
    handle_ids: list[int | None] = [None] * len(hp)
    interior: list[int] = []
    verts = [tuple(p) for p in poly]
    if len(hp):
        dist, edge = distance_to_segments(hp, poly)
        inside = point_in_polygon(hp, poly)
        insert: dict[int, list[tuple[float, int]]] = {}
        for k, p in enumerate(hp):
            vd = np.linalg.norm(poly - p, axis=1)
            if vd.min() <= on_edge_tol:
                handle_ids[k] = int(vd.argmin())
            elif dist[k] <= on_edge_tol:
                e = int(edge[k])
                t = float(np.linalg.norm(p - poly[e]))
                insert.setdefault(e, []).append((t, k))
            elif inside[k]:
                interior.append(k)
            else:
                raise ContourError(f"handle {k + 1} at ({p[0]:g}, {p[1]:g}) lies outside the contour")
        if insert:
            new_verts, owners = [], []
            for e, v in enumerate(verts):
                new_verts.append(v)
                owners.append(None)
                for _, k in sorted(insert.get(e, [])):
                    new_verts.append(tuple(hp[k]))
                    owners.append(k)
            verts = new_verts
            vertex_of = {k: i for i, k in enumerate(owners) if k is not None}
            # contour-vertex handles were indexed in the old contour: remap
            old_to_new = [i for i, k in enumerate(owners) if k is None]
            for k in range(len(hp)):
                if k in vertex_of:
                    handle_ids[k] = vertex_of[k]
                elif handle_ids[k] is not None:
                    handle_ids[k] = old_to_new[handle_ids[k]]
    n_c = len(verts)
    pts = np.array(verts + [tuple(hp[k]) for k in interior], dtype=np.float64)
    for m, k in enumerate(interior):
        handle_ids[k] = n_c + m
    segments = np.stack([np.arange(n_c), (np.arange(n_c) + 1) % n_c], axis=1)
    opts = f"pq{min_angle:g}Q" + (f"a{max_area:.12g}" if max_area is not None else "")
    try:
        out = tr.triangulate({"vertices": pts, "segments": segments}, opts)
    except Exception as exc:  # Triangle reports problems as plain exceptions
        raise ContourError(f"triangulation failed: {exc}") from None
    points, tris = out["vertices"].astype(np.float64), out["triangles"].astype(np.int64)
    if len(tris) == 0:
        raise ContourError("triangulation produced no triangles")
    if not np.allclose(points[: len(pts)], pts):
        raise ContourError("triangulation moved an input point (points too close together)")
    tris = np.where((triangle_areas(points, tris) < 0)[:, None], tris[:, [0, 2, 1]], tris)
    used = np.zeros(len(points), bool)
    used[tris.ravel()] = True
    if not used[: len(pts)].all():
        raise ContourError("a handle or contour point is not part of the mesh")
    return TriMesh(points, tris, np.array(handle_ids, dtype=np.int64), np.array(verts))


def gradient_operators(points: np.ndarray, triangles: np.ndarray):
    """Sparse (T, N) operators Dx, Dy: the per-triangle constant gradient of a P1 field."""
    p = points[triangles]
    Dm = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=2)  # columns e1, e2
    Minv = np.linalg.inv(Dm)  # rows: coefficients of (f1 - f0), (f2 - f0)
    t = len(triangles)
    rows = np.repeat(np.arange(t), 3)
    ops = []
    for axis in (0, 1):
        c1, c2 = Minv[:, 0, axis], Minv[:, 1, axis]
        vals = np.stack([-(c1 + c2), c1, c2], axis=1).ravel()
        ops.append(sp.csr_matrix((vals, (rows, triangles.ravel())), shape=(t, len(points))))
    return ops[0], ops[1]
