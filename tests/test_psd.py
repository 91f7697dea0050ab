"""Photoshop layers in: generated PSDs (written by psd-tools) read as objects over the
composite of the other layers, or flattened; bad files refused in one line."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image, ImageDraw

from ebd.errors import UserError
from ebd.io.psd import layer_names, load_psd, psd_size
from ebd.jobs import deforming
from ebd.project.document import load_project

from .conftest import one_line_error, run_cli

W, H = 160, 120
#: The two object layers: a ball (an ellipse, anti-aliased) and a box, apart.
BALL_BOX = (20, 30, 70, 90)  # x0, y0, x1, y1 on the canvas
BOX_BOX = (95, 25, 145, 80)


def background_pixels() -> np.ndarray:
    """A smooth RGB texture, opaque, so that the saliency has detail to see."""
    y, x = np.mgrid[0:H, 0:W]
    rgb = np.stack([128 + 60 * np.sin(x / 7.0), 128 + 60 * np.cos(y / 9.0),
                    np.full_like(x, 90.0, dtype=float)], axis=-1)
    return np.dstack([rgb.round().astype(np.uint8), np.full((H, W), 255, np.uint8)])


def ball_layer() -> Image.Image:
    x0, y0, x1, y1 = BALL_BOX
    big = Image.new("RGBA", ((x1 - x0) * 4, (y1 - y0) * 4), (0, 0, 0, 0))
    ImageDraw.Draw(big).ellipse((4, 4, big.width - 5, big.height - 5), fill=(230, 40, 40, 255))
    ImageDraw.Draw(big).line((20, 40, big.width - 20, big.height - 40), fill=(20, 20, 20, 255),
                             width=8)
    return big.resize((x1 - x0, y1 - y0), Image.Resampling.LANCZOS)


def box_layer() -> Image.Image:
    x0, y0, x1, y1 = BOX_BOX
    im = Image.new("RGBA", (x1 - x0, y1 - y0), (0, 0, 0, 0))
    draw = ImageDraw.Draw(im)
    draw.rectangle((3, 3, im.width - 4, im.height - 4), fill=(30, 80, 220, 255))
    draw.rectangle((12, 12, 24, 30), fill=(250, 250, 250, 255))
    return im


def make_psd(path, mode="RGBA", depth=8, layers=True, hidden=(), suffix=""):
    """A PSD of the background and the two object layers (``hidden``: layers not shown;
    ``suffix`` ends each stored name)."""
    from psd_tools import PSDImage
    from psd_tools.api.layers import PixelLayer

    psd = PSDImage.new(mode, (W, H), color=0, depth=depth)
    if layers:
        parts = [("background", Image.fromarray(background_pixels(), "RGBA"), (0, 0)),
                 ("ball", ball_layer(), BALL_BOX[:2]), ("box", box_layer(), BOX_BOX[:2])]
        for name, im, (left, top) in parts:
            layer = PixelLayer.frompil(im, psd, name + suffix, top=top, left=left)
            layer.visible = name not in hidden
    psd.save(path)
    return path


def write_project(folder, doc, name="layers.ebd.json"):
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def layered_doc(psd_name="art.psd") -> dict:
    """Both layers as objects: the ball moved right and down by its two handles, the box
    kept in place."""
    return {"image": psd_name, "objects": [
        {"layer": "ball", "mesh": {"max_area": 30},
         "handles": [{"rest": [35, 60], "target": [41, 66]},
                     {"rest": [55, 60], "target": [61, 66]}]},
        {"layer": "box", "mesh": {"max_area": 30},
         "handles": [{"rest": [110, 50], "target": [110, 50]},
                     {"rest": [130, 50], "target": [130, 50]}]}]}


@pytest.fixture
def art(tmp_path):
    return make_psd(tmp_path / "art.psd")


def test_a_psd_with_two_layers_round_trips_into_two_objects(tmp_path, art):
    project = load_project(write_project(tmp_path, layered_doc()))
    assert [o.layer for o in project.objects] == ["ball", "box"]
    assert all(o.from_alpha for o in project.objects)
    job = deforming.prepare_project(project)
    parts = job.prepared.objects
    assert len(parts) == 2
    for part, (x0, y0, x1, y1) in zip(parts, (BALL_BOX, BOX_BOX)):
        lo, hi = part.mesh.contour.min(axis=0), part.mesh.contour.max(axis=0)
        # each object's outline is its own layer's alpha, grown by the tracing and the
        # 2 px expansion: within a few pixels of the layer's box
        assert x0 - 4 <= lo[0] <= x0 + 6 and y0 - 4 <= lo[1] <= y0 + 6, lo
        assert x1 - 6 <= hi[0] <= x1 + 4 and y1 - 6 <= hi[1] <= y1 + 4, hi
    # textured from the layers' own pixels: transparent away from them
    image = job.image
    assert image[5, 5, 3] == 0 and image[100, 150, 3] == 0
    ball = np.asarray(ball_layer()).astype(int)
    x0, y0 = BALL_BOX[:2]
    drawn = image[y0:y0 + ball.shape[0], x0:x0 + ball.shape[1]].astype(int)
    # psd-tools composites in floats: the partly transparent edge within a level
    assert np.array_equal(drawn[ball[..., 3] == 255], ball[ball[..., 3] == 255])
    assert np.abs(drawn - ball)[ball[..., 3] > 0].max() <= 1
    # the backdrop is the background layer alone: no ball, no box in it
    assert np.array_equal(job.prepared.background, background_pixels())
    # the project is written back with its layers and loads again
    project.save(tmp_path / "again.ebd.json")
    again = json.loads((tmp_path / "again.ebd.json").read_text())
    assert [o["layer"] for o in again["objects"]] == ["ball", "box"]
    assert [o.layer for o in load_project(tmp_path / "again.ebd.json").objects] == ["ball", "box"]


def test_deform_draws_the_layers_over_the_other_layers(tmp_path, art):
    project = write_project(tmp_path, layered_doc())
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png", "--background", "original")
    assert code == 0, err
    out = np.asarray(Image.open(tmp_path / "out.png").convert("RGBA")).astype(int)
    bg = background_pixels().astype(int)
    # where the ball was and is no more (its left edge moved 6 px right), the background
    # layer shows as it is, not an inpainting
    assert np.abs(out[60, 22:25] - bg[60, 22:25]).max() <= 1
    assert np.abs(out[5:15, 5:150] - bg[5:15, 5:150]).max() <= 1
    # the ball moved by 6 px: its red is now where its handles went
    assert out[66, 47, 0] > 180 and out[66, 47, 1] < 90
    # the box stayed
    assert tuple(out[50, 100, :3]) == (30, 80, 220)


def test_a_psd_without_layers_in_the_project_is_its_flattened_picture(tmp_path, art):
    pictures = load_psd(art)
    assert pictures.backdrop is None and not pictures.alphas
    assert pictures.image.shape == (H, W, 4)
    ball = np.asarray(ball_layer())
    x0, y0 = BALL_BOX[:2]
    inside = ball[..., 3] == 255
    assert np.array_equal(pictures.image[y0:y0 + ball.shape[0], x0:x0 + ball.shape[1]][inside],
                          ball[inside])
    assert np.array_equal(pictures.image[5, 5], background_pixels()[5, 5])
    doc = {"image": "art.psd", "contour": [[20, 30], [70, 30], [70, 90], [20, 90]],
           "handles": [{"rest": [40, 60], "target": [44, 60]}]}
    code, err = run_cli("deform", write_project(tmp_path, doc), "-o", tmp_path / "flat.png")
    assert code == 0, err


def test_the_editor_offers_the_visible_pixel_layers(tmp_path):
    path = make_psd(tmp_path / "art.psd", hidden=("box",))
    assert layer_names(path) == ["background", "ball"]
    # a hidden layer named in a project is read all the same, and left out of the backdrop
    pictures = load_psd(path, ["box"])
    assert np.array_equal(pictures.backdrop[100, 150], background_pixels()[100, 150])
    assert pictures.image[50, 100, 3] == 255


@pytest.mark.parametrize("make, words", [
    (lambda p: make_psd(p, mode="CMYK"), ("CMYK", "RGB")),
    (lambda p: make_psd(p, depth=16), ("16 bits", "8")),
    (lambda p: make_psd(p, layers=False), ("no pixel layers",)),
    (lambda p: p.write_bytes(b"8BPS" + b"\0" * 10), ("not a Photoshop file",)),
])
def test_bad_psds_are_refused_in_one_line(tmp_path, make, words):
    make(tmp_path / "art.psd")
    out = tmp_path / "out.png"
    code, err = run_cli("deform", write_project(tmp_path, layered_doc()), "-o", out)
    one_line_error(code, err, *words)
    assert not out.exists()


def patched_header(path, offset: int, fmt: str, value: int) -> None:
    """A valid PSD at ``path`` with one header field (at ``offset``, struct ``fmt``) set."""
    import struct

    raw = bytearray(make_psd(path).read_bytes())
    struct.pack_into(fmt, raw, offset, value)
    path.write_bytes(bytes(raw))


@pytest.mark.parametrize("offset, fmt, value, words", [
    (18, ">I", 0, ("0x120 px", "1 to 30000 px a side")),  # width
    (14, ">I", 0, ("160x0 px",)),  # height
    (18, ">I", 30_001, ("30001x120 px", "PSD")),
    (12, ">H", 0, ("0 channels", "1 to 56")),
    (12, ">H", 57, ("57 channels",)),
    (4, ">H", 3, ("version 3",)),
])
def test_header_fields_out_of_range_are_named_in_one_line(tmp_path, offset, fmt, value, words):
    """psd-tools' own message for these names no field ("'{name}' must be in range [])"."""
    patched_header(tmp_path / "art.psd", offset, fmt, value)
    out = tmp_path / "out.png"
    code, err = run_cli("deform", write_project(tmp_path, layered_doc()), "-o", out)
    line = one_line_error(code, err, "not a Photoshop file", *words)
    assert "{name}" not in line and "[]" not in line
    assert not out.exists()


def test_a_psb_may_be_wider_than_a_psd(tmp_path):
    """The PSB limit is 300,000 px a side: a 30,001 px wide PSB header is read."""
    path = tmp_path / "art.psd"
    patched_header(path, 18, ">I", 30_001)
    raw = bytearray(path.read_bytes())
    raw[4:6] = (2).to_bytes(2, "big")
    path.write_bytes(bytes(raw))
    assert psd_size(path) == (30_001, H)


@pytest.mark.parametrize("change, words", [
    (lambda d: d["objects"][0].update(layer="nothing"), ("no pixel layer 'nothing'",)),
    (lambda d: d["objects"][1].update(layer="ball"), ("two objects", "ball")),
    (lambda d: d["objects"][1].update(layer=None, contour="alpha"),
     ("every object needs its 'layer'",)),
    (lambda d: d.update(image="art.png"), ("needs a Photoshop image",)),
    (lambda d: d["objects"][0].update(layer=""), ("'layer' must be",)),
    (lambda d: d["objects"][0].update(layer="background"), ("background", "opaque")),
])
def test_bad_layers_are_refused_in_one_line(tmp_path, art, change, words):
    Image.fromarray(background_pixels()).save(tmp_path / "art.png")
    doc = layered_doc()
    change(doc)
    out = tmp_path / "out.ora"
    code, err = run_cli("deform", write_project(tmp_path, doc), "-o", out)
    one_line_error(code, err, *words)
    assert not out.exists()


def test_two_layers_of_one_name_are_refused(tmp_path):
    from psd_tools import PSDImage
    from psd_tools.api.layers import PixelLayer

    psd = PSDImage.new("RGBA", (W, H), color=0)
    PixelLayer.frompil(ball_layer(), psd, "ball", top=30, left=20)
    PixelLayer.frompil(box_layer(), psd, "ball", top=25, left=95)
    psd.save(tmp_path / "art.psd")
    with pytest.raises(UserError, match="2 pixel layers named 'ball'"):
        load_psd(tmp_path / "art.psd", ["ball"])


_VALID: dict[str, bytes] = {}


def _valid_psd(tmp_path_factory) -> bytes:
    if not _VALID:
        path = make_psd(tmp_path_factory.mktemp("psd") / "art.psd")
        _VALID["bytes"] = path.read_bytes()
    return _VALID["bytes"]


@settings(max_examples=30)
@given(data=st.data())
def test_mutated_psds_load_or_are_refused_in_one_line(tmp_path_factory, data):
    valid = _valid_psd(tmp_path_factory)
    raw = bytearray(valid)
    for _ in range(data.draw(st.integers(1, 8))):
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(26, len(raw)))
    path = tmp_path_factory.mktemp("fuzz") / "art.psd"
    path.write_bytes(bytes(raw[:cut]))
    for layers in ((), ("ball", "box")):
        try:
            pictures = load_psd(path, layers)
        except UserError as exc:
            assert "\n" not in str(exc)
            continue
        assert pictures.image.dtype == np.uint8 and pictures.image.shape[2] == 4


def test_every_layer_an_object_leaves_a_transparent_background(tmp_path):
    from psd_tools import PSDImage
    from psd_tools.api.layers import PixelLayer

    psd = PSDImage.new("RGBA", (W, H), color=0)
    PixelLayer.frompil(ball_layer(), psd, "ball", top=BALL_BOX[1], left=BALL_BOX[0])
    PixelLayer.frompil(box_layer(), psd, "box", top=BOX_BOX[1], left=BOX_BOX[0])
    psd.save(tmp_path / "art.psd")
    out = tmp_path / "out.png"
    code, err = run_cli("deform", write_project(tmp_path, layered_doc()), "-o", out,
                        "--background", "original")
    assert code == 0, err
    alpha = np.asarray(Image.open(out).convert("RGBA"))[..., 3]
    assert alpha[5, 5] == 0 and alpha[50, 100] == 255  # nothing under the objects


def test_a_greyscale_psd_is_read_as_grey_rgba(tmp_path):
    path = make_psd(tmp_path / "grey.psd", mode="LA")
    pictures = load_psd(path, ["ball"])
    image = pictures.image[pictures.image[..., 3] == 255]
    assert len(image) and np.array_equal(image[:, 0], image[:, 1])
    assert np.array_equal(pictures.backdrop[..., 0], pictures.backdrop[..., 2])


def test_a_layer_name_ending_in_nul_is_named_without_it(tmp_path):
    """Krita ends the Unicode layer names it writes with a NUL, which psd-tools keeps: the
    layers are named, and found, without it."""
    make_psd(tmp_path / "art.psd", suffix="\x00")
    from psd_tools import PSDImage
    assert PSDImage.open(tmp_path / "art.psd")[1].name == "ball\x00"  # as stored
    assert layer_names(tmp_path / "art.psd") == ["background", "ball", "box"]
    pictures = load_psd(tmp_path / "art.psd", ["ball", "box"])
    assert set(pictures.alphas) == {"ball", "box"}
