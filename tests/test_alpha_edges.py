"""Edges of transparent objects: no dark fringe, whatever colour the invisible pixels hold.

A saturated disc with an anti-aliased edge on fully transparent pixels is drawn by both
renderers (moved by a fraction of a pixel, shrunk, enlarged, multisampled), by the
editor's display copies and canvas, and by ``ebd resize`` and ``ebd deform`` (PNG and
OpenRaster); every pixel that shows at all must keep the disc's colour, and the
colour of the transparent pixels (black or white) must not change the picture.
"""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from ebd.model.display import DetailRequest, downscale, make_detail
from ebd.render.renderer import MeshRenderer
from ebd.solver.grid import make_grid

from .conftest import run_cli
from .test_editor import dialogs, drawn, editor, frame_array  # noqa: F401 - fixtures
from .test_editor_outline import shoot
from .test_renderer import renderer  # noqa: F401 - the fixture: GPU and CPU

DISC = np.array([200, 60, 30])
SIZE = (64, 56)  # W, H


def disc_image(hidden: int, size=SIZE, centre=(31.3, 27.6), radius=19.2) -> np.ndarray:
    """The disc (alpha 255) on transparency whose colour channels are all ``hidden``,
    its edge's alpha the pixel's coverage (16x16 samples)."""
    w, h = size
    n = 16
    ys, xs = np.mgrid[0:h * n, 0:w * n]
    inside = np.hypot((xs + 0.5) / n - centre[0], (ys + 0.5) / n - centre[1]) <= radius
    coverage = inside.reshape(h, n, w, n).mean(axis=(1, 3))
    rgba = np.empty((h, w, 4), np.uint8)
    alpha = np.rint(coverage * 255).astype(np.uint8)
    rgba[..., :3] = np.where(alpha[..., None] > 0, DISC, hidden)
    rgba[..., 3] = alpha
    return rgba


def colour_error(rgba: np.ndarray) -> np.ndarray:
    """How far each shown pixel's (straight) colour is from the disc's, beyond what 8-bit
    premultiplied storage allows: a premultiplied level is 255 / alpha straight levels,
    and a picture is rounded premultiplied up to three times (the texture, the filtered
    samples, the output) before its colour is divided out; 0 where it is that close."""
    shown = rgba[..., 3] > 0
    alpha = rgba[..., 3][shown].astype(float)
    error = np.abs(rgba[..., :3][shown].astype(float) - DISC).max(axis=1)
    return np.maximum(error - (0.5 + 1.5 * 255.0 / alpha), 0.0)


def worst(rgba: np.ndarray) -> str:
    """The pixel furthest beyond its bound, in words (for a failing assertion)."""
    px = rgba[rgba[..., 3] > 0]
    excess = colour_error(rgba)
    k = int(np.argmax(excess))
    return (f"{np.count_nonzero(excess)} of {len(px)} shown pixels off the disc's colour "
            f"{DISC.tolist()}; the worst RGBA {tuple(int(v) for v in px[k])}")


CASES = {  # name: (output size, mesh moved by, zoom, samples)
    "identity": (SIZE, (0.0, 0.0), 1.0, 0),
    "moved a fraction of a pixel": (SIZE, (0.37, -0.21), 1.0, 0),
    "antialiased": (SIZE, (0.37, -0.21), 1.0, 4),
    "shrunk (mipmaps)": ((22, 19), (0.37, -0.21), 0.34, 0),
    "enlarged": ((160, 140), (0.37, -0.21), 2.5, 4),
}


def render(drawer, image: np.ndarray, case: str, background=None) -> np.ndarray:
    """``image`` on a grid moved as ``case`` says, drawn by ``drawer`` (a renderer)."""
    size, move, zoom, samples = CASES[case]
    g = make_grid(image.shape[1], image.shape[0], 8)
    drawer.set_image(image)
    drawer.set_mesh(g.rest, g.triangles(), g.rest + move)
    return drawer.render(size, background, samples=samples, zoom=zoom)


@pytest.mark.parametrize("case", list(CASES))
def test_edges_keep_the_objects_colour(renderer, case):
    out = render(renderer, disc_image(0), case)
    assert (out[..., 3] > 0).sum() > 0.2 * out[..., 3].size
    assert colour_error(out).max() == 0, worst(out)


@pytest.mark.parametrize("case", list(CASES))
def test_the_colour_of_transparent_pixels_does_not_show(renderer, case):
    black, white = (render(renderer, disc_image(hidden), case) for hidden in (0, 255))
    assert np.array_equal(black, white)


def test_over_a_background_the_edge_blends_the_two_colours(renderer):
    """Over an opaque background the edge is the disc "over" it, not darker."""
    blue = np.zeros((SIZE[1], SIZE[0], 4), np.uint8)
    blue[...] = (20, 40, 240, 255)
    alone = render(renderer, disc_image(0), "moved a fraction of a pixel").astype(float)
    over = render(renderer, disc_image(0), "moved a fraction of a pixel", blue)
    a = alone[..., 3:] / 255.0
    expected = alone[..., :3] * a + blue[..., :3] * (1.0 - a)
    assert (over[..., 3] == 255).all()
    assert np.abs(over[..., :3] - expected).max() <= 2


@pytest.mark.parametrize("make", ["proxy", "detail"])
def test_display_copies_keep_the_edges_colour(make):
    """The editor's smaller copies (its proxy, its levels of detail) average colours by
    their alpha: the disc's edge does not darken, and the hidden colour does not show."""
    copies = []
    for hidden in (0, 255):
        image = disc_image(hidden)
        if make == "proxy":
            copies.append(downscale(image, 0.37))
        else:
            copies.append(make_detail(image, DetailRequest((5, 3, 60, 50), 0.45)))
    assert colour_error(copies[0]).max() == 0, worst(copies[0])
    assert np.array_equal(*copies)


def test_an_opaque_image_downscales_as_before(sample_images):
    """Plain area averaging, byte for byte, where there is no transparency."""
    import cv2

    img = sample_images["coffee.jpg"]
    assert np.array_equal(downscale(img, 0.3),
                          cv2.resize(img, (180, 120), interpolation=cv2.INTER_AREA))


def test_resize_writes_edges_in_the_objects_colour(tmp_path):
    """``ebd resize`` of a cut-out: the written PNG, read back by Pillow."""
    outputs = []
    for hidden in (0, 255):
        src = tmp_path / f"disc-{hidden}.png"
        Image.fromarray(disc_image(hidden), "RGBA").save(src)
        out = tmp_path / f"wide-{hidden}.png"
        code, err = run_cli("resize", src, "-o", out, "--width", 91, "--method", "uniform")
        assert code == 0, err
        outputs.append(np.asarray(Image.open(out).convert("RGBA")))
    assert outputs[0].shape == (SIZE[1], 91, 4)
    assert colour_error(outputs[0]).max() == 0, worst(outputs[0])
    assert np.array_equal(*outputs)


def test_a_level_of_detail_keeps_the_edges_colour(gl_context):
    """The editor's drawing from a smaller copy and a sharper part of the image."""
    gpu = MeshRenderer(gl_context)
    image = disc_image(0)
    g = make_grid(SIZE[0], SIZE[1], 8)
    gpu.set_image(downscale(image, 0.4), SIZE)
    gpu.set_detail(image[8:48, 20:64], (20, 8, 64, 48))
    gpu.set_mesh(g.rest, g.triangles(), g.rest + (0.37, -0.21))
    out = gpu.render((160, 140), zoom=2.5)
    assert colour_error(out).max() == 0, worst(out)


def off_the_blend(frame: np.ndarray, under: np.ndarray) -> np.ndarray:
    """Each pixel's distance (grey levels) from the blends of the disc's colour over
    ``under``'s: a dark fringe lies off them, toward black."""
    rgb = frame[..., :3].astype(float)
    span = DISC - under
    t = np.clip((rgb - under) @ span / (span @ span), 0.0, 1.0)
    return np.linalg.norm(rgb - (under + t[..., None] * span), axis=-1)


def test_the_canvas_draws_a_transparent_edge_without_a_fringe(editor, qtbot, tmp_path):
    """The editor zoomed in 12x on the disc's edge, the image alone and then the object
    made from its alpha over it: every pixel a blend of the disc's colour and the
    canvas's (the object's outline, drawn over it, left out)."""
    import cv2

    from ebd.editor.canvas import BACKGROUND

    w = editor
    path = tmp_path / "disc.png"
    size, centre, radius = (120, 100), (60.3, 50.6), 38.2
    Image.fromarray(disc_image(0, size, centre, radius), "RGBA").save(path)
    w.open_path(path)
    c = w.canvas
    edge = np.array([centre[0] + radius * 0.8, centre[1] - radius * 0.6])
    under = np.rint(np.array(BACKGROUND[:3]) * 255)
    c.set_transparency(tuple(under))  # one colour under the disc, not the checkerboard

    def zoomed(name: str) -> np.ndarray:
        c.zoom = 12.0
        c.offset = np.array([c.width() / 2, c.height() / 2]) - c.zoom * edge
        drawn(c, qtbot)
        shoot(w, tmp_path, name)
        return frame_array(c)

    # 8-bit premultiplied layers (the image; the object over it) round a level or so a
    # channel each; a fringe is 15 levels and more off
    image_only = zoomed("disc-edge-image.png")
    assert off_the_blend(image_only, under).max() <= 3
    w.alpha_button.click()
    qtbot.waitUntil(lambda: w.doc.state.closed and w.mesh is not None, timeout=10000)
    with_object = zoomed("disc-edge-object.png")
    outline = np.zeros(with_object.shape[:2], np.uint8)
    points = c.to_widget(c.vertices[c._boundary.ravel()]).reshape(-1, 2, 2)
    cv2.polylines(outline, np.rint(points).astype(np.int32), False, 1, thickness=7)
    seen = off_the_blend(with_object, under)[outline == 0]
    assert seen.size > 0.5 * outline.size
    assert seen.max() <= 4


@pytest.mark.parametrize("suffix", [".png", ".ora"])
def test_deform_writes_edges_in_the_objects_colour(tmp_path, suffix):
    """``ebd deform`` of the disc traced from its alpha and moved by a fraction of a pixel,
    over transparency: the PNG, or the .ora's object layer, read back by Pillow."""
    import json

    from .test_openraster import read_ora

    src = tmp_path / "disc.png"
    Image.fromarray(disc_image(0), "RGBA").save(src)
    doc = {"image": str(src), "contour": "alpha",
           "handles": [{"rest": [25, 20], "target": [25.37, 19.79]},
                       {"rest": [38, 35], "target": [38.37, 34.79]}]}
    project = tmp_path / "disc.ebd.json"
    project.write_text(json.dumps(doc))
    out = tmp_path / f"moved{suffix}"
    code, err = run_cli("deform", project, "-o", out, "--allow-outside")
    assert code == 0, err
    if suffix == ".png":
        picture = np.asarray(Image.open(out).convert("RGBA"))
    else:
        picture = read_ora(out)["layers"][0]["pixels"]  # the top: the object
    assert (picture[..., 3] > 0).sum() > 1000
    assert colour_error(picture).max() == 0, worst(picture)
