"""Handles added, removed or moved on a kept mesh and factorisation equal a full rebuild;
the Schur-complement solves against dense ones; the coarse LSCM start against the exact."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import ebd.solver.conformal_start as conformal_start
import ebd.solver.deform as deform
from ebd.model.prepare import prepare
from ebd.model.problems import DeformProblem
from ebd.solver.deform import DeformSolver
from ebd.solver.linear import ReducedSystem, RefixedSystem
from ebd.solver.trimesh import triangulate

CUP = [(180, 80), (420, 80), (470, 180), (430, 330), (200, 330), (150, 200)]
REST = [(200, 300), (420, 110), (300, 200)]
TARGETS = [(200, 300), (470, 60), (330, 190)]


def dense_reduced_solve(L: np.ndarray, fixed, b: np.ndarray, values: np.ndarray) -> np.ndarray:
    n = len(L)
    free = np.setdiff1d(np.arange(n), fixed)
    x = np.zeros((n,) + b.shape[1:])
    x[fixed] = values
    x[free] = np.linalg.solve(L[np.ix_(free, free)], b[free] - L[np.ix_(free, fixed)] @ values)
    return x


def test_the_schur_columns_kept_are_those_of_the_last_fixed_set():
    mesh = triangulate(CUP, (), 400.0)
    base = ReducedSystem(DeformSolver(mesh, method="arap").L, np.array([3]))
    for v in range(10, 60):  # a handle re-pinned over fifty vertices
        RefixedSystem(base, np.array([3, v]))
    assert set(base._columns) == {("added", 59)}


def test_a_refixed_system_is_a_dense_solve_with_the_new_fixed_set():
    mesh = triangulate(CUP, (), 400.0)
    L = DeformSolver(mesh, method="arap").L
    n = L.shape[0]
    rng = np.random.default_rng(4)
    base = ReducedSystem(L, np.array([3, 17, 40]))
    b = rng.normal(size=(n, 2))
    for fixed in ([3, 40, 55, 61], [90], [3, 17, 40], [17, 5, 6, 7, 8]):
        fixed = np.array(sorted(fixed))
        values = rng.normal(size=(len(fixed), 2))
        system = RefixedSystem(base, fixed)
        expected = dense_reduced_solve(L.toarray(), fixed, b, values)
        assert np.abs(system.solve(b, values) - expected).max() <= 1e-9
        assert np.abs(system.solve(b[:, 0], values[:, 0]) - expected[:, 0]).max() <= 1e-9


def handle_sets():
    """A walk through handle sets: add, add, move a rest point, remove, remove to one."""
    yield REST[:2]
    yield REST
    yield [REST[0], REST[1], (310, 230)]
    yield [REST[0], (310, 230)]
    yield [(310, 230)]


@pytest.mark.parametrize("method", ["ebd", "arap", "ebd-paper", "lscm", "mls"])
def test_handles_added_removed_and_moved_equal_a_full_rebuild(method):
    mesh = triangulate(CUP, (), 60.0)  # no handles yet: factored with a vertex held
    solver = DeformSolver(mesh, np.linspace(0, 1, len(mesh.triangles)), method)
    for rest in handle_sets():
        moved = mesh.with_handles(rest)
        quick = solver.with_handles(moved)
        assert quick.rest is solver.rest and quick.L is solver.L  # no re-mesh, no new matrix
        fresh = DeformSolver(triangulate(CUP, rest, 60.0), solver.saliency, method)
        assert np.array_equal(fresh.rest, quick.rest)
        assert np.array_equal(fresh.handles, quick.handles)
        targets = np.array(rest, float) + [25.0, -15.0] * np.arange(len(rest))[:, None]
        a, b = quick.solve(targets), fresh.solve(targets)
        assert a.iterations == b.iterations
        assert np.abs(a.vertices - b.vertices).max() <= 1e-6
        solver = quick


def test_the_model_keeps_the_mesh_and_saliency_for_new_handles():
    image = np.random.default_rng(0).integers(0, 255, (400, 600, 3), dtype=np.uint8)
    first = prepare(DeformProblem(image, CUP, REST[:2]))
    _ = first.background
    second = prepare(DeformProblem(image, CUP, REST), first)
    assert second.mesh.points is first.mesh.points
    assert second.solver.saliency is first.solver.saliency
    assert second.background is first.background
    assert "handles" in second.times and "precompute" in second.times
    rebuilt = prepare(DeformProblem(image, CUP, REST))
    a = second.solver.solve(np.array(TARGETS, float)).vertices
    b = rebuilt.solver.solve(np.array(TARGETS, float)).vertices
    assert np.abs(a - b).max() <= 1e-6
    other = prepare(DeformProblem(image, CUP, REST, max_area=80.0), second)
    assert other.mesh.points is not first.mesh.points  # another density: a new mesh


def test_two_handles_on_one_vertex_share_it():
    mesh = triangulate(CUP, (), 600.0).with_handles([(300, 200), (300.5, 200.2)])
    assert mesh.handles[0] == mesh.handles[1]


def test_barycentric_rows_reproduce_points_inside_the_mesh():
    mesh = triangulate(CUP, (), 300.0)
    rng = np.random.default_rng(2)
    tri = mesh.points[mesh.triangles[rng.integers(0, len(mesh.triangles), 200)]]
    w = rng.dirichlet(np.ones(3), 200)
    at = np.einsum("mk,mkd->md", w, tri)
    rows = conformal_start.TriangleLocator(mesh.points, mesh.triangles).rows(at)
    assert rows.min() >= 0 and np.allclose(rows.sum(axis=1), 1)
    assert np.abs(rows @ mesh.points - at).max() <= 1e-9


def test_the_coarse_lscm_start_settles_where_the_exact_one_does(monkeypatch):
    """ebd on a 5k-vertex mesh, started from a 1k-vertex mesh's LSCM, ends within 0.5 px of
    its settle from the exact LSCM (the start only needs to be in the minimum's basin)."""
    mesh = triangulate(CUP, REST, 12.0)
    assert len(mesh.points) > 4 * conformal_start.COARSE_START_VERTICES
    saliency = np.random.default_rng(1).random(len(mesh.triangles))
    coarse = DeformSolver(mesh, saliency)
    assert coarse._start.coarse is not None
    monkeypatch.setattr(conformal_start, "COARSE_START_VERTICES", 10 ** 9)
    exact = DeformSolver(mesh, saliency)
    assert exact._start.coarse is None
    targets = np.array(TARGETS, float)
    start_gap = np.abs(coarse.lscm(coarse.vertex_targets(targets))
                       - exact.lscm(exact.vertex_targets(targets))).max()
    a, b = coarse.solve(targets), exact.solve(targets)
    settled_gap = np.abs(a.vertices - b.vertices).max()
    print(f"LSCM starts {start_gap:.2f} px apart; settles {settled_gap:.4f} px")
    assert a.converged and b.converged
    assert np.abs(a.vertices - b.vertices).max() <= 0.5


_FUZZ_MESH = triangulate(CUP, (), 200.0)
_FUZZ_BASE = DeformSolver(_FUZZ_MESH, None, "arap")


@given(st.lists(st.lists(st.sampled_from(range(len(_FUZZ_MESH.points))), max_size=12,
                         unique=True), min_size=1, max_size=6),
       st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_any_walk_through_handle_sets_equals_a_full_rebuild(walk, dx, dy):
    """Handle sets (any vertices, the contour's included, in any order; none, one or
    many) reached one after another on the kept factorisation solve as a fresh one."""
    solver = _FUZZ_BASE
    for vertices in walk:
        rest = _FUZZ_MESH.points[vertices]
        mesh = _FUZZ_MESH.with_handles(rest)
        solver = solver.with_handles(mesh)
        fresh = DeformSolver(mesh, None, "arap")
        targets = rest + [dx, dy] * (np.arange(len(rest))[:, None] % 2)
        a = solver.solve(targets, max_iterations=3)
        b = fresh.solve(targets, max_iterations=3)
        scale = 1.0 + abs(dx) + abs(dy)
        assert np.abs(a.vertices - b.vertices).max() <= 1e-7 * scale


def test_solves_on_two_threads_equal_those_on_one(monkeypatch):
    import ebd.solver.linear as linear

    mesh = triangulate(CUP, REST, 100.0)
    L = DeformSolver(mesh, method="arap").L
    b = np.random.default_rng(5).normal(size=(L.shape[0], 2))
    one, other = ReducedSystem(L, np.array([0, 5, 9])), ReducedSystem(L, np.array([1, 2]))
    serial = [one.solve_free(b[one.free]),
              *linear.solve_pair(one, b[one.free, 0], other, b[other.free, 1])]
    monkeypatch.setattr(linear, "PARALLEL_UNKNOWNS", 0)
    threaded = [one.solve_free(b[one.free]),
                *linear.solve_pair(one, b[one.free, 0], other, b[other.free, 1])]
    for x, y in zip(serial, threaded):
        assert np.array_equal(x, y)


def test_past_the_schur_bound_the_handles_are_factored_afresh(monkeypatch):
    mesh = triangulate(CUP, REST[:2], 200.0)
    solver = DeformSolver(mesh, None, "arap")
    monkeypatch.setattr(deform, "MAX_SCHUR_ENTRIES", 0)
    monkeypatch.setattr(conformal_start, "MAX_SCHUR_ENTRIES", 0)
    moved = solver.with_handles(mesh.with_handles(REST))
    assert isinstance(moved.system, ReducedSystem)
    assert np.array_equal(moved.system.fixed, moved.handles)
    exact = DeformSolver(mesh, None, "lscm").with_handles(mesh.with_handles(REST))
    assert isinstance(exact._lscm.system, RefixedSystem) and exact._lscm.system.size == 0
    fresh = DeformSolver(triangulate(CUP, REST, 200.0), None, "arap")
    targets = np.array(TARGETS, float)
    assert np.abs(moved.solve(targets).vertices - fresh.solve(targets).vertices).max() <= 1e-9
