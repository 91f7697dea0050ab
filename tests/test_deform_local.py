"""Theorems 3 and 4 (signed SVD projections) against a generic constrained minimiser."""
import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from ebd.solver.deform_local import allowed_set_params, project, rotation, signed_svd

LS, LR = 0.33, 0.75
entries = st.floats(-3, 3, allow_nan=False)


def member(params, lo, hi):
    """R(phi) diag(t, t / rho) R(psi), rho in [lo, hi] (a point of G_as or G_sr)."""
    t, rho, phi, psi = params
    return (rotation(np.array([phi]))[0] @ np.diag([t, t / rho]) @ rotation(np.array([psi]))[0])


def distance(params, J):
    """``||J - member(params)||^2`` and its gradient in ``(t, rho, phi, psi)`` (a
    rotation's derivative is the rotation by a further quarter turn)."""
    t, rho, phi, psi = params
    R_phi, R_psi, dR_phi, dR_psi = rotation(np.array([phi, psi, phi + np.pi / 2,
                                                      psi + np.pi / 2]))
    S = np.diag([t, t / rho])
    E = J - R_phi @ S @ R_psi
    parts = (R_phi @ np.diag([1.0, 1.0 / rho]) @ R_psi, R_phi @ np.diag([0.0, -t / rho ** 2])
             @ R_psi, dR_phi @ S @ R_psi, R_phi @ S @ dR_psi)
    return np.sum(E ** 2), np.array([-2 * np.sum(E * d) for d in parts])


def brute_force(J, lam):
    in_as, alpha, beta = allowed_set_params(np.array([lam]), LS, LR)
    if in_as[0]:
        hi = 1e6 if alpha[0] == 0 else 1.0 / alpha[0]
        ratio, t_bounds = (1.0 / hi, hi), (0, None)
    else:
        b = beta[0]
        ratio = (1.0, 1.0)
        t_bounds = (b, None if b == 0 else 1.0 / b)
    best = np.inf
    rng = np.random.default_rng(0)
    for _ in range(12):
        x0 = [rng.uniform(0.1, 3), rng.uniform(*np.clip(ratio, 0.2, 5)),
              rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)]
        x0[0] = np.clip(x0[0], t_bounds[0], t_bounds[1] or np.inf)
        res = minimize(distance, x0, args=(J,), jac=True, method="L-BFGS-B",
                       bounds=[t_bounds, ratio, (None, None), (None, None)])
        best = min(best, res.fun)
    return best


# random cases as the Hypothesis profile says (tests/conftest.py: 20 in CI, 1000 with
# HYPOTHESIS_PROFILE=long), on top of the pinned ones below; each costs 12 minimisations
@settings(deadline=None)
@given(entries, entries, entries, entries,
       st.sampled_from([0.0, 0.1, 0.2, 0.33, 0.4, 0.6, 0.75, 0.9]))
# every case of the closed form: inside G_as, its anisotropy bound binding, its limit at
# lambda = 0 with a reflection; G_sr's scale clamped low and high; rigid sets with a
# shear, a reflection, a pure anti-similarity and the zero matrix
@example(1.2, 0.0, 0.0, 0.9, 0.2)
@example(3.0, 0.4, -0.2, 0.5, 0.2)
@example(1.0, 0.0, 0.0, -0.5, 0.0)
@example(0.08, -0.06, 0.06, 0.08, 0.4)
@example(2.5, -1.5, 1.5, 2.5, 0.6)
@example(1.0, 0.8, 0.0, 1.0, 0.9)
@example(-1.0, 0.0, 0.0, 1.0, 0.9)
@example(1.0, 0.0, 0.0, -1.0, 0.4)
@example(0.0, 0.0, 0.0, 0.0, 0.6)
@example(1.5520838783126106e-161, 0.0, 0.0, 1.5520838783126106e-161, 0.4)  # subnormal squares
@example(0.0, 0.0, 0.0, 1.5520838783126106e-161, 0.4)
@example(1e-155, 0.0, 0.0, 0.0, 0.0)
def test_projection_matches_brute_force(a, b, c, d, lam):
    J = np.array([[a, b], [c, d]])
    G = project(J[None], np.array([lam]), LS, LR)[0]
    ours = np.sum((J - G) ** 2)
    assert ours <= brute_force(J, lam) + 1e-6 * (1 + ours)
    # the output lies in its allowed set: no reflection, bounded anisotropy or scale
    assert np.linalg.det(G) >= -1e-12
    s = np.linalg.svd(G, compute_uv=False)
    in_as, alpha, beta = allowed_set_params(np.array([lam]), LS, LR)
    if in_as[0] and alpha[0] > 0:
        assert s[0] <= s[1] / alpha[0] + 1e-9
    if not in_as[0]:
        assert abs(s[0] - s[1]) <= 1e-9
        assert s[0] >= beta[0] - 1e-9 and (beta[0] == 0 or s[0] <= 1 / beta[0] + 1e-9)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.05, 3), st.floats(1.0, 3.0), st.floats(-3, 3), st.floats(-3, 3),
       st.sampled_from([0.0, 0.1, 0.2, 0.5, 0.8]))
def test_members_map_to_themselves(t, rho, phi, psi, lam):
    in_as, alpha, beta = allowed_set_params(np.array([lam]), LS, LR)
    if in_as[0]:
        hi = np.inf if alpha[0] == 0 else 1 / alpha[0]
        rho = min(rho, hi)
    else:
        rho = 1.0
        b = beta[0]
        t = np.clip(t, b, np.inf if b == 0 else 1 / b)
    g = member([t, rho, phi, psi], 1.0, 1.0)
    assert np.abs(project(g[None], np.array([lam]), LS, LR)[0] - g).max() <= 1e-9


def test_signed_svd_reconstructs_and_flags_reflections():
    J = np.random.default_rng(3).normal(size=(500, 2, 2))
    U, s1, s2, V = signed_svd(J)
    S = np.zeros_like(J)
    S[:, 0, 0], S[:, 1, 1] = s1, s2
    assert np.abs(U @ S @ V.transpose(0, 2, 1) - J).max() <= 1e-12
    assert np.all(s1 >= np.abs(s2) - 1e-12)
    assert np.array_equal(s2 < 0, np.linalg.det(J) < 0)
    assert np.allclose(np.linalg.det(U), 1) and np.allclose(np.linalg.det(V), 1)


def test_flipped_jacobian_never_projects_to_a_reflection():
    J = np.array([[[1.0, 0.0], [0.0, -0.5]]] * 3)
    G = project(J, np.array([0.0, 0.2, 0.9]), LS, LR)
    assert np.all(np.linalg.det(G) >= 0)


def test_projection_distance_matches_the_entries():
    from ebd.solver.deform_local import AllowedSets, project_entries

    rng = np.random.default_rng(5)
    J = rng.normal(size=(400, 2, 2))
    J[:50] = [[1.0, 0.0], [0.0, -1.0]]  # pure anti-similarities
    J[50:100] = [[2.0, -1.0], [1.0, 2.0]]  # pure similarities
    lam = rng.random(400)
    sets = AllowedSets.from_saliency(lam, LS, LR)
    (a, b, c, d), dist2 = project_entries(J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1], sets)
    G = np.stack([np.stack([a, b], -1), np.stack([c, d], -1)], -2)
    assert np.allclose(dist2, np.sum((J - G) ** 2, axis=(1, 2)), atol=1e-12)
