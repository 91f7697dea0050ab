"""The command line with rigs: ``ebd deform`` and ``ebd animate`` read bones and bone
keys, and ``--mesh-out`` writes the bones and their angles at every frame."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ebd.model.problems import DeformProblem
from ebd.project.bones import Bone, posed_segments
from ebd.project.document import load_project
from ebd.project.edits import EditState
from ebd.project.timeline import project_animation

from .conftest import run_cli
from .test_bones import ROOT_AT, TIP_AT, TWO, limb_project

SWING = [{"channel": "bone", "bone": "upper", "frame": 0, "value": 0.0, "easing": "ease-in-out"},
         {"channel": "bone", "bone": "upper", "frame": 4, "value": 60.0},
         {"channel": "bone", "bone": "lower", "frame": 0, "value": 0.0, "easing": "bezier",
          "curve": [0.4, 0.0, 0.2, 1.0]},
         {"channel": "bone", "bone": "lower", "frame": 4, "value": -90.0}]


def nearest(rest: np.ndarray, p) -> int:
    return int(np.argmin(np.linalg.norm(rest - np.asarray(p), axis=1)))


def test_deform_poses_the_mesh_by_the_bones_still_angles(tmp_path):
    bones = [dict(TWO[0], angle=30.0), dict(TWO[1], angle=-45.0)]
    project = limb_project(tmp_path, bones)
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png", "--mesh-out",
                        tmp_path / "mesh.json")
    assert code == 0, err
    mesh = json.loads((tmp_path / "mesh.json").read_text())
    assert [(b["name"], b["angle"], b.get("parent")) for b in mesh["bones"]] == [
        ("upper", 30.0, None), ("lower", -45.0, "upper")]
    rest, deformed = np.array(mesh["rest"]), np.array(mesh["deformed"])
    segments = posed_segments([Bone(b["name"], tuple(b["head"]), tuple(b["tail"]),
                                    b.get("parent"), b["angle"]) for b in mesh["bones"]])
    for k, p in enumerate((ROOT_AT, (210.0, 150.0), TIP_AT)):
        posed = segments[0, 0] if k == 0 else segments[k - 1, 1]
        assert np.abs(deformed[nearest(rest, p)] - posed).max() < 1e-6


def test_animate_writes_the_bones_and_their_angles_at_every_frame(tmp_path):
    project = limb_project(tmp_path, TWO, keys=SWING, frames=5)
    code, err = run_cli("animate", project, "-o", tmp_path / "limb.glb", "--mesh-out",
                        tmp_path / "mesh.json")
    assert code == 0, err
    mesh = json.loads((tmp_path / "mesh.json").read_text())
    anim = project_animation(load_project(project))
    upper, lower = mesh["bones"]
    assert upper["angles"] == pytest.approx([anim.objects[0].pose(f)["upper"] for f in range(5)])
    assert upper["angles"][4] == 60.0 and lower["angles"][4] == -90.0
    assert upper["angles"][2] == pytest.approx(30.0)  # ease-in-out's middle
    bones = load_project(project).objects[0].bones
    rest = np.array(mesh["rest"])
    tip = nearest(rest, TIP_AT)
    for f, frame in enumerate(mesh["frames"]):
        posed = posed_segments(bones, {"upper": upper["angles"][f], "lower": lower["angles"][f]})
        assert np.abs(np.array(frame["vertices"])[tip] - posed[1, 1]).max() < 1e-3
    assert (tmp_path / "limb.glb").read_bytes()[:4] == b"glTF"  # morph targets as before


def test_the_editors_state_keeps_the_rig_and_solves_its_bone_points(tmp_path):
    """The editor does not edit bones yet, but a project it opens and saves keeps them, and
    its request holds the bone points the mesh has."""
    path = limb_project(tmp_path, [dict(TWO[0], angle=20.0), TWO[1]], keys=SWING, frames=5)
    project = load_project(path)
    state, mode, extra = EditState.from_project(project, (300, 300), path)
    problem = DeformProblem.from_object(state.objects[0].to_object(), state,
                                        np.zeros((300, 300, 3), np.uint8))
    assert len(problem.rest) == len(state.scene_targets()) > 0
    assert np.array_equal(state.scene_targets(), project.targets())
    # its animation (what its exports and playback solve) is the project's, bones and all
    for f in range(5):
        assert np.array_equal(state.animation().targets(f),
                              project_animation(project).targets(f))
    state.to_project(project.image, mode, extra).save(tmp_path / "again.ebd.json")
    again = json.loads((tmp_path / "again.ebd.json").read_text())
    source = json.loads(path.read_text())
    assert again["version"] == 2 and again["bones"] == [dict(TWO[0], angle=20.0), TWO[1]]
    assert again["keys"] == [dict(k, easing=k.get("easing", "linear")) for k in source["keys"]]
