"""Pin rotation: a handle's angle turns the triangles around it."""
import numpy as np
import pytest
import scipy.optimize
from hypothesis import given
from hypothesis import strategies as st

from ebd.solver.deform import ANGLE_METHODS, DeformSolver
from ebd.solver.pin_angles import screen_angle
from ebd.solver.trimesh import triangulate

BAR = [(0, 0), (300, 0), (300, 60), (0, 60)]


def bar(max_area=100.0, handles=((60, 30), (280, 30))):
    return triangulate(BAR, handles, max_area)


def saliency(mesh, seed=0):
    return np.random.default_rng(seed).random(len(mesh.triangles))


def jacobians(solver, f):
    """Entries (a, b, c, d) of every triangle's Jacobian at vertices ``f``."""
    g = solver._D @ f
    n_t = len(solver.area)
    return g[:n_t, 0], g[n_t:, 0], g[:n_t, 1], g[n_t:, 1]


def ring_rotation(solver, f, handle):
    """The area-weighted circular mean of the angles (degrees, counter-clockwise on
    screen) of the nearest rotations of the triangles around ``handle``'s vertex."""
    ring = np.flatnonzero((solver.triangles == solver.handles[handle]).any(axis=1))
    angle = np.radians(screen_angle(*(e[ring] for e in jacobians(solver, f))))
    w = solver.area[ring]
    return np.degrees(np.arctan2(w @ np.sin(angle), w @ np.cos(angle)))


def angle_gap(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("method", ANGLE_METHODS)
@pytest.mark.parametrize("angle", [90.0, -45.0, 180.0])
def test_an_angled_handle_turns_its_one_ring_by_its_angle(method, angle):
    m = bar()
    s = DeformSolver(m, saliency(m), method, angles=[angle, np.nan])
    res = s.solve(m.handle_points)
    assert angle_gap(ring_rotation(s, res.vertices, 0), angle) <= 2.0
    assert np.isfinite(res.vertices).all()
    # the far handle, without an angle, is not turned by it
    assert angle_gap(ring_rotation(s, res.vertices, 1), 0.0) < abs(angle)


def test_counter_clockwise_on_screen_turns_right_into_up():
    """y points down: 90 degrees counter-clockwise on screen takes (x, y) to (y, -x); one
    angled handle turns the whole shape rigidly about itself."""
    m = bar(handles=((150, 30),))
    for method in ("arap", "ebd"):
        res = DeformSolver(m, None, method, angles=[90.0]).solve(m.handle_points)
        hv = m.handles[0]
        offset = m.points - m.points[hv]
        expected = m.points[hv] + np.stack([offset[:, 1], -offset[:, 0]], axis=1)
        assert np.abs(res.vertices - expected).max() < 0.01 * edge_length(m)


def edge_length(mesh):
    """The mesh's mean edge length."""
    corners = mesh.points[mesh.triangles]
    return float(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).mean())


@pytest.mark.parametrize("method", ["ebd", "arap", "ebd-paper", "lscm", "mls"])
def test_nan_angles_are_no_angles_exactly(method):
    m = bar(handles=((60, 30), (280, 30), (170, 30)))
    targets = m.handle_points + [[0, 0], [-20, 70], [0, 25]]
    plain = DeformSolver(m, saliency(m), method).solve(targets)
    for angles in ([np.nan] * 3, np.full(3, np.nan)):
        res = DeformSolver(m, saliency(m), method, angles=angles).solve(targets)
        assert np.array_equal(res.vertices, plain.vertices)
        assert res.energies == plain.energies
    angled = DeformSolver(m, saliency(m), method, angles=[30.0, np.nan, np.nan])
    back = angled.with_angles(None).solve(targets)
    assert np.array_equal(back.vertices, plain.vertices)


def test_methods_without_a_local_step_say_they_ignore_angles():
    m = bar()
    for method in ("lscm", "mls"):
        s = DeformSolver(m, None, method, angles=[90.0, np.nan])
        assert not s.honours_angles
        plain = DeformSolver(m, None, method).solve(m.handle_points + [0, 10])
        assert np.array_equal(s.solve(m.handle_points + [0, 10]).vertices, plain.vertices)
    assert all(DeformSolver(m, None, method).honours_angles for method in ANGLE_METHODS)


def test_changing_only_the_angles_keeps_the_system():
    m = bar()
    first = DeformSolver(m, saliency(m), "ebd", angles=[90.0, np.nan])
    turned = first.with_angles([-30.0, np.nan])
    assert turned.system is first.system
    fresh = DeformSolver(m, saliency(m), "ebd", angles=[-30.0, np.nan])
    targets = m.handle_points + [[0, 0], [10, 40]]
    assert np.abs(turned.solve(targets).vertices - fresh.solve(targets).vertices).max() < 1e-8
    # angling another handle adds its neighbours to the fixed set, as adding handles does
    both = first.with_angles([90.0, 10.0])
    assert both.system is not first.system and both.system.base is first.system.base
    again = first.with_handles(m.with_handles(m.handle_points[::-1]), angles=[np.nan, 90.0])
    assert np.abs(again.solve(targets[::-1]).vertices
                  - first.solve(targets).vertices).max() < 1e-8


@pytest.mark.parametrize("angles, message", [([90.0], "1 handle angles for 2"),
                                             ([np.inf, 0.0], "infinite"),
                                             (["a", 0.0], "numbers")])
def test_bad_angles_are_refused(angles, message):
    with pytest.raises(ValueError, match=message):
        DeformSolver(bar(), None, "ebd", angles=angles)


def test_the_global_step_matches_a_dense_solve_with_the_ring_held():
    m = bar(max_area=400.0)
    s = DeformSolver(m, saliency(m), "ebd", angles=[70.0, np.nan])
    targets = s.vertex_targets(m.handle_points + [[5, -3], [20, 30]])
    G = np.random.default_rng(3).normal(size=(4, len(m.triangles)))
    ours = s.global_step(tuple(G), targets)
    D = np.vstack([s.Dx.toarray(), s.Dy.toarray()])
    w = np.sqrt(np.concatenate([s.area, s.area]))[:, None]
    held = s.fixed_values(targets)
    free = np.setdiff1d(np.arange(len(m.points)), s.fixed)
    dense = np.empty_like(ours)
    dense[s.fixed] = held
    for axis, (gx, gy) in enumerate([(G[0], G[1]), (G[2], G[3])]):
        rhs = w[:, 0] * (np.concatenate([gx, gy]) - D[:, s.fixed] @ held[:, axis])
        dense[free, axis] = np.linalg.lstsq(w * D[:, free], rhs, rcond=None)[0]
    assert np.abs(ours - dense).max() < 1e-8
    # the ring is turned about its handle's target
    ring = s.ring_vertices
    offset = s.rest[ring] - s.rest[s.handles[0]]
    c, si = np.cos(np.radians(70.0)), np.sin(np.radians(70.0))
    turned = np.stack([c * offset[:, 0] + si * offset[:, 1],
                       c * offset[:, 1] - si * offset[:, 0]], axis=1)
    assert np.allclose(ours[ring], targets[0] + turned)


@pytest.mark.parametrize("method", ["arap", "ebd"])
def test_the_solve_is_a_minimum_a_generic_minimiser_cannot_lower(method):
    """The local-global solve with an angled handle against scipy's L-BFGS on the same
    energy, as a function of the free vertices (the fixed ones held)."""
    m = bar(max_area=600.0)
    s = DeformSolver(m, saliency(m), method, angles=[60.0, np.nan])
    targets = s.vertex_targets(m.handle_points + [[0, 0], [-30, 40]])
    held = s.fixed_values(targets)
    free = s.system.free

    def energy(u):
        f = np.empty_like(s.rest)
        f[free] = u.reshape(-1, 2)
        f[s.fixed] = held
        return s.local(f)[1]

    ours = s.solve(m.handle_points + [[0, 0], [-30, 40]])
    generic = scipy.optimize.minimize(energy, s.lscm(targets)[free].ravel(), method="L-BFGS-B",
                                      options={"maxiter": 20000, "maxfun": 10 ** 7,
                                               "ftol": 1e-15, "gtol": 1e-10})
    e_ours = energy(ours.vertices[free].ravel())
    assert e_ours <= generic.fun * (1 + 1e-5) + 1e-9
    assert np.abs(generic.x.reshape(-1, 2) - ours.vertices[free]).max() < 0.05


@given(st.lists(st.one_of(st.just(np.nan), st.floats(-720, 720)), min_size=3, max_size=3),
       st.sampled_from(ANGLE_METHODS),
       st.lists(st.floats(-40, 40), min_size=6, max_size=6))
def test_angled_solves_stay_monotone_and_finite(angles, method, moves):
    m = bar(max_area=300.0, handles=((60, 30), (280, 30), (170, 30)))
    s = DeformSolver(m, saliency(m), method, angles=angles)
    res = s.solve(m.handle_points + np.reshape(moves, (3, 2)))
    assert np.isfinite(res.vertices).all()
    energies = [res.initial_energy] + res.energies
    assert all(b <= a * (1 + 1e-12) + 1e-12 for a, b in zip(energies, energies[1:]))
    assert res.converged or method == "arap-imh05"
    for k, angle in enumerate(angles):
        if not np.isnan(angle) and not np.isin(s.handles[k], s.ring_vertices):
            ring = np.flatnonzero((s.triangles == s.handles[k]).any(axis=1))
            # only a ring shared with another angled handle may be off its angle
            if not np.isin(s.triangles[ring], s.handles[np.arange(3) != k]).any():
                assert angle_gap(ring_rotation(s, res.vertices, k), angle) <= 2.0
