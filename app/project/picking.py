"""Picking and painting on the canvas, without Qt: handles, contour points, lassos, mask
strokes, points on the mesh.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ebd.project.objects import Point, as_point


def pick(points: Sequence, p, radius: float) -> int | None:
    """The index of the point nearest to ``p`` if it lies within ``radius``."""
    if not len(points):
        return None
    d = np.linalg.norm(np.asarray(points, float).reshape(-1, 2) - np.asarray(p, float), axis=1)
    i = int(np.argmin(d))
    return i if d[i] <= radius else None


def click_selection(selected: set[int], i: int, toggle: bool) -> set[int]:
    """The selection after a click on handle ``i``: ``toggle`` (Shift) flips it in or
    out; a plain click selects it alone unless it is selected (a drag then moves all)."""
    if toggle:
        return selected ^ {i}
    return set(selected) if i in selected else {i}


def band_selection(points: Sequence, a, b) -> set[int]:
    """The indices of the points inside the rectangle with corners ``a`` and ``b``."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    t = np.asarray(points, float).reshape(-1, 2)
    return {int(i) for i in np.flatnonzero(((t >= lo) & (t <= hi)).all(axis=1))}


def contour_click(contour: Sequence, p, radius: float) -> str:
    """What a click at ``p`` does to an open contour: "close" on its first point once it
    has three, else "add"."""
    return "close" if len(contour) >= 3 and pick(contour, p, radius) == 0 else "add"


def extend_lasso(lasso: list[Point] | None, press, p, step: float,
                 may_start: bool) -> list[Point] | None:
    """The lasso after the mouse moved to ``p`` (pressed at ``press``): it starts once a
    drag exceeds ``step`` (when ``may_start``) and then gains a point every ``step``."""
    if lasso is None:
        if not may_start or np.linalg.norm(np.subtract(p, press)) <= step:
            return None
        lasso = [as_point(press)]
    if np.linalg.norm(np.subtract(p, lasso[-1])) >= step:
        lasso.append(as_point(p))
    return lasso


def paint_segment(mask: np.ndarray, a, b, radius: float, value: bool,
                  hardness: float = 1.0, strength: float = 1.0) -> None:
    """Paint (``value`` true) or erase the segment a-b into ``mask`` (H, W).

    A bool mask is set to ``value`` at the pixels whose centres lie within ``radius`` of
    the segment. A uint8 mask (weights, 255 full) gets a feathered stroke of weight
    ``strength`` (0-1): full within ``hardness * radius``, falling linearly to nothing at
    ``radius``; painting keeps the larger weight, erasing lowers each pixel to at most
    one minus the stroke's."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    h, w = mask.shape
    lo = np.floor(np.minimum(a, b) - radius).astype(int)
    hi = np.ceil(np.maximum(a, b) + radius).astype(int)
    x0, y0 = max(lo[0], 0), max(lo[1], 0)
    x1, y1 = min(hi[0], w), min(hi[1], h)
    if x0 >= x1 or y0 >= y1:
        return
    ys, xs = np.mgrid[y0:y1, x0:x1]
    px = np.stack([xs + 0.5, ys + 0.5], axis=-1)
    ab = b - a
    t = np.clip(((px - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
    d = np.linalg.norm(px - (a + t[..., None] * ab), axis=-1)
    if mask.dtype == bool:
        mask[y0:y1, x0:x1][d <= radius] = value
        return
    soft = max(radius * (1.0 - hardness), 1e-9)
    weight = 255.0 * float(np.clip(strength, 0.0, 1.0))
    stroke = np.round(weight * np.clip((radius - d) / soft, 0.0, 1.0)).astype(np.uint8)
    part = mask[y0:y1, x0:x1]
    if value:
        np.maximum(part, stroke, out=part)
    else:
        np.minimum(part, 255 - stroke, out=part)


def _barycentric(p, vertices: np.ndarray, triangles: np.ndarray):
    """The second and third barycentric coordinates of ``p`` in every triangle, and
    which triangles hold it."""
    v, tris = np.asarray(vertices, float), np.asarray(triangles)
    a, b, c = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
    d = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    ok = np.abs(d) > 1e-12
    d = np.where(ok, d, 1.0)
    l1 = ((p[0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (p[1] - a[:, 1]) * (c[:, 0] - a[:, 0])) / d
    l2 = ((b[:, 0] - a[:, 0]) * (p[1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (p[0] - a[:, 0])) / d
    return l1, l2, ok & (l1 >= -1e-9) & (l2 >= -1e-9) & (l1 + l2 <= 1 + 1e-9)


def triangles_at(p, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Which triangles of a mesh shown at ``vertices`` hold the point ``p`` (T,) bool."""
    return _barycentric(p, vertices, triangles)[2]


def rest_point(p, vertices: np.ndarray, triangles: np.ndarray,
               rest: np.ndarray) -> np.ndarray | None:
    """The rest-shape point under ``p`` on a mesh shown deformed to ``vertices`` (the
    same barycentric coordinates in the first triangle that holds it), or None when
    no triangle does."""
    l1, l2, holds = _barycentric(p, vertices, triangles)
    hit = np.flatnonzero(holds)
    if len(hit) == 0:
        return None
    t, r, tris = hit[0], np.asarray(rest, float), np.asarray(triangles)
    l1, l2 = l1[t], l2[t]
    return (1 - l1 - l2) * r[tris[t, 0]] + l1 * r[tris[t, 1]] + l2 * r[tris[t, 2]]
