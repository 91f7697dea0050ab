"""The default deformation energy ``ebd``: its local and global steps against brute
force, an isolated minimum reached by the settled solve, and rigid detail on bends of
the sample photographs (against ARAP)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from ebd.jobs.deforming import prepare_project
from ebd.project.document import Handle, Project, SceneObject, load_project
from ebd.solver.deform import EBD_RIGIDITY, DeformSolver
from ebd.solver.deform_local import (
    AllowedSets,
    project,
    project_entries,
    rotation,
    saliency_ranks,
    signed_svd,
)
from ebd.solver.local_global import StopCriterion
from ebd.solver.trimesh import triangulate

from .conftest import BUDGET, ROOT
from .test_deform_solver import BAR, bend


def nearest_rotation_brute_force(J: np.ndarray) -> np.ndarray:
    """argmin over angles of ||J - R||^2, by a dense scan refined by a scalar minimiser."""
    angles = np.linspace(-np.pi, np.pi, 721)
    cost = [np.sum((J - rotation(np.array([a]))[0]) ** 2) for a in angles]
    a0 = angles[int(np.argmin(cost))]
    res = minimize_scalar(lambda a: np.sum((J - rotation(np.array([a]))[0]) ** 2),
                          bounds=(a0 - 0.01, a0 + 0.01), method="bounded",
                          options={"xatol": 1e-12})
    return rotation(np.array([res.x]))[0]


@settings(max_examples=BUDGET * 4, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4), st.floats(0, 1),
       st.floats(0.01, 2.0))
def test_rigidity_local_step_matches_brute_force(entries, lam, mu):
    """The local step of ||J - g||^2 + mu ||J - R||^2: g the allowed set's projection,
    R the nearest rotation, and the global step's target (g + mu R) / (1 + mu)."""
    J = np.array(entries, float).reshape(1, 2, 2)
    sets = AllowedSets.from_saliency(np.array([lam]))
    (a, b, c, d), dist2 = project_entries(*(J[:, i, j] for i, j in
                                           ((0, 0), (0, 1), (1, 0), (1, 1))), sets, mu)
    g = project(J, np.array([lam]))[0]
    R = nearest_rotation_brute_force(J[0])
    best = np.sum((J[0] - g) ** 2) + mu * np.sum((J[0] - R) ** 2)
    assert dist2[0] <= best + 1e-7 * (1 + best)
    blended = np.array([[a[0], b[0]], [c[0], d[0]]])
    expected = (g + mu * R) / (1 + mu)
    if np.linalg.norm(J[0] + J[0][::-1, ::-1] * [[1, -1], [-1, 1]]) > 1e-6:  # R unique
        assert np.abs(blended - expected).max() <= 1e-5


def test_one_iteration_is_a_dense_least_squares_solve():
    """A global step of ebd minimises sum A (||J - g||^2 + mu ||J - R||^2) for the
    local step's g and R: checked against a dense solve of that least-squares problem."""
    m = triangulate([(0, 0), (40, 0), (40, 30), (0, 30)], [(5, 5), (35, 25)], 60)
    rng = np.random.default_rng(3)
    s = DeformSolver(m, rng.random(len(m.triangles)), "ebd")
    handle_targets = np.array([[0.0, 10.0], [50.0, 20.0]])
    targets = s.vertex_targets(handle_targets)
    start = s.lscm(targets) + rng.normal(0, 2, m.points.shape)
    start[m.handles] = targets
    ours = s.solve(handle_targets, start=start, accelerate=False, max_iterations=1).vertices
    J = np.stack([s.Dx @ start, s.Dy @ start], axis=2)
    g = project(J, s.set_lambda, s.lambda_s, s.lambda_r)
    U, _, _, V = signed_svd(J)
    R = U @ np.transpose(V, (0, 2, 1))
    n = len(m.points)
    w = np.sqrt(s.area)[:, None]
    Dx, Dy = s.Dx.toarray() * w, s.Dy.toarray() * w
    free = np.setdiff1d(np.arange(n), m.handles)
    for i in range(2):
        M = np.vstack([Dx, Dy, np.sqrt(EBD_RIGIDITY) * Dx, np.sqrt(EBD_RIGIDITY) * Dy])
        rhs = np.concatenate([g[:, i, 0] * w[:, 0], g[:, i, 1] * w[:, 0],
                              np.sqrt(EBD_RIGIDITY) * R[:, i, 0] * w[:, 0],
                              np.sqrt(EBD_RIGIDITY) * R[:, i, 1] * w[:, 0]])
        x, *_ = np.linalg.lstsq(M[:, free], rhs - M[:, m.handles] @ targets[:, i], rcond=None)
        assert np.abs(ours[free, i] - x).max() <= 1e-8


def test_saliency_ranks_are_area_weighted_mid_ranks():
    sal = np.array([0.5, 0.1, 0.5, 0.9])
    area = np.array([1.0, 2.0, 1.0, 4.0])
    # below 0.1: nothing; 0.5 ties share 2 of 8 after 2; 0.9 has 4 after 4
    assert np.allclose(saliency_ranks(sal, area), [3 / 8, 1 / 8, 3 / 8, 6 / 8])
    assert np.allclose(saliency_ranks(np.zeros(3), np.ones(3)), 0.5)


def test_the_settled_solve_is_at_the_minimum():
    """20,000 further plain iterations lower the energy by under 1e-4 of it and move
    no vertex by 0.1 px; a warm start from a detour converges to the same picture."""
    m = triangulate(BAR, [(10, 30), (290, 30), (150, 30)], 150.0)
    s = DeformSolver(m, np.random.default_rng(0).random(len(m.triangles)), "ebd")
    targets = bend(70)
    settled = s.solve(targets)
    assert settled.converged
    further = s.solve(targets, start=settled.vertices, accelerate=False,
                      stop=StopCriterion("paper", 0.0, 1.0, 20000))
    e, e_min = settled.energies[-1], further.energies[-1]
    assert 0 <= e - e_min <= 1e-4 * e_min
    assert np.abs(further.vertices - settled.vertices).max() <= 0.1
    # a long warm-started detour, then a tight solve from there: the same minimum
    prev = None
    for a in list(np.linspace(0, 140, 15)) + list(np.linspace(140, 70, 8)):
        prev = s.solve(bend(a), start=prev, max_iterations=4).vertices
    warm = s.solve(targets, start=prev)
    assert np.abs(warm.vertices - settled.vertices).max() <= 0.25


def _cat_head() -> Project:
    return Project(ROOT / "assets" / "chelsea.png", [SceneObject(
        contour=[(60, 30), (200, 10), (380, 20), (370, 200), (300, 285), (150, 285), (40, 200)],
        handles=[Handle((150, 270), (150, 270)), Handle((300, 270), (300, 270)),
                 Handle((120, 60), (60, 110)), Handle((350, 60), (300, 20))],
        max_area=40.0)])


def _coffee_cup() -> Project:
    return Project(ROOT / "assets" / "coffee.jpg", [SceneObject(
        contour=[(150, 60), (450, 60), (470, 250), (400, 360), (200, 360), (130, 250)],
        handles=[Handle((200, 340), (200, 340)), Handle((400, 340), (400, 340)),
                 Handle((170, 90), (240, 110)), Handle((430, 90), (490, 150))],
        max_area=40.0)])


def rigidity_and_area(job, vertices: np.ndarray) -> tuple[float, float]:
    """Area-weighted mean of (sigma - 1)^2 over both singular values on the most
    detailed 30% of the triangles, and the relative change of the shape's area."""
    s = job.solver
    _, s1, s2, _ = signed_svd(np.stack([s.Dx @ vertices, s.Dy @ vertices], axis=2))
    top = job.saliency >= np.quantile(job.saliency, 0.7)
    dist = ((s1 - 1) ** 2 + (s2 - 1) ** 2) / 2
    rigid = float(s.area[top] @ dist[top] / s.area[top].sum())
    return rigid, float(s.area @ (s1 * s2) / s.area.sum() - 1)


@pytest.mark.parametrize("make", [lambda: load_project(ROOT / "assets" / "rocket-bend.ebd.json"),
                                  _cat_head, _coffee_cup], ids=["rocket", "cat", "coffee"])
def test_detail_stays_rigid_and_bends_do_not_balloon(make, record_property):
    """On bends of the sample photographs: the most detailed 30% at least as rigid as
    ARAP's, and an area change at most 2.5 times ARAP's and at most 8%."""
    project = make()
    figures = {}
    for method in ("ebd", "arap", "ebd-paper"):
        job = prepare_project(project, method)
        res = job.solver.solve(project.targets())
        figures[method] = rigidity_and_area(job, res.vertices)
    record_property("rigidity_area", figures)
    print(figures)
    (rig, area), (rig_arap, area_arap) = figures["ebd"], figures["arap"]
    assert rig <= rig_arap
    # the cup's ebd area change has two regimes as the mesh varies: -4.7% to -7.8% for
    # max_area 36-44 (ARAP: -3.3% to -3.9%), measured before and after handles stopped
    # being inserted into the mesh
    assert abs(area) <= min(2.5 * abs(area_arap), 0.08)
