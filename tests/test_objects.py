"""Several objects in one project: the file's two forms, solving each object on its own,
drawing them in the order their handles' depths give, and bad input."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.jobs import deforming
from ebd.model.prepare import prepare
from ebd.model.problems import DeformProblem, SceneProblem
from ebd.project.document import load_project

from .conftest import ROOT, one_line_error, run_cli

RED, BLUE = (220, 30, 30), (30, 60, 220)
#: Two squares side by side on a white 300x200 image.
RED_SQUARE = [(40, 60), (130, 60), (130, 140), (40, 140)]
BLUE_SQUARE = [(170, 60), (260, 60), (260, 140), (170, 140)]


def squares_image(folder) -> str:
    img = np.full((200, 300, 3), 255, np.uint8)
    img[60:140, 40:130] = RED
    img[60:140, 170:260] = BLUE
    Image.fromarray(img).save(folder / "squares.png")
    return "squares.png"


def scene_doc(folder, red_depth=0.0, blue_depth=0.0, shift=130.0) -> dict:
    """The red square slid ``shift`` px right onto the blue one, whose handles stay."""
    red = [{"rest": [60, 100], "target": [60 + shift, 100], "depth": red_depth},
           {"rest": [110, 100], "target": [110 + shift, 100], "depth": red_depth}]
    blue = [{"rest": [190, 100], "target": [190, 100], "depth": blue_depth},
            {"rest": [240, 100], "target": [240, 100], "depth": blue_depth}]
    return {"image": squares_image(folder),
            "objects": [{"contour": RED_SQUARE, "handles": red, "mesh": {"max_area": 80}},
                        {"contour": BLUE_SQUARE, "handles": blue, "mesh": {"max_area": 80}}]}


def write(folder, doc, name="scene.ebd.json"):
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def test_the_single_object_form_loads_and_is_written_back_in_its_shape(tmp_path):
    src = ROOT / "assets" / "rocket-sway.ebd.json"
    project = load_project(src)
    assert len(project.objects) == 1 and project.objects[0].keyframes
    doc = project.to_json(src)
    original = json.loads(src.read_text())
    assert "objects" not in doc and doc["contour"] == original["contour"]
    assert doc["animation"]["keyframes"] == original["animation"]["keyframes"]
    project.save(tmp_path / "again.ebd.json")
    again = load_project(tmp_path / "again.ebd.json")
    assert again.to_json(tmp_path / "again.ebd.json")["handles"] == doc["handles"]


def test_a_project_saved_in_another_folder_names_its_image_relative_to_it(tmp_path):
    """Save As into a sub- or sibling folder writes the image relative to the new file
    (it had been written as an absolute path), so the folders move together."""
    base = tmp_path / "work"
    base.mkdir()
    project = load_project(write(base, scene_doc(base)))
    image = Path(project.image).name
    for folder, expected in (("sub", f"../{image}"), ("sub/deeper", f"../../{image}")):
        (base / folder).mkdir(parents=True)
        project.save(base / folder / "p.ebd.json")
        assert json.loads((base / folder / "p.ebd.json").read_text())["image"] == expected
    base.rename(tmp_path / "moved")
    again = load_project(tmp_path / "moved" / "sub" / "deeper" / "p.ebd.json")
    assert Path(again.image).resolve() == (tmp_path / "moved" / image).resolve()


def test_the_objects_form_round_trips_with_depths_angles_and_keyframes(tmp_path):
    doc = scene_doc(tmp_path, red_depth=2.0)
    doc["objects"][1]["handles"][0]["angle"] = 45.0
    doc["objects"][0]["keyframes"] = [{"frame": 0, "targets": [[60, 100], [110, 100]]},
                                      {"frame": 10, "targets": [[70, 100], [120, 100]]}]
    doc["animation"] = {"fps": 12, "frames": 20}
    project = load_project(write(tmp_path, doc))
    red, blue = project.objects
    assert list(red.depths()) == [2.0, 2.0] and np.isnan(blue.angles()[1])
    assert blue.angles()[0] == 45.0 and [k.frame for k in red.keyframes] == [0, 10]
    assert not blue.keyframes and project.targets().shape == (4, 2)
    project.save(tmp_path / "saved.ebd.json")
    again = load_project(tmp_path / "saved.ebd.json")
    assert again.to_json(tmp_path / "x.json") == project.to_json(tmp_path / "x.json")


@pytest.mark.parametrize("change, words", [
    (lambda d: d.update(contour=RED_SQUARE), ["both", "objects"]),
    (lambda d: d.update(objects=[]), ["objects", "non-empty"]),
    (lambda d: d["objects"][0]["handles"][0].update(depth="front"), ["object 1", "depth"]),
    (lambda d: d["objects"][1]["handles"][1].update(angle=[90]), ["object 2", "angle"]),
    (lambda d: d["objects"][0]["handles"][0].update(depth=1e300), ["depth"]),
    (lambda d: d.update(animation={"keyframes": [{"frame": 0, "targets": []}]}),
     ["keyframes belong to each object"]),
    (lambda d: d["objects"][1].update(contour=[(100, 80), (200, 80), (200, 120), (100, 120)]),
     ["objects 1 and 2 overlap"]),
])
def test_bad_objects_get_one_line(tmp_path, change, words):
    doc = scene_doc(tmp_path)
    change(doc)
    code, err = run_cli("deform", write(tmp_path, doc), "-o", tmp_path / "out.png")
    one_line_error(code, err, *words)
    assert not (tmp_path / "out.png").exists()


def test_a_nan_angle_is_refused_in_one_line(tmp_path):
    text = json.dumps(scene_doc(tmp_path)).replace('"depth": 0.0}',
                                                   '"depth": 0.0, "angle": NaN}', 1)
    path = tmp_path / "nan.ebd.json"
    path.write_text(text)
    code, err = run_cli("deform", path, "-o", tmp_path / "out.png")
    one_line_error(code, err, "NaN")


def scene_problem(folder, **kw) -> tuple[SceneProblem, np.ndarray]:
    project = load_project(write(folder, scene_doc(folder, **kw)))
    image = np.asarray(Image.open(project.image).convert("RGBA"))
    return SceneProblem.from_project(project, image), project.targets()


@settings(max_examples=8, deadline=None)
@given(st.floats(-40, 40), st.floats(-40, 40))
def test_a_scene_solves_each_object_as_if_alone(tmp_path_factory, dx, dy):
    scene, targets = scene_problem(tmp_path_factory.mktemp("scene"), shift=0.0)
    targets = targets + [[dx, dy], [dx, dy], [0, 0], [-dy, dx]]
    joined = prepare(scene).solver.solve(targets).vertices
    alone = [prepare(obj).solver.solve(t).vertices
             for obj, t in zip(scene.objects, (targets[:2], targets[2:]))]
    assert np.array_equal(joined, np.concatenate(alone))


def test_a_scene_keeps_the_unchanged_objects_prepared(tmp_path):
    scene, _ = scene_problem(tmp_path)
    first = prepare(scene)
    red, blue = scene.objects
    moved = DeformProblem(blue.image, blue.contour, blue.rest[:1], blue.max_area)
    second = prepare(SceneProblem((red, moved)), first)
    assert second.parts[0] is first.parts[0]  # the same object: nothing redone
    assert second.parts[1].mesh.points is first.parts[1].mesh.points  # one handle fewer


@pytest.mark.parametrize("red_depth, blue_depth, colour", [(1.0, 0.0, RED), (0.0, 1.0, BLUE),
                                                           (0.0, 0.0, BLUE)])
def test_the_object_with_the_higher_depth_is_in_front(tmp_path, red_depth, blue_depth, colour):
    """The red square slid onto the blue one: the overlap shows the one in front (ties:
    the later object)."""
    path = write(tmp_path, scene_doc(tmp_path, red_depth, blue_depth))
    out, mesh = tmp_path / "out.png", tmp_path / "mesh.json"
    code, err = run_cli("deform", path, "-o", out, "--mesh-out", mesh)
    assert code == 0, err
    picture = np.asarray(Image.open(out).convert("RGB")).astype(int)
    overlap = picture[80:120, 190:240].reshape(-1, 3)
    assert np.abs(overlap - colour).max(axis=1).mean() < 10
    doc = json.loads(mesh.read_text())
    assert doc["version"] == 2 and len(doc["objects"]) == 2
    second = doc["objects"][1]
    assert second["vertex_offset"] == doc["objects"][0]["vertices"]
    assert sorted(doc["draw_order"]) == list(range(len(doc["faces"])))
    assert second["handles"][0]["depth"] == blue_depth


def test_the_vacated_areas_of_all_objects_are_filled(tmp_path):
    doc = scene_doc(tmp_path, shift=0.0)
    for obj in doc["objects"]:  # both squares slide down by 50 px
        for h in obj["handles"]:
            h["target"] = [h["rest"][0], h["rest"][1] + 50]
    project = load_project(write(tmp_path, doc))
    job = deforming.solve_project(project)
    out = deforming.render_deformation(job, "original")
    top = out[62:80, :, :3].astype(int)  # where both squares were, and no longer are
    for x0, x1, colour in ((45, 125, RED), (175, 255, BLUE)):
        assert np.abs(top[:, x0:x1] - colour).max(axis=2).min() > 60


def test_a_handle_angle_turns_its_ring_and_methods_without_one_say_so(tmp_path):
    doc = scene_doc(tmp_path, shift=0.0)
    doc["objects"] = doc["objects"][:1]
    doc["objects"][0]["handles"][0]["angle"] = 90.0
    path = write(tmp_path, doc)
    mesh_path = tmp_path / "mesh.json"
    code, err = run_cli("deform", path, "-o", tmp_path / "out.png", "--mesh-out", mesh_path)
    # the angle is used; the ring turned whole 20 px from the edge of this coarse mesh lies
    # over the triangles beside it (about 540 px^2 of 6,200 drawn twice), as is said
    assert code == 0 and "angles are not used" not in err, err
    assert err == ("ebd: note: the shape overlaps itself: its outline crosses itself, so "
                   "part of it is drawn over the rest\n"), err
    mesh = json.loads(mesh_path.read_text())
    rest, deformed = np.array(mesh["rest"]), np.array(mesh["deformed"])
    centre = mesh["handles"][0]
    ring = {v for f in mesh["faces"] if centre in f for v in f} - {centre}
    turned = [np.degrees(np.arctan2(-(deformed[v] - deformed[centre])[1],
                                    (deformed[v] - deformed[centre])[0])
                         - np.arctan2(-(rest[v] - rest[centre])[1], (rest[v] - rest[centre])[0]))
              for v in ring]
    assert np.allclose(np.mod(np.array(turned) - 90.0 + 180.0, 360.0) - 180.0, 0.0, atol=2.0)
    assert mesh["objects"][0]["handles"][0]["angle"] == 90.0
    code, err = run_cli("deform", path, "-o", tmp_path / "out.png", "--method", "lscm")
    assert code == 0 and "angles are not used" in err
