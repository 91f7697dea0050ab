"""Local step of image-sensitive shape deformation (Section 4.2, Theorems 3 and 4).

Every triangle's Jacobian is projected onto its allowed set G_x through the
signed 2x2 SVD, in closed form over all triangles at once.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import defaults


def rotation(angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 2, 2) for angles (N,)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def signed_svd(J: np.ndarray):
    """Signed SVD of (N, 2, 2) matrices: ``J = U diag(s1, s2) V^T``.

    ``U`` and ``V`` are rotations, ``s1 >= |s2|``, and ``s2 < 0`` exactly when
    ``det J < 0``. Returns ``(U, s1, s2, V)``.
    """
    a, b, c, d = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
    E, F = (a + d) / 2, (a - d) / 2
    G, H = (c + b) / 2, (c - b) / 2
    Q, R = np.hypot(E, H), np.hypot(F, G)
    a1, a2 = np.arctan2(G, F), np.arctan2(H, E)
    theta, phi = (a2 - a1) / 2, (a2 + a1) / 2
    return rotation(phi), Q + R, Q - R, rotation(-theta)


def allowed_set_params(lam: np.ndarray, lambda_s: float, lambda_r: float):
    """Split saliency into the two regimes: ``(in_as, alpha, beta)``.

    ``in_as`` marks triangles with ``lam <= lambda_s`` (sets G_as(alpha),
    ``alpha = lam / lambda_s``); the others use G_sr(beta) with ``beta``
    rising linearly to 1 at ``lambda_r``.
    """
    lam = np.asarray(lam, dtype=np.float64)
    in_as = lam <= lambda_s
    alpha = np.clip(lam / lambda_s, 0.0, 1.0)
    beta = np.clip((lam - lambda_s) / (lambda_r - lambda_s), 0.0, 1.0)
    return in_as, alpha, beta


@dataclass(frozen=True)
class AllowedSets:
    """Per-triangle bounds of the allowed sets, fixed while the handles move.

    ``in_as`` picks Theorem 3's sets G_as (anisotropy at most ``u``, finite
    where ``finite_u``) over Theorem 4's G_sr (scale in ``[lo, hi]``).
    """

    in_as: np.ndarray
    u: np.ndarray
    finite_u: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    u2p1: np.ndarray  # u^2 + 1

    def take(self, triangles: np.ndarray) -> "AllowedSets":
        """The sets of the ``triangles`` alone (indices)."""
        return AllowedSets(*(getattr(self, f.name)[triangles] for f in fields(self)))

    @classmethod
    def from_saliency(cls, lam: np.ndarray, lambda_s: float = defaults.LAMBDA_S,
                      lambda_r: float = defaults.LAMBDA_R,
                      eta: float = defaults.ETA) -> "AllowedSets":
        """The sets of Section 4.1 for per-triangle saliency ``lam``."""
        in_as, alpha, beta = allowed_set_params(lam, lambda_s, lambda_r)
        # bounds too large for a float are unbounded: their limit sets
        with np.errstate(divide="ignore", over="ignore"):
            u_as = np.where(alpha > 0, alpha ** (-eta), np.inf)
            hi = np.where(beta > 0, beta ** (-eta), np.inf)
            finite_u = np.isfinite(u_as) & np.isfinite(u_as * u_as)
            u = np.where(finite_u, u_as, 1.0)
            return cls(in_as, u, finite_u, beta ** eta, hi, u * u + 1.0)


def project_singular_values(s1, s2, sets: AllowedSets):
    """Projected singular values ``(t1, t2)`` (Theorem 3) or scale ``(t, t)`` (Theorem 4)."""
    u, finite_u = sets.u, sets.finite_u
    # Theorem 3: only the upper bound u can bind for ordered singular values
    inside = np.where(finite_u, s2 * u >= s1, s2 >= 0)
    t = (u * s1 + s2) / sets.u2p1
    t1_as = np.where(inside, s1, np.where(finite_u, u * t, s1))
    t2_as = np.where(inside, s2, np.where(finite_u, t, np.maximum(s2, 0.0)))
    # Theorem 4: sigma R with sigma clamped to [l(beta), u(beta)]
    sigma = np.clip((s1 + s2) / 2.0, sets.lo, sets.hi)
    return np.where(sets.in_as, t1_as, sigma), np.where(sets.in_as, t2_as, sigma)


def similarity_parts(a, b, c, d):
    """The similarity ``[[E, -H], [H, E]]`` and anti-similarity ``[[F, G], [G, -F]]`` parts
    of ``[[a, b], [c, d]]`` and their magnitudes: ``(E, F, G, H, Q, R)``."""
    E, F = (a + d) / 2, (a - d) / 2
    G, H = (c + b) / 2, (c - b) / 2
    Q, R = np.sqrt(E * E + H * H), np.sqrt(F * F + G * G)  # 8x faster than np.hypot
    return E, F, G, H, Q, R


def project_entries(a, b, c, d, sets: AllowedSets, rigidity: float = 0.0):
    """Project Jacobians given by their entries ``[[a, b], [c, d]]`` (arrays of shape (N,)).

    Uses the split of a 2x2 matrix into a similarity ``[[E, -H], [H, E]]`` and
    an anti-similarity ``[[F, G], [G, -F]]``: their magnitudes ``Q``, ``R`` give
    the signed singular values ``Q + R``, ``Q - R``, and projecting them to
    ``(t1, t2)`` only rescales the two parts (same rotations U, V), so no
    trigonometry or matrix products are needed. Returns the projected entries
    and ``||J - P(J)||^2`` per triangle.

    With ``rigidity`` ``mu > 0`` it is the local step of the regularised energy
    ``||J - g||^2 + mu ||J - R||^2`` (``g`` in the allowed set, ``R`` a rotation):
    both are projected, and the entries returned are the global step's target
    ``(P(J) + mu R(J)) / (1 + mu)``, with the two distances' sum.
    """
    E, F, G, H, Q, R = similarity_parts(a, b, c, d)
    t1, t2 = project_singular_values(Q + R, Q - R, sets)
    q_new, r_new = (t1 + t2) / 2, (t1 - t2) / 2
    # parts negligible next to the other carry no usable rotation; below 1e-150 the
    # squares above lose precision to subnormal numbers, so such parts count as zero
    tiny = 1e-14 * (Q + R) + 1e-150
    safe_q = Q > tiny
    kq = np.divide(q_new, Q, out=np.zeros_like(Q), where=safe_q)
    kr = np.divide(r_new, R, out=np.zeros_like(R), where=R > tiny)
    # a pure anti-similarity has no rotation of its own: take the identity's
    Es = np.where(safe_q, kq * E, q_new)
    Hs, Fs, Gs = kq * H, kr * F, kr * G
    # the two parts are orthogonal, each of squared norm 2 |part|^2; rescaling a part
    # by k moves it by |1 - k| |part|, so the distance needs no entries where it is safe
    dist2 = 2.0 * ((Q - q_new) ** 2 + (R - r_new) ** 2)
    odd = ~safe_q | (R <= tiny)
    if odd.any():
        dist2[odd] = 2.0 * ((E - Es) ** 2 + (H - Hs) ** 2 + (F - Fs) ** 2 + (G - Gs) ** 2)[odd]
    if rigidity > 0:
        # the nearest rotation is the similarity part rescaled to norm 1 (the identity
        # where that part vanishes); its distance is 2 ((Q - 1)^2 + R^2)
        kr_rot = np.divide(1.0, Q, out=np.zeros_like(Q), where=safe_q)
        Er, Hr = np.where(safe_q, kr_rot * E, 1.0), kr_rot * H
        w = 1.0 / (1.0 + rigidity)
        Es, Hs = w * (Es + rigidity * Er), w * (Hs + rigidity * Hr)
        Fs, Gs = w * Fs, w * Gs
        dist2 = dist2 + rigidity * 2.0 * ((Q - 1.0) ** 2 + R * R)
    return (Es + Fs, Gs - Hs, Hs + Gs, Es - Fs), dist2


def project(J: np.ndarray, lam: np.ndarray, lambda_s: float = defaults.LAMBDA_S,
            lambda_r: float = defaults.LAMBDA_R,
            eta: float = defaults.ETA) -> np.ndarray:
    """The nearest member of each triangle's allowed set G_x to its Jacobian (N, 2, 2)."""
    sets = AllowedSets.from_saliency(lam, lambda_s, lambda_r, eta)
    (a, b, c, d), _ = project_entries(J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1], sets)
    out = np.empty_like(J)
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = a, b, c, d
    return out


def saliency_ranks(saliency: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Each triangle's area-weighted mid-rank in the shape's own saliency, in (0, 1):
    the share of the shape's area less salient than it, plus half its ties."""
    values, inverse = np.unique(saliency, return_inverse=True)
    weight = np.bincount(inverse, weights=area, minlength=len(values))
    below = np.concatenate([[0.0], np.cumsum(weight)[:-1]])
    return (below + 0.5 * weight)[inverse] / weight.sum()


def entry_hessians(a, b, c, d, sets: AllowedSets, rigidity: float = 0.0) -> np.ndarray:
    """The Hessians (N, 4, 4) by ``(a, b, c, d)`` of :func:`project_entries`' distance
    ``||J - P(J)||^2 + mu ||J - R(J)||^2`` at Jacobians of positive determinant, each made
    positive semi-definite.

    The distance is a function ``phi(Q, R)`` of the two parts' magnitudes alone. Its
    Hessian splits into the magnitudes' 2x2 block ``4 (I - dP) + 4 mu I`` (``dP`` the
    projection's derivative, a projector where the set is convex in ``(Q, R)``) and each
    part's turn, of curvature ``phi_Q / Q`` and ``phi_R / R``, which is negative where the
    rigidity term pulls a shrunk similarity part outward (the twist of Smith, de Goes and
    Kim 2019) and is clamped to 0 there."""
    E, F, G, H, Q, R = similarity_parts(a, b, c, d)
    s1, s2 = Q + R, Q - R
    t1, t2 = project_singular_values(s1, s2, sets)
    q_new, r_new = (t1 + t2) / 2, (t1 - t2) / 2
    # dP in (Q, R), symmetric: the identity inside G_as; onto the ray (u, 1) on its edge
    # ((u + 1, u - 1) in (Q, R)); onto the scale (1, 0) inside G_sr's interval, 0 outside
    u = sets.u
    inside = np.where(sets.finite_u, s2 * u >= s1, s2 >= 0)
    ray = sets.in_as & ~inside & sets.finite_u
    along = 1.0 / (2.0 * sets.u2p1)
    d_qq = np.where(ray, (u + 1.0) ** 2 * along, 1.0)
    d_qr = np.where(ray, (u * u - 1.0) * along, 0.0)
    d_rr = np.where(ray, (u - 1.0) ** 2 * along, 1.0)
    sr = ~sets.in_as
    d_qq = np.where(sr, ((Q > sets.lo) & (Q < sets.hi)).astype(np.float64), d_qq)
    d_qr, d_rr = np.where(sr, 0.0, d_qr), np.where(sr, 0.0, d_rr)
    # the magnitudes' block 4 (I - dP) + 4 mu I
    rq, rqr, rr = 4.0 * (1.0 + rigidity - d_qq), -4.0 * d_qr, 4.0 * (1.0 + rigidity - d_rr)
    phi_q = 4.0 * (Q - q_new) + 4.0 * rigidity * (Q - 1.0)
    phi_r = 4.0 * (R - r_new) + 4.0 * rigidity * R
    tiny = 1e-12 * Q + 1e-150
    turn_q = np.maximum(phi_q / np.maximum(Q, tiny), 0.0)
    # a vanishing part turns with the curvature of its magnitude (phi is smooth there)
    turn_r = np.maximum(np.divide(phi_r, R, out=rr.copy(), where=R > tiny), 0.0)
    # each part's unit direction, (e, h) and (f, g); the turn is at right angles to it
    e, h = E / np.maximum(Q, tiny), H / np.maximum(Q, tiny)
    vanishing = R <= tiny
    f = np.where(vanishing, 1.0, F / np.maximum(R, tiny))
    g = np.where(vanishing, 0.0, G / np.maximum(R, tiny))
    eh, fg = (rq - turn_q) * e * h, (rr - turn_r) * f * g
    parts = [[rq * e * e + turn_q * h * h, eh, rqr * e * f, rqr * e * g],  # by (E, H, F, G)
             [eh, rq * h * h + turn_q * e * e, rqr * h * f, rqr * h * g],
             [rqr * e * f, rqr * h * f, rr * f * f + turn_r * g * g, fg],
             [rqr * e * g, rqr * h * g, fg, rr * g * g + turn_r * f * f]]
    return _by_entries(parts)


def _by_entries(parts: list[list[np.ndarray]]) -> np.ndarray:
    """A Hessian by ``(E, H, F, G)`` (4 x 4 arrays of shape (N,)) taken to ``(a, b, c, d)``
    (N, 4, 4), where ``a = E + F``, ``b = G - H``, ``c = H + G``, ``d = E - F``."""
    def combine(E, H, F, G):
        return [E + F, G - H, H + G, E - F]
    columns = [combine(*row) for row in parts]  # [y][x]
    rows = [combine(*(columns[y][x] for y in range(4))) for x in range(4)]  # [x][x']
    return 0.25 * np.stack([np.stack(r, axis=1) for r in rows], axis=2)
