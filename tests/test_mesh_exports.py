"""glTF 2.0 and Spine JSON exports of deformations and animations: read back by readers
written here (json, struct and numpy; nothing of the writers), checked against the
Khronos glTF-Validator and Spine's documented JSON format, and bad output paths."""
from __future__ import annotations

import io
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.exports.mesh.motion import export_files

from .conftest import ROOT, one_line_error, run_cli
from .spine_reader import Skeleton, read_atlas, spine_mesh_px
from .test_fuzz import (
    BUDGET,
    _animation_base,
    _case_folder,
    _project_text,
    mutations,
    run_case,
    text_edits,
)
from .test_objects import scene_doc, write

SWAY = ROOT / "assets" / "rocket-sway.ebd.json"
#: The documented convention: 1000 image pixels a metre, y up, the image's bottom-left
#: corner at the origin.
PIXELS_PER_METRE = 1000.0
VALIDATOR = ROOT / ".tools" / "node_modules" / "gltf-validator"
COMPONENTS = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def sway_project(folder: Path, frames: int = 7, interpolation: str = "catmull-rom") -> Path:
    """The rocket's sway, shortened to ``frames`` frames (keys at 0, the middle and the
    end)."""
    doc = json.loads(SWAY.read_text())
    doc["image"] = str(ROOT / "assets" / "rocket.jpg")
    keys = doc["animation"]["keyframes"]
    doc["animation"] = {"fps": 12, "frames": frames, "interpolation": interpolation,
                        "keyframes": [keys[0], dict(keys[1], frame=frames // 2),
                                      dict(keys[3], frame=frames - 1)]}
    return write(folder, doc, "sway.ebd.json")


def two_objects_project(folder: Path) -> Path:
    """Two squares: the red one (in front, depth 1) slides right over the blue one, which
    holds still."""
    doc = scene_doc(folder, red_depth=1.0)
    red = [[60, 100], [110, 100]]
    doc["objects"][0]["keyframes"] = [
        {"frame": 0, "targets": red}, {"frame": 4, "targets": [[x + 90, y] for x, y in red]}]
    doc["animation"] = {"fps": 10, "frames": 5, "interpolation": "linear"}
    return write(folder, doc)


# --- a glTF reader (GLB or .gltf with its .bin), independent of the writer ------------

def read_gltf(path: Path) -> tuple[dict, bytes]:
    """The JSON document and the binary buffer of a .glb or .gltf."""
    data = path.read_bytes()
    if path.suffix == ".gltf":
        doc = json.loads(data)
        return doc, (path.parent / unquote(doc["buffers"][0]["uri"])).read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    json_length, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON"
    doc = json.loads(data[20:20 + json_length])
    bin_length, bin_type = struct.unpack_from("<I4s", data, 20 + json_length)
    assert bin_type == b"BIN\0"
    start = 28 + json_length
    return doc, data[start:start + bin_length]


def view_bytes(doc: dict, blob: bytes, index: int) -> bytes:
    view = doc["bufferViews"][index]
    assert "byteStride" not in view  # tightly packed, as everything here is
    start = view.get("byteOffset", 0)
    return blob[start:start + view["byteLength"]]


def accessor(doc: dict, blob: bytes, index: int) -> np.ndarray:
    """An accessor's values, (count,) or (count, width), sparse ones expanded."""
    acc = doc["accessors"][index]
    dtype, width = COMPONENTS[acc["componentType"]], WIDTHS[acc["type"]]
    if "bufferView" in acc:
        raw = view_bytes(doc, blob, acc["bufferView"])[acc.get("byteOffset", 0):]
        values = np.frombuffer(raw, dtype=dtype, count=acc["count"] * width).astype(np.float64)
    else:
        values = np.zeros(acc["count"] * width)
    if "sparse" in acc:
        sparse = acc["sparse"]
        ids = np.frombuffer(view_bytes(doc, blob, sparse["indices"]["bufferView"]),
                            dtype=COMPONENTS[sparse["indices"]["componentType"]],
                            count=sparse["count"])
        new = np.frombuffer(view_bytes(doc, blob, sparse["values"]["bufferView"]),
                            dtype=dtype, count=sparse["count"] * width)
        values.reshape(-1, width)[ids] = new.reshape(-1, width)
    return values if width == 1 else values.reshape(-1, width)


def sample_weights(times: np.ndarray, outputs: np.ndarray, t: float) -> np.ndarray:
    """A LINEAR weights sampler at time ``t`` (held outside its times)."""
    rows = outputs.reshape(len(times), -1)
    i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    s = np.clip((t - times[i]) / (times[i + 1] - times[i]), 0.0, 1.0)
    return (1 - s) * rows[i] + s * rows[i + 1]


def node_vertices_px(doc: dict, blob: bytes, node: dict, weights, height: float
                     ) -> np.ndarray:
    """A node's vertices in image pixels for morph ``weights`` (None: the mesh's own)."""
    mesh = doc["meshes"][node["mesh"]]
    (prim,) = mesh["primitives"]
    xyz = accessor(doc, blob, prim["attributes"]["POSITION"])
    targets = [accessor(doc, blob, t["POSITION"]) for t in prim.get("targets", [])]
    weights = mesh.get("weights", []) if weights is None else weights
    for w, target in zip(weights, targets):
        xyz = xyz + w * target
    xyz = xyz + np.asarray(node.get("translation", [0, 0, 0]))
    return np.column_stack([xyz[:, 0] * PIXELS_PER_METRE, height - xyz[:, 1] * PIXELS_PER_METRE])


def object_rows(mesh_doc: dict, name: str) -> slice:
    """The vertices of object ``object-K`` in MESH.json's arrays."""
    obj = mesh_doc["objects"][int(name.split("-")[1]) - 1]
    return slice(obj["vertex_offset"], obj["vertex_offset"] + obj["vertices"])


def animate(project: Path, out: Path, *extra) -> dict:
    """``ebd animate`` to ``out`` with ``--mesh-out``; the mesh document."""
    mesh_out = out.parent / f"{out.name}.mesh.json"
    code, err = run_cli("animate", project, "-o", out, "--mesh-out", mesh_out,
                        "--allow-outside", *extra)
    assert code == 0, err
    return json.loads(mesh_out.read_text())


@pytest.mark.parametrize("name", ["sway.glb", "sway.gltf"])
def test_gltf_vertices_at_each_frame_time_are_the_animation_frames(tmp_path, name):
    mesh_doc = animate(sway_project(tmp_path), tmp_path / name)
    doc, blob = read_gltf(tmp_path / name)
    w, h = mesh_doc["image_size"]
    (anim,) = doc["animations"]
    (channel,) = anim["channels"]
    assert channel["target"]["path"] == "weights"
    sampler = anim["samplers"][channel["sampler"]]
    assert sampler["interpolation"] == "LINEAR"
    times = accessor(doc, blob, sampler["input"])
    outputs = accessor(doc, blob, sampler["output"])
    frames = mesh_doc["frames"]
    assert np.allclose(times, np.arange(len(frames)) / mesh_doc["fps"], atol=1e-6)
    node = doc["nodes"][channel["target"]["node"]]
    rows = object_rows(mesh_doc, node["name"])
    worst = 0.0
    for f, frame in enumerate(frames):
        got = node_vertices_px(doc, blob, node, sample_weights(times, outputs, times[f]), h)
        worst = max(worst, np.abs(got - np.array(frame["vertices"])[rows]).max())
    assert worst < 1e-4
    # between two frames a viewer blends them linearly; the mesh alone is frame 0
    half = node_vertices_px(doc, blob, node, sample_weights(times, outputs,
                                                            (times[2] + times[3]) / 2), h)
    blend = (np.array(frames[2]["vertices"]) + np.array(frames[3]["vertices"]))[rows] / 2
    assert np.abs(half - blend).max() < 1e-4
    assert np.abs(node_vertices_px(doc, blob, node, None, h)
                  - np.array(frames[0]["vertices"])[rows]).max() < 1e-4
    # texture coordinates are the rest vertices over the image size; the texture is it
    (prim,) = doc["meshes"][node["mesh"]]["primitives"]
    uv = accessor(doc, blob, prim["attributes"]["TEXCOORD_0"])
    assert np.abs(uv * [w, h] - np.array(mesh_doc["rest"])[rows]).max() < 1e-3
    (image,) = doc["images"]
    assert image["mimeType"] == "image/png"
    texture = Image.open(io.BytesIO(view_bytes(doc, blob, image["bufferView"])))
    assert texture.mode == "RGBA" and texture.size == (w, h)
    original = np.asarray(Image.open(ROOT / "assets" / "rocket.jpg").convert("RGBA"))
    assert np.array_equal(np.asarray(texture), original)
    # the triangles are MESH.json's faces (in another order), all facing the viewer
    faces = accessor(doc, blob, prim["indices"]).astype(int).reshape(-1, 3)
    assert {tuple(sorted(t)) for t in faces} == {tuple(sorted(t)) for t in mesh_doc["faces"]}
    rest = np.array(mesh_doc["rest"]) * [1, -1]  # y up
    a, b, c = rest[faces[:, 0]], rest[faces[:, 1]], rest[faces[:, 2]]
    (u, v), (p, q) = (b - a).T, (c - a).T
    assert (u * q - v * p > 0).all()


def test_objects_are_nodes_back_to_front_each_with_its_own_motion(tmp_path):
    mesh_doc = animate(two_objects_project(tmp_path), tmp_path / "squares.glb")
    doc, blob = read_gltf(tmp_path / "squares.glb")
    h = mesh_doc["image_size"][1]
    # the red square (object 1) is in front: drawn last, nearer the viewer
    assert [n["name"] for n in doc["nodes"]] == ["object-2", "object-1"]
    assert doc["nodes"][0]["translation"][2] < doc["nodes"][1]["translation"][2]
    (anim,) = doc["animations"]
    for channel in anim["channels"]:
        sampler = anim["samplers"][channel["sampler"]]
        times = accessor(doc, blob, sampler["input"])
        outputs = accessor(doc, blob, sampler["output"])
        node = doc["nodes"][channel["target"]["node"]]
        rows = object_rows(mesh_doc, node["name"])
        for f, frame in enumerate(mesh_doc["frames"]):
            got = node_vertices_px(doc, blob, node, sample_weights(times, outputs, times[f]), h)
            assert np.abs(got - np.array(frame["vertices"])[rows]).max() < 1e-4
    moved = [np.ptp([np.array(f["vertices"])[object_rows(mesh_doc, name)].mean(axis=0)[0]
                     for f in mesh_doc["frames"]]) for name in ("object-1", "object-2")]
    assert moved[0] > 80 and moved[1] < 1e-9


def test_a_still_is_the_deformed_mesh_without_animation(tmp_path):
    project = ROOT / "assets" / "rocket-bend.ebd.json"
    code, err = run_cli("deform", project, "-o", tmp_path / "bend.glb",
                        "--mesh-out", tmp_path / "bend.json")
    assert code == 0, err
    mesh_doc = json.loads((tmp_path / "bend.json").read_text())
    doc, blob = read_gltf(tmp_path / "bend.glb")
    assert "animations" not in doc
    (node,) = doc["nodes"]
    got = node_vertices_px(doc, blob, node, None, mesh_doc["image_size"][1])
    assert np.abs(got - np.array(mesh_doc["deformed"])).max() < 1e-4
    assert np.abs(got - np.array(mesh_doc["rest"])).max() > 10  # it is bent
    assert doc["materials"][0]["alphaMode"] == "OPAQUE"  # a photograph has no alpha
    # as Spine: the bent mesh is the setup pose, and there is no animation
    code, err = run_cli("deform", project, "-o", tmp_path / "bend.spine.json")
    assert code == 0, err
    skeleton = json.loads((tmp_path / "bend.spine.json").read_text())
    assert "animations" not in skeleton
    mesh = skeleton["skins"][0]["attachments"]["object-1"]["object-1"]
    setup = spine_mesh_px(mesh["vertices"], mesh_doc["image_size"][1])
    deformed = np.array(mesh_doc["deformed"])
    assert max(np.abs(deformed - p).sum(axis=1).min() for p in setup) < 2e-4
    # a project without animation, given to ebd animate, is the same still, with a note
    code, err = run_cli("animate", project, "-o", tmp_path / "anim.glb")
    assert code == 0 and "still" in err, err
    anim_doc, anim_blob = read_gltf(tmp_path / "anim.glb")
    assert "animations" not in anim_doc
    assert np.abs(node_vertices_px(anim_doc, anim_blob, anim_doc["nodes"][0], None,
                                   mesh_doc["image_size"][1]) - got).max() < 1e-4


def test_a_cut_out_is_blended_by_its_alpha(tmp_path):
    handles = [{"rest": [55, 250], "target": [55, 250]}, {"rest": [55, 150], "target": [75, 150]}]
    project = write(tmp_path, {"image": str(ROOT / "assets" / "rocket-cutout.png"),
                               "contour": "alpha", "handles": handles}, "cutout.ebd.json")
    code, err = run_cli("deform", project, "-o", tmp_path / "cutout.glb", "--allow-outside")
    assert code == 0, err
    doc, blob = read_gltf(tmp_path / "cutout.glb")
    assert doc["materials"][0]["alphaMode"] == "BLEND"
    texture = np.asarray(Image.open(io.BytesIO(view_bytes(doc, blob,
                                                          doc["images"][0]["bufferView"]))))
    assert np.array_equal(texture, np.asarray(Image.open(ROOT / "assets" / "rocket-cutout.png")))


# --- the Khronos validator ------------------------------------------------------------

def validate(path: Path) -> dict:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the Khronos glTF-Validator runs on Node.js "
                    "(scripts/setup.sh installs it where npm exists)")
    if not VALIDATOR.is_dir():
        pytest.skip("the gltf-validator npm package is not in .tools/ (scripts/setup.sh "
                    "installs it where npm exists)")
    run = subprocess.run([node, str(ROOT / "scripts" / "validate_gltf.mjs"), str(path)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode in (0, 1), run.stderr
    return json.loads(run.stdout)


@pytest.mark.parametrize("name", ["sway.glb", "sway.gltf", "squares.glb", "still.glb"])
def test_the_khronos_validator_finds_no_error_and_no_warning(tmp_path, name):
    if name == "still.glb":
        code, err = run_cli("deform", ROOT / "assets" / "rocket-bend.ebd.json",
                            "-o", tmp_path / name)
        assert code == 0, err
    else:
        project = sway_project(tmp_path) if name.startswith("sway") else \
            two_objects_project(tmp_path)
        animate(project, tmp_path / name)
    report = validate(tmp_path / name)
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    # the infos: only that the image's sides are not powers of two (WebGL 2 draws those)
    assert {m["code"] for m in issues["messages"]} <= {"IMAGE_NPOT_DIMENSIONS"}
    assert report["info"]["hasMorphTargets"] == (name != "still.glb")
    assert report["info"]["hasTextures"]


def test_the_validator_sees_a_broken_file(tmp_path):
    """The validator check can fail: a glTF whose accessor runs past its buffer."""
    animate(sway_project(tmp_path, frames=3), tmp_path / "sway.gltf")
    doc = json.loads((tmp_path / "sway.gltf").read_text())
    doc["accessors"][0]["count"] *= 1000
    (tmp_path / "sway.gltf").write_text(json.dumps(doc))
    assert validate(tmp_path / "sway.gltf")["issues"]["numErrors"] > 0


# --- Spine JSON -------------------------------------------------------------------------

@pytest.mark.parametrize("interpolation", ["catmull-rom", "linear"])
def test_spine_skeleton_has_the_documented_structure_and_the_frames(tmp_path, interpolation):
    project = sway_project(tmp_path, interpolation=interpolation)
    mesh_doc = animate(project, tmp_path / "sway.spine.json")
    w, h = mesh_doc["image_size"]
    skeleton = json.loads((tmp_path / "sway.spine.json").read_text())
    assert skeleton["skeleton"]["spine"].startswith("4.2")
    assert skeleton["bones"] == [{"name": "root"}]
    (slot,) = skeleton["slots"]
    assert slot["bone"] == "root"
    (skin,) = skeleton["skins"]  # 4.x: skins are a list of {name, attachments}
    assert skin["name"] == "default"
    mesh = skin["attachments"][slot["name"]][slot["attachment"]]
    assert mesh["type"] == "mesh" and mesh["path"] in read_atlas(tmp_path / "sway.atlas")[
        "regions"]
    n = len(mesh["uvs"]) // 2
    assert len(mesh["vertices"]) == 2 * n == 2 * len(mesh_doc["rest"])  # not weighted
    triangles = np.array(mesh["triangles"]).reshape(-1, 3)
    assert len(triangles) == len(mesh_doc["faces"]) and triangles.max() == n - 1
    # the hull: the first `hull` vertices are the outer boundary, in order
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]],
                                    triangles[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = {tuple(e) for e in unique[counts == 1]}
    hull = mesh["hull"]
    assert all(tuple(sorted((i, (i + 1) % hull))) in boundary for i in range(hull))
    # setup pose, texture coordinates: the rest mesh, as MESH.json has it (up to a
    # permutation of the vertices)
    setup_px = spine_mesh_px(mesh["vertices"], h)
    rest = np.array(mesh_doc["rest"])
    perm = [int(np.argmin(np.abs(rest - p).sum(axis=1))) for p in setup_px]
    assert sorted(perm) == list(range(n))
    assert np.abs(setup_px - rest[perm]).max() < 1e-4
    assert np.abs(np.array(mesh["uvs"]).reshape(-1, 2) * [w, h] - rest[perm]).max() < 1e-4
    # deform keys: offsets from the setup pose at the key times; vertices = setup + key
    deform = skeleton["animations"]["animation"]["attachments"]["default"][slot["name"]][
        slot["attachment"]]["deform"]
    fps, frames = mesh_doc["fps"], mesh_doc["frames"]
    key_frames = [round(k["time"] * fps) for k in deform]
    expected = (list(range(len(frames))) if interpolation != "linear" else
                [0, len(frames) // 2, len(frames) - 1])
    assert key_frames == expected
    for key, f in zip(deform, key_frames):
        offsets = np.zeros(2 * n)
        values = key.get("vertices", [])
        offsets[key.get("offset", 0):key.get("offset", 0) + len(values)] = values
        assert "curve" not in key  # linear between keys
        posed = spine_mesh_px(np.array(mesh["vertices"]) + offsets, h)
        assert np.abs(posed - np.array(frames[f]["vertices"])[perm]).max() < 1e-4
    # the shared reader (which the rig's tests use) sees the same mesh at every frame
    reader = Skeleton(skeleton)
    for f, frame in enumerate(frames):
        world = spine_mesh_px(reader.mesh_vertices(slot["name"], f / fps), h)
        # (key times are written to 1e-6 s: a frame's time lies a hair past its key)
        assert np.abs(world - np.array(frame["vertices"])[perm]).max() < 1e-3 or (
            interpolation == "linear" and f not in expected)  # blended between keys
    assert "bones" not in skeleton["animations"]["animation"]  # no rig: no bone timelines
    # the atlas: its page is the PNG beside it, the image with its size
    atlas = read_atlas(tmp_path / "sway.atlas")
    page = Image.open(tmp_path / atlas["page"])
    assert page.size == (w, h) and atlas["fields"]["size"] == [str(w), str(h)]
    assert atlas["regions"][mesh["path"]]["bounds"] == ["0", "0", str(w), str(h)]


def test_spine_slots_are_in_drawing_order(tmp_path):
    animate(two_objects_project(tmp_path), tmp_path / "scene.spine.json")
    skeleton = json.loads((tmp_path / "scene.spine.json").read_text())
    assert [s["name"] for s in skeleton["slots"]] == ["object-2", "object-1"]
    timelines = skeleton["animations"]["animation"]["attachments"]["default"]
    # the blue square holds still: its keys hold no offsets
    assert all("vertices" not in k for k in timelines["object-2"]["object-2"]["deform"])
    assert any("vertices" in k for k in timelines["object-1"]["object-1"]["deform"])


# --- a canvas grown to fit the deformed objects -----------------------------------------

def test_a_fit_canvas_places_gltf_and_spine_as_the_picture_has_it(tmp_path):
    from .test_transparency import bent, source_alpha

    project = bent(tmp_path, -170, 160)  # the cut-out's nose past the image's left edge
    png, mesh_out = tmp_path / "fit.png", tmp_path / "m.json"
    code, err = run_cli("deform", project, "-o", png, "--canvas", "fit", "--mesh-out", mesh_out)
    assert code == 0, err
    mesh_doc = json.loads(mesh_out.read_text())
    offset, (cw, ch) = np.array(mesh_doc["canvas_offset"]), mesh_doc["output_size"]
    assert offset[0] > 100 and cw > 200
    deformed = np.array(mesh_doc["deformed"])
    alpha = np.asarray(Image.open(png))[..., 3]
    for name in ("fit.glb", "fit.spine.json"):
        out_mesh = tmp_path / f"{name}.json"
        code, err = run_cli("deform", project, "-o", tmp_path / name, "--canvas", "fit",
                            "--mesh-out", out_mesh)
        assert code == 0, err
        doc = json.loads(out_mesh.read_text())
        assert doc["canvas_offset"] == mesh_doc["canvas_offset"]
        assert doc["output_size"] == [cw, ch]
    # glTF: the origin is the fit canvas's bottom-left corner, so the vertices lie on
    # the picture's pixels where the PNG export on that canvas draws them
    doc, blob = read_gltf(tmp_path / "fit.glb")
    (node,) = doc["nodes"]
    got = node_vertices_px(doc, blob, node, None, ch)
    assert np.abs(got - offset - deformed).max() < 1e-4
    assert doc["scenes"][0]["extras"] == {"image_size": mesh_doc["image_size"],
                                          "canvas_size": [cw, ch],
                                          "canvas_offset": list(map(int, offset))}
    pixels = np.floor(got).astype(int)
    assert (pixels >= 0).all() and (pixels < [cw, ch]).all()
    # the vertices on the object's opaque pixels at rest lie on the picture's object (the
    # others are the mesh's margin over transparency)
    rest = np.floor(mesh_doc["rest"]).astype(int)
    opaque = source_alpha()[rest[:, 1].clip(0, 319), rest[:, 0].clip(0, 109)] == 255
    assert opaque.sum() > 100 and (alpha[pixels[:, 1], pixels[:, 0]] > 0)[opaque].mean() > 0.98
    report = validate(tmp_path / "fit.glb")
    assert report["issues"]["numErrors"] == 0 and report["issues"]["numWarnings"] == 0
    # Spine: the root bone stands at the image's bottom-left corner on the canvas, and
    # the skeleton's box bounds the setup pose in that frame
    skeleton = json.loads((tmp_path / "fit.spine.json").read_text())
    (bone,) = skeleton["bones"]
    assert (bone["x"], bone["y"]) == (offset[0], ch - mesh_doc["image_size"][1] - offset[1])
    mesh = skeleton["skins"][0]["attachments"]["object-1"]["object-1"]
    world = spine_mesh_px(Skeleton(skeleton).mesh_world("object-1", 0.0), ch)
    assert max(np.abs(deformed + offset - p).sum(axis=1).min() for p in world) < 2e-4
    box = skeleton["skeleton"]
    up = np.array(mesh["vertices"]).reshape(-1, 2) + [bone["x"], bone["y"]]
    assert np.allclose([box["x"], box["y"]], up.min(axis=0))
    assert np.allclose([box["width"], box["height"]], np.ptp(up, axis=0))
    # the image's canvas (the default for a mesh) keeps the image's frame
    code, err = run_cli("deform", project, "-o", tmp_path / "image.spine.json")
    assert code == 0, err
    assert json.loads((tmp_path / "image.spine.json").read_text())["bones"] == [{"name": "root"}]


def test_an_animation_on_a_fit_canvas_places_every_frame(tmp_path):
    from .test_transparency import bent_animation

    project = Path(bent_animation(tmp_path))
    mesh_doc = animate(project, tmp_path / "anim.glb", "--canvas", "fit")
    offset, (cw, ch) = np.array(mesh_doc["canvas_offset"]), mesh_doc["output_size"]
    assert offset[0] > 150
    doc, blob = read_gltf(tmp_path / "anim.glb")
    (anim,) = doc["animations"]
    (channel,) = anim["channels"]
    sampler = anim["samplers"][channel["sampler"]]
    times = accessor(doc, blob, sampler["input"])
    outputs = accessor(doc, blob, sampler["output"])
    node = doc["nodes"][channel["target"]["node"]]
    for f, frame in enumerate(mesh_doc["frames"]):
        got = node_vertices_px(doc, blob, node, sample_weights(times, outputs, times[f]), ch)
        assert np.abs(got - offset - np.array(frame["vertices"])).max() < 1e-4
        assert (got > 0).all() and (got < [cw, ch]).all()  # every frame on the canvas
    issues = validate(tmp_path / "anim.glb")["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0
    spine_doc = animate(project, tmp_path / "anim.spine.json", "--canvas", "fit")
    assert spine_doc["canvas_offset"] == mesh_doc["canvas_offset"]
    reader = Skeleton(json.loads((tmp_path / "anim.spine.json").read_text()))
    frames = spine_doc["frames"]
    for f in (0, len(frames) - 1):  # the keyframes (linear keys); --mesh-out's + offset
        world = spine_mesh_px(reader.mesh_world("object-1", f / spine_doc["fps"]), ch)
        want = np.array(frames[f]["vertices"]) + offset
        assert max(np.abs(want - p).sum(axis=1).min() for p in world) < 2e-4


# --- bad output paths: one line, exit 2, nothing written -------------------------------

def listing(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.parametrize("name", ["out.glb", "out.gltf", "out.spine.json"])
def test_an_export_into_a_read_only_folder_is_refused(tmp_path, name):
    project = sway_project(tmp_path, frames=3)
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        one_line_error(*run_cli("animate", project, "-o", folder / name, "--allow-outside"),
                       "not writable")
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("name, locked", [("out.gltf", "out.bin"),
                                          ("out.spine.json", "out.atlas"),
                                          ("out.spine.json", "out.spine.png")])
def test_a_read_only_file_beside_the_export_keeps_everything(tmp_path, name, locked):
    project = sway_project(tmp_path, frames=3)
    out = tmp_path / "out"
    out.mkdir()
    for file in (name, locked):
        (out / file).write_bytes(b"earlier " + file.encode())
    (out / locked).chmod(0o444)
    before = listing(out)
    one_line_error(*run_cli("animate", project, "-o", out / name, "--allow-outside"),
                   "did not write", locked)  # neither file is ebd's
    one_line_error(*run_cli("animate", project, "-o", out / name, "--allow-outside",
                            "--replace-side-files"), "read-only", locked)
    assert listing(out) == before


def test_a_spine_page_is_never_the_image_of_its_name(tmp_path):
    doc = scene_doc(tmp_path)  # its image is squares.png beside the project
    project = write(tmp_path, doc)
    before = (tmp_path / "squares.png").read_bytes()
    code, err = run_cli("animate", project, "-o", tmp_path / "squares.spine.json")
    assert code == 0, err
    assert (tmp_path / "squares.png").read_bytes() == before
    assert (tmp_path / "squares.atlas").read_text().splitlines()[0] == "squares.spine.png"


def test_mesh_exports_refuse_picture_options_and_oversized_animations(tmp_path):
    project = sway_project(tmp_path, frames=3)
    one_line_error(*run_cli("animate", project, "-o", tmp_path / "a.glb", "--size", "320x214",
                            "--allow-outside"), "--size")
    doc = json.loads(project.read_text())
    doc["animation"]["frames"] = 10_000
    big = write(tmp_path, doc, "big.ebd.json")
    one_line_error(*run_cli("animate", big, "-o", tmp_path / "big.glb", "--allow-outside"),
                   "10000 frames", "cap")
    one_line_error(*run_cli("deform", project, "-o", tmp_path / "a.obj",
                            "--allow-outside"), "unknown output type .obj",
                   ".png, .ora, .glb, .gltf, .spine.json)")
    assert sorted(os.listdir(tmp_path)) == ["big.ebd.json", "sway.ebd.json"]


@settings(max_examples=BUDGET)
@given(edits=st.lists(mutations, min_size=1, max_size=3), text_edit=text_edits,
       output=st.sampled_from(["a.glb", "a.gltf", "a.spine.json"]))
def test_mesh_exports_survive_hostile_projects(tmp_path_factory, edits, text_edit, output):
    """Mutated projects (tests/test_fuzz.py's): exit 0 and files that read back, or exit 2
    and one line, and nothing changed outside the export's files."""
    folder = _case_folder(tmp_path_factory, "mesh", _project_text(_animation_base(), edits,
                                                                  text_edit))
    out = folder / output
    run_case(folder, ["animate", folder / "p.ebd.json", "-o", out], export_files(out))
