"""The resizing solver: monotone energy, exact borders, no foldovers, invariances."""
import numpy as np
import pytest
import scipy.sparse as sp

from ebd.solver.grid import grid_lines, make_grid
from ebd.solver.local_global import StopCriterion
from ebd.solver.resize import ResizeSolver, build_resize_solver
from ebd.solver.resize_grid import predict_grid, quad_foldovers
from ebd.solver.saliency import quad_means, saliency_map

from .conftest import SAMPLES


@pytest.fixture(scope="module")
def solvers(sample_images):
    return {name: build_resize_solver(saliency_map(img[..., :3]))
            for name, img in sample_images.items()}


def test_grid_lines_cover_exactly():
    for length in (1, 15, 16, 17, 23, 24, 741, 500):
        lines = grid_lines(length, 16)
        assert lines[0] == 0 and lines[-1] == length
        widths = np.diff(lines)
        assert np.all(widths > 0)
        assert np.all(widths[:-1] == 16) or len(widths) == 1
        if len(widths) > 1:
            assert 8 <= widths[-1] < 24


def test_grid_refuses_a_cell_larger_than_the_image():
    with pytest.raises(ValueError, match="at least 2x2"):
        make_grid(40, 30, 32)


def test_quad_saliency_is_the_cell_mean():
    lam = np.random.default_rng(0).random((37, 50))
    g = make_grid(50, 37, 16)
    q = quad_means(lam, g.xs, g.ys)
    xs, ys = g.xs.astype(int), g.ys.astype(int)
    assert np.isclose(q[0], lam[ys[0]:ys[1], xs[0]:xs[1]].mean())
    assert np.isclose(q[-1], lam[ys[-2]:ys[-1], xs[-2]:xs[-1]].mean())


@pytest.mark.parametrize("name", SAMPLES)
@pytest.mark.parametrize("factor", [(0.5, 1.0), (2.4, 1.0), (1.0, 0.5)])
def test_ebd_monotone_exact_borders_no_foldovers(solvers, sample_images, name, factor):
    s = solvers[name]
    h, w = sample_images[name].shape[:2]
    ow, oh = round(w * factor[0]), round(h * factor[1])
    res = s.solve((ow, oh))
    e = np.array([res.initial_energy] + res.energies)
    assert np.all(np.diff(e) <= 1e-9 * e[0]), "energy increased"
    f, b = res.vertices, s.grid.border_vertices()
    assert np.abs(f[b["left"], 0]).max() <= 1e-6
    assert np.abs(f[b["right"], 0] - ow).max() <= 1e-6
    assert np.abs(f[b["top"], 1]).max() <= 1e-6
    assert np.abs(f[b["bottom"], 1] - oh).max() <= 1e-6
    assert res.flipped == 0
    assert res.converged


def test_plain_iteration_energy_is_monotone(solvers, sample_images):
    s = solvers["coffee.jpg"]
    res = s.solve((300, 400), accelerate=False, stop=StopCriterion("relative", 0.0, 1.0, 60))
    e = np.array([res.initial_energy] + res.energies)
    assert np.all(np.diff(e) <= 1e-9 * e[0])


def test_ebd_global_folds_at_width_2_4(solvers, sample_images, record_property):
    """Figure 3: saliency as a weight in the global step folds over; ebd does not."""
    counts = {}
    for name, img in sample_images.items():
        h, w = img.shape[:2]
        lam = saliency_map(img[..., :3])
        g = make_grid(w, h, 16)
        glob = ResizeSolver(g, quad_means(lam, g.xs, g.ys), "ebd-global")
        counts[name] = glob.solve((round(2.4 * w), h)).flipped
        assert solvers[name].solve((round(2.4 * w), h)).flipped == 0
    record_property("ebd_global_foldovers", counts)
    print("ebd-global foldovers at width x2.4:", counts)
    assert sum(counts.values()) > 0


def test_uniform_target_gives_uniform_scaling(solvers, sample_images):
    img = sample_images["chelsea.png"]
    h, w = img.shape[:2]
    s = solvers["chelsea.png"]
    for k in (0.5, 1.0, 1.7):
        res = s.solve((w * k, h * k))
        assert np.abs(res.vertices - s.grid.rest * k).max() <= 1e-6


@pytest.mark.parametrize("name", SAMPLES)
def test_direct_and_indirect_shrink_agree(solvers, sample_images, name):
    h, w = sample_images[name].shape[:2]
    k = 0.6
    s = solvers[name]
    direct = s.solve((k * w, h)).vertices
    indirect = s.solve((w, h / k)).vertices * k
    assert np.abs(direct - indirect).max() <= 0.5


def test_content_awareness_keeps_detailed_patch_aspect():
    rng = np.random.default_rng(1)
    img = np.full((192, 256), 0.5)
    img[64:128, 96:160] = rng.random((64, 64))  # a detailed patch in a flat field
    lam = saliency_map(img)
    s = build_resize_solver(lam)
    g = s.grid
    res = s.solve((128, 192))
    centre = g.rest[g.quads].mean(axis=1)
    patch = ((centre[:, 0] > 100) & (centre[:, 0] < 156) &
             (centre[:, 1] > 68) & (centre[:, 1] < 124))
    a, b = res.extra["scales"]
    ratio_ebd = np.abs(np.log(a[patch] / b[patch])).mean()
    ratio_uniform = abs(np.log(0.5))
    assert ratio_ebd < 0.3 * ratio_uniform


def test_global_step_matches_dense_solve():
    """One global step equals the dense least-squares minimiser with the borders fixed."""
    rng = np.random.default_rng(2)
    g = make_grid(64, 48, 16)
    s = ResizeSolver(g, rng.random(len(g.quads)))
    a, b = rng.uniform(0.5, 1.5, len(g.quads)), rng.uniform(0.5, 1.5, len(g.quads))
    c = s.d_rest * np.stack([np.repeat(a, 4), np.repeat(b, 4)], axis=1)
    rhs = s.BT @ c
    B = s.B.toarray()
    step = s.global_step((a, b), (80.0, 30.0))  # the step that solve() runs
    for axis, system, value in ((0, s.sys_x, 80.0), (1, s.sys_y, 30.0)):
        fixed_vals = np.concatenate([np.zeros(len(system.fixed) // 2),
                                     np.full(len(system.fixed) // 2, value)])
        ours = system.solve(rhs[:, axis], fixed_vals)
        free = system.free
        target = c[:, axis] - B[:, system.fixed] @ fixed_vals
        dense, *_ = np.linalg.lstsq(B[:, free], target, rcond=None)
        assert np.abs(ours[free] - dense).max() <= 1e-9
        assert np.abs(step[free, axis] - dense).max() <= 1e-9
        assert np.array_equal(step[system.fixed, axis], fixed_vals)


def test_foldover_count_detects_a_flipped_quad():
    g = make_grid(64, 64, 16)
    f = g.rest.copy()
    assert quad_foldovers(f, g.quads, g.rest) == 0
    f[g.vertex_index(1, 1)] = [40.0, 40.0]  # pushed past its neighbours
    assert quad_foldovers(f, g.quads, g.rest) > 0


def test_resolve_reuses_the_precompute(solvers):
    s = solvers["rocket.jpg"]
    before = (s.sys_x._V, s.sys_x._U, s.sys_y._V, s.sys_y._U)
    s.solve((500, 427))
    s.solve((700, 300))
    assert all(a is b for a, b in zip((s.sys_x._V, s.sys_x._U, s.sys_y._V, s.sys_y._U), before))
    assert sp.issparse(s.B)


def test_predict_extrapolates_along_the_slider():
    rest = make_grid(200, 100, 16.0).rest

    def uniform(size):
        return rest * np.array([size[0] / 200, size[1] / 100])
    history = [((300, 100), uniform((300, 100))), ((290, 100), uniform((290, 100)))]
    for size in [(280, 100), (270, 100), (295, 100), (285, 101)]:
        assert np.abs(predict_grid(history, size) - uniform(size)).max() <= 1e-9
    # one solution, or a jump far beyond the last step: plain rescaling
    assert np.allclose(predict_grid(history[:1], (150, 50)), uniform((150, 50)))
    far = predict_grid(history, (100, 100))
    assert np.allclose(far, uniform((100, 100)))


def test_predicted_slider_steps_need_few_iterations(sample_images):
    img = sample_images["coffee.jpg"]
    solver = build_resize_solver(saliency_map(img[..., :3]))
    res = solver.solve((900, 400))
    history, its = [((900, 400), res.vertices)], []
    for w in range(894, 840, -6):
        r = solver.solve((w, 400), predict_grid(history, (w, 400)))
        assert r.converged and r.flipped == 0
        its.append(r.iterations)
        history = [history[-1], ((w, 400), r.vertices)]
    print("iterations per 6 px slider step", its)
    assert np.median(its[1:]) <= 6


def test_interpolation_between_levels_is_scipys_bilinear():
    """The coarse level's deformation evaluated at the fine grid's rest points (the
    pyramid's start) is the piecewise-bilinear interpolation SciPy computes."""
    from scipy.interpolate import RegularGridInterpolator

    rng = np.random.default_rng(4)
    g = make_grid(331, 203, 32)
    deformed = g.rest + rng.normal(0, 3, g.rest.shape)
    points = np.vstack([make_grid(331, 203, 16).rest, rng.uniform([0, 0], [331, 203], (500, 2))])
    shape = (len(g.ys), len(g.xs))
    expected = np.stack([RegularGridInterpolator((g.ys, g.xs), deformed[:, c].reshape(shape))(
        points[:, ::-1]) for c in range(2)], axis=1)
    got = ResizeSolver(g, np.zeros(len(g.quads))).interpolate(deformed, points)
    assert np.abs(got - expected).max() <= 1e-9


def test_anderson_with_a_kept_gram_matrix_equals_the_recomputed_one():
    """The mixing keeps the Gram matrix of its differences one row and column a step;
    every extrapolation equals the one from the whole matrix recomputed (the least
    squares of the type-II method), through the window's wrap-around and a reset."""
    from ebd.solver.local_global import _Anderson

    def recomputed(us, gs, m):
        F = np.diff(np.array(gs) - np.array(us), axis=0)[-m:].T
        G = np.diff(np.array(gs), axis=0)[-m:].T
        f = gs[-1] - us[-1]
        norms = np.linalg.norm(F, axis=0)
        gram = (F.T @ F) / np.outer(norms, norms) + 1e-10 * np.eye(F.shape[1])
        return gs[-1] - G @ (np.linalg.solve(gram, (F.T @ f) / norms) / norms)

    rng = np.random.default_rng(6)
    anderson, m = _Anderson(4), 4
    us, gs = [], []
    for k in range(11):
        if k == 7:
            anderson.reset()
            us, gs = [], []
        u, g = rng.normal(size=50), rng.normal(size=50)
        us.append(u)
        gs.append(g)
        out = anderson.step(u, g)
        expected = g if len(us) == 1 else recomputed(us, gs, m)
        assert np.abs(out - expected).max() <= 1e-9


def test_the_directly_assembled_operators_are_the_products_they_stand_for():
    """B (edge differences) and P_j = (per-quad sums) diag(d_j) B, assembled entry by entry,
    equal the sparse products that define them."""
    g = make_grid(83, 61, 16)
    s = ResizeSolver(g, np.zeros(len(g.quads)))
    n_e = len(s.edges)
    B = sp.coo_matrix((np.tile([-1.0, 1.0], n_e), (np.repeat(np.arange(n_e), 2),
                                                   s.edges.ravel())), shape=(n_e, len(g.rest)))
    sum_q = sp.coo_matrix((np.ones(n_e), (np.repeat(np.arange(len(g.quads)), 4),
                                          np.arange(n_e))), shape=(len(g.quads), n_e))
    assert abs(s.B - B).max() == 0
    for P, axis in ((s.Px, 0), (s.Py, 1)):
        assert abs(P - sum_q @ sp.diags(s.d_rest[:, axis]) @ B).max() <= 1e-12


@pytest.mark.parametrize("size, cell", [((200, 120), 16.0), ((97, 61), 10.0), ((64, 45), 20.0)])
def test_the_grid_systems_are_dense_solves_with_the_borders_fixed(size, cell):
    """The x and y systems, solved through the grid Laplacian's Kronecker structure, equal
    dense solves of L with the left and right (top and bottom) borders fixed."""
    from ebd.solver.grid import make_grid
    from ebd.solver.resize import ResizeSolver

    grid = make_grid(*size, cell)
    s = ResizeSolver(grid, np.random.default_rng(0).random(len(grid.quads)))
    L = s.L.toarray()
    rng = np.random.default_rng(1)
    for system in (s.sys_x, s.sys_y):
        free, fixed = system.free, system.fixed
        b, values = rng.normal(size=len(L)), rng.normal(size=len(fixed))
        expected = np.linalg.solve(L[np.ix_(free, free)], b[free] - L[np.ix_(free, fixed)] @ values)
        error = np.abs(system.solve(b, values)[free] - expected).max()
        assert error <= 1e-9 * np.abs(expected).max()
        assert np.array_equal(system.solve(b, values)[fixed], values)
