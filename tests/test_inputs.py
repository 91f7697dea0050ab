"""Input the user did not mean: formats that run Ghostscript, EXIF orientation, float and
16-bit images, greyscale, transparency in JPEG, and images outside a project's folder."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import EpsImagePlugin, Image

from ebd.io.files import load_image
from ebd.project.document import image_outside

from .conftest import run_cli
from .test_outputs import one_line_error, small_project

EPS = b"""%!PS-Adobe-3.0 EPSF-3.0
%%BoundingBox: 0 0 16 16
%%EndComments
{ } loop
"""


def test_postscript_disguised_as_an_image_never_reaches_ghostscript(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(EpsImagePlugin, "Ghostscript", lambda *a, **k: calls.append(a))
    fake = tmp_path / "photo.jpg"
    fake.write_bytes(EPS)
    one_line_error(*run_cli("resize", fake, "-o", tmp_path / "o.png", "--width", "8"),
                   "not an image file of a known raster format")
    project = small_project(tmp_path)
    (tmp_path / "img.png").write_bytes(EPS)
    one_line_error(*run_cli("deform", project, "-o", tmp_path / "o.png"), "raster format")
    assert calls == []
    assert not (tmp_path / "o.png").exists()


def test_exif_orientation_is_applied(tmp_path):
    stored = np.zeros((32, 64, 3), np.uint8)
    stored[:, :32] = (255, 0, 0)  # left red, right blue as stored
    stored[:, 32:] = (0, 0, 255)
    im = Image.fromarray(stored)
    exif = im.getexif()
    exif[0x0112] = 6  # viewers turn it 90 degrees clockwise: the left side goes on top
    path = tmp_path / "portrait.jpg"
    im.save(path, exif=exif, quality=95)
    rgba, _ = load_image(path)
    assert rgba.shape == (64, 32, 4)
    assert rgba[2, 16, 0] > 200 and rgba[2, 16, 2] < 50  # red on top
    assert rgba[-3, 16, 2] > 200 and rgba[-3, 16, 0] < 50  # blue below
    out = tmp_path / "o.png"
    assert run_cli("resize", path, "-o", out, "--height", "32")[0] == 0
    assert Image.open(out).size == (32, 32)  # the width kept is the upright one


def test_float_and_16_bit_images_are_read_by_their_range(tmp_path):
    ramp = np.linspace(0.0, 1.0, 64, dtype=np.float32).reshape(8, 8)
    Image.fromarray(ramp, "F").save(tmp_path / "float.tif")
    rgba, _ = load_image(tmp_path / "float.tif")
    assert np.abs(rgba[..., 0].astype(int) - np.rint(ramp * 255)).max() <= 1
    assert rgba[..., 0].max() == 255  # not black
    wide = (ramp * 65535).astype(np.uint16)
    Image.fromarray(wide).save(tmp_path / "wide.png")
    rgba, _ = load_image(tmp_path / "wide.png")
    assert np.abs(rgba[..., 0].astype(int) - np.rint(wide / 257)).max() <= 1
    Image.fromarray((ramp * 255).astype(np.uint16)).save(tmp_path / "dark.png")
    rgba, _ = load_image(tmp_path / "dark.png")
    assert rgba[..., 0].max() == 1  # 255 of 65535 is dark, not white


@pytest.mark.parametrize("mode, suffix", [("L", ".png"), ("LA", ".png"), ("L", ".jpg")])
def test_greyscale_stays_greyscale(tmp_path, mode, suffix):
    rng = np.random.default_rng(1)
    grey = Image.fromarray(rng.integers(0, 255, (40, 60, len(mode)), dtype=np.uint8).squeeze(),
                           mode)
    src = tmp_path / f"grey{suffix}"
    grey.save(src)
    out = tmp_path / f"out{suffix}"
    code, err = run_cli("resize", src, "-o", out, "--width", "40", "--cell", "8")
    assert code == 0, err
    assert Image.open(out).mode == mode


def test_transparency_in_a_jpeg_is_laid_over_a_colour_with_a_note(tmp_path):
    rgba = np.zeros((40, 60, 4), np.uint8)
    rgba[:, :30] = (0, 200, 0, 255)  # the right half transparent
    Image.fromarray(rgba, "RGBA").save(tmp_path / "cut.png")
    out = tmp_path / "o.jpg"
    for extra, colour in [((), (255, 255, 255)), (("--jpeg-background", "#ff0000"), (255, 0, 0))]:
        code, err = run_cli("resize", tmp_path / "cut.png", "-o", out, "--width", "60",
                            "--method", "uniform", *extra)
        assert code == 0, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "jpeg has no transparency" in lines[0].lower(), err
        pixels = np.asarray(Image.open(out).convert("RGB")).astype(int)
        assert np.abs(pixels[20, 50] - colour).max() < 8
        assert np.abs(pixels[20, 10] - (0, 200, 0)).max() < 8
    one_line_error(*run_cli("resize", tmp_path / "cut.png", "-o", out, "--width", "60",
                            "--jpeg-background", "nocolour"), "not a colour")


def test_images_outside_the_project_folder_need_consent(tmp_path):
    folder = tmp_path / "shared"
    folder.mkdir()
    project = small_project(folder)
    private = tmp_path / "private.png"
    os.replace(folder / "img.png", private)
    (folder / "sub").mkdir()
    doc = json.loads(project.read_text())
    refused = {"absolute": str(private), "dotdot": "../private.png", "link": "link.png",
               "folder-link": "sub-link/private.png"}
    (folder / "link.png").symlink_to(private)
    (folder / "sub-link").symlink_to(tmp_path)
    for name, image in refused.items():
        path = folder / f"{name}.ebd.json"
        path.write_text(json.dumps(dict(doc, image=image)))
        assert image_outside(path, path.parent / image)
        out = tmp_path / f"{name}.png"
        code, err = run_cli("deform", path, "-o", out)
        one_line_error(code, err, "refusing", "--allow-outside")
        assert str(path.parent / image) in err
        assert not out.exists()
    code, err = run_cli("deform", folder / "link.ebd.json", "-o", tmp_path / "ok.png",
                        "--allow-outside")
    assert code == 0, err
    code, err = run_cli("compare", folder / "dotdot.ebd.json", "-o", tmp_path / "fig.png")
    one_line_error(code, err, "refusing")
    os.replace(private, folder / "sub" / "img.png")
    inside = folder / "inside.ebd.json"
    inside.write_text(json.dumps(dict(doc, image="sub/../sub/img.png")))
    assert not image_outside(inside, inside.parent / "sub/../sub/img.png")
    code, err = run_cli("deform", inside, "-o", tmp_path / "inside.png")
    assert code == 0, err
    assert not image_outside(Path(os.path.relpath(inside)), Path(os.path.relpath(inside.parent))
                             / "sub" / "img.png")


def test_a_projects_protect_mask_is_read_as_png_only(tmp_path, monkeypatch):
    import base64

    from ebd.errors import UserError
    from ebd.project.masks import mask_from_png

    calls = []
    monkeypatch.setattr(EpsImagePlugin, "Ghostscript", lambda *a, **k: calls.append(a))
    with pytest.raises(UserError, match="not a readable PNG"):
        mask_from_png(base64.b64encode(EPS).decode(), (16, 16), tmp_path / "p.ebd.json")
    assert calls == []
