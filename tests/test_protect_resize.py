"""Protection that protects: protected regions keep their aspect, kept regions their size,
the amount blends with the uniform scaling, each measured on the output grid."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize

from ebd.model.prepare import prepare
from ebd.model.problems import ResizeProblem
from ebd.solver.grid import make_grid
from ebd.solver.resize import ResizeSolver
from ebd.solver.resize_local import gamma_objective, local_step, protected_step
from ebd.solver.saliency import quad_means

finite = st.floats(-50, 50, allow_nan=False)
positive = st.floats(0.1, 50, allow_nan=False)
weight = st.floats(0.0, 1.0)


@given(positive, finite, positive, finite, st.floats(1.0, 4.0), st.booleans(), weight, weight)
def test_protected_step_minimises_the_blended_energy(D1, E1, D2, E2, psi_q, wide, w, k):
    """The blend of the three minimisers is the minimiser of the blended energy: its
    Gamma part equals a generic minimiser's over the cone, the uniform scalings and the
    identity, weighted (1 - k)(1 - w), (1 - k) w and k."""
    (a, b), gam = protected_step(*map(np.atleast_1d, (D1, E1, D2, E2, psi_q)), wide, w, k)

    def blended(v):  # v = (a_s, b_s, t): one point of the cone and one uniform scaling
        if wide:
            return (1 - k) * ((1 - w) * gamma_objective(v[0], v[1], D1, E1, D2, E2)
                              + w * gamma_objective(v[2], v[2], D1, E1, D2, E2))
        return (1 - k) * ((1 - w) * gamma_objective(v[1], v[0], D1, E1, D2, E2)
                          + w * gamma_objective(v[2], v[2], D1, E1, D2, E2))

    cons = [{"type": "ineq", "fun": lambda v: v[0] - v[1]},
            {"type": "ineq", "fun": lambda v: psi_q * v[1] - v[0]}]
    best = min(minimize(blended, start, method="SLSQP", bounds=[(0, None)] * 3,
                        constraints=cons, options={"ftol": 1e-14, "maxiter": 500}).fun
               for start in ([1.0, 1.0, 1.0], [psi_q, 1.0, 0.5], [3.0, 2.0, 4.0]))
    best += k * gamma_objective(1.0, 1.0, D1, E1, D2, E2)
    assert gam[0] <= best + 1e-7 * (1 + abs(best))
    # the scaling the global step gets is that blend of the three minimisers
    a_s, b_s = local_step(*map(np.atleast_1d, (D1, E1, D2, E2, psi_q)), wide)
    t = max((E1 + E2) / (D1 + D2), 0.0)
    assert a[0] == pytest.approx((1 - k) * ((1 - w) * a_s[0] + w * t) + k, abs=1e-12)
    assert b[0] == pytest.approx((1 - k) * ((1 - w) * b_s[0] + w * t) + k, abs=1e-12)


@pytest.mark.parametrize("size, cell", [((200, 120), 16.0), ((97, 61), 10.0)])
def test_the_weighted_grid_systems_are_dense_solves(size, cell):
    """With protected quads the x and y systems are the quad-weighted Laplacian's (no
    Kronecker sum): they equal dense solves of it with the borders fixed."""
    grid = make_grid(*size, cell)
    rng = np.random.default_rng(0)
    protect = np.where(rng.random(len(grid.quads)) < 0.3, rng.random(len(grid.quads)), 0.0)
    s = ResizeSolver(grid, rng.random(len(grid.quads)), protect=protect)
    weights = np.repeat(s.quad_weight, 4)
    L = (s.B.T @ np.diag(weights) @ s.B.toarray())
    assert np.abs(s.L.toarray() - L).max() <= 1e-9
    for system in (s.sys_x, s.sys_y):
        free, fixed = system.free, system.fixed
        b, values = rng.normal(size=len(L)), rng.normal(size=len(fixed))
        expected = np.linalg.solve(L[np.ix_(free, free)], b[free] - L[np.ix_(free, fixed)] @ values)
        error = np.abs(system.solve(b, values)[free] - expected).max()
        assert error <= 1e-9 * np.abs(expected).max()


def synthetic(w=320, h=240):
    """A noisy (detailed everywhere) image with a square region in its middle."""
    rng = np.random.default_rng(0)
    rgb = (rng.random((h, w, 3)) * 60 + 100).astype(np.uint8)
    mask = np.zeros((h, w), np.float32)
    mask[80:160, 120:200] = 1.0
    return np.dstack([rgb, np.full((h, w), 255, np.uint8)]), mask


def photo_with_region(sample_images, name):
    rgba = sample_images[name]
    h, w = rgba.shape[:2]
    mask = np.zeros((h, w), np.float32)
    mask[h // 4: 3 * h // 4, int(w * 0.35): int(w * 0.65)] = 1.0
    return rgba, mask


def region_scales(solver, vertices, mask) -> tuple[float, float]:
    """How much wider and taller the fully masked quads' bounding box is in the output
    grid (the mean over its rows of the right edge minus the left, likewise for columns)."""
    g = solver.grid
    full = (quad_means(mask, g.xs, g.ys) > 0.99).reshape(g.shape)
    rows, cols = np.flatnonzero(full.any(1)), np.flatnonzero(full.any(0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    v = vertices.reshape(len(g.ys), len(g.xs), 2)
    width = np.mean(v[r0:r1 + 1, c1, 0] - v[r0:r1 + 1, c0, 0]) / (g.xs[c1] - g.xs[c0])
    height = np.mean(v[r1, c0:c1 + 1, 1] - v[r0, c0:c1 + 1, 1]) / (g.ys[r1] - g.ys[r0])
    return float(width), float(height)


@pytest.mark.parametrize("image", ["synthetic", "coffee.jpg", "chelsea.png"])
def test_protected_regions_keep_their_aspect(sample_images, image):
    """Widened 1.5x and 2x, a protected region stays within 5% of its aspect (it may scale
    uniformly); without protection it stretches (here more than 10%)."""
    rgba, mask = synthetic() if image == "synthetic" else photo_with_region(sample_images, image)
    h, w = rgba.shape[:2]
    protected, plain = prepare(ResizeProblem(rgba, mask)), prepare(ResizeProblem(rgba))
    for factor in (1.5, 2.0):
        size = (round(w * factor), h)
        res = protected.solver.solve(size)
        sx, sy = region_scales(protected.solver, res.vertices, mask)
        assert abs(sx / sy - 1.0) <= 0.05, (factor, sx, sy)
        assert res.flipped == 0 and res.converged
        sx, sy = region_scales(plain.solver, plain.solver.solve(size).vertices, mask)
        assert sx / sy > 1.1


@pytest.mark.parametrize("image", ["synthetic", "rocket.jpg"])
def test_kept_regions_keep_their_size(sample_images, image):
    """A keep-size region neither grows nor shrinks (within 5% a side) when the image is
    widened 1.5x or 2x or narrowed to 0.6x."""
    rgba, mask = synthetic() if image == "synthetic" else photo_with_region(sample_images, image)
    h, w = rgba.shape[:2]
    kept = prepare(ResizeProblem(rgba, keep=mask))
    for factor in (1.5, 2.0, 0.6):
        res = kept.solver.solve((round(w * factor), h))
        sx, sy = region_scales(kept.solver, res.vertices, mask)
        assert abs(sx - 1.0) <= 0.05 and abs(sy - 1.0) <= 0.05, (factor, sx, sy)
        assert res.flipped == 0


def test_amount_blends_the_vertices_with_the_uniform_scaling(sample_images):
    """Amount 0 is the uniform scaling exactly, 1 is ebd exactly, and in between each
    vertex lies that far along the line from the one to the other; a warm start from the
    blended grid gives the same picture."""
    rgba = sample_images["chelsea.png"]
    h, w = rgba.shape[:2]
    size = (round(1.5 * w), h)
    full = prepare(ResizeProblem(rgba)).solver.solve(size).vertices
    uniform = prepare(ResizeProblem(rgba, method="uniform")).solver.solve(size).vertices
    for amount in (0.0, 0.3, 1.0):
        solver = prepare(ResizeProblem(rgba, amount=amount)).solver
        res = solver.solve(size)
        expected = (1 - amount) * uniform + amount * full
        # two solves of one grid agree to rounding (1.5e-9 px seen after the editor's tests
        # had run in the same process), not always bit for bit
        assert np.abs(res.vertices - expected).max() <= 1e-6
        if amount == 0.0:
            assert np.array_equal(res.vertices, uniform)
        warm = solver.solve(size, start=res.vertices)
        assert np.abs(warm.vertices - res.vertices).max() <= 0.05
