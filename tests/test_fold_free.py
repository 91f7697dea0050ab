"""The default method (ebd) folds no triangle where a fold-free map through the handles exists:
the gestures of benchmarks/bench_gestures.py, repeatably; a note where none exists; the
untangling and refinement's pieces against finite differences and scipy.optimize."""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.optimize
from PIL import Image

from ebd.project.document import load_project
from ebd.solver import deform, fold_free
from ebd.solver.deform import DeformSolver
from ebd.solver.deform_local import AllowedSets, entry_hessians, project_entries
from ebd.solver.linear import ReducedSystem
from ebd.solver.trimesh import flipped_triangles, triangulate

from .conftest import ROOT, run_cli

#: The coarse meshes' scale of the benchmark's largest triangle area.
SCALE = 4.0


@pytest.fixture(scope="module")
def bench():
    from benchmarks import bench_gestures
    return bench_gestures


def rocket_pinned():
    """assets/rocket-bend.ebd.json with 90 degrees on its last handle (it folded 1)."""
    from ebd.jobs import deforming

    project = load_project(ROOT / "assets" / "rocket-bend.ebd.json")
    job = deforming.prepare_project(project, "ebd")
    angles = np.full(len(job.solver.handles), np.nan)
    angles[-1] = 90
    return job.mesh, job.saliency, np.asarray(project.targets(), float), angles


def gestures(bench):
    out = [(g.name, g.mesh, g.saliency, g.targets, g.angles) for g in bench.generated(SCALE)]
    return out + [("rocket-bend, 90 at the nose", *rocket_pinned())]


def added_one_by_one(solver: DeformSolver, mesh, angles) -> DeformSolver:
    """``solver``'s handles added one by one as the editor adds them: from a solver of the
    first handle, through the Schur complements of DeformSolver.with_handles."""
    points = mesh.handle_points
    out = DeformSolver(mesh.with_handles(points[:1]), solver.saliency, angles=angles[:1])
    for k in range(2, len(points) + 1):
        out = out.with_handles(mesh.with_handles(points[:k]), angles[:k])
    return out


def test_every_gesture_is_fold_free_and_repeatable(bench):
    """ebd gives 0 flipped triangles; the same mesh, to the bit, solved cold, settled after
    a warm detour (the handles and angles swept a little past their targets and back, four
    iterations a step, as the editor's previews), settled from the detour's end where the
    fold-free stage ran, and with the handles added one by one as in the editor; the rest
    mesh at rest."""
    ran = 0
    for name, mesh, sal, targets, angles in gestures(bench):
        solver = DeformSolver(mesh, sal, "ebd", angles=angles)
        cold = solver.solve(targets)
        assert cold.flipped == 0 and cold.fold_free is True, name
        assert cold.converged, name
        rest_targets, turned = mesh.handle_points, np.nan_to_num(angles)
        prev, pose = None, solver
        for t in list(np.linspace(0, 1.05, 13)) + [1.02]:
            pose = solver.with_angles(np.where(np.isnan(angles), np.nan, t * turned))
            preview = pose.solve(rest_targets + t * (targets - rest_targets), start=prev,
                                 max_iterations=4)
            assert "untangle_iterations" not in preview.extra, name  # previews never unfold
            prev = preview.vertices
        settled = solver.with_angles(angles).solve(targets)
        assert np.array_equal(settled.vertices, cold.vertices), name
        incremental = added_one_by_one(solver, mesh, angles).solve(targets)
        assert np.array_equal(incremental.vertices, cold.vertices), name
        at_rest = pose.with_angles(np.where(np.isnan(angles), np.nan, 0.0)).solve(rest_targets)
        assert np.abs(at_rest.vertices - mesh.points).max() <= 1e-9, name
        if "refine_iterations" not in cold.extra:
            # the first stage alone: from a warm start it may settle in another of its
            # local minima (1-170 px away on the cactus and the limb), which is why the
            # settled picture always starts cold (docs/deformation.md)
            continue
        # the fold-free stage always starts from the cold first stage's map
        ran += 1
        warm = solver.solve(targets, start=prev)
        assert np.array_equal(warm.vertices, cold.vertices), name
    assert ran >= 4


def test_ebd_before_the_fold_free_stage_folds_some_gestures(bench):
    """The gestures are hard: the local-global stage alone folds four of them (pins of 180
    degrees at an end, in the middle and on the cactus, and the twisted ellipse)."""
    folded = 0
    for name, mesh, sal, targets, angles in gestures(bench):
        solver = DeformSolver(mesh, sal, "ebd", angles=angles)
        solver.unfolds = False
        folded += solver.solve(targets).flipped > 0
    assert folded >= 4


def test_the_stage_moves_only_the_rings_around_the_folds(monkeypatch):
    """The rocket pinned at 90 degrees folds one triangle: the stage moves the free vertices
    near it alone, the rest keep the first stage's map to the bit; where no part untangles,
    the whole mesh does, still fold-free."""
    mesh, sal, targets, angles = rocket_pinned()
    first = DeformSolver(mesh, sal, "ebd", angles=angles)
    first.unfolds = False
    before = first.solve(targets)
    assert before.flipped > 0
    solver = DeformSolver(mesh, sal, "ebd", angles=angles)
    out = solver.solve(targets)
    assert out.flipped == 0 and out.fold_free is True
    free = len(solver.system.free)
    moved = np.flatnonzero((out.vertices != before.vertices).any(axis=1))
    assert 0 < len(moved) <= out.extra["unfolded_vertices"] < free
    monkeypatch.setattr(deform, "PART_UNTANGLE_WORK", 0)  # no part can untangle
    whole = DeformSolver(mesh, sal, "ebd", angles=angles).solve(targets)
    assert whole.flipped == 0 and whole.fold_free is True
    assert whole.extra["unfolded_vertices"] == free


def test_ebd_fold_free_is_another_name_of_ebd(tmp_path):
    """Projects and command lines that name ebd-fold-free get ebd, and its outputs say ebd."""
    mesh = triangulate(SQUARE, CORNERS[:2], 2000.0)
    solver = DeformSolver(mesh, None, "ebd-fold-free")
    assert solver.method == "ebd" and solver.unfolds
    project = write_square_project(tmp_path, CORNERS[:2], [(95, 105), (305, 95)])
    code, err = run_cli("deform", project, "-o", tmp_path / "o.png", "--method",
                        "ebd-fold-free", "--mesh-out", tmp_path / "m.json")
    assert code == 0, err
    assert json.loads((tmp_path / "m.json").read_text())["method"] == "ebd"


SQUARE = [(100, 100), (300, 100), (300, 300), (100, 300)]
CORNERS = [(105, 105), (295, 105), (295, 295), (105, 295)]


def write_square_project(folder, rest, targets):
    """A project of SQUARE on a plain image, with handles at ``rest`` dragged to ``targets``."""
    Image.new("RGB", (400, 400), (200, 120, 40)).save(folder / "i.png")
    project = folder / "p.ebd.json"
    project.write_text(json.dumps({
        "image": "i.png", "contour": SQUARE, "mesh": {"max_area": 2000},
        "handles": [{"rest": list(r), "target": list(t)} for r, t in zip(rest, targets)]}))
    return project


def test_handles_dragged_through_each_other_fold_with_a_note(tmp_path):
    """The three corners of one triangle of the mesh dragged through each other (mirrored):
    no map through them is fold-free; the folding map is kept, fold_free is False, and the
    command line says so in one note line."""
    corners = triangulate(SQUARE, (), 2000.0)
    rest = corners.points[corners.triangles[len(corners.triangles) // 2]]
    mirrored = rest * [-1, 1] + [2 * rest[:, 0].mean(), 0]
    mesh = triangulate(SQUARE, rest, 2000.0)
    res = DeformSolver(mesh, None).solve(mirrored)
    assert res.fold_free is False and res.flipped > 0 and res.converged
    assert np.abs(res.vertices[mesh.handles] - mirrored).max() <= 1e-5
    project = write_square_project(tmp_path, rest.tolist(), mirrored.tolist())
    code, err = run_cli("deform", project, "-o", tmp_path / "o.png")
    assert code == 0, err
    notes = [line for line in err.splitlines() if "fold-free" in line]
    assert len(notes) == 1
    assert notes[0].startswith("ebd: note: no fold-free map reaches these handles; ")
    assert notes[0].endswith(" triangles fold")


def test_untangling_energy_and_barrier_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(4, 50))
    J[:, :10] *= 1e-3  # near-degenerate Jacobians too
    for eps in (1.0, 1e-3):
        _, grads = fold_free.untangling_energy(*J, eps)
        for i in range(4):
            h = np.zeros((4, 1))
            h[i] = 1e-7
            up = fold_free.untangling_energy(*(J + h), eps)[0]
            down = fold_free.untangling_energy(*(J - h), eps)[0]
            np.testing.assert_allclose(grads[i], (up - down) / 2e-7, rtol=1e-4, atol=1e-4)
    det = np.linspace(0.01, 0.3, 40)
    _, first, second = fold_free.barrier(det)
    h = 1e-7
    np.testing.assert_allclose(first, (fold_free.barrier(det + h)[0]
                                       - fold_free.barrier(det - h)[0]) / (2 * h),
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(second, (fold_free.barrier(det + h)[1]
                                        - fold_free.barrier(det - h)[1]) / (2 * h),
                               rtol=1e-4, atol=1e-4)
    assert np.isinf(fold_free.barrier(np.array([0.0, -1.0]))[0]).all()


def test_the_largest_flip_free_step_is_where_a_triangle_first_folds():
    rng = np.random.default_rng(2)
    mesh = triangulate(SQUARE, (), 2000.0)
    for _ in range(5):
        p = rng.normal(size=mesh.points.shape) * 40
        t = fold_free.largest_flip_free_step(mesh.points, p, mesh.triangles)
        assert np.isfinite(t) and t > 0
        assert flipped_triangles(mesh.points + 0.999 * t * p, mesh.triangles) == 0
        assert flipped_triangles(mesh.points + 1.001 * t * p, mesh.triangles) > 0


def tiny_problem():
    """A folded map of a small square, its corners held."""
    mesh = triangulate(SQUARE, CORNERS, 1500.0)
    solver = DeformSolver(mesh, None)
    held = mesh.points[solver.fixed]
    problem = fold_free.FoldFreeProblem(solver.Dx, solver.Dy, solver.area, solver.triangles,
                                        solver.system.free, solver.fixed, held,
                                        solver.system.solve_free, solver.edge_length)
    u0 = mesh.points[solver.system.free].copy()
    u0[0] = u0[0] + (mesh.points[solver.system.free][1] - u0[0]) * 2.5  # drag one across
    return solver, problem, u0


def test_untangling_and_refinement_reach_a_generic_minimiser():
    """The untangling unfolds a folded start; the refinement's minimum equals
    scipy.optimize's L-BFGS-B on the same energy from the same start."""
    solver, problem, u0 = tiny_problem()
    assert flipped_triangles(problem.vertices(u0), solver.triangles) > 0
    tangle = fold_free.untangle(problem, u0)
    assert tangle.converged
    assert flipped_triangles(problem.vertices(tangle.u), solver.triangles) == 0
    mine = fold_free.refine(problem, tangle.u, solver._energy_derivatives,
                            solver._energy_hessians)
    assert mine.converged
    total = problem.area.sum()

    def energy(x):
        a, b, c, d = problem.jacobians(x.reshape(-1, 2))
        e, de = solver._energy_derivatives((a, b, c, d))
        bar, first, _ = fold_free.barrier(a * d - b * c)
        first = fold_free.BARRIER_WEIGHT * first
        grad = problem.pull_back(de[0] + first * d, de[1] - first * c, de[2] - first * b,
                                 de[3] + first * a)
        value = float(problem.area @ (e + fold_free.BARRIER_WEIGHT * bar)) / total
        return (value, grad.ravel() / total) if np.isfinite(value) else (1e10, grad.ravel())

    ref = scipy.optimize.minimize(energy, tangle.u.ravel(), jac=True, method="L-BFGS-B",
                                  options={"maxiter": 20000, "ftol": 1e-15, "gtol": 1e-12})
    assert energy(mine.u.ravel())[0] <= ref.fun + 1e-9
    assert np.abs(mine.u.ravel() - ref.x).max() <= 0.05



def test_the_newton_system_solves_as_a_dense_solve_of_its_hessian():
    """The refinement's Newton system, assembled triangle by triangle into one pattern,
    solves as numpy's dense solve of ``K^T W K`` (K the free coordinates' map to every
    Jacobian's entries), and again after its weights change (QDLDL refactored in place)."""
    solver, problem, _ = tiny_problem()
    system = problem.newton_system()
    assert problem.with_held(problem.held + 1.0).newton_system() is system
    free = problem.free
    Dx, Dy = solver.Dx[:, free].toarray(), solver.Dy[:, free].toarray()
    zero = np.zeros_like(Dx)
    K = np.concatenate([np.concatenate(p, 1) for p in
                        ((Dx, zero), (Dy, zero), (zero, Dx), (zero, Dy))], 0)  # (4T, 2F)
    rng = np.random.default_rng(3)
    t = len(solver.area)
    for _ in range(2):
        weights = np.stack([m @ m.T + 0.1 * np.eye(4) for m in rng.normal(size=(t, 4, 4))])
        dense = np.zeros((4 * t, 4 * t))
        for i in range(4):
            for j in range(4):
                dense[i * t:(i + 1) * t, j * t:(j + 1) * t] = np.diag(weights[:, i, j])
        r = rng.normal(size=(len(free), 2))
        want = np.linalg.solve(K.T @ dense @ K, np.concatenate([r[:, 0], r[:, 1]]))
        got = system.solver(weights)(r)
        np.testing.assert_allclose(np.concatenate([got[:, 0], got[:, 1]]), want,
                                   rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_a_refinement_with_nothing_free_is_done_at_once():
    """Every vertex held: the refinement returns its start, converged, without a system
    to factor (QDLDL refuses an empty one)."""
    solver, _, _ = tiny_problem()
    everything = np.arange(len(solver.rest))
    problem = fold_free.FoldFreeProblem(solver.Dx, solver.Dy, solver.area, solver.triangles,
                                        everything[:0], everything, solver.rest,
                                        solver.system.solve_free, solver.edge_length)
    out = fold_free.refine(problem, np.zeros((0, 2)), solver._energy_derivatives,
                           solver._energy_hessians)
    assert out.converged and out.iterations == 0 and out.u.shape == (0, 2)


@pytest.mark.parametrize("rigidity", [0.0, 0.1])
def test_the_energys_hessian_is_its_gradients_finite_difference_made_semi_definite(rigidity):
    """``entry_hessians`` against central differences of the energy's gradient
    (``2 (1 + mu) (J - T)``), each symmetrised and its negative eigenvalues set to 0, on
    Jacobians of positive determinant in both kinds of allowed set, inside them and out."""
    rng = np.random.default_rng(4)
    J = rng.normal(size=(3000, 4)) * 0.6 + [1.0, 0.0, 0.0, 1.0]
    J = J[J[:, 0] * J[:, 3] - J[:, 1] * J[:, 2] > 0.05]
    # similarities too (no anisotropic part at all), the identity among them
    scale, turn = rng.uniform(0.5, 2.0, 200), rng.uniform(-np.pi, np.pi, 200)
    turn[0], scale[0] = 0.0, 1.0
    c, s = scale * np.cos(turn), scale * np.sin(turn)
    J = np.concatenate([J, np.stack([c, -s, s, c], axis=1)])
    sets = AllowedSets.from_saliency(rng.random(len(J)))
    assert sets.in_as.any() and not sets.in_as.all()

    def gradient(x):
        target, _ = project_entries(*x.T, sets, rigidity)
        return 2.0 * (1.0 + rigidity) * (x - np.stack(target, axis=1))
    h = 1e-6
    fd = np.stack([(gradient(J + h * e) - gradient(J - h * e)) / (2 * h) for e in np.eye(4)],
                  axis=2)
    values, vectors = np.linalg.eigh(0.5 * (fd + fd.transpose(0, 2, 1)))
    want = np.einsum("tij,tj,tkj->tik", vectors, np.maximum(values, 0.0), vectors)
    got = entry_hessians(*J.T, sets, rigidity)
    assert np.abs(got - want).max() <= 1e-6
    assert (values.min(axis=1) < -1e-3).any()  # some were indefinite, and were clamped
    assert np.linalg.eigvalsh(got).min() >= -1e-12


def test_a_swirl_turns_its_inside_keeps_its_outside_and_every_area(bench):
    """solver.fold_free.swirl: the vertices within ``inner`` turned by the angle exactly
    (counter-clockwise on screen), those past ``outer`` unmoved, no triangle flipped, and
    the areas' changes shrinking with the triangles (the continuous twist keeps every area:
    a mesh's discrete twist only approximates it, and on a coarse one can fold)."""
    from ebd.solver.trimesh import triangle_areas

    square = np.array([(0, 0), (200, 0), (200, 200), (0, 200)], float)
    center = np.array([100.0, 100.0])

    def area_change(max_area: float) -> float:
        mesh = triangulate(square, center[None], max_area)
        out = fold_free.swirl(mesh.points, center, 180.0, 10.0, 90.0)
        assert flipped_triangles(out, mesh.triangles) == 0
        before = triangle_areas(mesh.points, mesh.triangles)
        return float(np.abs(triangle_areas(out, mesh.triangles) / before - 1).max())

    assert area_change(1.0) < 0.7 * area_change(4.0)  # about halved with the edges
    mesh = triangulate(square, center[None], 4.0)
    out = fold_free.swirl(mesh.points, center, 180.0, 10.0, 90.0)
    r = np.hypot(*(mesh.points - center).T)
    inside, outside = r <= 10, r >= 90
    assert np.allclose(out[inside] - center, center - mesh.points[inside], atol=1e-9)
    assert np.array_equal(out[outside], mesh.points[outside])
    ccw = fold_free.swirl(np.array([(110.0, 100.0)]), center, 90.0, 20.0, 40.0)
    assert np.allclose(ccw, [(100.0, 90.0)])  # up on screen: counter-clockwise


def swirled_middle_pin(bench, scale: float):
    g = bench.pin_middle(180, scale)
    return g, DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles)


def untangling_fails_from_the_folding_map(g, monkeypatch):
    """The first stage's folding map of gesture ``g``, from which untangling is made to
    find no fold-free map (it still runs from any other start)."""
    folded = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles)
    folded.unfolds = False
    first = folded.solve(g.targets)
    assert first.flipped > 0
    untangle = deform.untangle

    def failing_from_the_folding_map(problem, u0, *args):
        if np.array_equal(u0, first.vertices[problem.free]):
            return fold_free.Outcome(u0, 0, False)
        return untangle(problem, u0, *args)
    monkeypatch.setattr(deform, "untangle", failing_from_the_folding_map)
    return first


def test_a_pin_that_no_untangling_unfolds_is_swirled(bench, monkeypatch):
    """Where no untangling of the folding map finds a fold-free map (here forced by no
    to fail), a turned pin's map starts again from the unturned map twisted about the pin:
    fold-free, the same to the bit from a warm start, and no less rigid than the folded
    one by more than a few times."""
    g, solver = swirled_middle_pin(bench, SCALE)
    first = untangling_fails_from_the_folding_map(g, monkeypatch)
    out = solver.solve(g.targets)
    assert out.flipped == 0 and out.fold_free is True and out.extra.get("swirled") is True
    rigid = bench.rigidity(g.mesh, g.saliency, out.vertices)
    assert rigid <= 5 * bench.rigidity(g.mesh, g.saliency, first.vertices)
    warm = solver.solve(g.targets, start=first.vertices + 0.5)
    assert np.array_equal(warm.vertices, out.vertices)


def test_the_middle_pin_at_the_benchmarks_scale_is_fold_free(bench):
    """The bar held at both ends, its middle pinned at 180 degrees, at the benchmark's
    1,049 vertices: untangling the folding map finds no fold-free map there, the swirled
    start does."""
    g, solver = swirled_middle_pin(bench, 1.0)
    out = solver.solve(g.targets)
    assert out.flipped == 0 and out.fold_free is True and out.extra.get("swirled") is True
    # the whole mesh's untangling waits on no more than its first share before the swirl
    # (whose own untangling takes a few)
    rings = len(deform.UNFOLD_RINGS) * fold_free.PART_UNTANGLE_WORK
    assert out.extra["untangle_iterations"] <= (rings + deform.TURNED_UNTANGLE_WORK
                                                + fold_free.PART_UNTANGLE_WORK)


def test_where_the_swirl_gives_nothing_the_whole_untangling_runs(bench, monkeypatch):
    """A pin whose whole mesh untangles (no rings allowed here) in more iterations than the
    first share before the swirl: with no swirled start either, the whole untangling runs
    again from the folding map and gives the same map, to the bit, as one untangling."""
    g = bench.pin_end(180, 1.0)
    monkeypatch.setattr(deform, "UNFOLD_RINGS", ())
    whole = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets)
    assert whole.fold_free is True and "swirled" not in whole.extra
    assert whole.extra["untangle_iterations"] > 1
    monkeypatch.setattr(deform, "TURNED_UNTANGLE_WORK", 1)
    monkeypatch.setattr(DeformSolver, "_swirled_start", lambda self, *args: None)
    late = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets)
    assert np.array_equal(late.vertices, whole.vertices)
    assert late.extra["untangle_iterations"] == whole.extra["untangle_iterations"] + 1


def test_the_twisted_ellipse_at_the_benchmarks_scale_is_fold_free(bench):
    """The ellipse pulled and twisted by four handles without angles, at the benchmark's
    1,550 vertices: untangling its folding map finds no fold-free map, the path from the
    rest mesh does."""
    g = bench.ellipse_twist(1.0)
    out = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets)
    assert out.flipped == 0 and out.fold_free is True and out.extra.get("continued") is True


def test_whole_turns_of_a_swirled_pin_give_the_same_picture(bench, monkeypatch):
    """A pin of 540 degrees holds its one-ring where one of 180 does, and is swirled by
    180 (solver.deform.nearest_turn): the same mesh (to a millionth of a pixel: the two
    angles' sines differ in rounding), fold-free, where a swirl of
    one and a half turns would fold more than untangling unfolds."""
    assert [deform.nearest_turn(a) for a in (180, 540, -540, 190, 35820)] == [
        180, 180, -180, -170, 180]
    fails = []

    def failing_from_the_folding_map(problem, u0, *args):
        if any(np.array_equal(u0, f[problem.free]) for f in fails):
            return fold_free.Outcome(u0, 0, False)
        return untangle(problem, u0, *args)
    untangle = deform.untangle
    monkeypatch.setattr(deform, "untangle", failing_from_the_folding_map)
    out = []
    for degrees in (180, 540):
        g = bench.pin_middle(degrees, SCALE)
        folded = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles)
        folded.unfolds = False
        fails.append(folded.solve(g.targets).vertices)
        out.append(DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets))
    assert out[1].extra.get("swirled") is True and out[1].flipped == 0
    assert np.abs(out[0].vertices - out[1].vertices).max() <= 1e-6


def test_the_biharmonic_extension_is_a_dense_solves_and_keeps_a_translation():
    """The free vertices' move equals a dense solve of the biharmonic system with the
    fixed ones' move given, and a translation of every fixed vertex moves the rest alike."""
    from ebd.solver.trimesh import gradient_operators

    mesh = triangulate(SQUARE, CORNERS, 600.0)
    Dx, Dy = gradient_operators(mesh.points, mesh.triangles)
    area = mesh.areas()
    L = (Dx.T @ (Dx.multiply(area[:, None])) + Dy.T @ (Dy.multiply(area[:, None]))).tocsr()
    fixed = np.unique(np.concatenate([mesh.handles, [0, 7]]))
    free = np.setdiff1d(np.arange(len(mesh.points)), fixed)
    extend = fold_free.biharmonic_extension(
        fold_free.biharmonic_matrix(L, area, mesh.triangles), free, fixed)
    move = np.random.default_rng(4).normal(size=(len(fixed), 2)) * 10
    mass = np.zeros(len(mesh.points))
    np.add.at(mass, mesh.triangles.ravel(), np.repeat(area / 3, 3))
    B = (L.toarray() / mass) @ L.toarray()  # L M^-1 L, L symmetric
    dense = -np.linalg.solve(B[np.ix_(free, free)], B[np.ix_(free, fixed)] @ move)
    np.testing.assert_allclose(extend(move), dense, rtol=1e-8, atol=1e-8)
    shift = np.tile([3.0, -2.0], (len(fixed), 1))
    np.testing.assert_allclose(extend(shift), np.tile([3.0, -2.0], (len(free), 1)),
                               atol=1e-8)


def test_the_continuation_never_folds_and_gives_up_on_a_path_that_must(monkeypatch):
    """Along a half turn of the held corners, every step's map (as the refinement gets it)
    is fold-free, and so is the end, the corners where the path ends; a path that mirrors
    a triangle of held vertices would fold it, and the steps shrink until it gives up."""
    mesh = triangulate(SQUARE, CORNERS, 600.0)
    solver = DeformSolver(mesh, None, "ebd")
    free, fixed = solver.system.free, solver.fixed
    centre = np.array([200.0, 200.0])
    rest = mesh.points[fixed]
    extend = fold_free.biharmonic_extension(
        fold_free.biharmonic_matrix(solver.L, solver.area, mesh.triangles), free, fixed)
    problem = fold_free.FoldFreeProblem(solver.Dx, solver.Dy, solver.area, mesh.triangles,
                                        free, fixed, rest, solver.system.solve_free,
                                        solver.edge_length)
    energy = solver._energy_derivatives
    starts = []
    refine = fold_free.refine

    def recorded(problem, u0, *args):
        starts.append(flipped_triangles(problem.vertices(u0), mesh.triangles))
        return refine(problem, u0, *args)
    monkeypatch.setattr(fold_free, "refine", recorded)

    def turned(t):
        c, s = np.cos(np.pi * t), np.sin(np.pi * t)
        return centre + (rest - centre) @ np.array([[c, s], [-s, c]])
    out = fold_free.continue_from_rest(problem, mesh.points, turned, [extend], energy,
                                       solver._energy_hessians)
    assert out.converged and len(starts) >= 2 and not any(starts)
    end = problem.with_held(turned(1.0)).vertices(out.u)
    assert flipped_triangles(end, mesh.triangles) == 0
    np.testing.assert_allclose(end[fixed], turned(1.0), atol=1e-9)

    three = mesh.triangles[len(mesh.triangles) // 2]
    held = np.unique(np.concatenate([fixed, three]))
    free = np.setdiff1d(np.arange(len(mesh.points)), held)
    rest = mesh.points[held]
    mirrored = rest.copy()
    inside = np.isin(held, three)
    mirrored[inside, 0] = 2 * rest[inside, 0].mean() - rest[inside, 0]
    problem = fold_free.FoldFreeProblem(solver.Dx, solver.Dy, solver.area, mesh.triangles,
                                        free, held, rest,
                                        ReducedSystem(solver.L, held).solve_free,
                                        solver.edge_length)
    extend = fold_free.biharmonic_extension(
        fold_free.biharmonic_matrix(solver.L, solver.area, mesh.triangles), free, held)
    out = fold_free.continue_from_rest(problem, mesh.points, lambda t: rest + t * (
        mirrored - rest), [extend], energy, solver._energy_hessians)
    assert not out.converged and not out.interrupted


def test_a_continuation_that_hardly_moves_gives_up_early(monkeypatch):
    """Where every step the flip-free bound allows is a thousandth of the path, the last 50
    tries go less than 5% of the way left: it gives up there, long before its 500 tries."""
    mesh = triangulate(SQUARE, CORNERS, 600.0)
    solver = DeformSolver(mesh, None, "ebd")
    free, fixed = solver.system.free, solver.fixed
    rest = mesh.points[fixed]
    problem = fold_free.FoldFreeProblem(solver.Dx, solver.Dy, solver.area, mesh.triangles,
                                        free, fixed, rest, solver.system.solve_free,
                                        solver.edge_length)
    extend = fold_free.biharmonic_extension(
        fold_free.biharmonic_matrix(solver.L, solver.area, mesh.triangles), free, fixed)
    steps = []
    refine = fold_free.refine

    def counted(*args):
        steps.append(1)
        return refine(*args)
    monkeypatch.setattr(fold_free, "refine", counted)
    # a move of t * 100 px is allowed up to 0.1 px: steps of 0.001 of the path
    monkeypatch.setattr(fold_free, "largest_flip_free_step",
                        lambda f, p, triangles: 0.2 / np.abs(p).max())
    out = fold_free.continue_from_rest(problem, mesh.points, lambda t: rest + [100.0 * t, 0],
                                       [extend], solver._energy_derivatives,
                                       solver._energy_hessians)
    assert not out.converged and not out.interrupted
    assert 0 < len(steps) <= fold_free.CONTINUE_WINDOW < fold_free.CONTINUE_STEPS


def test_a_map_no_other_start_unfolds_is_reached_from_rest(bench, monkeypatch):
    """Where untangling the folding map finds no fold-free map and no pin turns (here
    forced, on the twisted ellipse, coarse), the stage reaches one from the rest mesh along
    the handles' straight paths: fold-free, through the handles, the same to the bit from
    a warm start; cut short there (by an interrupt that says so once), the settle is
    unconverged rather than a converged fold."""
    g = bench.ellipse_twist(4 * SCALE)
    first = untangling_fails_from_the_folding_map(g, monkeypatch)
    solver = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles)
    out = solver.solve(g.targets)
    assert out.flipped == 0 and out.fold_free is True and out.extra.get("continued") is True
    assert out.converged
    np.testing.assert_allclose(out.vertices[solver.handle_vertices],
                               solver.vertex_targets(g.targets), atol=1e-9)
    warm = solver.solve(g.targets, start=first.vertices + 0.5)
    assert np.array_equal(warm.vertices, out.vertices)

    newer = []  # a newer request arrives as the continuation starts
    continuation = deform.continue_from_rest

    def arriving(*args):
        newer.append(True)
        return continuation(*args)
    monkeypatch.setattr(deform, "continue_from_rest", arriving)
    said = []

    def once() -> bool:  # says so once: the stage must remember it
        if newer and not said:
            said.append(True)
            return True
        return False
    res = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets,
                                                                         interrupt=once)
    assert said and res.converged is False and res.fold_free is False
    assert "continued" not in res.extra


def test_a_fold_free_map_whose_outline_crosses_is_said_to_overlap(bench, tmp_path):
    """The bar's end pinned at 180 degrees on a coarse mesh folds nowhere, but its one-ring
    turned whole lies over the triangles around it: its outline crosses itself
    (solver.trimesh.outline_crosses), and ``ebd deform`` notes that the shape overlaps
    itself; a bend's outline does not cross, nor the rest mesh's."""
    from ebd.solver.trimesh import boundary_edges, outline_crosses

    from .conftest import run_cli

    g = bench.pin_end(180, SCALE)
    edges = boundary_edges(g.mesh.triangles)
    out = DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets)
    assert out.flipped == 0 and outline_crosses(out.vertices, edges)
    assert not outline_crosses(g.mesh.points, edges)
    bend = bench.bend(90, SCALE)
    res = DeformSolver(bend.mesh, bend.saliency, "ebd", angles=bend.angles).solve(bend.targets)
    assert res.flipped == 0 and not outline_crosses(res.vertices, boundary_edges(
        bend.mesh.triangles))
    Image.new("RGB", (600, 600), (200, 180, 160)).save(tmp_path / "bar.png")
    doc = {"image": "bar.png", "contour": bench.BAR,
           "handles": [{"rest": list(p), "target": list(p)}
                       for p in [(102, 272), (102, 328), (497, 300)]],
           "mesh": {"max_area": 20 * SCALE}}
    doc["handles"][2]["angle"] = 180.0
    (tmp_path / "bar.ebd.json").write_text(json.dumps(doc))
    code, err = run_cli("deform", tmp_path / "bar.ebd.json", "-o", tmp_path / "out.png")
    assert code == 0 and err == ("ebd: note: the shape overlaps itself: its outline crosses "
                                 "itself, so part of it is drawn over the rest\n"), err
    doc["handles"][2]["angle"] = 30.0
    (tmp_path / "bar.ebd.json").write_text(json.dumps(doc))
    code, err = run_cli("deform", tmp_path / "bar.ebd.json", "-o", tmp_path / "out.png")
    assert code == 0 and err == "", err
