"""Automatic protection (faces, skin tones) and ``ebd resize``'s --amount, --keep-size,
--protect-faces and --protect-skin, with their one-line errors."""
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.model.protection import DETECTION_SIDE, face_boxes, face_mask, skin_mask

from .conftest import ROOT, one_line_error, run_cli

ASTRONAUT = ROOT / "assets" / "astronaut.jpg"
ROCKET = ROOT / "assets" / "rocket.jpg"
#: Eileen Collins's face in assets/astronaut.jpg (x0, y0, x1, y1), by eye
FACE = (180, 70, 270, 160)


def rgba(path):
    return np.asarray(Image.open(path).convert("RGBA"))


def test_the_face_of_a_photograph_is_found_and_protected():
    image = rgba(ASTRONAUT)
    mask, count = face_mask(image)
    assert count == 1 and mask.shape == image.shape[:2] and mask.dtype == np.float32
    x0, y0, x1, y1 = FACE
    assert mask[(y0 + y1) // 2, (x0 + x1) // 2] == pytest.approx(1.0)
    assert mask[y0:y1, x0:x1].mean() > 0.9
    assert mask[400:, :].max() == 0 and mask[:, :100].max() == 0  # the suit, the flag
    assert ((mask > 0.05) & (mask < 0.95)).any()  # a feathered edge


def test_a_big_photograph_is_searched_on_a_small_copy():
    """The detector works on a copy of at most DETECTION_SIDE px; boxes come back in the
    image's own pixels."""
    big = np.asarray(Image.open(ASTRONAUT).convert("RGBA").resize((2048, 2048)))
    boxes = face_boxes(big)
    small = face_boxes(rgba(ASTRONAUT))
    assert len(boxes) == len(small) == 1
    assert np.abs(boxes / 4 - small).max() <= 0.1 * small[0, 2]
    assert DETECTION_SIDE < 2048


def test_no_face_is_an_empty_mask():
    mask, count = face_mask(rgba(ROCKET))
    assert count == 0 and not mask.any()


def test_skin_tones_are_the_face_not_the_background():
    mask = skin_mask(rgba(ASTRONAUT))
    x0, y0, x1, y1 = FACE
    assert mask[y0 + 20:y1 - 20, x0 + 20:x1 - 20].mean() > 0.8
    assert mask[100:200, 440:500].mean() < 0.05  # the grey wall
    assert mask[430:500, 300:400].mean() < 0.05  # the helmet
    assert 0.0 <= mask.min() and mask.max() <= 1.0


def test_protect_faces_keeps_the_face_round(tmp_path):
    """Widened 1.5x with --protect-faces, the face's quads keep their aspect (within 5%,
    measured on --mesh-out); without, they stretch."""
    out = tmp_path / "o.png"
    aspects = {}
    for name, flags in (("faces", ("--protect-faces",)), ("plain", ())):
        mesh = tmp_path / f"{name}.json"
        code, err = run_cli("resize", ASTRONAUT, "-o", out, "--width", 768, "--mesh-out", mesh,
                            *flags)
        assert code == 0 and err == "", err
        m = json.loads(mesh.read_text())
        rest, f, quads = np.array(m["rest"]), np.array(m["deformed"]), np.array(m["faces"])
        x0, y0, x1, y1 = FACE
        c = rest[quads].mean(axis=1)
        inside = (c[:, 0] > x0) & (c[:, 0] < x1) & (c[:, 1] > y0) & (c[:, 1] < y1)
        sx = (f[quads[:, 1], 0] - f[quads[:, 0], 0]) / (rest[quads[:, 1], 0] - rest[quads[:, 0], 0])
        sy = (f[quads[:, 3], 1] - f[quads[:, 0], 1]) / (rest[quads[:, 3], 1] - rest[quads[:, 0], 1])
        aspects[name] = sx[inside].sum() / sy[inside].sum()
        if name == "faces":
            assert m["params"]["faces"] == 1 and m["params"]["protect"]
            assert max(m["protect"]) == pytest.approx(1.0) and len(m["protect"]) == len(quads)
    assert abs(aspects["faces"] - 1.0) <= 0.05
    assert aspects["plain"] > 1.1


def test_no_face_found_is_a_note(tmp_path):
    code, err = run_cli("resize", ROCKET, "-o", tmp_path / "o.png", "--width", 700,
                        "--protect-faces", "--protect-skin", "--mesh-out", tmp_path / "m.json")
    assert code == 0
    assert err.strip().splitlines() == [f"note: no faces found in {ROCKET}; "
                                        "--protect-faces protects nothing"]
    params = json.loads((tmp_path / "m.json").read_text())["params"]
    assert params["faces"] == 0 and params["skin"]


def test_amount_zero_is_uniform_and_one_is_ebd(tmp_path):
    """--amount 0 gives uniform's grid and picture, --amount 1 ebd's; --mesh-out says it."""
    meshes = {}
    for name, flags in (("a0", ("--amount", "0")), ("uniform", ("--method", "uniform")),
                        ("a1", ("--amount", "1")), ("ebd", ()), ("half", ("--amount", "0.5"))):
        out, mesh = tmp_path / f"{name}.png", tmp_path / f"{name}.json"
        code, err = run_cli("resize", ASTRONAUT, "-o", out, "--width", 700, "--mesh-out", mesh,
                            *flags)
        assert code == 0, err
        meshes[name] = json.loads(mesh.read_text())
        meshes[name]["picture"] = np.asarray(Image.open(out))
    for a, b in (("a0", "uniform"), ("a1", "ebd")):
        # two runs agree to rounding (1e-9 px seen when other tests ran in the process)
        assert np.abs(np.subtract(meshes[a]["deformed"], meshes[b]["deformed"])).max() <= 1e-6
        assert np.abs(meshes[a]["picture"].astype(int) - meshes[b]["picture"]).max() <= 1
    half = np.array(meshes["half"]["deformed"])
    ends = (np.array(meshes["uniform"]["deformed"]) + np.array(meshes["ebd"]["deformed"])) / 2
    assert np.abs(half - ends).max() <= 1e-6
    assert meshes["half"]["params"]["amount"] == 0.5 and meshes["ebd"]["params"]["amount"] == 1


def test_keep_size_keeps_the_region(tmp_path):
    mask = np.zeros((512, 512), np.uint8)
    mask[150:350, 150:350] = 255
    Image.fromarray(mask).save(tmp_path / "keep.png")
    mesh = tmp_path / "m.json"
    code, err = run_cli("resize", ASTRONAUT, "-o", tmp_path / "o.png", "--width", 1024,
                        "--keep-size", tmp_path / "keep.png", "--mesh-out", mesh)
    assert code == 0, err
    m = json.loads(mesh.read_text())
    rest, f, quads = np.array(m["rest"]), np.array(m["deformed"]), np.array(m["faces"])
    kept = np.array(m["keep_size"]) > 0.99
    assert kept.any() and m["params"]["keep_size"]
    for axis, (a, b) in ((0, (0, 1)), (1, (0, 3))):
        scale = (f[quads[kept, b], axis] - f[quads[kept, a], axis]).sum() / (
            rest[quads[kept, b], axis] - rest[quads[kept, a], axis]).sum()
        assert abs(scale - 1.0) <= 0.05


@pytest.mark.parametrize("flags, words", [
    (("--amount", "1.5"), ("amount", "0 to 1")),
    (("--amount", "-0.1"), ("amount", "0 to 1")),
    (("--amount", "nan"), ("amount", "finite")),
    (("--amount", "x"), ("amount", "number")),
    (("--keep-size", "WRONG"), ("keep-size", "64x64", "512x512")),
    (("--keep-size", "BROKEN"), ("broken.png",)),
    (("--protect", "WRONG"), ("protect", "64x64")),
    (("--keep-size", "KEEP", "--method", "ebd-global"), ("keep-size", "ebd")),
    (("--amount", "0.5", "--method", "oss"), ("amount", "oss")),
])
def test_bad_values_are_one_line_errors(tmp_path, flags, words):
    Image.fromarray(np.zeros((64, 64), np.uint8)).save(tmp_path / "wrong.png")
    Image.fromarray(np.full((512, 512), 255, np.uint8)).save(tmp_path / "keep.png")
    (tmp_path / "broken.png").write_bytes(b"\x89PNG not really")
    files = {"WRONG": tmp_path / "wrong.png", "BROKEN": tmp_path / "broken.png",
             "KEEP": tmp_path / "keep.png"}
    flags = [str(files.get(f, f)) for f in flags]
    code, err = run_cli("resize", ASTRONAUT, "-o", tmp_path / "o.png", "--width", 600, *flags)
    one_line_error(code, err, *words)
    assert not (tmp_path / "o.png").exists()


@settings(max_examples=20, deadline=None)
@given(shape=st.sampled_from([(48, 64), (48, 65), (1, 1), (64, 48)]),
       mode=st.sampled_from(["L", "RGB", "RGBA", "I;16", "1"]), flag=st.sampled_from(
           ["--keep-size", "--protect"]), fill=st.integers(0, 255),
       faces=st.booleans(), amount=st.sampled_from(["0", "0.25", "1", "2", "-1e-9", "inf"]))
def test_masks_and_flags_survive_hostile_files(tmp_path_factory, shape, mode, flag, fill, faces,
                                               amount):
    """Any mask file and amount give exit 0 or one line and exit 2."""
    folder = tmp_path_factory.mktemp("mask")
    rng = np.random.default_rng(fill)
    Image.fromarray(rng.integers(0, 255, (48, 64, 3), np.uint8)).save(folder / "in.png")
    values = rng.integers(0, 256, shape).astype(np.uint8) & np.uint8(fill)
    Image.fromarray(values).convert(mode).save(folder / "mask.png")
    args = ["resize", folder / "in.png", "-o", folder / "o.png", "--width", 90, "--cell", 8,
            flag, folder / "mask.png", "--amount", amount] + (["--protect-faces"] if faces else [])
    code, err = run_cli(*args)
    if code == 0:
        assert Image.open(folder / "o.png").size == (90, 48)
    else:
        one_line_error(code, err)
        assert not (folder / "o.png").exists()
