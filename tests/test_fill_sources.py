"""Fills never copy an object: an object textured with colours found nowhere else in a
photograph, outlined a few pixels inside its true (anti-aliased) edge, is moved; no
pixel of the fill carries its colours, on the command line (``--background original``)
and on the editor's canvas, and the fill meets the image around it without a seam."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from PIL import Image, ImageDraw

from ebd.model.display import vacated_proxy
from ebd.model.fill import FILLS, fill_mask, inpaint_vacated
from ebd.model.outline import Outline

from .conftest import ROOT, run_cli

#: the object's true edge, and the outline drawn 3 px inside it (x0, y0, x1, y1)
TRUE_BOX = (420, 230, 560, 350)
INSET = 3
MOVE = (-300.0, -150.0)


def ellipse(box, inset: float = 0.0, n: int = 48) -> np.ndarray:
    x0, y0, x1, y1 = box
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    cx, cy, ax, ay = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2 - inset, (y1 - y0) / 2 - inset
    return np.stack([cx + ax * np.cos(t), cy + ay * np.sin(t)], axis=1)


def object_colours(rgb: np.ndarray) -> np.ndarray:
    """Where a pixel carries the object's colours (green or blue over the red channel:
    none of the coffee photograph's browns and reds do)."""
    rgb = rgb[..., :3].astype(int)
    return (rgb[..., 1] - rgb[..., 0] > 40) | (rgb[..., 2] - rgb[..., 0] > 40)


def photo_with_object() -> np.ndarray:
    """assets/coffee.jpg with an ellipse of green and blue stripes on the wood, its edge
    anti-aliased (drawn at 4x and reduced)."""
    photo = np.asarray(Image.open(ROOT / "assets" / "coffee.jpg").convert("RGB"))
    assert not object_colours(photo).any()
    h, w = photo.shape[:2]
    big = Image.new("L", (4 * w, 4 * h), 0)
    ImageDraw.Draw(big).ellipse([4 * v for v in TRUE_BOX], fill=255)
    alpha = np.asarray(big.resize((w, h), Image.BOX), float)[..., None] / 255
    ys, xs = np.mgrid[:h, :w]
    stripes = np.where(((xs + ys) // 6 % 2 == 0)[..., None], (20, 230, 40), (30, 50, 240))
    out = photo * (1 - alpha) + stripes * alpha
    return np.dstack([out.round(), np.full((h, w), 255)]).astype(np.uint8)


def border_ratio(filled: np.ndarray, hole: np.ndarray) -> float:
    """The mean gradient (Sobel, grey) across the hole's border over the image's own in
    a ring 4-16 px outside it: 1 where the fill continues the image, a seam is more."""
    grey = cv2.cvtColor(np.ascontiguousarray(filled[..., :3]), cv2.COLOR_RGB2GRAY)
    grey = grey.astype(np.float32)
    grad = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1))
    h8 = hole.astype(np.uint8)
    border = (cv2.dilate(h8, np.ones((3, 3))) > 0) & (cv2.erode(h8, np.ones((3, 3))) == 0)
    ring = (cv2.dilate(h8, np.ones((33, 33))) > 0) & ~(cv2.dilate(h8, np.ones((9, 9))) > 0)
    return float(grad[border].mean() / grad[ring].mean())


def drawn_area(size) -> np.ndarray:
    """The pixels the moved object may cover: its outline moved, and 2 px of edge."""
    area = fill_mask([Outline(ellipse(TRUE_BOX, INSET) + MOVE)], size)  # generously grown
    return cv2.dilate(area.astype(np.uint8), np.ones((5, 5))) > 0


@pytest.mark.parametrize("fill", FILLS)
def test_the_fill_takes_none_of_the_objects_colours_and_has_no_seam(fill):
    image = photo_with_object()
    outline = Outline(ellipse(TRUE_BOX, INSET))
    out = inpaint_vacated(image, [outline], fill)
    hole = fill_mask([outline], (600, 400))
    assert not object_colours(out).any()  # the rim the outline missed is filled too
    assert np.array_equal(out[~hole], image[~hole])
    assert border_ratio(out, hole) <= 1.5


@pytest.mark.parametrize("fill", FILLS)
def test_the_command_lines_fill_takes_none_of_the_objects_colours(tmp_path, fill):
    Image.fromarray(photo_with_object()).save(tmp_path / "photo.png")
    contour = ellipse(TRUE_BOX, INSET, 24)
    rests = [(450.0, 290.0), (530.0, 290.0), (490.0, 260.0)]
    project = {"image": "photo.png", "contour": contour.round(2).tolist(),
               "handles": [{"rest": list(r), "target": list(np.add(r, MOVE))} for r in rests],
               "mesh": {"max_area": 400}, "saliency": {"enabled": True}}
    (tmp_path / "p.ebd.json").write_text(json.dumps(project))
    code, text = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "out.png",
                         "--background", "original", "--fill", fill)
    assert code == 0, text
    out = np.asarray(Image.open(tmp_path / "out.png").convert("RGB"))
    assert not (object_colours(out) & ~drawn_area((600, 400))).any()


@pytest.mark.parametrize("fill", FILLS)
def test_the_display_fill_takes_none_of_the_objects_colours(fill):
    """The canvas's fill (ebd.display.vacated_proxy with the fill the editor passes), at
    the proxy scale of a small window."""
    image = photo_with_object()
    proxy = cv2.resize(image, (450, 300), interpolation=cv2.INTER_AREA)
    outline = Outline(ellipse(TRUE_BOX, INSET)).scaled((0.75, 0.75))
    out = vacated_proxy(proxy, [outline], lambda im, rs: inpaint_vacated(im, rs, fill))
    assert not object_colours(out).any()


def test_the_editors_canvas_fill_takes_none_of_the_objects_colours(tmp_path, qtbot):
    """Through the editor's own path: the project opened, its canvas's vacated proxy."""
    from .test_editor import make_window

    Image.fromarray(photo_with_object()).save(tmp_path / "photo.png")
    project = {"image": "photo.png", "contour": ellipse(TRUE_BOX, INSET, 24).round(2).tolist(),
               "handles": [{"rest": [490.0, 290.0], "target": [190.0, 140.0]}],
               "mesh": {"max_area": 400}, "saliency": {"enabled": True}}
    (tmp_path / "p.ebd.json").write_text(json.dumps(project))
    w = make_window(qtbot)
    try:
        assert w.open_path(tmp_path / "p.ebd.json")
        qtbot.waitUntil(lambda: w.mesh is not None and w.canvas.vacated is not None,
                        timeout=30000)
        assert not object_colours(w.canvas.vacated).any()
    finally:
        w.doc.undo_stack.setClean()
        w.close()
