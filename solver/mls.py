"""Rigid moving least squares (Schaefer, McPhail, Warren 2006), the ``mls`` method."""
from __future__ import annotations

import numpy as np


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
