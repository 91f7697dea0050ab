"""Project values: bounded JSON numbers and nesting, coordinates near the image, finite splines."""
import json

import numpy as np
import pytest
from PIL import Image

from ebd.errors import UserError
from ebd.io.values import json_depth, parse_json
from ebd.solver.animation import Keyframe, interpolate_targets
from ebd.solver.limits import MAX_JSON_DEPTH

from .conftest import one_line_error, run_cli

CONTOUR = [[10, 10], [190, 10], [190, 90], [10, 90]]


def _project(tmp_path, doc, name="p.ebd.json"):
    Image.new("RGB", (200, 100), "grey").save(tmp_path / "img.png")
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def _doc(**fields) -> dict:
    return {"image": "img.png", "contour": CONTOUR,
            "handles": [{"rest": [20, 50], "target": [20, 50]},
                        {"rest": [180, 50], "target": [150, 20]}], **fields}


@pytest.mark.parametrize("text,words", [
    ('{"image": "img.png", "contour": [[1' + "0" * 400 + ', 10], [5, 5], [50, 50]]}',
     ("401-digit number",)),
    ('{"image": "img.png", "contour": [[1' + "0" * 5000 + ', 10], [5, 5], [50, 50]]}',
     ("5001-digit number",)),
    ('{"image": "img.png", "contour": [[1.5e400, 10], [5, 5], [50, 50]]}', ("out of range",)),
    ('{"image": "img.png", "contour": [[NaN, 10], [5, 5], [50, 50]]}', ("nan is not allowed",)),
    ('{"image": "img.png", "contour": [[-Infinity, 10], [5, 5], [50, 50]]}',
     ("-infinity is not allowed",)),
    ('{"image": "img.png", "x": ' + "[" * 10_000 + "]" * 10_000 + ', "contour": []}',
     ("nested 10001 levels deep",)),
    ('{"image": "img.png", "x": ' + "{\"a\": " * 10_000 + "1" + "}" * 10_000 + ', "contour": []}',
     ("nested 10001 levels deep",)),
])
def test_hostile_json_numbers_and_nesting_give_one_line(tmp_path, text, words):
    # were OverflowError, ValueError (int digits limit) and RecursionError tracebacks
    code, err = run_cli("deform", _project(tmp_path, text), "-o", tmp_path / "o.png")
    one_line_error(code, err, *words)
    assert not (tmp_path / "o.png").exists()


def test_the_depth_scan_skips_brackets_inside_strings():
    assert json_depth('{"a": "[[[[{{{{\\"[[", "b": [[1]]}') == 3
    assert parse_json('{"a": "[[[[", "b": [[1]]}') == {"a": "[[[[", "b": [[1]]}
    with pytest.raises(UserError, match="nested"):
        parse_json("[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1))


@pytest.mark.parametrize("target", [1e100, 1e200, -1e6])
def test_a_target_far_outside_the_image_is_refused(tmp_path, target):
    # 1e100 wrote a blank image and reported 0 px error; 1e200 ended in a NaN traceback
    doc = _doc(handles=[{"rest": [20, 50], "target": [20, 50]},
                        {"rest": [180, 50], "target": [target, 20]}])
    code, err = run_cli("deform", _project(tmp_path, doc), "-o", tmp_path / "o.png",
                        "--report", tmp_path / "r.json")
    one_line_error(code, err, "handle target 2",
                   "more than 4 image sizes outside the 200x100 image")
    assert not (tmp_path / "o.png").exists() and not (tmp_path / "r.json").exists()


def test_a_target_within_the_margin_is_accepted(tmp_path):
    doc = _doc(handles=[{"rest": [20, 50], "target": [20, 50]},
                        {"rest": [180, 50], "target": [900, -350]}])  # 4 W right, 3.5 H up
    code, err = run_cli("deform", _project(tmp_path, doc), "-o", tmp_path / "o.png",
                        "--canvas", "image")
    assert code == 0, err
    assert Image.open(tmp_path / "o.png").size == (200, 100)


def test_a_keyframe_far_outside_the_image_is_refused(tmp_path):
    anim = {"frames": 3, "keyframes": [{"frame": 0, "targets": [[20, 50], [180, 50]]},
                                       {"frame": 2, "targets": [[20, 50], [1e200, 50]]}]}
    code, err = run_cli("animate", _project(tmp_path, _doc(animation=anim)), "-o",
                        tmp_path / "frames/")
    one_line_error(code, err, "keyframe at frame 2: target 2", "outside the 200x100 image")
    assert not (tmp_path / "frames").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["img.png", "p.ebd.json"]


@pytest.mark.parametrize("far,output", [(1e10, "a.gif"), (1e300, "a.glb"), (-1e6, "frames/")])
def test_a_handle_key_far_outside_the_image_is_refused(tmp_path, far, output):
    """A version-2 key's handle position is held near the image as targets are (1e300
    had solved with overflow warnings and written a GIF of non-finite vertices)."""
    doc = _doc(keys=[{"channel": "handle", "handle": 1, "frame": 0, "value": [180, 50]},
                     {"channel": "handle", "handle": 1, "frame": 2, "value": [far, 50]}],
               animation={"frames": 3}, version=2)
    code, err = run_cli("animate", _project(tmp_path, doc), "-o", tmp_path / output)
    one_line_error(code, err, "key 2 (handle 1, frame 2)", "outside the 200x100 image")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["img.png", "p.ebd.json"]


@pytest.mark.parametrize("params,words", [({"lambda_s": 0.9, "lambda_r": 0.5}, ("lambda_s",)),
                                          ({"eta": -1}, ("eta must be positive",)),
                                          ({"lambda_r": True}, ("finite number",))])
def test_bad_parameters_are_named(tmp_path, params, words):
    code, err = run_cli("deform", _project(tmp_path, _doc(params=params)), "-o",
                        tmp_path / "o.png")
    one_line_error(code, err, *words)


def test_catmull_rom_stays_finite_for_huge_finite_keys():
    big = np.finfo(np.float64).max / 2
    keys = [Keyframe(0, np.array([[0.0, -big]])), Keyframe(10, np.array([[big, big]])),
            Keyframe(20, np.array([[-big, big]])), Keyframe(30, np.array([[big, -big]]))]
    for frame in np.linspace(0, 30, 61):
        out = interpolate_targets(keys, frame, "catmull-rom")
        assert np.isfinite(out).all(), frame
    assert np.array_equal(interpolate_targets(keys, 10, "catmull-rom"), [[big, big]])


def test_catmull_rom_is_unchanged_for_ordinary_keys():
    keys = [Keyframe(f, np.array([[x, y]], float))
            for f, x, y in [(0, 0, 0), (4, 10, 5), (8, 0, 20), (12, 5, 5)]]
    p0, p1, p2, p3 = (k.targets for k in keys)
    t = 0.25
    expected = 0.5 * (2 * p1 + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
                      + (-p0 + 3 * p1 - 3 * p2 + p3) * t ** 3)
    assert np.allclose(interpolate_targets(keys, 5, "catmull-rom"), expected)
