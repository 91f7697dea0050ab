"""Bad rigs and keys: each refused in one line (exit 2 on the command line, a UserError
from the loader), and the loader and the command line fuzzed over the rig's fields."""
from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.project.document import load_project

from .conftest import one_line_error, run_cli
from .test_bones import TWO, limb_project
from .test_fuzz import BUDGET, DELETE, _mutate, index, run_case, values, wrong_types

SQUARE_A = [[20, 20], [120, 20], [120, 120], [20, 120]]
SQUARE_B = [[160, 20], [260, 20], [260, 120], [160, 120]]


def two_bones(changes: dict) -> list[dict]:
    bones = copy.deepcopy(TWO)
    for (i, key), value in changes.items():
        bones[i][key] = value
    return bones


BAD = [
    ("outside", two_bones({(1, "tail"): [290.0, 150.0]}), (), "lies outside its object"),
    ("zero length", two_bones({(0, "tail"): [160.0, 150.0]}), (), "zero length"),
    ("cycle", two_bones({(0, "parent"): "lower"}), (), "cycle"),
    ("no parent", two_bones({(1, "parent"): "elbow"}), (), "not a bone of the same object"),
    ("limits", two_bones({(1, "limits"): [30, -30]}), (), "min 30 greater than max -30"),
    ("bone key", TWO, [{"channel": "bone", "bone": "wrist", "frame": 0, "value": 1}],
     "does not have"),
    ("handle key", TWO, [{"channel": "handle", "handle": 3, "frame": 0, "value": [1, 2]}],
     "does not have"),
    ("pin key", TWO, [{"channel": "pin", "handle": 0, "frame": 0, "value": 1}], "does not have"),
    ("backwards", TWO, [{"channel": "bone", "bone": "upper", "frame": 0, "value": 0,
                         "easing": "bezier", "curve": [0.5, 0, 1.5, 1]}],
     "run backwards in time"),
    ("nan head", two_bones({(0, "head"): [math.nan, 150.0]}), (), "nan"),
    ("surrogate", two_bones({(0, "name"): "up\ud800"}), (), "lone surrogate"),
    ("key past the end", TWO, [{"channel": "bone", "bone": "upper", "frame": 99, "value": 0}],
     "frame 99 is outside 0.."),
    ("key at a text frame", TWO, [{"channel": "bone", "bone": "upper", "frame": "9", "value": 0}],
     "frame '9' is outside 0.."),
    ("nan key", TWO, [{"channel": "bone", "bone": "upper", "frame": 0, "value": math.nan}],
     "nan"),
    ("nan curve", TWO, [{"channel": "bone", "bone": "upper", "frame": 0, "value": 1,
                         "easing": "bezier", "curve": [0.5, math.nan, 0.5, 1]}], "nan"),
]


@pytest.mark.parametrize("name, bones, keys, words", BAD, ids=[b[0] for b in BAD])
def test_bad_rigs_are_refused_in_one_line(tmp_path, name, bones, keys, words):
    project = limb_project(tmp_path, bones, keys)
    line = one_line_error(*run_cli("animate", project, "-o", tmp_path / "out.gif"))
    assert words.lower() in line.lower()
    assert not (tmp_path / "out.gif").exists()
    with pytest.raises(UserError):
        load_project(project)


def test_keys_turning_a_pinned_angle_turn_it_at_every_frame(tmp_path):
    """Keys on a pin turn the handle's one-ring frame by frame (linearly, 10 to 50
    degrees): every frame is ``ebd deform`` of the project with that frame's angle (to
    the animation file's 4 decimals; to the bit in tests/test_frame_workers.py), and the
    one-ring has turned by the keys' 40 degrees at the last."""
    handle = [{"rest": [265, 150], "target": [265, 150], "angle": 10.0}]
    pins = [{"channel": "pin", "handle": 0, "frame": f, "value": v} for f, v in ((0, 10), (4, 50))]
    project = limb_project(tmp_path, TWO, pins, handle, frames=5)
    code, err = run_cli("animate", project, "-o", tmp_path / "out.gif", "--mesh-out",
                        tmp_path / "anim.json")
    assert code == 0, err
    anim = json.loads((tmp_path / "anim.json").read_text())
    frames = [np.array(f["vertices"]) for f in anim["frames"]]
    rest, faces = np.array(anim["rest"]), np.array(anim["faces"])
    for f, angle in ((0, 10.0), (2, 30.0), (4, 50.0)):
        still = json.loads(project.read_text())
        still["handles"][0]["angle"] = angle
        del still["keys"]
        (tmp_path / "still.ebd.json").write_text(json.dumps(still))
        code, err = run_cli("deform", tmp_path / "still.ebd.json", "-o", tmp_path / "s.png",
                            "--mesh-out", tmp_path / "still.json")
        assert code == 0, err
        deformed = np.array(json.loads((tmp_path / "still.json").read_text())["deformed"])
        assert np.abs(deformed - frames[f]).max() <= 5.001e-5, f
    v = int(np.argmin(np.linalg.norm(rest - [265, 150], axis=1)))
    ring = np.unique(faces[(faces == v).any(axis=1)])
    ring = np.setdiff1d(ring, anim["handles"])  # the bone points near it hold still

    def directions(vertices):  # screen angles, counter-clockwise (y points down)
        d = vertices[ring] - vertices[v]
        return np.degrees(np.arctan2(-d[:, 1], d[:, 0]))
    turned = (directions(frames[4]) - directions(frames[0]) + 180) % 360 - 180
    assert np.abs(turned - 40.0).max() < 0.01  # the file's 4 decimals


def test_a_parent_in_another_object_is_refused(tmp_path):
    limb_project(tmp_path)  # the image
    doc = {"image": "limb.png", "objects": [
        {"contour": SQUARE_A, "bones": [{"name": "a", "head": [40, 70], "tail": [100, 70]}]},
        {"contour": SQUARE_B, "bones": [{"name": "b", "parent": "a", "head": [180, 70],
                                         "tail": [240, 70]}]}]}
    path = tmp_path / "two.ebd.json"
    path.write_text(json.dumps(doc))
    one_line_error(*run_cli("deform", path, "-o", tmp_path / "out.png"), "object 2",
                   "'a' is not a bone of the same object")


@pytest.mark.parametrize("contour, words", [
    ([[1, 1], [2, 2]], "the contour has 2 points; at least 3 are needed"),
    ([[20, 20], [120, 120], [120, 20], [20, 120]], "the contour intersects itself")])
def test_a_broken_outline_with_bones_is_named_before_its_bones(tmp_path, contour, words):
    """A bone in an outline that is no polygon: the outline's fault (the bone had been
    blamed, or shapely's "A linearring requires at least 4 coordinates" shown)."""
    limb_project(tmp_path)  # the image
    path = tmp_path / "bad.ebd.json"
    path.write_text(json.dumps({"image": "limb.png", "contour": contour, "bones": [
        {"name": "a", "head": [40, 70], "tail": [100, 70]}]}))
    one_line_error(*run_cli("deform", path, "-o", tmp_path / "out.png"), words)


def test_a_bone_outside_an_alpha_traced_object_is_refused(tmp_path):
    img = np.zeros((100, 100, 4), np.uint8)
    img[30:70, 30:70] = (200, 50, 50, 255)
    Image.fromarray(img).save(tmp_path / "cut.png")
    path = tmp_path / "cut.ebd.json"
    path.write_text(json.dumps({"image": "cut.png", "contour": "alpha", "bones": [
        {"name": "a", "head": [40, 50], "tail": [90, 50]}]}))
    one_line_error(*run_cli("deform", path, "-o", tmp_path / "out.png"),
                   "bone 'a' lies outside its object")


bone_fields = st.sampled_from(["name", "parent", "head", "tail", "angle", "limits"])
key_fields = st.sampled_from(["channel", "bone", "handle", "frame", "value", "easing",
                              "curve", "turn"])
rig_mutations = st.one_of(
    st.tuples(st.just(("bones",)), st.one_of(wrong_types, st.just(DELETE))),
    st.tuples(st.tuples(st.just("bones"), index, bone_fields),
              st.one_of(values, st.just(DELETE), st.sampled_from(["upper", "lower"]))),
    st.tuples(st.tuples(st.just("bones"), index, st.sampled_from(["head", "tail", "limits"]),
                        st.integers(0, 1)), values),
    st.tuples(st.just(("keys",)), st.one_of(wrong_types, st.just(DELETE))),
    st.tuples(st.tuples(st.just("keys"), index, key_fields),
              st.one_of(values, st.just(DELETE), st.sampled_from(
                  ["bone", "handle", "pin", "upper", "bezier", "step", "as-written"]))),
    st.tuples(st.tuples(st.just("keys"), index, st.just("curve"), st.integers(0, 3)), values),
    st.tuples(st.just(("version",)), st.one_of(values, st.just(2))),
)
RIG_KEYS = [{"channel": "bone", "bone": "upper", "frame": 0, "value": 0.0, "easing": "bezier",
             "curve": [0.2, 0.0, 0.8, 1.0]},
            {"channel": "bone", "bone": "lower", "frame": 3, "value": 40.0},
            {"channel": "handle", "handle": 0, "frame": 2, "value": [265.0, 150.0]}]


@settings(max_examples=BUDGET * 2)
@given(edits=st.lists(rig_mutations, min_size=1, max_size=4))
def test_the_loader_refuses_bad_rigs_only_as_user_errors(tmp_path_factory, edits):
    folder = tmp_path_factory.getbasetemp() / "rig-loader"
    path = folder / "limb.ebd.json"
    if not folder.exists():
        folder.mkdir()
        limb_project(folder, TWO, RIG_KEYS, [{"rest": [265, 150], "target": [265, 150]}],
                     frames=5)
        (folder / "base.json").write_text(path.read_text())
    doc = json.loads((folder / "base.json").read_text())
    for where, value in edits:
        doc = _mutate(doc, where, copy.deepcopy(value))
    path.write_text(json.dumps(doc))
    try:
        project = load_project(path)
    except UserError as exc:
        assert "\n" not in str(exc)
        return
    for obj in project.objects:
        points = np.array([p for b in obj.bones for p in (b.head, b.tail)]).reshape(-1, 2)
        assert np.isfinite(points).all()
        assert all(math.isfinite(v) for k in obj.keys for v in k.value)


@settings(max_examples=BUDGET)
@given(edits=st.lists(rig_mutations, min_size=1, max_size=3))
def test_animate_survives_hostile_rigs(tmp_path_factory, edits):
    """Exit 0 with a Spine export and MESH.json that read back, or exit 2 and one line."""
    folder = tmp_path_factory.mktemp("rig-cli")
    path = limb_project(folder, TWO, RIG_KEYS, [{"rest": [265, 150], "target": [265, 150]}],
                        frames=4)
    doc = json.loads(path.read_text())
    for where, value in edits:
        doc = _mutate(doc, where, copy.deepcopy(value))
    path.write_text(json.dumps(doc))
    out = folder / "out.spine.json"
    run_case(folder, ["animate", path, "-o", out, "--mesh-out", folder / "mesh.json"],
             [out, folder / "out.atlas", folder / "out.spine.png", folder / "mesh.json"])


def test_a_pins_key_on_a_handle_without_an_angle_is_refused(tmp_path):
    """Keys on the pinned angle of a free handle would be ignored: refused in one line."""
    handle = [{"rest": [265, 150], "target": [265, 150]}]
    pins = [{"channel": "pin", "handle": 0, "frame": f, "value": v} for f, v in ((0, 10), (4, 50))]
    project = limb_project(tmp_path, TWO, pins, handle, frames=5)
    one_line_error(*run_cli("animate", project, "-o", tmp_path / "out.gif"),
                   "pinned angle of handle 0", "has no 'angle'")
    assert not (tmp_path / "out.gif").exists()
    with pytest.raises(UserError, match="has no 'angle'"):
        load_project(project)


def test_handles_on_one_vertex_turned_apart_by_keys_name_the_frame(tmp_path):
    """Two pinned handles on one vertex, keys turning one of them from frame 0 on: the frame
    where they first differ is named in the one line."""
    handles = [{"rest": [265, 150], "target": [265, 150], "angle": 10.0},
               {"rest": [265.2, 150], "target": [265.2, 150], "angle": 10.0}]
    pins = [{"channel": "pin", "handle": 0, "frame": f, "value": v} for f, v in ((0, 10), (4, 50))]
    project = limb_project(tmp_path, TWO, pins, handles, frames=5)
    one_line_error(*run_cli("animate", project, "-o", tmp_path / "out.gif"),
                   "frame 1:", "different angles")
    assert not (tmp_path / "out.gif").exists()


def test_a_handle_on_a_bone_pulled_apart_from_it_says_so(tmp_path, monkeypatch):
    """A handle nearer a bone's point than any other mesh vertex shares that vertex: where
    the bone turns and the handle holds, the one line names the handle and the bone, not
    a bone point by a handle number the user never made; the same from frame workers."""
    from ebd.jobs import animating

    bones = two_bones({(0, "angle"): 30.0})
    handle = [{"rest": [185.6, 150.4], "target": [185.6, 150.4]}]
    project = limb_project(tmp_path, bones, (), handle)
    line = one_line_error(*run_cli("deform", project, "-o", tmp_path / "out.png"))
    assert 'handle 1 lies on bone "upper"' in line and "move the handle off the bone" in line
    assert not (tmp_path / "out.png").exists()
    # at rest the two agree: no refusal
    project = limb_project(tmp_path, TWO, (), handle)
    assert run_cli("deform", project, "-o", tmp_path / "out.png")[0] == 0
    keys = [{"channel": "bone", "bone": "upper", "frame": f, "value": v}
            for f, v in ((0, 0), (4, 40))]
    project = limb_project(tmp_path, TWO, keys, handle, frames=5)
    lines = []
    for count in (0, 1):
        monkeypatch.setattr(animating, "worker_count", lambda frames, vertices, n=count: n)
        lines.append(one_line_error(*run_cli("animate", project, "-o", tmp_path / "a.gif")))
    assert lines[0] == lines[1]
    assert lines[0].startswith('ebd: error: frame 1: handle 1 lies on bone "upper"')


def test_pins_turned_apart_in_a_scenes_second_object_name_it(tmp_path, monkeypatch):
    """Two pinned handles of the second object on one vertex, turned apart by keys (and in
    a still): the line names the second object and its handles, serially and from frame
    workers; no bone is involved."""
    from ebd.jobs import animating

    limb_project(tmp_path)  # the image
    square = {"contour": SQUARE_A, "mesh": {"max_area": 40},
              "handles": [{"rest": [30, 30], "target": [30, 30]}]}
    pins = {"contour": [[150, 140], [270, 140], [270, 160], [150, 160]],
            "mesh": {"max_area": 12},
            "handles": [{"rest": [265, 150], "target": [265, 150], "angle": 10.0},
                        {"rest": [265.2, 150], "target": [265.2, 150], "angle": 10.0}],
            "keys": [{"channel": "pin", "handle": 0, "frame": f, "value": v}
                     for f, v in ((0, 10), (4, 50))]}
    path = tmp_path / "two.ebd.json"
    path.write_text(json.dumps({"image": "limb.png", "objects": [square, pins],
                                "animation": {"fps": 24, "frames": 5}}))
    lines = []
    for count in (0, 1):
        monkeypatch.setattr(animating, "worker_count", lambda frames, vertices, n=count: n)
        lines.append(one_line_error(*run_cli("animate", path, "-o", tmp_path / "a.gif")))
    assert lines[0] == lines[1]
    assert lines[0].startswith("ebd: error: frame 1: object 2: handles 1 and 2 hold one mesh "
                               "vertex but turn it by different angles")
    pins["handles"][1]["angle"] = 50.0
    del pins["keys"]
    path.write_text(json.dumps({"image": "limb.png", "objects": [square, pins]}))
    line = one_line_error(*run_cli("deform", path, "-o", tmp_path / "out.png"))
    assert line.startswith("ebd: error: object 2: handles 1 and 2 hold one mesh vertex")


def test_a_bone_far_outside_the_image_is_named_by_its_bone(tmp_path):
    """A bone inside its (huge) object but far outside the image: the refusal names the
    bone, not a handle the project does not have."""
    Image.new("RGB", (200, 100), (90, 120, 150)).save(tmp_path / "img.png")
    project = tmp_path / "far.ebd.json"
    project.write_text(json.dumps({
        "image": "img.png", "contour": [[0, 0], [1e6, 0], [0, 1e6]], "version": 2,
        "handles": [{"rest": [20, 50], "target": [20, 50]}],
        "bones": [{"name": "reach", "head": [100, 100], "tail": [90000, 100]}]}))
    line = one_line_error(*run_cli("deform", project, "-o", tmp_path / "out.png"))
    assert "handle target on bone reach at" in line and "image sizes outside" in line
