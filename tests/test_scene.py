"""Several objects as one solver: the scene's result is its parts' own, joined."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ebd.solver import scene
from ebd.solver.deform import DeformSolver
from ebd.solver.local_global import StopCriterion
from ebd.solver.scene import SceneSolver, SceneStop
from ebd.solver.trimesh import triangulate

SHAPES = [
    ([(0, 0), (200, 0), (200, 40), (0, 40)], [(10, 20), (190, 20), (100, 20)], 120.0),
    ([(300, 0), (360, 0), (360, 150), (300, 150)], [(330, 10), (330, 140)], 150.0),
    ([(0, 100), (120, 60), (150, 160)], [(100, 110)], 200.0),
    ([(400, 0), (460, 0), (460, 60), (400, 60)], [], 200.0),
]


def part(k, method="ebd", angles=None):
    contour, handles, max_area = SHAPES[k]
    mesh = triangulate(contour, handles, max_area)
    saliency = np.random.default_rng(k).random(len(mesh.triangles))
    return DeformSolver(mesh, saliency, method, angles=angles)


PARTS = [part(k) for k in range(len(SHAPES))]


def solve_alone(parts, targets, starts=None, **kwargs):
    results, at = [], 0
    for k, p in enumerate(parts):
        t = targets[at:at + len(p.handles)]
        at += len(p.handles)
        results.append(p.solve(t, None if starts is None else starts[k], **kwargs))
    return results


def test_the_scene_concatenates_its_parts():
    s = SceneSolver(PARTS)
    n = [len(p.rest) for p in PARTS]
    assert list(s.vertex_offsets) == [0, *np.cumsum(n)]
    assert list(s.handle_offsets) == [0, 3, 5, 6, 6]
    assert np.array_equal(s.rest, np.concatenate([p.rest for p in PARTS]))
    assert np.array_equal(s.triangles[len(PARTS[0].triangles):][:3],
                          PARTS[1].triangles[:3] + n[0])
    assert np.array_equal(s.handles, np.concatenate(
        [p.handles + off for p, off in zip(PARTS, s.vertex_offsets)]))
    assert np.array_equal(s.saliency, np.concatenate([p.saliency for p in PARTS]))
    targets = np.concatenate([p.mesh.handle_points for p in PARTS]) + 3.0
    assert np.array_equal(s.vertex_targets(targets), np.concatenate(
        [p.vertex_targets(t) for p, t in zip(PARTS, s.split_handles(targets))]))
    assert s.method == "ebd" and s.honours_angles
    assert SceneSolver([PARTS[0], part(1, "mls")]).method == "mixed"


@given(st.integers(1, 4), st.data(), st.booleans())
def test_a_scene_solves_each_part_exactly_as_alone(count, data, threads):
    parts = PARTS[:count]
    h = sum(len(p.handles) for p in parts)
    moves = np.array(data.draw(st.lists(st.floats(-40, 40), min_size=2 * h, max_size=2 * h)))
    targets = np.concatenate([p.mesh.handle_points for p in parts]) + moves.reshape(-1, 2)
    keep = scene.PARALLEL_VERTICES
    scene.PARALLEL_VERTICES = 0 if threads else 10 ** 9
    try:
        res = SceneSolver(parts).solve(targets)
    finally:
        scene.PARALLEL_VERTICES = keep
    alone = solve_alone(parts, targets)
    assert np.array_equal(res.vertices, np.concatenate([r.vertices for r in alone]))
    assert res.iterations == max(r.iterations for r in alone)
    assert res.converged == all(r.converged for r in alone)
    assert res.flipped == sum(r.flipped for r in alone)
    for i, e in enumerate(res.energies):
        assert e == sum(r.energies[min(i, len(r.energies) - 1)] for r in alone)
    assert len(res.energies) == max(len(r.energies) for r in alone)
    assert [r.vertices.tolist() for r in res.extra["parts"]] == \
        [r.vertices.tolist() for r in alone]


def test_starts_and_stop_rules_reach_every_part():
    s = SceneSolver(PARTS[:3])
    targets = np.concatenate([p.mesh.handle_points for p in PARTS[:3]]) + [5.0, -7.0]
    starts = [p.rest + 1.0 for p in PARTS[:3]]
    res = s.solve(targets, np.concatenate(starts))
    alone = solve_alone(PARTS[:3], targets, starts)
    assert np.array_equal(res.vertices, np.concatenate([r.vertices for r in alone]))
    # a scene's default rule is each part's own; a capped one caps every part
    stop = s.default_stop(targets)
    assert isinstance(stop, SceneStop) and stop.parts[1] == PARTS[1].default_stop()
    capped = s.solve(targets, stop=dataclasses.replace(stop, max_iterations=2))
    assert all(r.iterations == 2 for r in capped.extra["parts"][:2])
    assert np.array_equal(capped.vertices, np.concatenate(
        [r.vertices for r in solve_alone(PARTS[:3], targets, max_iterations=2)]))
    plain = StopCriterion("paper", 0.5, 1.0, 3)
    assert np.array_equal(s.solve(targets, stop=plain).vertices, np.concatenate(
        [r.vertices for r in solve_alone(PARTS[:3], targets, stop=plain)]))


def test_an_interrupt_reaches_every_part():
    s = SceneSolver(PARTS[:3])
    asked = []
    targets = np.concatenate([p.mesh.handle_points for p in PARTS[:3]]) + 20.0
    res = s.solve(targets, interrupt=lambda: asked.append(1) or True)
    assert len(asked) == 3 and res.iterations == 0 and not res.converged


def test_predict_is_each_parts_own():
    s = SceneSolver(PARTS[:2])
    rest = np.concatenate([p.mesh.handle_points for p in PARTS[:2]])
    history = [(rest + k, s.solve(rest + k).vertices) for k in (0.0, 2.0)]
    guess = s.predict(history, rest + 4.0)
    own = [p.predict([(t[:len(p.handles)] if i == 0 else t[3:], v[:len(p.rest)] if i == 0
                       else v[len(PARTS[0].rest):]) for t, v in history],
                     (rest + 4.0)[:3] if i == 0 else (rest + 4.0)[3:])
           for i, p in enumerate(PARTS[:2])]
    assert np.array_equal(guess, np.concatenate(own))
    assert s.predict([], rest) is None


def test_replacing_a_part_and_angles_and_the_draw_order():
    s = SceneSolver(PARTS[:2])
    other = s.replace(1, PARTS[2])
    assert other.parts[0] is PARTS[0] and other.parts[1] is PARTS[2]
    assert s.with_parts(PARTS[:1]).parts == (PARTS[0],)
    angled = s.with_angles([np.nan, 90.0, np.nan, np.nan, np.nan])
    assert angled.parts[0].system is not PARTS[0].system  # a ring held: another fixed set
    assert angled.parts[1].system is PARTS[1].system
    targets = np.concatenate([p.mesh.handle_points for p in PARTS[:2]])
    assert np.array_equal(angled.solve(targets).vertices[len(PARTS[0].rest):],
                          PARTS[1].solve(targets[3:]).vertices)
    order = s.draw_order([0.0, 0.0, 0.0, 5.0, 5.0])
    assert sorted(order) == list(range(len(s.triangles)))
    assert (order[-len(PARTS[1].triangles):] >= len(PARTS[0].triangles)).all()


@pytest.mark.parametrize("call, message", [
    (lambda s: s.solve(np.zeros((4, 2))), "4 values for 5 handles"),
    (lambda s: s.solve(np.zeros((5, 2)), np.zeros((3, 2))), "3 vertices for a scene"),
    (lambda s: s.solve(np.full((5, 2), np.nan)), "finite"),
])
def test_bad_requests_are_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call(SceneSolver(PARTS[:2]))
    with pytest.raises(ValueError, match="at least one object"):
        SceneSolver([])
