"""Keyframe animation: interpolation, frames as functions of their targets, exports and
``ebd animate``."""
from __future__ import annotations

import json
import shutil

import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.exports import frames as exports_frames
from ebd.jobs import animating, deforming
from ebd.project import timeline
from ebd.project.document import load_project
from ebd.solver.animation import INTERPOLATIONS, Keyframe, interpolate_targets

from .conftest import ROOT, run_cli

SWAY = ROOT / "assets" / "rocket-sway.ebd.json"


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a[..., :3].astype(float) - b[..., :3].astype(float)) ** 2)
    return 10 * np.log10(255.0 ** 2 / max(mse, 1e-12))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 200), min_size=1, max_size=6, unique=True),
       st.sampled_from(INTERPOLATIONS), st.integers(0, 2 ** 31))
def test_interpolation_passes_exactly_through_the_keys(frames, mode, seed):
    rng = np.random.default_rng(seed)
    keys = [Keyframe(f, rng.normal(size=(3, 2)) * 100) for f in frames]
    for k in keys:
        assert np.array_equal(interpolate_targets(keys, k.frame, mode), k.targets)
    first, last = min(keys, key=lambda k: k.frame), max(keys, key=lambda k: k.frame)
    assert np.array_equal(interpolate_targets(keys, first.frame - 5, mode), first.targets)
    assert np.array_equal(interpolate_targets(keys, last.frame + 5, mode), last.targets)


def test_interpolation_shapes():
    a, b, c = np.zeros((1, 2)), np.full((1, 2), 10.0), np.array([[20.0, 0.0]])
    two = [Keyframe(0, a), Keyframe(10, b)]
    assert np.allclose(interpolate_targets(two, 5, "linear"), 5.0)
    assert np.allclose(interpolate_targets(two, 2, "ease"), 10 * (0.04 * (3 - 0.4)))
    assert np.allclose(interpolate_targets(two, 5, "catmull-rom"), 5.0)  # two keys: linear
    three = [Keyframe(0, a), Keyframe(10, b), Keyframe(20, c)]
    mid = interpolate_targets(three, 5, "catmull-rom")
    assert not np.allclose(mid, interpolate_targets(three, 5, "linear"))  # a curve
    with pytest.raises(ValueError):
        interpolate_targets([Keyframe(0, a), Keyframe(0, b)], 0)


def two_key_project(tmp_path, frames=6):
    doc = json.loads(SWAY.read_text())
    doc["image"] = str(ROOT / "assets" / "rocket.jpg")
    keys = doc["animation"]["keyframes"]
    doc["animation"] = {"fps": 12, "frames": frames, "interpolation": "linear",
                        "keyframes": [keys[0], dict(keys[1], frame=frames - 1)]}
    path = tmp_path / "two.ebd.json"
    path.write_text(json.dumps(doc))
    return path, [np.array(keys[0]["targets"], float), np.array(keys[1]["targets"], float)]


def keyframe_render(path, targets) -> np.ndarray:
    project = load_project(path)
    for h, t in zip(project.objects[0].handles, targets):
        h.target = tuple(t)
    job = deforming.solve_project(project)
    return deforming.render_deformation(job, "original")


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_two_key_export_has_the_right_frames(tmp_path, suffix):
    path, (first, last) = two_key_project(tmp_path)
    out = tmp_path / f"anim{suffix}"
    code, err = run_cli("animate", path, "-o", out, "--allow-outside")
    assert code == 0, err
    frames = [np.asarray(f) for f in iio.imiter(out)]
    assert len(frames) == 6
    # H.264 in 4:2:0 needs even sizes: the odd height is padded by one copied row
    assert frames[0].shape[:2] == ((428, 640) if suffix == ".mp4" else (427, 640))
    frames = [f[:427] for f in frames]
    if suffix == ".mp4":
        assert "ebd: note: 640x427 padded to 640x428 (H.264 video needs even sizes)" in err
    assert psnr(frames[0], keyframe_render(path, first)) > 28
    assert psnr(frames[-1], keyframe_render(path, last)) > 28
    assert psnr(frames[0], frames[-1]) < psnr(frames[0], keyframe_render(path, first))


def test_png_frames_keep_alpha_and_size(tmp_path):
    path, _ = two_key_project(tmp_path, frames=3)
    out = tmp_path / "frames"
    code, err = run_cli("animate", path, "-o", f"{out}/", "--size", "320x214",
                        "--mesh-out", tmp_path / "mesh.json", "--allow-outside")
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir() if p.name != exports_frames.MANIFEST)
    assert names == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    im = Image.open(out / names[0])
    assert im.mode == "RGBA" and im.size == (320, 214)
    alpha = np.asarray(im)[..., 3]
    assert alpha.min() == 0 and alpha.max() == 255
    mesh = json.loads((tmp_path / "mesh.json").read_text())
    assert len(mesh["frames"]) == 3 and len(mesh["uv"]) == len(mesh["rest"])
    assert all(len(f["vertices"]) == len(mesh["rest"]) for f in mesh["frames"])
    assert np.allclose(np.array(mesh["uv"]) * [640, 427], mesh["rest"])


def test_frames_are_a_function_of_their_targets(tmp_path):
    """rest -> pose -> rest -> pose: back at rest the frame is the rest mesh, the pose
    repeats, held poses do not flicker, and every frame equals ``ebd deform`` of its
    targets, whatever the frames before it."""
    doc = json.loads(SWAY.read_text())
    shutil.copy(ROOT / "assets" / "rocket.jpg", tmp_path / "rocket.jpg")
    rest = [h["rest"] for h in doc["handles"]]
    pose = [[x + 40.0 * (y < 300), y + 10.0 * (y < 200)] for x, y in rest]
    doc["animation"] = {"fps": 12, "frames": 16, "interpolation": "linear", "keyframes": [
        {"frame": 0, "targets": rest}, {"frame": 4, "targets": pose},
        {"frame": 6, "targets": pose}, {"frame": 9, "targets": rest},
        {"frame": 13, "targets": pose}]}
    project = tmp_path / "p.ebd.json"
    project.write_text(json.dumps(doc))
    code, err = run_cli("animate", project, "-o", tmp_path / "frames/", "--mesh-out",
                        tmp_path / "anim.json")
    assert code == 0, err
    anim = json.loads((tmp_path / "anim.json").read_text())
    rest_mesh = np.array(anim["rest"])
    frames = [np.array(f["vertices"]) for f in anim["frames"]]
    for f in (0, 9):
        assert np.abs(frames[f] - rest_mesh).max() <= 0.05
    for f in (5, 6, 13, 14, 15):
        assert np.abs(frames[f] - frames[4]).max() <= 0.25
    assert np.array_equal(frames[4], frames[13])  # the same state, the same numbers
    for f in (2, 11, 13):  # a still of the frame's targets, by the command line
        still = dict(doc, handles=[{"rest": r, "target": t} for r, t in
                                   zip(rest, timeline.project_animation(
                                       load_project(project)).targets(f).tolist())])
        still.pop("animation")
        (tmp_path / "still.ebd.json").write_text(json.dumps(still))
        code, err = run_cli("deform", tmp_path / "still.ebd.json", "-o", tmp_path / "s.png",
                            "--mesh-out", tmp_path / "still.json")
        assert code == 0, err
        deformed = np.array(json.loads((tmp_path / "still.json").read_text())["deformed"])
        assert np.abs(deformed - frames[f]).max() <= 0.25


def test_cancel_leaves_no_partial_file(tmp_path):
    project = load_project(SWAY)
    anim = timeline.project_animation(project)
    job = deforming.solve_project(project)
    render = animating.frame_renderer(job, None, "original")
    for name in ("cancel.gif", "cancel.mp4", "frames/"):
        target = tmp_path / name
        writer = exports_frames.FrameWriter(target, anim.fps)
        with pytest.raises(KeyboardInterrupt):
            animating.write_frames(job, anim, writer, render, lambda done, total, r: done < 3)
        assert not (tmp_path / name.rstrip("/")).exists()
        assert [p.name for p in tmp_path.iterdir()] == []


def test_existing_export_is_kept_when_cancelled(tmp_path):
    project = load_project(SWAY)
    anim = timeline.project_animation(project)
    job = deforming.solve_project(project)
    target = tmp_path / "keep.gif"
    target.write_bytes(b"old")
    writer = exports_frames.FrameWriter(target, anim.fps)
    with pytest.raises(KeyboardInterrupt):
        animating.write_frames(job, anim, writer, animating.frame_renderer(job, None, "original"),
                               lambda done, total, r: False)
    assert target.read_bytes() == b"old"


def test_bad_animations_give_clear_errors(tmp_path):
    doc = json.loads(SWAY.read_text())
    doc["image"] = str(ROOT / "assets" / "rocket.jpg")

    def run(anim, *extra):
        d = dict(doc, animation=anim)
        p = tmp_path / "bad.ebd.json"
        p.write_text(json.dumps(d))
        return run_cli("animate", p, "-o", tmp_path / "out.gif", "--allow-outside", *extra)

    keys = doc["animation"]["keyframes"]
    three = dict(keys[0], targets=keys[0]["targets"][:3])
    code, err = run(dict(doc["animation"], keyframes=[three]))
    assert code == 2 and "has 3 targets; the project has 5 handles" in err
    code, err = run(dict(doc["animation"], keyframes=[dict(keys[0], frame=99)]))
    assert code == 2 and "outside 0..47" in err
    code, err = run(dict(doc["animation"], keyframes=[keys[0], dict(keys[1], frame=0)]))
    assert code == 2 and "two keyframes" in err
    code, err = run(dict(doc["animation"], interpolation="cubic"))
    assert code == 2 and "unknown interpolation" in err
    code, err = run_cli("animate", SWAY, "-o", tmp_path / "missing" / "out.gif")
    assert code == 2 and "does not exist" in err
    code, err = run_cli("animate", SWAY, "-o", tmp_path / "out.avi")
    assert code == 2 and ".gif, .mp4, .glb, .gltf or .spine.json" in err
    code, err = run_cli("animate", SWAY, "-o", tmp_path / "out.gif", "--size", "100x100")
    assert code == 2 and "aspect ratio" in err
    for e in (err,):
        assert len(e.strip().splitlines()) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["bad.ebd.json"]


def test_projects_without_keyframes_still_load():
    project = load_project(ROOT / "assets" / "rocket-bend.ebd.json")
    anim = timeline.project_animation(project)
    assert len(anim.tracks[0]) == 1 and np.array_equal(anim.tracks[0][0].targets,
                                                       project.targets())
