"""Local step of content-aware resizing (Section 3.2, Theorem 2 as corrected in
docs/paper-corrections.md).

Each quad q gets an axis-aligned scaling g_q = diag(a, b) that minimises
``Gamma(a, b) = D1 a^2 - 2 E1 a + D2 b^2 - 2 E2 b`` over the allowed cone.
"""
from __future__ import annotations

import numpy as np


def psi(lam: np.ndarray, r: float, gamma: float, beta: float) -> np.ndarray:
    """Largest allowed anisotropy ``(beta lam + gamma r) / (beta lam + 1)`` for ``r >= 1``."""
    lam = np.asarray(lam, dtype=np.float64)
    return (beta * lam + gamma * r) / (beta * lam + 1.0)


def gamma_objective(a, b, D1, E1, D2, E2):
    """Gamma(a, b) of Theorem 2 (with the squares the theorem misprints)."""
    return D1 * a * a - 2.0 * E1 * a + D2 * b * b - 2.0 * E2 * b


def project_cone(D1, E1, D2, E2, psi_q):
    """Minimise Gamma over ``b <= a <= psi b, a, b >= 0`` for every quad at once.

    All arguments are arrays of one shape, or broadcast to one (``psi_q >= 1``);
    returns ``(a, b)``. Off the cone's inside the minimiser lies on one of its two
    rays: on ``a = c b`` it is ``b = max(n / m, 0)`` with ``n = c E1 + E2`` and
    ``m = c^2 D1 + D2``, where Gamma is ``-n b``, so the lower of the two is the ray
    with the larger ``n b``.
    """
    args = [np.asarray(v, dtype=np.float64) for v in (D1, E1, D2, E2, psi_q)]
    if len({arg.shape for arg in args}) > 1:
        args = np.broadcast_arrays(*args)
    D1, E1, D2, E2, psi_q = args
    a_hat = E1 / D1
    b_hat = E2 / D2
    free_ok = (b_hat <= a_hat) & (a_hat <= psi_q * b_hat) & (b_hat >= 0)
    n_eq = E1 + E2  # the ray a = b
    t_eq = np.maximum(n_eq / (D1 + D2), 0.0)
    n_psi = psi_q * E1 + E2  # the ray a = psi b
    b_psi = np.maximum(n_psi / (psi_q * psi_q * D1 + D2), 0.0)
    use_eq = n_eq * t_eq >= n_psi * b_psi
    a = np.where(free_ok, a_hat, np.where(use_eq, t_eq, psi_q * b_psi))
    b = np.where(free_ok, b_hat, np.where(use_eq, t_eq, b_psi))
    return a, b


def anisotropy_bound(lam, r: float, gamma: float, beta: float) -> np.ndarray:
    """Each quad's ``psi`` for a target ratio ``r = s_x / s_y`` of either order: computed
    from ``r`` if ``r >= 1``, else from ``1 / r``."""
    return psi(lam, r if r >= 1.0 else 1.0 / r, gamma, beta)


def local_step(D1, E1, D2, E2, psi_q, wide: bool):
    """The EBD resizing local step for either axis order.

    ``wide`` (``r = s_x / s_y >= 1``): the cone is ``b <= a <= psi b``; otherwise the
    roles of the axes swap: ``a <= b <= psi a``. ``psi_q`` is
    :func:`anisotropy_bound`'s. Returns the per-quad ``(a, b)``.
    """
    if wide:
        return project_cone(D1, E1, D2, E2, psi_q)
    b, a = project_cone(D2, E2, D1, E1, psi_q)
    return a, b


def project_similarity(D1, E1, D2, E2):
    """Minimise Gamma over the uniform scalings ``a = b = t >= 0``: ``t = max((E1 + E2) /
    (D1 + D2), 0)`` (the paper's similarity set on an axis-aligned quad)."""
    return np.maximum((np.asarray(E1) + E2) / (np.asarray(D1) + D2), 0.0)


def protected_step(D1, E1, D2, E2, psi_q, wide: bool, protect, keep):
    """The local step of a grid whose quads are partly protected and partly kept in size.

    A quad's energy is ``(1 - k) ((1 - w) d_S^2 + w d_U^2) + k |J - I|^2`` for its
    protect weight ``w`` and keep-size weight ``k`` (both in [0, 1]): ``d_S`` is the
    distance to the saliency's cone (:func:`local_step`), ``d_U`` to the uniform scalings
    (:func:`project_similarity`), and ``I`` the identity. For fixed ``J`` it is
    ``|J - g|^2`` plus a constant, with ``g`` the same blend of the three minimisers,
    so the global step needs only ``g``. Returns the scalings ``g = (a, b)`` and each
    quad's Gamma part of the energy (the blend of the three Gammas).
    """
    a_s, b_s = local_step(D1, E1, D2, E2, psi_q, wide)
    t = project_similarity(D1, E1, D2, E2)
    w, k = np.asarray(protect, np.float64), np.asarray(keep, np.float64)
    a = (1.0 - k) * ((1.0 - w) * a_s + w * t) + k
    b = (1.0 - k) * ((1.0 - w) * b_s + w * t) + k
    gam = ((1.0 - k) * ((1.0 - w) * gamma_objective(a_s, b_s, D1, E1, D2, E2)
                        + w * gamma_objective(t, t, D1, E1, D2, E2))
           + k * gamma_objective(1.0, 1.0, D1, E1, D2, E2))
    return (a, b), gam
