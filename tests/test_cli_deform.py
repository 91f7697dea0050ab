"""``ebd deform`` end to end on the sample project, and its clear errors."""
import json

import numpy as np
import pytest
from PIL import Image

from .conftest import ROOT, run_cli

PROJECT = ROOT / "assets" / "rocket-bend.ebd.json"


@pytest.mark.parametrize("method", ["ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls"])
def test_deform_each_method(tmp_path, method):
    out, mesh, report = tmp_path / "o.png", tmp_path / "m.json", tmp_path / "r.json"
    code, err = run_cli("deform", PROJECT, "-o", out, "--method", method, "--mesh-out", mesh,
                        "--report", report)
    assert code == 0, err
    im = Image.open(out)
    assert im.mode == "RGBA" and im.size == (640, 427)
    alpha = np.asarray(im)[..., 3]
    assert 0 < (alpha > 0).mean() < 0.2  # the object only, over transparency
    m = json.loads(mesh.read_text())
    for key in ("kind", "method", "image_size", "rest", "deformed", "faces", "saliency", "params",
                "iterations", "converged", "energy", "handles"):
        assert key in m
    assert m["kind"] == "triangle" and len(m["faces"][0]) == 3
    assert set(m["params"]) >= {"lambda_s", "lambda_r", "eta"}
    assert len(m["saliency"]) == len(m["faces"])
    deformed, rest = np.array(m["deformed"]), np.array(m["rest"])
    handles = json.loads(PROJECT.read_text())["handles"]
    moves = np.array([h["target"] for h in handles]) - [h["rest"] for h in handles]
    # each handle moves its (nearest) vertex by its own displacement
    assert np.abs(deformed[m["handles"]] - rest[m["handles"]] - moves).max() <= 1e-6
    r = json.loads(report.read_text())
    if method in ("ebd", "ebd-paper"):
        assert r["flipped_triangles"] == 0


def test_original_background_fills_the_vacated_area(tmp_path):
    from ebd.model.outline import polygon_mask

    code, err = run_cli("deform", PROJECT, "-o", tmp_path / "o.png", "--background", "original")
    assert code == 0, err
    code, err = run_cli("deform", PROJECT, "-o", tmp_path / "t.png")
    assert code == 0, err
    img = np.asarray(Image.open(tmp_path / "o.png").convert("RGB")).astype(float)
    src = np.asarray(Image.open(ROOT / "assets" / "rocket.jpg").convert("RGB")).astype(float)
    moved = np.asarray(Image.open(tmp_path / "t.png"))[..., 3] > 0
    contour = json.loads(PROJECT.read_text())["contour"]
    vacated = polygon_mask(np.array(contour), (640, 427)) & ~moved
    assert vacated.sum() > 500
    # the white rocket body is gone from where it was: filled with the darker sky
    bright_src = (src[vacated].mean(axis=1) > 120).sum()
    bright_out = (img[vacated].mean(axis=1) > 120).sum()
    assert bright_src > 1000 and bright_out < 0.1 * bright_src
    # outside the object's old and new places the photograph is unchanged
    far = ~polygon_mask(np.array(contour), (640, 427)) & ~moved
    assert np.abs(img[far] - src[far]).mean() < 2.0


def _write(tmp_path, doc, name="p.ebd.json"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def test_bad_projects_give_one_line_errors(tmp_path):
    img = tmp_path / "img.png"
    Image.new("RGB", (200, 100), "grey").save(img)
    ok = {"image": "img.png", "contour": [[10, 10], [190, 10], [190, 90], [10, 90]],
          "handles": [{"rest": [20, 50], "target": [20, 50]},
                      {"rest": [180, 50], "target": [150, 20]}]}
    cases = [
        ({**ok, "contour": [[10, 10], [50, 50]]}, "at least 3"),
        ({**ok, "contour": [[10, 10], [190, 90], [190, 10], [10, 80]]}, "intersects itself"),
        ({**ok, "contour": [[10, 10], [50, 50], [90, 90]]}, "no area"),
        ({**ok, "contour": [[10, 10], [300, 10], [190, 90]]}, "outside the"),
        ({**ok, "handles": [{"rest": [500, 50], "target": [0, 0]}]}, "outside the contour"),
        ({**ok, "handles": [{"rest": [50, 50], "target": [0, 0]},
                            {"rest": [50, 50], "target": [9, 9]}]},
         "handles 1 and 2 hold one mesh vertex"),
        ({**ok, "image": "missing.png"}, "no such file"),
        ({**ok, "mesh": {"max_area": 1e-5}}, "would have about"),
        ('{"image": "img.png", "contour": [[10, 10], [NaN, 5], [50, 50]]}', "nan"),
        ('{"image": "img.png", "contour": [[1e999, 10], [5, 5], [50, 50]]}', "nan or infinity"),
        ("{not json", "not valid json"),
        ({"contour": []}, "no 'image'"),
    ]
    for doc, words in cases:
        path = _write(tmp_path, doc)
        code, err = run_cli("deform", path, "-o", tmp_path / "o.png")
        assert code == 2, (doc, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert words.lower() in lines[0].lower(), (words, lines[0])
    assert not (tmp_path / "o.png").exists()
    code, err = run_cli("deform", tmp_path / "none.json", "-o", tmp_path / "o.png")
    assert code == 2 and "no such file" in err
