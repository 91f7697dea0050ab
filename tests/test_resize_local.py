"""Theorem 2's closed-form local step against a generic constrained minimiser."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from ebd.solver.resize_local import (
    anisotropy_bound,
    gamma_objective,
    local_step,
    project_cone,
    psi,
)

from .conftest import BUDGET

finite = st.floats(-50, 50, allow_nan=False)
positive = st.floats(0.1, 50, allow_nan=False)


def brute_force(D1, E1, D2, E2, lo_ratio_axis, psi_q):
    """Minimise Gamma over the cone by scipy's TNC, the cone written as ``p u + q v`` over
    ``p, q >= 0`` for its two edges ``u``, ``v``: only bounds, which a cone of ``psi = 1``
    (a ray) does not make degenerate, as it made SLSQP's two constraints. Gamma is convex
    (``D1, D2 > 0``), so one start finds its minimum; that it is one is checked.

    ``lo_ratio_axis`` 0: ``b <= a <= psi b``; 1: ``a <= b <= psi a``.
    """
    edges = np.array([[1.0, 1.0], [psi_q, 1.0] if lo_ratio_axis == 0 else [1.0, psi_q]])

    def f(w):
        a, b = w @ edges
        grad = np.array([2 * D1 * a - 2 * E1, 2 * D2 * b - 2 * E2])
        return gamma_objective(a, b, D1, E1, D2, E2), edges @ grad

    res = minimize(f, [1.0, 1.0], jac=True, method="TNC", bounds=[(0, None)] * 2)
    w, g = res.x, f(res.x)[1]  # at a minimum: no descent within the bounds
    assert np.all(np.where(w > 0, np.abs(g), -g) <= 1e-5 * (1 + abs(E1) + abs(E2))), res
    return res.fun


@settings(max_examples=BUDGET * 15, deadline=None)
@given(positive, finite, positive, finite, st.floats(1.0, 6.0))
def test_cone_projection_matches_brute_force(D1, E1, D2, E2, psi_q):
    a, b = project_cone(D1, E1, D2, E2, psi_q)
    assert a >= 0 and b >= 0
    assert b <= a * (1 + 1e-12) + 1e-12 and a <= psi_q * b * (1 + 1e-12) + 1e-12
    ours = gamma_objective(a, b, D1, E1, D2, E2)
    ref = brute_force(D1, E1, D2, E2, 0, psi_q)
    assert ours <= ref + 1e-7 * (1 + abs(ref))


@settings(max_examples=BUDGET * 10, deadline=None)
@given(positive, finite, positive, finite, st.floats(0.0, 1.0), st.floats(0.2, 5.0),
       st.floats(1.0, 3.0), st.floats(0.0, 20.0))
def test_local_step_both_axis_orders(D1, E1, D2, E2, lam, r, gamma, beta):
    a, b = local_step(np.array([D1]), np.array([E1]), np.array([D2]), np.array([E2]),
                      anisotropy_bound(np.array([lam]), r, gamma, beta), r >= 1)
    if r >= 1:
        p, axis = float(psi(lam, r, gamma, beta)), 0
        assert b[0] <= a[0] + 1e-9 and a[0] <= p * b[0] + 1e-9
    else:
        p, axis = float(psi(lam, 1 / r, gamma, beta)), 1
        assert a[0] <= b[0] + 1e-9 and b[0] <= p * a[0] + 1e-9
    ours = gamma_objective(a[0], b[0], D1, E1, D2, E2)
    assert ours <= brute_force(D1, E1, D2, E2, axis, p) + 1e-7 * (1 + abs(ours))


def test_feasible_unconstrained_point_is_kept():
    a, b = project_cone(2.0, 3.0, 2.0, 2.0, 2.0)  # (1.5, 1.0) lies in the cone
    assert (a, b) == (1.5, 1.0)


def test_psi_limits():
    assert psi(0.0, 2.0, 2.0, 5.0) == 4.0
    assert psi(1.0, 1.0, 1.0, 5.0) == 1.0
    assert np.all(np.diff(psi(np.linspace(0, 1, 11), 2.0, 2.0, 5.0)) < 0)
