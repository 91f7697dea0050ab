"""The Spine export with bones, read back by the reader written from Spine's documented
format (tests/spine_reader.py): the bone hierarchy, rotate timelines whose curves give the
project's angles at every frame (and between), and world vertices equal to --mesh-out."""
from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from ebd.project.channels import BONE, value_at
from ebd.project.document import load_project
from ebd.project.timeline import project_animation

from .conftest import run_cli
from .spine_reader import Skeleton
from .test_bones import TWO, limb_project

FPS, FRAMES = 12, 13
KEYS = [
    {"channel": "bone", "bone": "upper", "frame": 0, "value": 0.0, "easing": "ease-in-out"},
    {"channel": "bone", "bone": "upper", "frame": 4, "value": 50.0, "easing": "step"},
    {"channel": "bone", "bone": "upper", "frame": 6, "value": 20.0, "easing": "catmull-rom"},
    {"channel": "bone", "bone": "upper", "frame": 9, "value": -40.0, "easing": "ease-out"},
    {"channel": "bone", "bone": "upper", "frame": 12, "value": 170.0},
    {"channel": "bone", "bone": "lower", "frame": 2, "value": 0.0, "easing": "bezier",
     "curve": [0.7, -0.2, 0.1, 1.3]},
    {"channel": "bone", "bone": "lower", "frame": 10, "value": -80.0, "easing": "ease-in"}]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("spine-bones")
    project = limb_project(folder, TWO, keys=KEYS, frames=FRAMES)
    doc = json.loads(project.read_text())
    doc["animation"]["fps"] = FPS
    project.write_text(json.dumps(doc))
    code, err = run_cli("animate", project, "-o", folder / "limb.spine.json", "--mesh-out",
                        folder / "mesh.json")
    assert code == 0, err
    return (project, json.loads((folder / "limb.spine.json").read_text()),
            json.loads((folder / "mesh.json").read_text()))


def test_the_bones_are_a_hierarchy_under_root_with_rotate_timelines(exported):
    _, skeleton, _ = exported
    bones = skeleton["bones"]
    assert [b["name"] for b in bones] == ["root", "upper", "lower"]
    assert [b.get("parent") for b in bones] == [None, "root", "upper"]
    assert bones[1]["x"] == 160 and bones[1]["y"] == 300 - 150 and bones[1]["rotation"] == 0
    assert bones[2]["x"] == 50 and bones[2]["y"] == 0 and bones[2]["length"] == 50
    timelines = skeleton["animations"]["animation"]["bones"]
    for name in ("upper", "lower"):
        keys = timelines[name]["rotate"]
        times = [k["time"] for k in keys]
        assert times == sorted(times) and len(set(times)) == len(times)
        assert all(k.get("curve", "stepped") == "stepped" or (
            isinstance(k["curve"], list) and len(k["curve"]) == 4) for k in keys)
    upper = timelines["upper"]["rotate"]
    assert {"time": round(4 / FPS, 9), "value": 50.0, "curve": "stepped"} in upper
    # the slot stays on root: the deform keys alone place the mesh
    assert [s["bone"] for s in skeleton["slots"]] == ["root"]


def test_bone_rotations_and_world_vertices_match_the_project_at_every_frame(exported):
    project_path, doc, mesh = exported
    skeleton = Skeleton(doc)
    project = load_project(project_path)
    rig = project_animation(project).objects[0]
    bones = {b["name"]: b for b in doc["bones"]}
    h = mesh["image_size"][1]
    rest = np.array(mesh["rest"])
    slot = doc["slots"][0]["name"]
    setup = np.array(doc["skins"][0]["attachments"][slot][slot]["vertices"]).reshape(-1, 2)
    setup_px = np.column_stack([setup[:, 0], h - setup[:, 1]])
    for f in range(FRAMES):
        t = f / FPS
        rotations = skeleton.rotations(t)
        for bone in rig.bones:
            angle = rotations[bone.name] - bones[bone.name]["rotation"]
            assert angle == pytest.approx(rig.pose(f)[bone.name], abs=0.01)
            assert angle == pytest.approx(mesh["bones"][[b["name"] for b in mesh["bones"]]
                                                        .index(bone.name)]["angles"][f], abs=0.01)
        # the bones' world tails are the posed tails (y up)
        tail = rig.bone_rest[-1], rig.targets(f)[-1]
        assert np.abs(skeleton.tip("lower", t) - [tail[1][0], h - tail[1][1]]).max() < 1e-3
        vertices = skeleton.mesh_vertices(slot, t)
        world = np.column_stack([vertices[:, 0], h - vertices[:, 1]])
        solved = np.array(mesh["frames"][f]["vertices"])
        perm = [int(np.argmin(np.abs(rest - p).sum(axis=1))) for p in setup_px]
        assert np.abs(world - solved[perm]).max() < 1e-3


def test_the_curves_follow_the_easing_between_frames(exported):
    project_path, doc, _ = exported
    skeleton = Skeleton(doc)
    rig = project_animation(load_project(project_path)).objects[0]
    setup = {b["name"]: b.get("rotation", 0) for b in doc["bones"]}
    for name in ("upper", "lower"):
        track = rig.channels.by_channel[(BONE, name)]
        values = rig.channels.values[(BONE, name)]
        for f in np.arange(0, FRAMES - 1, 0.25):
            spine = skeleton.rotations(f / FPS)[name] - setup[name]
            assert spine == pytest.approx(value_at(track, f, values)[0], abs=0.01), (name, f)


def test_a_still_rig_is_its_posed_setup_without_an_animation(tmp_path):
    bones = [dict(TWO[0], angle=30.0), dict(TWO[1], angle=-60.0)]
    project = limb_project(tmp_path, bones)
    code, err = run_cli("animate", project, "-o", tmp_path / "still.spine.json")
    assert code == 0 and "does not move" in err, err
    doc = json.loads((tmp_path / "still.spine.json").read_text())
    assert "animations" not in doc
    skeleton = Skeleton(doc)
    tail = load_project(project).objects[0].targets()[-1]  # the posed tail, image pixels
    assert np.abs(skeleton.tip("lower", 0.0) - [tail[0], 300 - tail[1]]).max() < 1e-3


def test_a_fit_canvas_moves_the_whole_rig_by_its_offset(tmp_path):
    project = limb_project(tmp_path, TWO, keys=KEYS, frames=FRAMES)
    limb = Image.open(tmp_path / "limb.png")
    limb.crop((0, 0, 300, 165)).save(tmp_path / "limb.png")  # the limb swings out below
    out = {}
    for canvas in ("image", "fit"):
        code, err = run_cli("animate", project, "-o", tmp_path / f"{canvas}.spine.json",
                            "--canvas", canvas, "--mesh-out", tmp_path / f"{canvas}.json")
        assert code == 0, err
        out[canvas] = (Skeleton(json.loads((tmp_path / f"{canvas}.spine.json").read_text())),
                       json.loads((tmp_path / f"{canvas}.json").read_text()))
    (image, _), (fit, fit_doc) = out["image"], out["fit"]
    (ox, oy), (_, ch) = fit_doc["canvas_offset"], fit_doc["output_size"]
    lift = np.array([ox, ch - 165 - oy])
    assert ch > 165 and lift[1] > 0  # the canvas grew down, and the rig moved up in y-up
    slot = image.doc["slots"][0]["name"]
    for f in (0, 6, FRAMES - 1):
        t = f / FPS
        for name in ("upper", "lower"):
            assert np.abs(fit.tip(name, t) - image.tip(name, t) - lift).max() < 1e-6
        assert np.abs(fit.mesh_world(slot, t) - image.mesh_world(slot, t) - lift).max() < 1e-6


def test_a_bone_held_at_its_limits_is_held_there_in_spine_at_every_frame(tmp_path):
    """The keys above pass the upper bone's limits of -30..40 (50, -40, 170): the project
    holds it at them, and so do Spine's rotations (a key a frame) and --mesh-out."""
    bones = [dict(TWO[0], limits=[-30.0, 40.0]), TWO[1]]
    project = limb_project(tmp_path, bones, keys=KEYS, frames=FRAMES)
    code, err = run_cli("animate", project, "-o", tmp_path / "limb.spine.json", "--mesh-out",
                        tmp_path / "mesh.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "limb.spine.json").read_text())
    mesh = json.loads((tmp_path / "mesh.json").read_text())
    rig = project_animation(load_project(project)).objects[0]
    skeleton = Skeleton(doc)
    setup = {b["name"]: b.get("rotation", 0) for b in doc["bones"]}
    fps = json.loads(project.read_text())["animation"]["fps"]
    upper = [rig.pose(f)["upper"] for f in range(FRAMES)]
    assert min(upper) == -30.0 and max(upper) == 40.0  # held at both limits
    angles = mesh["bones"][0]["angles"]
    for f in range(FRAMES):
        spine = skeleton.rotations(f / fps)["upper"] - setup["upper"]
        assert spine == pytest.approx(upper[f], abs=0.01), f
        assert angles[f] == pytest.approx(upper[f], abs=1e-9), f


def test_bone_names_stay_unique_when_one_is_named_like_a_qualified_one(tmp_path):
    """Two objects' bones ``x``, and one named ``object-2/x``, which the qualified name of
    the second ``x`` had duplicated (its parent was ambiguous and a rotate timeline was
    lost): every Spine bone has its own name and every keyed bone its timeline."""
    Image.new("RGB", (300, 150), (200, 120, 40)).save(tmp_path / "img.png")
    left = [[20, 20], [120, 20], [120, 120], [20, 120]]
    right = [[160, 20], [260, 20], [260, 120], [160, 120]]

    def keys(bone, angle):
        return [{"channel": "bone", "bone": bone, "frame": 0, "value": 0},
                {"channel": "bone", "bone": bone, "frame": 2, "value": angle}]
    doc = {"version": 2, "image": "img.png", "mesh": {"max_area": 200},
           "animation": {"fps": 24, "frames": 3}, "objects": [
               {"contour": left, "handles": [], "keys": keys("object-2/x", 30),
                "bones": [{"name": "x", "head": [30, 70], "tail": [60, 70]},
                          {"name": "object-2/x", "parent": "x", "head": [60, 70],
                           "tail": [100, 70]}]},
               {"contour": right, "handles": [], "keys": keys("x", -30),
                "bones": [{"name": "x", "head": [170, 70], "tail": [250, 70]}]}]}
    (tmp_path / "p.ebd.json").write_text(json.dumps(doc))
    code, err = run_cli("animate", tmp_path / "p.ebd.json", "-o", tmp_path / "o.spine.json")
    assert code == 0, err
    out = json.loads((tmp_path / "o.spine.json").read_text())
    names = [b["name"] for b in out["bones"]]
    assert len(set(names)) == len(names) == 4, names
    parents = {b["name"]: b.get("parent") for b in out["bones"]}
    assert parents["object-2/x"] == "object-1/x" and parents["object-2/x-2"] == "root"
    turns = {name: track["rotate"][-1]["value"]
             for name, track in out["animations"]["animation"]["bones"].items()}
    assert turns == {"object-1/x": 0, "object-2/x": pytest.approx(30),
                     "object-2/x-2": pytest.approx(-30)}


def test_a_limited_bone_turning_past_half_a_turn_turns_on_in_spine(tmp_path):
    """Limits of -180..180 and keys from 170 to -170 the shorter way (through 180): the
    bone turns 20 degrees, as the editor shows it, and Spine's rotations turn on without
    a whole turn between frames (a per-frame key from 180 to -178 had spun it back)."""
    bones = [dict(TWO[0], limits=[-180.0, 180.0]), TWO[1]]
    keys = [{"channel": "bone", "bone": "upper", "frame": 0, "value": 170.0},
            {"channel": "bone", "bone": "upper", "frame": 8, "value": -170.0}]
    project = limb_project(tmp_path, bones, keys=keys, frames=9)
    code, err = run_cli("animate", project, "-o", tmp_path / "limb.spine.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "limb.spine.json").read_text())
    rig = project_animation(load_project(project)).objects[0]
    skeleton = Skeleton(doc)
    setup = {b["name"]: b.get("rotation", 0) for b in doc["bones"]}
    fps = json.loads(project.read_text())["animation"]["fps"]
    shown = [rig.pose(f)["upper"] for f in range(9)]
    assert shown[0] == 170.0 and shown[-1] == pytest.approx(-170.0)
    times = np.linspace(0, 8 / fps, 65)
    spine = [skeleton.rotations(t)["upper"] - setup["upper"] for t in times]
    assert np.abs(np.diff(spine)).max() < 1.0  # no spin between frames
    for f in range(9):
        turned = skeleton.rotations(f / fps)["upper"] - setup["upper"]
        assert (turned - shown[f] + 180) % 360 - 180 == pytest.approx(0, abs=0.01), f
