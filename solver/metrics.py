"""Distortion measures used to compare methods."""
from __future__ import annotations

import numpy as np

from .trimesh import gradient_operators, triangle_areas


def _parts(rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray):
    """Magnitudes ``(Q, R)`` of each Jacobian's similarity and anti-similarity parts."""
    Dx, Dy = gradient_operators(rest, triangles)
    gx, gy = Dx @ deformed, Dy @ deformed
    a, b, c, d = gx[:, 0], gy[:, 0], gx[:, 1], gy[:, 1]
    return np.hypot((a + d) / 2, (c - b) / 2), np.hypot((a - d) / 2, (c + b) / 2)


def rigidity_deviation(rest: np.ndarray, deformed: np.ndarray,
                       triangles: np.ndarray) -> np.ndarray:
    """Per triangle, the distance of its Jacobian from the nearest rotation, per unit
    of length: ``sqrt((Q - 1)^2 + R^2)`` (0 for a rigid motion)."""
    q, r = _parts(rest, deformed, triangles)
    return np.hypot(q - 1.0, r)


def similarity_deviation(rest: np.ndarray, deformed: np.ndarray,
                         triangles: np.ndarray) -> np.ndarray:
    """Per triangle, how far its Jacobian is from a similarity: ``R / Q``.

    A 2x2 Jacobian splits into a similarity part of magnitude ``Q`` and an
    anti-similarity part of magnitude ``R`` (its signed singular values are
    ``Q + R`` and ``Q - R``). ``R / Q`` is 0 for a rotation-and-scale, ``(a - b) /
    (a + b)`` for a stretch ``diag(a, b)``, and above 1 for a flipped triangle.
    """
    q, r = _parts(rest, deformed, triangles)
    return np.divide(r, q, out=np.full_like(q, np.inf), where=q > 0)


def salient_distortion(rest: np.ndarray, deformed: np.ndarray, triangles: np.ndarray,
                       saliency: np.ndarray, rigid: bool = False) -> float:
    """The saliency- and area-weighted mean of :func:`similarity_deviation` (or, with
    ``rigid``, of :func:`rigidity_deviation`).

    Low when the detailed parts of the image keep their shape (up to rotation
    and scale, or up to rotation); an unweighted mean is returned when the
    saliency is all zero.
    """
    measure = rigidity_deviation if rigid else similarity_deviation
    dev = np.minimum(measure(rest, deformed, triangles), 10.0)
    w = np.abs(triangle_areas(rest, triangles)) * np.clip(saliency, 0.0, 1.0)
    if w.sum() <= 0:
        w = np.abs(triangle_areas(rest, triangles))
    return float(np.sum(w * dev) / np.sum(w))
