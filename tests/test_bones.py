"""Bones: forward kinematics against a hand-computed chain, inverse kinematics (two bones
exactly, longer chains within their limits), and the mesh held rigidly along each bone by
the same energy's constraints: a limb turned 180 degrees keeps its length."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from ebd.jobs import deforming
from ebd.project.bones import (
    Bone,
    bone_samples,
    end_point,
    forward,
    posed_segments,
    solve_ik,
    within_limits,
)
from ebd.project.document import load_project
from ebd.project.timeline import project_animation

#: A textured limb, 120 x 20 px, lying along y = 150 of a 300 x 300 image; its root at
#: x = 160, its tip at x = 260.
LIMB = [[150, 140], [270, 140], [270, 160], [150, 160]]
ROOT_AT, TIP_AT = (160.0, 150.0), (260.0, 150.0)
ARM = [{"name": "arm", "head": list(ROOT_AT), "tail": list(TIP_AT)}]
TWO = [{"name": "upper", "head": list(ROOT_AT), "tail": [210.0, 150.0]},
       {"name": "lower", "parent": "upper", "head": [210.0, 150.0], "tail": list(TIP_AT)}]


def limb_project(folder, bones=ARM, keys=(), handles=(), frames=25, name="limb.ebd.json"):
    """A project of the limb with ``bones``, channel ``keys`` and ``handles``."""
    rng = np.random.default_rng(3)
    img = np.full((300, 300, 3), 255, np.uint8)
    img[140:160, 150:270] = rng.integers(40, 200, (20, 120, 3))
    Image.fromarray(img).save(folder / "limb.png")
    doc = {"image": "limb.png", "contour": LIMB, "mesh": {"max_area": 12},
           "handles": list(handles), "bones": bones, "keys": list(keys),
           "animation": {"fps": 24, "frames": frames}}
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def end_midpoints(vertices: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """The deformed midpoints of the limb's two short ends (its contour's corners)."""
    corners = [int(np.argmin(np.linalg.norm(rest - c, axis=1))) for c in LIMB]
    v = vertices[corners]
    return np.array([(v[0] + v[3]) / 2, (v[1] + v[2]) / 2])


def limb_lengths(path) -> list[float]:
    """The limb's length (between its ends' midpoints) at every frame, solved."""
    project = load_project(path)
    job = deforming.prepare_project(project)
    anim = project_animation(project)
    rest = job.mesh.points
    lengths = []
    for f in range(anim.frames):
        ends = end_midpoints(job.prepared.solve(anim.targets(f)).vertices, rest)
        lengths.append(float(np.linalg.norm(ends[1] - ends[0])))
    return lengths


def test_forward_kinematics_composes_a_chain_as_computed_by_hand():
    bones = [Bone("a", (0.0, 0.0), (10.0, 0.0)),
             Bone("b", (10.0, 0.0), (20.0, 0.0), parent="a"),
             Bone("c", (20.0, 0.0), (20.0, 5.0), parent="b")]
    segments = posed_segments(bones, {"a": 90.0, "b": -90.0, "c": 45.0})
    # a turns 90 degrees counter-clockwise on screen (y down): its tail goes up
    r = 5 / math.sqrt(2)
    expected = [[[0, 0], [0, -10]], [[0, -10], [10, -10]], [[10, -10], [10 + r, -10 + r]]]
    assert np.allclose(segments, expected, atol=1e-12)
    placed = forward(bones, {"a": 90.0, "b": -90.0, "c": 45.0})
    assert [placed[n].turn for n in "abc"] == [90.0, 0.0, 45.0]
    # turning a bone turns its children: b's 30 degrees carry c's head about b's head
    moved = posed_segments(bones, {"b": 30.0})
    assert np.allclose(moved[2, 0], [10 + 10 * math.cos(math.radians(30)),
                                     -10 * math.sin(math.radians(30))])
    assert np.allclose(moved[0], [[0, 0], [10, 0]])  # the parent holds still


@pytest.mark.parametrize("target", [(15.0, 9.0), (3.0, -4.0), (-12.0, 2.0)])
def test_two_bone_ik_reaches_a_reachable_target_exactly(target):
    bones = [Bone("upper", (0.0, 0.0), (10.0, 0.0)),
             Bone("lower", (10.0, 0.0), (18.0, 0.0), parent="upper")]
    pose = solve_ik(bones, "lower", target, {"lower": 20.0})
    assert np.linalg.norm(end_point(bones, "lower", pose) - target) < 0.01
    assert np.linalg.norm(end_point(bones, "lower", pose) - target) < 1e-9
    bent = solve_ik(bones, "lower", target, {"lower": -20.0})  # bends the other way
    assert np.linalg.norm(end_point(bones, "lower", bent) - target) < 1e-9
    assert np.sign(pose["lower"]) != np.sign(bent["lower"])


def test_ik_toward_an_unreachable_target_stretches_the_chain_toward_it():
    bones = [Bone("upper", (0.0, 0.0), (10.0, 0.0)),
             Bone("lower", (10.0, 0.0), (18.0, 0.0), parent="upper"),
             Bone("hand", (18.0, 0.0), (20.0, 0.0), parent="lower")]
    for end, reach in (("lower", 18.0), ("hand", 20.0)):
        goal = np.array([30.0, -40.0])
        tip = end_point(bones, end, solve_ik(bones, end, goal))
        assert np.linalg.norm(tip) == pytest.approx(reach, abs=1e-6)
        assert np.allclose(tip / reach, goal / 50.0, atol=1e-6)  # on the line to the goal


def test_a_long_chain_reaches_by_ccd_and_limits_hold():
    bones = [Bone(f"b{i}", (10.0 * i, 0.0), (10.0 * (i + 1), 0.0),
                  parent=f"b{i - 1}" if i else None) for i in range(4)]
    goal = (12.0, -25.0)
    free = solve_ik(bones, "b3", goal)
    assert np.linalg.norm(end_point(bones, "b3", free) - goal) < 0.01
    rng = np.random.default_rng(1)
    for r, a in zip(rng.uniform(5, 39, 20), rng.uniform(0, 2 * np.pi, 20)):
        goal = (r * np.cos(a), r * np.sin(a))
        assert np.linalg.norm(end_point(bones, "b3", solve_ik(bones, "b3", goal)) - goal) < 0.01
    limited = [Bone(b.name, b.head, b.tail, b.parent, limits=(-40.0, 40.0)) for b in bones]
    pose = solve_ik(limited, "b3", goal)
    assert all(-40.0 <= pose[b.name] <= 40.0 for b in limited)
    assert max(abs(pose[b.name]) for b in limited) == pytest.approx(40.0)  # limits bite
    # an only partly chain: the root keeps its angle
    part = solve_ik(bones, "b3", (35.0, -10.0), {"b0": 5.0}, length=2)
    assert part["b0"] == 5.0 and part["b1"] == 0.0
    assert np.linalg.norm(end_point(bones, "b3", part) - (35.0, -10.0)) < 0.01


def test_bone_points_share_joints_and_span_each_bone():
    bones = [Bone("upper", (0.0, 0.0), (10.0, 0.0)),
             Bone("lower", (10.0, 0.0), (10.0, 7.0), parent="upper")]
    points, owners = bone_samples(bones, 4.0)
    assert np.allclose(points, [[0, 0], [10 / 3, 0], [20 / 3, 0], [10, 0], [10, 3.5], [10, 7]])
    assert owners == [0, 0, 0, 0, 1, 1]


def test_the_rest_pose_gives_the_rest_mesh_and_a_detour_the_same_picture(tmp_path):
    project = load_project(limb_project(tmp_path, TWO, handles=[
        {"rest": [265, 150], "target": [265, 150]}]))
    job = deforming.prepare_project(project)
    rest = job.prepared.solve(project.targets())
    assert np.abs(rest.vertices - job.mesh.points).max() < 1e-6
    pose = {"upper": 35.0, "lower": -50.0}
    anim_targets = project.objects[0].targets(pose)
    # the handle past the tip follows the lower bone, pulled 3 px further
    lower = forward(project.objects[0].bones, pose)["lower"]
    anim_targets[0] = lower.apply((210.0, 150.0), (268.0, 150.0))
    cold = job.prepared.solve(anim_targets)
    other = job.prepared.solve(project.objects[0].targets({"upper": -60.0}))
    warm = job.prepared.solve(anim_targets, start=other.vertices)
    assert cold.converged and warm.converged
    # a detour settles where the cold solve does (to the solver's stopping precision)...
    assert np.abs(cold.vertices - warm.vertices).max() < 0.05
    # ...and the state's own picture, solved from its own start, is always the same
    assert np.array_equal(job.prepared.solve(anim_targets).vertices, cold.vertices)


def test_a_limb_turned_half_a_turn_by_its_bone_keeps_its_length(tmp_path):
    keys = [{"channel": "bone", "bone": "arm", "frame": 0, "value": 0.0, "turn": "as-written"},
            {"channel": "bone", "bone": "arm", "frame": 24, "value": 180.0}]
    lengths = limb_lengths(limb_project(tmp_path, keys=keys))
    assert max(abs(v / lengths[0] - 1) for v in lengths) < 0.01
    # the bone did turn: at the last frame the tip is on the root's other side
    project = load_project(tmp_path / "limb.ebd.json")
    tip = project_animation(project).targets(24)[-1]
    assert np.allclose(tip, (60.0, 150.0), atol=1e-9)


@pytest.mark.parametrize("limits, angle, held", [
    ((-180.0, 180.0), 190.0, -170.0),  # a whole turn away: within them
    ((-90.0, 90.0), 350.0, -10.0),
    ((-30.0, 30.0), 20.0, 20.0),  # within them: as it is
    ((-30.0, 30.0), 100.0, 30.0),  # past a limit: at it
    ((-30.0, 30.0), 200.0, -30.0),  # nearer -30 around the circle (-160)
    ((-30.0, 30.0), -200.0, 30.0),
    ((10.0, 50.0), 390.0, 30.0),
    ((-400.0, 400.0), 500.0, 140.0),
])
def test_limits_hold_an_angle_as_an_angle(limits, angle, held):
    """A bone's limits take its angle round by whole turns first (190 is -170), else
    hold it at the limit nearest around the circle (they had compared the number: 190
    was held at 180, and 350 at 90)."""
    bone = Bone("arm", (0.0, 0.0), (10.0, 0.0), limits=limits)
    assert within_limits(bone, angle) == pytest.approx(held)
