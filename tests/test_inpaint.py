"""The fills of the area a deformed object leaves (ebd.model.FILLS): each fills only
that area and keeps the caller's image, shift-map keeps a texture that Telea smears,
large areas are filled at a bounded size, and the fill is a project, command-line and
editor-state field."""
from __future__ import annotations

import json
import warnings

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.model import fill as model_fill
from ebd.model.fill import FILLS, inpaint_vacated
from ebd.model.outline import Outline, polygon_mask
from ebd.project.document import load_project
from ebd.project.edits import EditState

from .conftest import ROOT, run_cli

MAGENTA = (255, 0, 255, 255)


def stripes(size=(160, 120)) -> np.ndarray:
    """Vertical stripes, 4 px dark and 4 px light, over a soft ramp (RGBA)."""
    w, h = size
    xs = np.arange(w)[None, :].repeat(h, 0)
    grey = np.where((xs // 4) % 2 == 0, 60, 190) + np.arange(h)[:, None] // 4
    return np.dstack([grey, grey, grey, np.full((h, w), 255)]).astype(np.uint8)


def vacated(size, contour) -> np.ndarray:
    """The pixels a fill may change: the contour's, grown by the model's fill margin."""
    return model_fill.fill_mask([Outline(contour)], size)


def detail(image: np.ndarray, where: np.ndarray) -> float:
    grey = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    gx = cv2.Sobel(grey.astype(np.float32), cv2.CV_32F, 1, 0)
    return float((gx ** 2)[where].mean())


SQUARE = np.array([[60.0, 40.0], [100.0, 40.0], [100.0, 80.0], [60.0, 80.0]])


@pytest.mark.parametrize("fill", FILLS)
def test_a_fill_changes_only_the_vacated_area_and_leaves_no_object_colour(fill):
    image = stripes()
    image[polygon_mask(SQUARE, (160, 120))] = MAGENTA
    before = image.copy()
    out = inpaint_vacated(image, [Outline(SQUARE)], fill)
    assert np.array_equal(image, before)  # the caller's image is kept
    inside = vacated((160, 120), SQUARE)
    assert np.array_equal(out[~inside], image[~inside])
    filled = out[inside].astype(int)
    assert not ((filled[:, 0] > 200) & (filled[:, 1] < 60) & (filled[:, 2] > 200)).any()


def test_shiftmap_keeps_the_texture_that_telea_smears():
    truth = stripes()
    image = truth.copy()
    image[polygon_mask(SQUARE, (160, 120))] = MAGENTA
    inner = cv2.erode(polygon_mask(SQUARE, (160, 120)).astype(np.uint8), np.ones((5, 5))) > 0
    ratio = {fill: detail(inpaint_vacated(image, [Outline(SQUARE)], fill), inner)
             / detail(truth, inner) for fill in ("shiftmap", "telea")}
    assert ratio["shiftmap"] > 0.6 and ratio["telea"] < 0.3, ratio


def test_a_large_area_is_filled_at_a_bounded_size(monkeypatch):
    """Over MAX_FILL_PIXELS the exemplar fills work on a reduced copy (a power of two
    smaller), and the result still covers the object."""
    monkeypatch.setattr(model_fill, "MAX_FILL_PIXELS", 2000)
    seen = []
    original = cv2.xphoto.inpaint

    def recording(src, mask, dst, kind):
        seen.append(src.shape[0] * src.shape[1])
        return original(src, mask, dst, kind)
    monkeypatch.setattr(cv2.xphoto, "inpaint", recording)
    image = stripes()
    image[polygon_mask(SQUARE, (160, 120))] = MAGENTA
    for fill in ("shiftmap", "fsr"):
        out = inpaint_vacated(image, [Outline(SQUARE)], fill)
        assert not (out[..., 1][polygon_mask(SQUARE, (160, 120))] < 30).all()
    assert len(seen) == 2 and all(0 < n <= 2000 for n in seen)


@given(st.lists(st.tuples(st.floats(-5, 65), st.floats(-5, 45)), min_size=3, max_size=6),
       st.sampled_from(FILLS))
def test_any_contour_changes_nothing_outside_its_area(points, fill):
    rng = np.random.default_rng(len(points))
    image = rng.integers(0, 256, (40, 60, 4), dtype=np.uint8)
    contour = np.array(points)
    out = inpaint_vacated(image, [Outline(contour)], fill)
    inside = vacated((60, 40), contour)
    assert out.shape == image.shape and np.array_equal(out[~inside], image[~inside])


def test_an_unknown_fill_is_one_line():
    with pytest.raises(UserError, match="unknown fill 'blur'"):
        inpaint_vacated(stripes(), [Outline(SQUARE)], "blur")


def test_the_fill_is_a_project_field_and_a_command_line_option(tmp_path):
    project = load_project(ROOT / "assets" / "rocket-bend.ebd.json")
    state, mode, extra = EditState.from_project(project, (640, 427), tmp_path / "p.ebd.json")
    assert state.fill == "telea"
    state.set_param("fill", "shiftmap")
    saved = state.to_project(project.image, mode, extra)
    saved.save(tmp_path / "p.ebd.json")
    assert json.loads((tmp_path / "p.ebd.json").read_text())["fill"] == "shiftmap"
    reloaded = load_project(tmp_path / "p.ebd.json")
    state = EditState.from_project(reloaded, (640, 427), tmp_path / "p.ebd.json")[0]
    assert state.fill == "shiftmap"
    (tmp_path / "bad.ebd.json").write_text(
        (tmp_path / "p.ebd.json").read_text().replace('"shiftmap"', '"blur"'))
    with pytest.raises(UserError, match="'fill' must be one of"):
        load_project(tmp_path / "bad.ebd.json")
    outputs = {}
    for fill in ("telea", "shiftmap"):
        out = tmp_path / f"{fill}.png"
        code, text = run_cli("deform", str(ROOT / "assets" / "rocket-bend.ebd.json"), "-o",
                             str(out), "--background", "original", "--fill", fill)
        assert code == 0, text
        outputs[fill] = np.asarray(Image.open(out).convert("RGB")).astype(int)
    # the two differ, and only where the rocket stood
    rocket = vacated((640, 427), np.array(project.objects[0].contour))
    changed = np.any(outputs["telea"] != outputs["shiftmap"], axis=2)
    assert changed.any() and not (changed & ~cv2.dilate(rocket.astype(np.uint8),
                                                        np.ones((5, 5))).astype(bool)).any()


@pytest.mark.parametrize("fill", FILLS)
def test_two_objects_areas_are_filled_together_and_only_they(fill):
    image = stripes()
    left, right = SQUARE - (45, 0), SQUARE + (40, 10)
    for c in (left, right):
        image[polygon_mask(c, (160, 120))] = MAGENTA
    out = inpaint_vacated(image, [Outline(left), Outline(right)], fill)
    inside = vacated((160, 120), left) | vacated((160, 120), right)
    assert np.array_equal(out[~inside], image[~inside])
    filled = out[inside].astype(int)
    assert not ((filled[:, 0] > 200) & (filled[:, 1] < 60) & (filled[:, 2] > 200)).any()


def test_a_scene_has_one_fill():
    from ebd.model.problems import DeformProblem, SceneProblem

    image = stripes()
    a = DeformProblem(image, SQUARE, [(70, 50)], fill="telea")
    b = DeformProblem(image, SQUARE + (50, 0), [(120, 50)], fill="shiftmap")
    assert SceneProblem((a, a)).fill == "telea"
    with pytest.raises(ValueError, match="one fill"):
        SceneProblem((a, b))


@settings(max_examples=60, deadline=None)
@given(points=st.lists(st.tuples(st.floats(-1e300, 1e300), st.floats(-1e300, 1e300)),
                       min_size=1, max_size=5),
       margin=st.integers(0, 40))
def test_the_fill_box_of_any_contour_is_cast_without_overflow(points, margin):
    """A contour's box at any finite coordinates (a file's 1e300 is refused later, in its
    own words): no overflow in the cast, and the box of a contour near the image is its
    pixels' within ``margin``."""
    from ebd.model.fill import crop_box

    contour = np.array(points, float)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x0, y0, x1, y1 = crop_box(contour, (200, 100), margin)
    near = np.clip(contour, -1.0, [201.0, 101.0])  # where the box is not clamped away
    bx0, by0, bx1, by1 = crop_box(near, (200, 100), margin)
    assert (bx0, by0) == (max(int(np.floor(near[:, 0].min())) - margin, 0),
                          max(int(np.floor(near[:, 1].min())) - margin, 0))
    assert (bx1, by1) == (min(int(np.ceil(near[:, 0].max())) + margin, 200),
                          min(int(np.ceil(near[:, 1].max())) + margin, 100))
    assert 0 <= x0 and 0 <= y0 and x1 <= 200 and y1 <= 100
