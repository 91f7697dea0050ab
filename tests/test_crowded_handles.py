"""Handles that crowd or share a vertex: merged where they move it alike, refused by
number where not, and no handle set makes a factorisation fail."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.model.prepare import prepare
from ebd.model.problems import DeformProblem
from ebd.solver.conformal_start import ConformalStart, coarse_mesh
from ebd.solver.deform import DeformSolver, HandleConflict
from ebd.solver.trimesh import triangulate

from .conftest import run_cli
from .test_editor import dialogs  # noqa: F401 - a fixture

SQUARE = np.array([[0.0, 0.0], [400.0, 0.0], [400.0, 400.0], [0.0, 400.0]])
#: about 12,000 vertices, as the mesh the crash was found on
BIG = triangulate(SQUARE, (), 400 * 400 / 15_000)


def bend(rest: np.ndarray) -> np.ndarray:
    """Targets that bend the square: no rigid motion, so every handle pulls its own way."""
    rest = np.asarray(rest, float)
    return rest + np.stack([25 * np.sin(rest[:, 1] / 80), 0.05 * rest[:, 0]], axis=1)


def test_the_big_mesh_is_big():
    assert len(BIG.points) > 11_000


@pytest.mark.parametrize("centre", [(100, 100), (300, 120), (150, 250), (200, 200)])
def test_five_handles_within_6_px_of_a_big_mesh_solve(centre):
    """The five vertices nearest a point (within 6 px of it, in one or two triangles of
    the coarse start's mesh) turned apart: the coarse start's system was singular."""
    centre = np.array(centre, float)
    nearest = np.argsort(np.linalg.norm(BIG.points - centre, axis=1))[:5]
    rest = BIG.points[nearest]
    assert np.linalg.norm(rest - centre, axis=1).max() <= 6.0
    angle = np.radians(40)
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    targets = (rest - centre) @ turn.T + centre + [30, -10]
    mesh = BIG.with_handles(rest)
    for method in ("ebd", "lscm"):
        s = DeformSolver(mesh, method=method)
        res = s.solve(targets, max_iterations=5)
        assert np.isfinite(res.vertices).all()
        assert np.abs(res.vertices[mesh.handles] - s.vertex_targets(targets)).max() <= 1e-6


def test_five_close_handles_moved_together_merge_where_they_share_a_vertex():
    rest = np.array([200.0, 200.0]) + [[0, 0], [1.5, 0.5], [3, 3], [0.5, 4], [5, 2]]
    mesh = BIG.with_handles(rest)
    assert len(np.unique(mesh.handles)) < 5  # some share a vertex
    res = DeformSolver(mesh).solve(rest + [12.0, -7.0], max_iterations=5)
    assert np.abs(res.vertices - (BIG.points + [12.0, -7.0])).max() <= 1e-6  # a translation


@pytest.mark.parametrize("count", [100, 1000])
def test_many_evenly_spread_handles_solve(count):
    side = int(round(np.sqrt(count)))
    grid = np.linspace(8, 392, side)
    rest = np.array([(x, y) for y in grid for x in grid])[:count]
    mesh = BIG.with_handles(rest)
    targets = bend(rest)
    for s in (DeformSolver(mesh), DeformSolver(BIG.with_handles(rest[:2])).with_handles(mesh)):
        res = s.solve(targets, max_iterations=3)
        assert np.isfinite(res.vertices).all()
        assert np.abs(res.vertices[mesh.handles] - s.vertex_targets(targets)).max() <= 1e-6


def test_the_coarse_start_meets_the_exact_constrained_coarse_lscm():
    """Where the coarse constraints are independent, the penalised start is the
    constrained LSCM of the coarse mesh (a dense KKT solve)."""
    rest = np.array([[40.0, 60.0], [350.0, 90.0], [200.0, 340.0]])
    mesh = BIG.with_handles(rest)
    coarse = coarse_mesh(mesh)
    start = ConformalStart(mesh, coarse).with_vertices(mesh.handles)
    targets = bend(mesh.points[mesh.handles])
    ours = start(targets)
    rows = start._locator.rows(mesh.points[mesh.handles]).toarray()
    B = np.block([[rows, np.zeros_like(rows)], [np.zeros_like(rows), rows]])
    Q = start.Q.toarray()
    kkt = np.block([[Q, B.T], [B, np.zeros((len(B), len(B)))]])
    rhs = np.concatenate([np.zeros(len(Q)), targets[:, 0], targets[:, 1]])
    z = np.linalg.solve(kkt, rhs)
    nc = len(coarse.points)
    dense = start.to_fine @ np.stack([z[:nc], z[nc:2 * nc]], axis=1)
    assert np.abs(ours - dense).max() <= 1e-3


# --- handles on one vertex ----------------------------------------------------------

BAR = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 60.0], [0.0, 60.0]])
BAR_MESH = triangulate(BAR, (), 40.0)
A, B = np.array([60.0, 30.0]), np.array([250.0, 30.0])
NEAR_A = A + [0.3, -0.2]  # on A's vertex


def test_two_handles_on_one_vertex_with_one_target_are_merged_in_any_order():
    alone = DeformSolver(BAR_MESH.with_handles([A, B]))
    want = alone.solve([A + [0, 20], B + [10, -15]]).vertices
    for rest, targets in [([A, NEAR_A, B], [A + [0, 20], NEAR_A + [0, 20], B + [10, -15]]),
                          ([B, A, A], [B + [10, -15], A + [0, 20], A + [0, 20]]),
                          ([NEAR_A, B, A], [NEAR_A + [0, 20], B + [10, -15], A + [0, 20]])]:
        mesh = BAR_MESH.with_handles(rest)
        assert len(np.unique(mesh.handles)) == 2
        for s in (DeformSolver(mesh), alone.with_handles(mesh)):
            assert np.abs(s.solve(targets).vertices - want).max() <= 1e-6


def test_two_handles_on_one_vertex_with_two_targets_are_refused_by_number():
    mesh = BAR_MESH.with_handles([B, A, (150, 30), NEAR_A])
    s = DeformSolver(mesh)
    targets = [B, A + [0, 20], (150, 30), NEAR_A + [0, -20]]
    with pytest.raises(HandleConflict, match="^handles 2 and 4 hold one mesh vertex but pull "
                                             "it to different places"):
        s.solve(targets)
    with pytest.raises(HandleConflict, match="handles 2 and 4"):
        s.check_targets(targets)
    with pytest.raises(HandleConflict, match="handles 2 and 4 .* turn it by different angles"):
        DeformSolver(mesh, angles=[np.nan, 30.0, np.nan, -30.0])
    # an angle on one of them turns the vertex: the other has none
    one = DeformSolver(mesh, angles=[np.nan, 30.0, np.nan, np.nan])
    assert np.isfinite(one.solve([B, A, (150, 30), NEAR_A], max_iterations=3).vertices).all()


def test_the_global_step_with_merged_handles_matches_a_dense_solve():
    mesh = BAR_MESH.with_handles([A, NEAR_A, B, (150, 40)])
    s = DeformSolver(mesh)
    targets = s.vertex_targets([A + [5, 9], NEAR_A + [5, 9], B + [-20, 4], (150, 55)])
    rng = np.random.default_rng(3)
    G = rng.normal(1.0, 0.3, (4, len(mesh.triangles)))
    ours = s.global_step(tuple(G), targets)
    held = np.unique(mesh.handles)
    place = {int(v): targets[list(mesh.handles).index(v)] for v in held}
    n = len(mesh.points)
    free = np.setdiff1d(np.arange(n), held)
    D = np.vstack([s.Dx.toarray(), s.Dy.toarray()])
    w = np.concatenate([s.area, s.area])
    M = D.T @ (w[:, None] * D)
    values = np.array([place[int(v)] for v in held])
    dense = np.empty((n, 2))
    dense[held] = values
    for axis, (gx, gy) in enumerate([(G[0], G[1]), (G[2], G[3])]):
        rhs = D.T @ (w * np.concatenate([gx, gy])) - M[:, held] @ values[:, axis]
        dense[free, axis] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
    assert np.abs(ours - dense).max() <= 1e-6


# --- fuzz: close, equal and many handles ---------------------------------------------

FUZZ_CONTOUR = np.array([[10.0, 10.0], [310.0, 10.0], [310.0, 210.0], [10.0, 210.0]])
FUZZ_IMAGE = np.full((220, 320, 3), 128, np.uint8)
_prepared: dict = {}


def _prepared_for(method: str, rest: np.ndarray):
    """The problem of ``rest``, from one precompute per method (the handles attached)."""
    problem = DeformProblem(FUZZ_IMAGE, FUZZ_CONTOUR, rest, max_area=20.0, method=method)
    first = _prepared.get(method)
    if first is None:
        first = _prepared[method] = prepare(
            DeformProblem(FUZZ_IMAGE, FUZZ_CONTOUR, [[20, 20], [300, 200]], max_area=20.0,
                          method=method))
    return prepare(problem, first)


@st.composite
def placements(draw):
    """Handle rest points: a cluster of close ones (down to one point), some repeated,
    and optionally many spread over the shape; and their targets."""
    centre = np.array([draw(st.floats(30, 290)), draw(st.floats(30, 190))])
    radius = draw(st.sampled_from([0.0, 0.5, 2.0, 6.0]))
    k = draw(st.integers(1, 8))
    seeds = np.random.default_rng(draw(st.integers(0, 2**16)))
    points = centre + radius * seeds.uniform(-1, 1, (k, 2))
    repeats = draw(st.lists(st.integers(0, k - 1), max_size=3))
    points = np.vstack([points, points[repeats]])
    many = draw(st.sampled_from([0, 50, 400]))
    if many:
        side = int(np.sqrt(many))
        xs, ys = np.linspace(14, 306, side), np.linspace(14, 206, side)
        grid = np.array([(x, y) for y in ys for x in xs])
        points = np.vstack([points, grid + seeds.uniform(-1, 1, grid.shape)])
    shift = np.array([draw(st.floats(-40, 40)), draw(st.floats(-40, 40))])
    spread = draw(st.sampled_from([0.0, 0.0, 3.0]))  # 0: every handle moves alike
    targets = points + shift + spread * seeds.normal(size=points.shape)
    return points, targets


@given(placements(), st.sampled_from(["ebd", "lscm", "arap-imh05", "mls"]))
def test_every_handle_placement_solves_or_says_why_in_one_line(placement, method):
    rest, targets = placement
    try:
        prepared = _prepared_for(method, rest)
        res = prepared.solve(targets, max_iterations=2)
    except UserError as exc:
        message = str(exc)
        assert message and "\n" not in message
        assert "hold one mesh vertex" in message
        return
    assert np.isfinite(res.vertices).all()
    at = prepared.solver.vertex_targets(targets)
    assert np.abs(res.vertices[prepared.mesh.handles] - at).max() <= 1e-6


# --- the command line -----------------------------------------------------------------

def _project(tmp_path, handles) -> str:
    Image.new("RGB", (200, 100), "grey").save(tmp_path / "img.png")
    doc = {"image": "img.png", "contour": [[10, 10], [190, 10], [190, 90], [10, 90]],
           "handles": [{"rest": list(r), "target": list(t)} for r, t in handles]}
    path = tmp_path / "p.ebd.json"
    path.write_text(json.dumps(doc))
    return str(path)


def test_deform_refuses_two_targets_on_one_vertex_in_one_line(tmp_path):
    project = _project(tmp_path, [((20, 50), (20, 50)), ((120, 50), (150, 30)),
                                  ((120.2, 50.1), (100, 70))])
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png")
    assert code == 2
    assert err.count("\n") == 1 and "handles 2 and 3 hold one mesh vertex" in err
    assert not (tmp_path / "out.png").exists()


def test_deform_merges_handles_with_one_target_and_close_handles_solve(tmp_path):
    moved = [((x, y), (x + 20, y - 5)) for x, y in
             [(100, 50), (100, 50), (101.5, 51), (103, 49), (99, 53), (104, 54)]]
    project = _project(tmp_path, [((20, 50), (20, 50))] + moved)
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png")
    assert (code, err) == (0, "")
    assert (tmp_path / "out.png").exists()


# --- the editor --------------------------------------------------------------------------

def test_the_solver_thread_reports_a_refused_request_and_solves_the_next(qtbot):
    """A setup whose handles pull one vertex apart is refused in one line; its mesh is
    held back (the last picture stays) and the thread solves the next good request."""
    from ebd.editor.worker import SolverWorker
    from ebd.model.problems import SceneProblem

    w = SolverWorker()
    meshes, frames, failures = [], [], []
    w.signals.mesh_ready.connect(meshes.append)
    w.signals.frame.connect(lambda f: (frames.append(f), w.frame_shown(f.seq)))
    w.signals.failed.connect(failures.append)
    w.start()
    try:
        image = np.full((60, 300, 3), 128, np.uint8)
        problem = DeformProblem(image, BAR, [A, NEAR_A, B], 40.0)
        w.post_setup(SceneProblem((problem,)), [A + [0, 20], NEAR_A, B])
        qtbot.waitUntil(lambda: bool(failures), timeout=10000)
        assert failures[0].startswith("handles 1 and 2 hold one mesh vertex")
        assert not meshes and not frames and w.isRunning()
        seq = w.post_target([A + [0, 20], NEAR_A + [0, 20], B])  # now they agree
        qtbot.waitUntil(lambda: any(f.seq == seq and f.converged for f in frames),
                        timeout=20000)
        assert len(meshes) == 1 and len(failures) == 1
    finally:
        w.stop()


def test_a_refused_solve_in_the_editor_reaches_the_status_bar_and_keeps_the_picture(
        qtbot, dialogs):
    """A new handle on a moved handle's rest point pulls its vertex elsewhere: the status
    bar says so, the picture stays, and once they agree the thread draws again."""
    from .test_editor import click, draw_cup, make_window, mouse

    w = make_window(qtbot)
    try:
        c = w.canvas
        draw_cup(w, qtbot)
        for p in [(230, 200), (400, 200)]:
            click(c, p)
        qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 2,
                        timeout=10000)
        mouse(c, "press", (230, 200))
        mouse(c, "move", (260, 210))
        mouse(c, "release", (260, 210))
        assert w.wait_converged()
        picture = c.vertices.copy()
        # a handle beside handle 1's rest point, on its vertex, where it left it (as a
        # project can hold; the editor's tool refuses to add one there)
        before, state = w.doc.snapshot(), w.doc.state
        state.add_handle((231.0, 200.4), (231.0, 200.4))
        w.doc.commit(before, "Add handle")
        qtbot.waitUntil(lambda: "Solver error: handles 1 and 3 hold one mesh vertex"
                        in w.statusBar().currentMessage(), timeout=10000)
        assert w.worker.isRunning() and len(w.mesh.handles) == 2
        assert np.array_equal(c.vertices, picture)  # the last good picture stays
        # and, after the message gives way to another, that it is not this state's
        w.statusBar().showMessage("another note")
        assert w.status_iter.text().startswith("not solved")
        assert "handles 1 and 3 hold one mesh vertex" in w.status_iter.toolTip()
        before = w.doc.snapshot()  # handle 3 moved as handle 1 was: they agree
        state.targets[2] = tuple(np.add(state.rest[2], np.subtract(state.targets[0],
                                                                   state.rest[0])))
        w.doc.commit(before, "Move handle")
        qtbot.waitUntil(lambda: w.mesh is not None and len(w.mesh.handles) == 3,
                        timeout=10000)
        assert w.wait_converged()
        assert np.abs(c.vertices - picture).max() <= 1e-6  # the same state's picture
        assert "converged" in w.status_iter.text() and not w.status_iter.toolTip()
    finally:
        w.doc.undo_stack.setClean()
        w.close()
