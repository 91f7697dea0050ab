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
