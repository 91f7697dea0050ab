"""The temporal term of a video's resize: its global step against a dense solve, its
solve against a generic minimiser, the shot resizer's rules and the jitter measure."""
import numpy as np
import pytest
from scipy.optimize import minimize

from ebd.solver.grid import make_grid
from ebd.solver.local_global import StopCriterion
from ebd.solver.resize import ResizeSolver
from ebd.solver.temporal import Jitter, ShotResizer
from ebd.solver.temporal_term import vertex_mass

SIZE = (150, 60)  # a 100x60 image widened 1.5x


def _solver(protect: bool = False, width: int = 100, height: int = 60, cell: float = 16.0,
            seed: int = 0) -> ResizeSolver:
    grid = make_grid(width, height, cell)
    rng = np.random.default_rng(seed)
    weights = rng.random(len(grid.quads)) if protect else None
    return ResizeSolver(grid, rng.random(len(grid.quads)), protect=weights)


def _anchor(solver: ResizeSolver, size=SIZE, seed: int = 1) -> np.ndarray:
    """The uniform grid for ``size`` with its inner vertices moved at random."""
    anchor = solver.uniform(size)
    b = solver.grid.border_vertices()
    inner_x = np.setdiff1d(np.arange(len(anchor)), np.concatenate([b["left"], b["right"]]))
    inner_y = np.setdiff1d(np.arange(len(anchor)), np.concatenate([b["top"], b["bottom"]]))
    rng = np.random.default_rng(seed)
    anchor[inner_x, 0] += rng.normal(0, 2, len(inner_x))
    anchor[inner_y, 1] += rng.normal(0, 2, len(inner_y))
    return anchor


def test_the_mass_is_the_quads_at_each_vertex_and_the_kronecker_diagonal():
    solver = _solver()
    mass = vertex_mass(solver.grid)
    rows, cols = len(solver.grid.ys), len(solver.grid.xs)
    expected = np.full((rows, cols), 4.0)
    expected[[0, -1], :] = 2.0
    expected[:, [0, -1]] = 2.0
    expected[[0, 0, -1, -1], [0, -1, 0, -1]] = 1.0
    assert np.array_equal(mass, expected.ravel())
    for system in (solver.sys_x, solver.sys_y):
        assert np.array_equal(system.mass, mass[system.free])


@pytest.mark.parametrize("protect", [False, True], ids=["kronecker", "factored"])
def test_the_temporal_global_step_matches_a_dense_solve(protect):
    weight = 0.7
    solver = _solver(protect).with_temporal(weight)
    grid, rng = solver.grid, np.random.default_rng(2)
    scalings = (rng.uniform(0.8, 2.0, len(grid.quads)), rng.uniform(0.8, 1.2, len(grid.quads)))
    anchor = _anchor(solver)
    got = solver.global_step(scalings, SIZE, anchor)
    # the normal equations of sum_q w_q sum_(e in q) |B_e f - diag(a_q, b_q) d_e|^2
    # + weight sum_v m_v |f_v - anchor_v|^2, assembled densely from the edges
    B = solver.B.toarray()
    edge_quad = np.repeat(np.arange(len(grid.quads)), 4)
    edge_weight = solver.quad_weight[edge_quad]
    mass = np.diag(vertex_mass(grid))
    borders = grid.border_vertices()
    for axis, (low, high), out in ((0, ("left", "right"), SIZE[0]),
                                   (1, ("top", "bottom"), SIZE[1])):
        H = B.T @ (edge_weight[:, None] * B) + weight * mass
        g = scalings[axis][edge_quad] * solver.d_rest[:, axis]
        rhs = B.T @ (edge_weight * g) + weight * mass @ anchor[:, axis]
        fixed = np.concatenate([borders[low], borders[high]])
        values = np.concatenate([np.zeros(len(borders[low])), np.full(len(borders[high]), out)])
        free = np.setdiff1d(np.arange(len(grid.rest)), fixed)
        dense = np.linalg.solve(H[np.ix_(free, free)],
                                rhs[free] - H[np.ix_(free, fixed)] @ values)
        assert np.abs(got[free, axis] - dense).max() < 1e-9
        assert np.array_equal(got[fixed, axis], values)


def test_a_temporal_solve_reaches_the_minimum_a_generic_minimiser_finds():
    weight = 0.5
    solver = _solver(width=64, height=48).with_temporal(weight)
    size = (96, 48)
    anchor = _anchor(solver, size)
    stop = StopCriterion("relative", 1e-9, 1.0, 5000, energy_tol=1e-12)
    res = solver.solve(size, anchor, anchor=anchor, stop=stop)
    mass = vertex_mass(solver.grid)
    free_x, free_y = solver.sys_x.free, solver.sys_y.free

    def grid_of(u):
        f = anchor.copy()
        f[free_x, 0], f[free_y, 1] = u[:len(free_x)], u[len(free_x):]
        return f

    def energy(u):  # the resize energy (its own local step) plus the temporal term
        f = grid_of(u)
        return solver.local(f, size)[1] + weight * float(mass @ ((f - anchor) ** 2).sum(1))

    start = np.concatenate([anchor[free_x, 0], anchor[free_y, 1]])
    generic = minimize(energy, start, method="BFGS", options={"gtol": 1e-8, "maxiter": 5000})
    ours = energy(np.concatenate([res.vertices[free_x, 0], res.vertices[free_y, 1]]))
    assert ours <= generic.fun * (1 + 1e-7)
    assert np.abs(res.vertices - grid_of(generic.x)).max() < 1e-2


def test_a_heavy_temporal_term_holds_the_grid_at_its_anchor():
    solver = _solver()
    anchor = _anchor(solver)
    free = solver.with_temporal(0.0).solve(SIZE, anchor)
    held = solver.with_temporal(1e6).solve(SIZE, anchor, anchor=anchor)
    assert np.abs(held.vertices - anchor).max() < 1e-3 < np.abs(free.vertices - anchor).max()


def test_an_anchor_without_a_temporal_weight_is_refused():
    solver = _solver()
    with pytest.raises(ValueError, match="temporal weight"):
        solver.solve(SIZE, anchor=solver.uniform(SIZE))


def test_the_shot_resizer_solves_the_first_frame_alone_and_smooths_the_saliency():
    solver, weight, smoothing = _solver(), 0.3, 0.25
    shot = ShotResizer(solver, SIZE, weight, smoothing)
    first = shot.first()
    assert np.array_equal(first.vertices, solver.solve(SIZE).vertices)
    later = np.random.default_rng(5).random(len(solver.grid.quads))
    second = shot.next(later)
    blended = smoothing * solver.saliency + (1 - smoothing) * later
    expected = solver.with_temporal(weight).with_saliency(blended).solve(
        SIZE, first.vertices, anchor=first.vertices)
    assert np.array_equal(second.vertices, expected.vertices)
    with pytest.raises(ValueError, match="first frame"):
        shot.first()


def test_jitter_is_the_mean_acceleration_within_shots():
    rest = np.zeros((5, 2))
    jitter = Jitter()
    for t in range(4):  # constant velocity: no acceleration
        jitter.add(rest + [3.0 * t, -t])
    assert jitter.value == 0.0
    jitter = Jitter()
    for t in range(4):  # constant acceleration (0.6, 0.8) per frame squared: 1 px
        jitter.add(rest + 0.5 * t * t * np.array([0.6, 0.8]))
    jitter.add(rest + 100.0, new_shot=True)  # a cut: no acceleration across it
    jitter.add(rest + 100.0)
    assert jitter.count == 2 * len(rest)
    assert jitter.value == pytest.approx(1.0)
