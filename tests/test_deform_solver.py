"""The deformation solver: invariances, constraints, no flips, LSCM and global step."""
import numpy as np
import pytest

from ebd.solver.deform import DeformSolver
from ebd.solver.local_global import StopCriterion
from ebd.solver.mls import mls_rigid
from ebd.solver.trimesh import ContourError, flipped_triangles, triangulate

BAR = [(0, 0), (300, 0), (300, 60), (0, 60)]


def bar_mesh(max_area=40.0, handles=((10, 30), (290, 30), (150, 30))):
    return triangulate(BAR, handles, max_area)


def random_saliency(mesh, seed=0):
    return np.random.default_rng(seed).random(len(mesh.triangles))


def bend(angle_deg, length=280.0):
    """Targets bending the bar's right end by an angle about its left handle."""
    a = np.radians(angle_deg)
    mid = np.array([10 + length / 2 * np.cos(a / 2), 30 - length / 2 * np.sin(a / 2)])
    end = np.array([10 + length * np.cos(a) * 0.75, 30 - length * np.sin(a) * 0.75])
    return np.array([[10.0, 30.0], end, mid])


def test_handles_attach_to_their_nearest_vertices_of_a_mesh_made_without_them():
    m = bar_mesh()
    bare = triangulate(BAR, [], 40.0)
    assert np.array_equal(m.points, bare.points) and np.array_equal(m.triangles, bare.triangles)
    rest = np.array([(10, 30), (290, 30), (150, 30)], float)
    assert np.array_equal(m.handle_points, rest)
    nearest = np.argmin(((m.points[None] - rest[:, None]) ** 2).sum(-1), axis=1)
    assert np.array_equal(m.handles, nearest)
    areas = m.areas()
    assert (areas > 0).all() and areas.max() <= 40.0 + 1e-9


def test_handles_on_the_contour_attach_to_its_vertices():
    m = triangulate(BAR, [(300, 0), (0, 0), (0, 60)], 200)
    assert np.allclose(m.points[m.handles], [(300, 0), (0, 0), (0, 60)])
    edge = triangulate(BAR, [(150, 0), (0, 0)], 200)
    assert np.isclose(edge.points[edge.handles[0], 1], 0.0)  # a vertex on that edge


@pytest.mark.parametrize("bad, message", [
    ([(0, 0), (1, 1)], "at least 3"),
    ([(0, 0), (10, 10), (10, 0), (0, 6)], "intersects itself"),
    ([(0, 0), (10, 10), (20, 20)], "no area"),
    ([(0, 0), (10, np.nan), (10, 0)], "nan"),
])
def test_bad_contours_are_refused(bad, message):
    with pytest.raises(ContourError, match=f"(?i){message}"):
        triangulate(bad, [], 10)


def test_bad_handles_are_refused():
    with pytest.raises(ContourError, match="outside"):
        triangulate(BAR, [(400, 30)], 40)
    same = triangulate(BAR, [(50, 30), (50, 30)], 40)  # one vertex: merged or refused
    assert same.handles[0] == same.handles[1]
    with pytest.raises(ContourError, match="would have about"):
        triangulate(BAR, [], 1e-4)


@pytest.mark.parametrize("method", ["ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls"])
def test_rest_targets_give_the_identity(method):
    m = bar_mesh()
    s = DeformSolver(m, random_saliency(m), method)
    res = s.solve(m.handle_points)
    assert np.abs(res.vertices - m.points).max() <= 1e-6


@pytest.mark.parametrize("method", ["ebd", "ebd-paper", "arap", "lscm", "mls"])
def test_rigid_motion_of_handles_moves_the_mesh_rigidly(method):
    m = bar_mesh()
    s = DeformSolver(m, random_saliency(m), method)
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    t = np.array([40.0, -25.0])
    # each handle moves its vertex by its own displacement, which a rigid motion of the
    # rest points gives at their vertices up to the rotation of the small offsets
    res = s.solve(m.handle_points @ R.T + t)
    offset = np.abs(m.points[m.handles] - m.handle_points).max()
    assert np.abs(res.vertices - (m.points @ R.T + t)).max() <= 0.5 + 2 * offset * np.sin(a / 2)


@pytest.mark.parametrize("angle", [45, 90, 120, 150, 180])
def test_ebd_energy_monotone_handles_exact_no_flips(angle, record_property):
    """Large bends of a bar of uniform detail: the paper's energy never flips (its
    foldover argument), ebd flips no more than ARAP; the others are recorded."""
    m = bar_mesh()
    targets = bend(angle)
    flips = {}
    for method in ("ebd-paper", "ebd", "arap", "lscm", "mls", "arap-imh05"):
        s = DeformSolver(m, np.full(len(m.triangles), 0.5), method)
        res = s.solve(targets)
        flips[method] = res.flipped
        if method in ("ebd-paper", "ebd", "arap"):
            e = np.array([res.initial_energy] + res.energies)
            assert np.all(np.diff(e) <= 1e-9 * max(e[0], 1e-12))
            assert np.abs(res.vertices[m.handles] - s.vertex_targets(targets)).max() <= 1e-6
    record_property("flipped", flips)
    print(f"bend {angle} deg, flipped triangles per method:", flips)
    assert flips["ebd-paper"] == 0
    assert flips["ebd"] <= flips["arap"]


@pytest.mark.parametrize("method", ["ebd", "ebd-paper"])
def test_ebd_energy_monotone_with_heterogeneous_saliency(method, record_property):
    """Random per-triangle detail: the energy still never increases and handles are exact.

    Flips are recorded, not asserted: the minimiser itself can contain a few
    near-degenerate flipped triangles where flat (lambda ~ 0) triangles, whose
    allowed set admits rank-deficient maps, meet rigid ones.
    """
    m = bar_mesh()
    s = DeformSolver(m, random_saliency(m), method)
    flips = {}
    for angle in (45, 90, 180):
        res = s.solve(bend(angle))
        e = np.array([res.initial_energy] + res.energies)
        assert np.all(np.diff(e) <= 1e-9 * e[0])
        assert np.abs(res.vertices[m.handles] - s.vertex_targets(bend(angle))).max() <= 1e-6
        flips[angle] = res.flipped
    record_property("flipped_random_saliency", flips)
    print(method, "flipped triangles with random saliency:", flips)


def test_lscm_matches_a_dense_least_squares_solve():
    m = triangulate([(0, 0), (40, 0), (40, 30), (0, 30)], [(5, 5), (35, 25)], 60)
    s = DeformSolver(m, None, "lscm")
    targets = np.array([[0.0, 10.0], [50.0, 20.0]])
    ours = s.lscm(targets)
    n = len(m.points)
    Dx, Dy = s.Dx.toarray(), s.Dy.toarray()
    w = np.sqrt(s.area)[:, None]
    M1 = np.hstack([Dx, -Dy]) * w
    M2 = np.hstack([Dy, Dx]) * w
    M = np.vstack([M1, M2])
    fixed = np.concatenate([m.handles, n + m.handles])
    free = np.setdiff1d(np.arange(2 * n), fixed)
    fv = np.concatenate([targets[:, 0], targets[:, 1]])
    z, *_ = np.linalg.lstsq(M[:, free], -M[:, fixed] @ fv, rcond=None)
    full = np.zeros(2 * n)
    full[free], full[fixed] = z, fv
    assert np.abs(ours - np.stack([full[:n], full[n:]], 1)).max() <= 1e-8


def test_global_step_matches_a_dense_solve():
    m = triangulate([(0, 0), (40, 0), (40, 30), (0, 30)], [(5, 5), (35, 25)], 60)
    s = DeformSolver(m, None, "ebd")
    rng = np.random.default_rng(4)
    G = rng.normal(size=(len(m.triangles), 2, 2))
    targets = np.array([[1.0, 2.0], [30.0, 40.0]])
    ours = s.global_step((G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1]), targets)
    n = len(m.points)
    w = np.sqrt(s.area)[:, None]
    Dx, Dy = s.Dx.toarray() * w, s.Dy.toarray() * w
    free = np.setdiff1d(np.arange(n), m.handles)
    for i in range(2):
        M = np.vstack([Dx, Dy])
        rhs = np.concatenate([G[:, i, 0], G[:, i, 1]] ) * np.concatenate([w[:, 0], w[:, 0]])
        rhs = rhs - M[:, m.handles] @ targets[:, i]
        x, *_ = np.linalg.lstsq(M[:, free], rhs, rcond=None)
        assert np.abs(ours[free, i] - x).max() <= 1e-8


def test_iteration_counts_cold_and_warm(record_property):
    m = bar_mesh(20.0)
    s = DeformSolver(m, random_saliency(m), "ebd")
    cold = s.solve(bend(90))
    prev, warm = cold.vertices, []
    for k in range(1, 11):
        t = bend(90)
        t[1] += [2.0 * k, 1.5 * k]  # mouse-sized moves of one handle
        r = s.solve(t, start=prev)
        warm.append(r.iterations)
        prev = r.vertices
    paper = s.solve(bend(90), accelerate=False, stop=StopCriterion("paper", 0.5, 1.0, 100))
    record_property("iterations", {"cold": cold.iterations, "warm": warm,
                                   "paper_cold": paper.iterations})
    print("cold", cold.iterations, "warm", warm, "paper rule cold", paper.iterations)
    assert cold.converged and cold.iterations <= 60
    assert np.median(warm) <= 20


def test_an_unmeasured_last_iteration_is_the_plain_step():
    m = bar_mesh()
    s = DeformSolver(m, random_saliency(m), "ebd")
    targets = bend(45)
    start = s.lscm(s.vertex_targets(targets))
    quick = s.solve(targets, start=start, max_iterations=1, measure_last=False)
    # one global step for the start's projected Jacobians, with no energy evaluated there
    step = s.global_step(s.local(start)[0], s.vertex_targets(targets))
    assert np.abs(quick.vertices - step).max() <= 1e-9
    assert quick.iterations == 1 and quick.energies == []
    measured = s.solve(targets, start=start, max_iterations=1)
    assert np.abs(measured.vertices - quick.vertices).max() <= 1e-9
    assert len(measured.energies) == 1 and measured.energies[0] <= quick.initial_energy
    # plain iterations: all but the last are measured; an extrapolated (Anderson) last
    # iterate must be measured to be accepted, so it is
    stop = StopCriterion("relative", 0.0, 1.0, 3)
    plain = s.solve(targets, start=start, accelerate=False, stop=stop, measure_last=False)
    full = s.solve(targets, start=start, accelerate=False, stop=stop)
    assert len(plain.energies) == 2 and full.energies[:2] == plain.energies
    assert np.abs(plain.vertices - full.vertices).max() <= 1e-9
    fast = s.solve(targets, start=start, stop=stop, measure_last=False)
    assert len(fast.energies) == fast.iterations == 3


def test_factorisation_is_kept_across_drags():
    m = bar_mesh()
    s = DeformSolver(m, random_saliency(m), "ebd")
    factor = s.system._factor
    s.solve(bend(30))
    s.solve(bend(60), max_iterations=4)
    assert s.system._factor is factor


def test_mls_interpolates_handles():
    pts = np.random.default_rng(5).uniform(0, 100, (50, 2))
    p = np.array([[10.0, 10.0], [90.0, 20.0], [50.0, 80.0]])
    q = p + [[0, 0], [10, 5], [-5, 10]]
    out = mls_rigid(np.vstack([pts, p]), p, q)
    assert np.abs(out[-3:] - q).max() <= 1e-9


def test_flipped_triangles_counts_reflections():
    m = bar_mesh()
    f = m.points.copy()
    assert flipped_triangles(f, m.triangles) == 0
    f[:, 1] *= -1
    assert flipped_triangles(f, m.triangles) == len(m.triangles)
