"""Triangle meshes of a drawn contour (Shewchuk's Triangle via the ``triangle`` package)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import shapely
import triangle as tr
from scipy.spatial import cKDTree

from .limits import (
    COORDINATE_STEP,
    MAX_CONTOUR_POINTS,
    MAX_COORDINATE,
    MAX_HANDLES,
    MAX_STEINER_POINTS,
    MAX_TRIANGLES,
)


class ContourError(ValueError):
    """A contour or handle set that cannot be meshed; the message names the problem."""


@dataclass(frozen=True)
class TriMesh:
    """A triangulated shape: ``points`` (N, 2), ``triangles`` (T, 3), its ``contour``, its
    handles: their vertex ids ``handles`` (H,) and their rest points ``handle_points``
    (H, 2), each near its vertex (:func:`attach_handles`; close handles may share one),
    and the ``holes`` (each (C, 2)) the mesh leaves out."""

    points: np.ndarray
    triangles: np.ndarray
    handles: np.ndarray
    contour: np.ndarray
    handle_points: np.ndarray
    holes: tuple[np.ndarray, ...] = ()

    def with_handles(self, handle_points) -> "TriMesh":
        """The same mesh with another handle set (checked as :func:`triangulate` does)."""
        hp = check_handle_points(handle_points, self.contour, holes=self.holes)
        return dataclasses.replace(self, handles=attach_handles(self.points, hp),
                                   handle_points=hp)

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


def snap(points: np.ndarray) -> np.ndarray:
    """Coordinates rounded to multiples of ``COORDINATE_STEP`` (no subnormals for Triangle)."""
    return np.round(points / COORDINATE_STEP) * COORDINATE_STEP


def validate_contour(contour, name: str = "the contour") -> np.ndarray:
    """A contour as an (N, 2) float array, or a ContourError naming what is wrong
    (and the polygon as ``name``: "the contour", "hole 2").

    Checks: at least 3 and at most ``MAX_CONTOUR_POINTS`` points, finite and
    within ``MAX_COORDINATE``, then (rounded by :func:`snap`) no repeated point,
    non-zero area, no self-intersection (GEOS's O(n log n) simplicity test,
    through shapely).
    """
    if hasattr(contour, "__len__") and len(contour) > MAX_CONTOUR_POINTS + 1:
        raise ContourError(f"{name} has {len(contour)} points; at most "
                           f"{MAX_CONTOUR_POINTS} are allowed")
    try:
        poly = np.asarray(contour, dtype=np.float64)
    except (TypeError, ValueError):
        raise ContourError(f"{name} must be a list of [x, y] points") from None
    if poly.ndim != 2 or poly.shape[1] != 2:
        raise ContourError(f"{name} must be a list of [x, y] points")
    if len(poly) > 1 and np.all(poly[0] == poly[-1]):
        poly = poly[:-1]
    if len(poly) < 3:
        raise ContourError(f"{name} has {len(poly)} points; at least 3 are needed")
    if len(poly) > MAX_CONTOUR_POINTS:
        raise ContourError(f"{name} has {len(poly)} points; at most "
                           f"{MAX_CONTOUR_POINTS} are allowed")
    if not np.isfinite(poly).all():
        raise ContourError(f"{name} contains NaN or infinite coordinates")
    if np.abs(poly).max() > MAX_COORDINATE:
        raise ContourError(f"{name} has a coordinate beyond {MAX_COORDINATE:g} px")
    poly = snap(poly)
    if len(np.unique(poly, axis=0)) < len(poly):
        raise ContourError(f"{name} repeats a point")
    scale = max(np.ptp(poly[:, 0]), np.ptp(poly[:, 1]), 1e-12)
    ring = shapely.LinearRing(poly)
    # a symmetric bow-tie's signed areas cancel too: it crosses itself (not on one line)
    if abs(polygon_area(poly)) <= 1e-9 * scale * scale and (
            ring.is_simple or shapely.convex_hull(ring).area <= 1e-9 * scale * scale):
        raise ContourError(f"{name} encloses no area")
    if not ring.is_simple:
        raise ContourError(f"{name} intersects itself")
    return poly


def validate_holes(holes, contour: np.ndarray) -> tuple[np.ndarray, ...]:
    """The holes of a validated ``contour`` as (C, 2) float arrays, or a ContourError
    naming the one that is wrong: each a polygon that :func:`validate_contour` accepts,
    strictly inside the contour (not touching it), none touching or holding another,
    and the contour and holes together at most ``MAX_CONTOUR_POINTS`` points."""
    if not hasattr(holes, "__len__"):
        raise ContourError("the holes must be a list of polygons")
    if len(holes) > MAX_CONTOUR_POINTS // 3:
        raise ContourError(f"{len(holes)} holes; at most {MAX_CONTOUR_POINTS // 3} are allowed")
    out, total = [], len(contour)
    for k, hole in enumerate(holes):
        poly = validate_contour(hole, f"hole {k + 1}")
        total += len(poly)
        if total > MAX_CONTOUR_POINTS:
            raise ContourError(f"the contour and its holes have more than "
                               f"{MAX_CONTOUR_POINTS} points")
        out.append(poly)
    if not out:
        return ()
    rings = _polygons(out)
    inside = shapely.contains_properly(shapely.Polygon(contour), rings)
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise ContourError(f"hole {k + 1} is not inside the contour (it crosses or touches it)")
    pairs = shapely.STRtree(rings).query(rings, predicate="intersects")
    pairs = pairs[:, pairs[0] < pairs[1]]
    if pairs.size:
        first, second = sorted(map(int, pairs[:, 0]))
        raise ContourError(f"holes {first + 1} and {second + 1} overlap or touch")
    return tuple(out)


def _polygons(rings) -> np.ndarray:
    """Shapely polygons of (C, 2) rings of any lengths."""
    return np.array([shapely.Polygon(r) for r in rings], dtype=object)


def point_in_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Whether each of (M, 2) points lies strictly inside a simple polygon (N, 2)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    shape = shapely.Polygon(poly)
    shapely.prepare(shape)
    return shapely.contains_xy(shape, points[:, 0], points[:, 1])


def distance_to_segments(points: np.ndarray, poly: np.ndarray):
    """Distance of each point to the polygon's edges, and the nearest edge index
    (an STR-tree of the edges: O((M + N) log N))."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    edges = shapely.linestrings(np.stack([poly, np.roll(poly, -1, axis=0)], axis=1))
    (which, edge), dist = shapely.STRtree(edges).query_nearest(
        shapely.points(points), return_distance=True, all_matches=False)
    out_d, out_e = np.empty(len(points)), np.empty(len(points), dtype=np.int64)
    out_d[which], out_e[which] = dist, edge
    return out_d, out_e


def _area(poly: np.ndarray, holes: tuple[np.ndarray, ...]) -> float:
    """The area of a polygon less its holes'."""
    return abs(polygon_area(poly)) - sum(abs(polygon_area(h)) for h in holes)


def estimate_vertices(poly: np.ndarray, max_area: float | None, min_angle: float = 30.0,
                      holes: tuple[np.ndarray, ...] = ()) -> float:
    """About how many vertices Triangle's quality mesh of ``poly`` will have, before any is made.

    Fitted to 420 meshes of ellipses, lassos, clicked polygons, stars and strips, and
    within about 10% of the real count from 1,000 vertices up (tests/test_mesh_density.py
    checks it on other shapes). The interior gives 0.81 vertices per ``max_area`` (a
    quality mesh's triangles average about ``max_area / 1.6``), or, for a thin shape,
    the ``L / w`` triangles a strip of length L and width w needs (perimeter^2 / area
    is ``4 L / w`` for it), whichever is more; the shape term's factor grows with the
    angle bound as triangles get rounder. Each contour edge adds 0.24 vertices per
    ``sqrt(max_area)`` of its length, or, where the contour's points lie closer than
    that, 2.3 for its point and the graded layer of smaller triangles around it, plus
    a little for each halving of the spacing (a pair of points very close together).
    ``holes`` take their area off the shape's and add their edges to its contour's.
    """
    area = _area(poly, holes)
    edges = np.concatenate([np.linalg.norm(ring - np.roll(ring, -1, axis=0), axis=1)
                            for ring in (poly, *holes)])
    perimeter = float(edges.sum())
    by_shape = 0.26 * (min_angle / 30.0) * perimeter * perimeter / area
    side = np.sqrt(max_area) if max_area is not None else np.inf
    interior = max(0.81 * area / max_area if max_area is not None else 0.0, by_shape)
    pieces = edges / side
    graded = np.log2(np.maximum(1.0, min(side, np.sqrt(area)) / np.maximum(edges, 1e-300)))
    boundary = (0.24 * np.maximum(pieces, 1.0) + 2.3 * np.maximum(0.0, 1.0 - pieces)
                + 0.07 * graded)
    return float(interior + boundary.sum())


def max_area_for_vertices(poly: np.ndarray, vertices: float, min_angle: float = 30.0,
                          holes: tuple[np.ndarray, ...] = ()) -> float:
    """The largest triangle area (px^2) whose mesh of ``poly`` (less its ``holes``)
    :func:`estimate_vertices` puts at ``vertices``; the shape's own area where even that
    makes more (the fewest a shape can have)."""
    area = _area(poly, holes)
    low, high = np.log(area) - 60.0, np.log(area)  # the estimate falls as the area grows
    if estimate_vertices(poly, area, min_angle, holes) >= vertices:
        return float(area)
    for _ in range(40):
        mid = 0.5 * (low + high)
        if estimate_vertices(poly, float(np.exp(mid)), min_angle, holes) > vertices:
            low = mid
        else:
            high = mid
    return float(np.exp(0.5 * (low + high)))


def triangulate(contour, handles=(), max_area: float | None = None,
                min_angle: float = 30.0, holes=(), inner=()) -> TriMesh:
    """Quality-triangulate the region inside the contour and outside its ``holes``
    (:func:`validate_holes`), through the points ``inner`` (vertices of the mesh, for
    instance points along bones; checked as handles are), then attach the handles to it.

    The mesh depends on the contour, the holes and the density alone, never on the
    handles (:func:`attach_handles`), so that adding, moving or removing a handle changes
    no vertex. Raises ContourError for a bad handle set (see there), or for a mesh
    estimated (:func:`estimate_vertices`) or found to need more than ``MAX_TRIANGLES``
    triangles: Triangle may add at most ``MAX_STEINER_POINTS`` points, which bounds its
    time and memory.
    """
    poly = validate_contour(contour)
    gaps = validate_holes(holes, poly)
    hp = check_handle_points(handles, poly, holes=gaps)
    through = check_handle_points(inner, poly, holes=gaps)
    if max_area is not None and not (np.isfinite(max_area) and max_area > 0):
        raise ContourError("the maximum triangle area must be a positive number")
    estimate = estimate_vertices(poly, max_area, min_angle, gaps)
    if estimate > MAX_STEINER_POINTS:
        area = _area(poly, gaps)
        bound = "none" if max_area is None else f"{max_area:g} px^2"
        raise ContourError(f"the mesh would have about {estimate:.3g} vertices (contour area "
                           f"{area:.4g} px^2, maximum triangle area {bound}, "
                           f"{len(poly)} points); at most {MAX_STEINER_POINTS} are allowed: "
                           "choose a larger maximum area or a less thin contour")
    rings = (poly, *gaps)
    starts = np.cumsum([0] + [len(r) for r in rings])
    n_c = int(starts[-1])
    segments = np.concatenate([np.stack([np.arange(len(r)), (np.arange(len(r)) + 1) % len(r)],
                                        axis=1) + start for r, start in zip(rings, starts)])
    vertices = np.concatenate(rings + ((through,) if len(through) else ()))
    opts = (f"pq{min_angle:g}QS{MAX_STEINER_POINTS}"
            + (f"a{max_area:.12g}" if max_area is not None else ""))
    shape = {"vertices": vertices, "segments": segments}
    if gaps:  # a point inside each hole: Triangle eats the triangles around it
        inner = shapely.point_on_surface(_polygons(gaps))
        shape["holes"] = shapely.get_coordinates(inner)
    try:
        out = tr.triangulate(shape, opts)
    except Exception as exc:  # Triangle reports problems as plain exceptions
        raise ContourError(f"triangulation failed: {exc}") from None
    points, tris = out["vertices"].astype(np.float64), out["triangles"].astype(np.int64)
    if len(points) >= n_c + MAX_STEINER_POINTS or len(tris) > MAX_TRIANGLES:
        raise ContourError(f"the mesh needs more than {MAX_STEINER_POINTS} vertices or "
                           f"{MAX_TRIANGLES} triangles (a contour part too thin for the "
                           f"{min_angle:g} degree quality bound); choose a larger maximum "
                           "area or a less thin contour")
    if len(tris) == 0:
        raise ContourError("triangulation produced no triangles")
    if not np.allclose(points[:len(vertices)], vertices):
        raise ContourError("triangulation moved an input point (points too close together)")
    tris = np.where((triangle_areas(points, tris) < 0)[:, None], tris[:, [0, 2, 1]], tris)
    used = np.zeros(len(points), bool)
    used[tris.ravel()] = True
    if not used[:n_c].all():
        raise ContourError("a contour point is not part of the mesh")
    return TriMesh(points, tris, attach_handles(points, hp), poly, hp, gaps)


def check_handle_points(handles, poly: np.ndarray, on_edge_tol: float = 1e-6,
                        holes: tuple[np.ndarray, ...] = ()) -> np.ndarray:
    """Handle rest points as an (H, 2) array, or a ContourError: over ``MAX_HANDLES``
    handles, a point that is not finite, outside the contour or inside one of its
    ``holes`` (more than ``on_edge_tol`` from its edge). Repeated points share a vertex
    (:func:`attach_handles`)."""
    hp = np.asarray(handles, dtype=np.float64).reshape(-1, 2)
    if len(hp) > MAX_HANDLES:
        raise ContourError(f"{len(hp)} handles; at most {MAX_HANDLES} are allowed")
    if not np.isfinite(hp).all():
        raise ContourError("a handle has NaN or infinite coordinates")
    low, high = poly.min(axis=0) - on_edge_tol, poly.max(axis=0) + on_edge_tol
    away = ((hp < low) | (hp > high)).any(axis=1)
    if len(hp) and not away.any():
        inside = point_in_polygon(hp, poly)
        if not inside.all():
            dist, _ = distance_to_segments(hp[~inside], poly)
            away[np.flatnonzero(~inside)[dist > on_edge_tol]] = True
    if away.any():
        k = int(np.flatnonzero(away)[0])
        raise ContourError(f"handle {k + 1} at ({hp[k, 0]:g}, {hp[k, 1]:g}) lies outside the "
                           "contour")
    if holes and len(hp):
        gaps = shapely.MultiPolygon(list(_polygons(holes)))
        shapely.prepare(gaps)
        inside = np.flatnonzero(shapely.contains_xy(gaps, hp[:, 0], hp[:, 1]))
        far = inside[shapely.distance(gaps.boundary, shapely.points(hp[inside])) > on_edge_tol]
        if far.size:
            k = int(far[0])
            raise ContourError(f"handle {k + 1} at ({hp[k, 0]:g}, {hp[k, 1]:g}) lies in a hole "
                               "of the shape")
    return snap(hp)


def attach_handles(points: np.ndarray, handle_points: np.ndarray) -> np.ndarray:
    """Each handle's mesh vertex: the one nearest its rest point. A handle moves its
    vertex by its own displacement; handles closer than the mesh's edges may share one,
    and are merged where they move it alike (:class:`ebd.solver.deform.DeformSolver`)."""
    if len(handle_points) == 0:
        return np.zeros(0, dtype=np.int64)
    _, ids = cKDTree(points).query(handle_points)
    return np.asarray(ids, dtype=np.int64)


def gradient_operators(points: np.ndarray, triangles: np.ndarray):
    """Sparse (T, N) operators Dx, Dy: the per-triangle constant gradient of a P1 field."""
    x, y = points[:, 0], points[:, 1]
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1x, e1y, e2x, e2y = x[b] - x[a], y[b] - y[a], x[c] - x[a], y[c] - y[a]
    det = e1x * e2y - e2x * e1y
    # rows of [[e1x, e2x], [e1y, e2y]]^-1: coefficients of (f1 - f0), (f2 - f0)
    inverse = ((e2y / det, -e2x / det), (-e1y / det, e1x / det))
    t = len(triangles)
    rows = np.repeat(np.arange(t), 3)
    ops = []
    for axis in (0, 1):
        c1, c2 = inverse[0][axis], inverse[1][axis]
        vals = np.stack([-(c1 + c2), c1, c2], axis=1).ravel()
        ops.append(sp.csr_matrix((vals, (rows, triangles.ravel())), shape=(t, len(points))))
    return ops[0], ops[1]


def unique_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All edges (E, 2) of a triangle mesh, and those on its boundary (of one triangle
    only: the outline, its holes' too)."""
    edges = np.sort(np.asarray(triangles, np.int64)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2),
                    axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return unique, unique[counts == 1]


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """The edges (E, 2) on the boundary of ``triangles`` (:func:`unique_edges`)."""
    return unique_edges(triangles)[1]


def outline_crosses(points: np.ndarray, edges: np.ndarray) -> bool:
    """Whether the outline ``edges`` (:func:`boundary_edges`) at ``points`` (N, 2) crosses
    itself: two of its edges meet elsewhere than at an end they share. A map without a
    flipped triangle whose outline does not cross itself is one-to-one; one whose outline
    crosses draws some of the shape over itself."""
    if not len(edges):
        return False
    return not bool(shapely.is_simple(shapely.multilinestrings(np.asarray(points)[edges])))


def flipped_triangles(points: np.ndarray, triangles: np.ndarray) -> int:
    """Number of triangles with negative signed area (rest triangles are positive)."""
    return int(np.count_nonzero(triangle_areas(points, triangles) < 0))
