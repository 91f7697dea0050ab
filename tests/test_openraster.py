"""OpenRaster out: ``ebd deform -o OUT.ora`` read back by a reader of its own (zipfile,
ElementTree and Pillow), its layer stack composited and compared with the flat export."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from PIL import Image

from .conftest import ROOT, one_line_error, run_cli
from .test_objects import scene_doc
from .test_psd import BALL_BOX, layered_doc, make_psd, write_project


def read_ora(path: Path) -> dict:
    """An OpenRaster file as a reader sees it: the zip's entries, the stack (top first)
    and each layer's RGBA pixels and place."""
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        root = ElementTree.fromstring(z.read("stack.xml"))
        layers = []
        for el in root.find("stack"):
            with z.open(el.get("src")) as f:
                pixels = np.asarray(Image.open(f).convert("RGBA"))
            layers.append({"name": el.get("name"), "x": int(el.get("x", 0)),
                           "y": int(el.get("y", 0)), "pixels": pixels,
                           "visible": el.get("visibility", "visible") == "visible",
                           "op": el.get("composite-op", "svg:src-over"),
                           "opacity": float(el.get("opacity", 1))})
        with z.open("mergedimage.png") as f:
            merged = np.asarray(Image.open(f).convert("RGBA"))
        with z.open("Thumbnails/thumbnail.png") as f:
            thumb = Image.open(f)
            thumb.load()
        return {"infos": infos, "mimetype": z.read("mimetype"), "root": root,
                "layers": layers, "merged": merged, "thumbnail": thumb}


def composite(ora: dict) -> np.ndarray:
    """The visible layers composited bottom to top with "over" (straight alpha), on a
    transparent canvas of the file's size."""
    w, h = int(ora["root"].get("w")), int(ora["root"].get("h"))
    colour, alpha = np.zeros((h, w, 3)), np.zeros((h, w, 1))
    for layer in reversed(ora["layers"]):
        if not layer["visible"]:
            continue
        assert layer["op"] == "svg:src-over" and layer["opacity"] == 1.0
        px = layer["pixels"] / 255.0
        x, y = layer["x"], layer["y"]
        lh, lw = px.shape[:2]
        src_c, src_a = px[..., :3], px[..., 3:]
        dst_c, dst_a = colour[y:y + lh, x:x + lw], alpha[y:y + lh, x:x + lw]
        out_a = src_a + dst_a * (1 - src_a)
        premultiplied = src_c * src_a + dst_c * dst_a * (1 - src_a)
        colour[y:y + lh, x:x + lw] = np.where(out_a > 0, premultiplied / np.maximum(out_a, 1e-12),
                                              0)
        alpha[y:y + lh, x:x + lw] = out_a
    return np.dstack([colour, alpha]) * 255.0


def flat(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGBA")).astype(float)


def assert_close(stack: np.ndarray, picture: np.ndarray) -> None:
    """Within 1 grey level, colour compared where the picture is not transparent."""
    assert np.abs(stack[..., 3] - picture[..., 3]).max() <= 1.0
    seen = picture[..., 3] > 0
    assert np.abs(stack[..., :3] - picture[..., :3])[seen].max() <= 1.0


def check_container(ora: dict) -> None:
    first = ora["infos"][0]
    assert first.filename == "mimetype" and first.compress_type == zipfile.ZIP_STORED
    assert ora["mimetype"] == b"image/openraster"
    names = [i.filename for i in ora["infos"]]
    assert names[1] == "stack.xml" and "mergedimage.png" in names
    assert max(ora["thumbnail"].size) <= 256 and ora["thumbnail"].mode in ("RGBA", "RGB")


@pytest.mark.parametrize("background", ["original", "transparent"])
def test_a_layered_ora_composites_to_the_flat_export(tmp_path, background):
    make_psd(tmp_path / "art.psd")
    project = write_project(tmp_path, layered_doc())
    code, err = run_cli("deform", project, "-o", tmp_path / "out.ora", "--background", background)
    assert code == 0, err
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png", "--background", background)
    assert code == 0, err
    ora = read_ora(tmp_path / "out.ora")
    check_container(ora)
    assert (ora["root"].get("w"), ora["root"].get("h")) == ("160", "120")
    # top first: the objects, then the background, which is hidden over transparency
    assert sorted(layer["name"] for layer in ora["layers"][:2]) == ["ball", "box"]
    back = ora["layers"][-1]
    assert back["name"] == "background" and back["visible"] == (background == "original")
    assert back["pixels"].shape == (120, 160, 4) and (back["x"], back["y"]) == (0, 0)
    picture = flat(tmp_path / "out.png")
    assert_close(composite(ora), picture)
    assert_close(ora["merged"].astype(float), picture)
    # the objects' layers are cropped to their pixels: the ball, moved by 6 px, lies
    # within its layer's box, placed on the canvas by x and y
    ball = next(layer for layer in ora["layers"] if layer["name"] == "ball")
    x0, y0, x1, y1 = BALL_BOX
    bh, bw = ball["pixels"].shape[:2]
    assert x0 + 6 - 3 <= ball["x"] <= x0 + 6 + 2 and y0 + 6 - 3 <= ball["y"] <= y0 + 6 + 2
    assert (x1 - x0) - 2 <= bw <= (x1 - x0) + 6 and (y1 - y0) - 2 <= bh <= (y1 - y0) + 6
    alpha = ball["pixels"][..., 3]
    assert alpha[0].any() and alpha[-1].any() and alpha[:, 0].any() and alpha[:, -1].any()


def test_a_flat_image_gives_an_inpainted_background_layer(tmp_path):
    """Two squares cut from a flat image, the red one moved: the background layer is the
    image with both squares' areas inpainted, and the stack composites to the flat
    export."""
    doc = scene_doc(tmp_path, shift=0.0)
    for handle in doc["objects"][0]["handles"]:
        handle["target"] = [handle["rest"][0] - 20, handle["rest"][1] + 30]
    project = tmp_path / "scene.ebd.json"
    project.write_text(json.dumps(doc))
    code, err = run_cli("deform", project, "-o", tmp_path / "out.ora", "--background", "original")
    assert code == 0, err
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png", "--background", "original")
    assert code == 0, err
    ora = read_ora(tmp_path / "out.ora")
    check_container(ora)
    assert [layer["name"] for layer in ora["layers"]] == ["object 2", "object 1", "background"]
    back = ora["layers"][-1]["pixels"].astype(int)
    # where the squares were, no red or blue is left: the fill of the white around them
    assert back[70:130, 50:120].min() > 200 and back[70:130, 180:250].min() > 200
    assert_close(composite(ora), flat(tmp_path / "out.png"))


def test_the_bundled_sample_exports_to_ora(tmp_path):
    project = tmp_path / "rocket-bend.ebd.json"
    shutil.copy(ROOT / "assets" / "rocket-bend.ebd.json", project)
    shutil.copy(ROOT / "assets" / "rocket.jpg", tmp_path / "rocket.jpg")
    code, err = run_cli("deform", project, "-o", tmp_path / "out.ora")
    assert code == 0, err
    code, err = run_cli("deform", project, "-o", tmp_path / "out.png")
    assert code == 0, err
    ora = read_ora(tmp_path / "out.ora")
    assert [layer["name"] for layer in ora["layers"]] == ["object 1", "background"]
    assert_close(composite(ora), flat(tmp_path / "out.png"))


@contextlib.contextmanager
def unprivileged():
    """Run as the user ``nobody`` for a while when run as root, whom no folder's mode
    stops from writing (effective ids only, restored after)."""
    if os.geteuid() != 0:
        yield
        return
    import pwd

    try:
        nobody = pwd.getpwnam("nobody")
    except KeyError:
        pytest.skip("run as root, and there is no user 'nobody' to write as")
    os.setegid(nobody.pw_gid)
    os.seteuid(nobody.pw_uid)
    try:
        yield
    finally:
        os.seteuid(0)
        os.setegid(0)


def test_an_export_into_a_read_only_folder_is_one_line_and_writes_nothing():
    folder = Path(tempfile.mkdtemp(prefix="ebd-ora-"))  # readable by others, unlike tmp_path
    locked = folder / "locked"
    try:
        folder.chmod(0o755)
        make_psd(folder / "art.psd")
        project = write_project(folder, layered_doc())
        code, err = run_cli("deform", project, "-o", folder / "first.ora")  # imports done
        assert code == 0, err
        locked.mkdir()
        (locked / "keep.txt").write_text("kept")
        locked.chmod(0o555)
        with unprivileged():
            code, err = run_cli("deform", project, "-o", locked / "out.ora")
        one_line_error(code, err, "out.ora", "not writable")
        assert sorted(p.name for p in locked.iterdir()) == ["keep.txt"]
    finally:
        if locked.exists():
            locked.chmod(0o755)
        shutil.rmtree(folder)


def test_ora_is_refused_where_there_are_no_layers(tmp_path):
    out = tmp_path / "out.ora"
    code, err = run_cli("resize", ROOT / "assets" / "rocket.jpg", "-o", out, "--width", "100")
    one_line_error(code, err, "unknown image type .ora")
    assert not out.exists()


@pytest.mark.skipif(not shutil.which("krita"),
                    reason="Krita (Debian's krita) is not installed: the check that a paint "
                           "program opens the .ora is skipped")
def test_krita_opens_the_ora_and_its_psd_comes_back_as_objects(tmp_path):
    """A real paint program: Krita composites the .ora to the flat export within a grey
    level, and the layered Photoshop file it writes from it gives the object back."""
    project = ROOT / "assets" / "rocket-bend.ebd.json"
    for out in ("out.ora", "out.png"):
        code, err = run_cli("deform", project, "-o", tmp_path / out, "--background", "original")
        assert code == 0, err

    def krita(target: str) -> None:
        # on the tests' own display (Xvfb): a second X server of xvfb-run's could take the
        # display number another test process's Xvfb is taking
        runtime = tmp_path / "runtime"
        runtime.mkdir(mode=0o700, exist_ok=True)
        subprocess.run(["krita", "--export", "--export-filename", str(tmp_path / target),
                        str(tmp_path / "out.ora")], check=True, capture_output=True,
                       timeout=120, env=dict(os.environ, QT_QPA_PLATFORM="xcb",
                                             HOME=str(tmp_path), XDG_RUNTIME_DIR=str(runtime)))
    krita("krita.png")
    assert_close(flat(tmp_path / "krita.png"), flat(tmp_path / "out.png"))
    krita("krita.psd")
    from ebd.io.psd import layer_names, load_psd
    assert layer_names(tmp_path / "krita.psd") == ["background", "object 1"]
    ora = read_ora(tmp_path / "out.ora")
    layer = next(entry for entry in ora["layers"] if entry["name"] == "object 1")
    pictures = load_psd(tmp_path / "krita.psd", ["object 1"])
    x, y = layer["x"], layer["y"]
    h, w = layer["pixels"].shape[:2]
    assert np.abs(pictures.image[y:y + h, x:x + w, 3].astype(int)
                  - layer["pixels"][..., 3]).max() <= 1
