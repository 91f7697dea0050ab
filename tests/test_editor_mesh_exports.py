"""The editor's glTF and Spine exports: offered by the export dialogs, written after the
frames are solved in the worker thread, the same vertices as its MESH.json; errors are
said and leave nothing."""
from __future__ import annotations

import json

import numpy as np
from PySide6.QtWidgets import QFileDialog, QMessageBox

from .test_editor import SAMPLE, SWAY, dialogs, editor  # noqa: F401 - fixtures
from .test_mesh_exports import (
    accessor,
    node_vertices_px,
    object_rows,
    read_gltf,
    sample_weights,
)


def short_sway(w, frames: int = 6) -> None:
    """The sample sway, cut to ``frames`` frames between its first two keyframes."""
    assert w.open_path(SWAY)
    s = w.doc.state
    s.n_frames = frames
    s.keyframes = [(0, s.keyframes[0][1]), (frames - 1, s.keyframes[1][1])]


def choose(monkeypatch, path, chosen: str) -> None:
    """Answer the next save dialog with ``path`` and the filter ``chosen``."""
    monkeypatch.setattr(QFileDialog, "getSaveFileName",
                        lambda *args, **kwargs: (str(path), chosen))


def test_the_animation_dialog_exports_gltf_and_spine_of_the_solved_frames(
        editor, qtbot, tmp_path, monkeypatch):
    w = editor
    short_sway(w)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    choose(monkeypatch, tmp_path / "sway.glb", "glTF binary (*.glb)")
    w.export_animation_dialog()
    assert "Exported 6 frames" in w.statusBar().currentMessage()
    assert w.export_animation(tmp_path / "sway.json")  # MESH.json, the lossless record
    mesh_doc = json.loads((tmp_path / "sway.json").read_text())
    doc, blob = read_gltf(tmp_path / "sway.glb")
    (anim,) = doc["animations"]
    (channel,) = anim["channels"]
    sampler = anim["samplers"][channel["sampler"]]
    times, outputs = accessor(doc, blob, sampler["input"]), accessor(doc, blob, sampler["output"])
    node = doc["nodes"][channel["target"]["node"]]
    rows = object_rows(mesh_doc, node["name"])
    h = mesh_doc["image_size"][1]
    for f, frame in enumerate(mesh_doc["frames"]):
        got = node_vertices_px(doc, blob, node, sample_weights(times, outputs, times[f]), h)
        assert np.abs(got - np.array(frame["vertices"])[rows]).max() < 1e-4
    choose(monkeypatch, tmp_path / "sway.spine.json", "Spine JSON with its atlas (*.spine.json)")
    w.export_animation_dialog()
    skeleton = json.loads((tmp_path / "sway.spine.json").read_text())
    deform = skeleton["animations"]["animation"]["attachments"]["default"]["object-1"][
        "object-1"]["deform"]
    assert len(deform) == 6  # the sample is a Catmull-Rom spline: a key per frame
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "sway.atlas", "sway.glb", "sway.json", "sway.spine.json", "sway.spine.png"]


def test_the_picture_dialog_exports_the_settled_pose_as_gltf(editor, qtbot, tmp_path,
                                                             monkeypatch):
    w = editor
    assert w.open_path(SAMPLE)
    assert w.wait_converged()
    choose(monkeypatch, tmp_path / "bend.gltf", "glTF with its .bin (*.gltf)")
    w.export_dialog()
    doc, blob = read_gltf(tmp_path / "bend.gltf")
    assert "animations" not in doc
    (node,) = doc["nodes"]
    got = node_vertices_px(doc, blob, node, None, w.doc.size[1])
    assert np.abs(got - w.last_frame.vertices).max() < 1e-4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bend.bin", "bend.gltf"]


def test_a_mesh_export_that_cannot_be_written_says_why_and_leaves_nothing(
        editor, qtbot, tmp_path, dialogs):  # noqa: F811 - the fixture
    w = editor
    short_sway(w, frames=3)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    (tmp_path / "sway.atlas").write_text("an earlier atlas")
    (tmp_path / "sway.atlas").chmod(0o444)
    assert not w.export_animation(tmp_path / "sway.spine.json")  # asked, and cancelled
    assert not w.export(tmp_path / "sway.spine.json")
    assert len(dialogs.messages) == 2 and all("ebd did not write it" in m
                                              for m in dialogs.messages)
    dialogs.answers = [QMessageBox.Yes, QMessageBox.Yes]  # replace it: it is read-only
    assert not w.export_animation(tmp_path / "sway.spine.json")
    assert not w.export(tmp_path / "sway.spine.json")
    assert len(dialogs.messages) == 6 and all("read-only" in m for m in dialogs.messages[3::2])
    assert [p.name for p in tmp_path.iterdir()] == ["sway.atlas"]
    w.set_mode("resize")
    assert not w.export(tmp_path / "grid.glb")
    assert "Deform mode" in dialogs.messages[-1]


def test_the_animation_export_places_gltf_on_a_fit_canvas_as_the_command_line(
        editor, qtbot, tmp_path):
    from .conftest import run_cli
    from .test_transparency import bent_animation

    w = editor
    project = bent_animation(tmp_path)
    assert w.open_path(project)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    w.deform_panel.params["canvas"] = "fit"
    assert w.export_animation(tmp_path / "ours.glb")
    code, err = run_cli("animate", project, "-o", tmp_path / "cli.glb", "--canvas", "fit")
    assert code == 0, err
    (ours, our_blob), (cli, cli_blob) = read_gltf(tmp_path / "ours.glb"), read_gltf(
        tmp_path / "cli.glb")
    extras = cli["scenes"][0]["extras"]
    assert ours["scenes"][0]["extras"] == extras and extras["canvas_offset"][0] > 150
    h = extras["canvas_size"][1]
    for weights in ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]):
        got = node_vertices_px(ours, our_blob, ours["nodes"][0], weights, h)
        want = node_vertices_px(cli, cli_blob, cli["nodes"][0], weights, h)
        assert np.abs(got - want).max() < 1e-4
