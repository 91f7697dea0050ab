"""``ebd resize`` end to end and its clear errors on bad input."""
import errno
import json
import os

import numpy as np
import pytest
from PIL import Image

from .conftest import ROOT, one_line_error, run_cli

SAMPLE = ROOT / "assets" / "chelsea.png"


def test_resize_end_to_end(tmp_path):
    out, mesh, report = tmp_path / "out.png", tmp_path / "m.json", tmp_path / "r.json"
    code, err = run_cli("resize", SAMPLE, "-o", out, "--width", 300, "--mesh-out", mesh,
                        "--report", report)
    assert code == 0, err
    assert Image.open(out).size == (300, 300)
    m = json.loads(mesh.read_text())
    for key in ("kind", "method", "image_size", "output_size", "rest", "deformed", "faces",
                "saliency", "params", "iterations", "converged", "energy"):
        assert key in m
    assert m["kind"] == "quad" and m["output_size"] == [300, 300]
    assert len(m["faces"][0]) == 4 and len(m["saliency"]) == len(m["faces"])
    assert set(m["params"]) >= {"gamma", "beta"}
    assert all(0 <= v <= 1 for v in m["saliency"])
    r = json.loads(report.read_text())
    assert r["foldovers"] == 0 and r["converged"]
    assert set(r["times_s"]) >= {"precompute", "iterations", "render"}


@pytest.mark.parametrize("method", ["ebd", "ebd-global", "uniform"])
def test_each_method_and_the_paper_solver(tmp_path, method):
    out = tmp_path / "o.jpg"
    code, err = run_cli("resize", SAMPLE, "-o", out, "--size", "200x240", "--method", method)
    assert code == 0, err
    assert Image.open(out).size == (200, 240)
    code, err = run_cli("resize", SAMPLE, "-o", out, "--height", 200, "--solver", "paper")
    assert code == 0, err


def _aspect_distortion(mesh_path, region):
    m = json.loads(mesh_path.read_text())
    rest, f, quads = np.array(m["rest"]), np.array(m["deformed"]), np.array(m["faces"])
    sel = region(rest[quads].mean(axis=1))
    sx = (f[quads[:, 1], 0] - f[quads[:, 0], 0]) / (rest[quads[:, 1], 0] - rest[quads[:, 0], 0])
    sy = (f[quads[:, 3], 1] - f[quads[:, 0], 1]) / (rest[quads[:, 3], 1] - rest[quads[:, 0], 1])
    return np.abs(np.log(sx / sy))[sel].mean()


def test_protect_mask_keeps_region(tmp_path):
    mask = np.zeros((300, 451), np.uint8)
    mask[:, 340:] = 255
    Image.fromarray(mask).save(tmp_path / "mask.png")
    args = ("resize", SAMPLE, "-o", tmp_path / "o.png", "--width", 330)
    code, err = run_cli(*args, "--protect", tmp_path / "mask.png", "--mesh-out",
                        tmp_path / "p.json")
    assert code == 0, err
    code, err = run_cli(*args, "--mesh-out", tmp_path / "n.json")
    assert code == 0, err
    region = lambda c: c[:, 0] > 350  # noqa: E731
    protected = _aspect_distortion(tmp_path / "p.json", region)
    unprotected = _aspect_distortion(tmp_path / "n.json", region)
    assert protected < 0.5 * unprotected


def test_rgba_keeps_alpha_and_modes_convert(tmp_path):
    rgba = np.zeros((64, 80, 4), np.uint8)
    rgba[..., 0] = 255
    rgba[..., 3] = np.linspace(0, 255, 80).astype(np.uint8)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    code, err = run_cli("resize", tmp_path / "a.png", "-o", tmp_path / "o.png", "--width", 40,
                        "--cell", 8)
    assert code == 0, err
    out = Image.open(tmp_path / "o.png")
    assert out.mode == "RGBA" and out.size == (40, 64)
    alpha = np.asarray(out)[..., 3]
    assert alpha[:, 0].mean() < 40 and alpha[:, -1].mean() > 215
    grey = (np.arange(64 * 80).reshape(64, 80) % 256).astype(np.uint8)
    Image.fromarray(grey, "L").save(tmp_path / "g.png")
    Image.fromarray(grey, "L").convert("P").save(tmp_path / "p.png")
    Image.fromarray(grey.astype("<u2") * 257).save(tmp_path / "i16.png")
    for name in ("g.png", "p.png", "i16.png"):
        code, err = run_cli("resize", tmp_path / name, "-o", tmp_path / "o2.png", "--width", 50,
                            "--cell", 8)
        assert code == 0, (name, err)
        assert Image.open(tmp_path / "o2.png").size == (50, 64)


def test_bad_inputs_give_one_line_errors(tmp_path):
    out = tmp_path / "o.png"
    (tmp_path / "corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 20)
    (tmp_path / "text.png").write_text("not an image")
    Image.new("RGB", (10, 10)).save(tmp_path / "small_mask.png")
    cases = [
        (("resize", tmp_path / "missing.png", "-o", out, "--width", 10), ("no such file",)),
        (("resize", tmp_path / "corrupt.png", "-o", out, "--width", 10), ("cannot read",)),
        (("resize", tmp_path / "text.png", "-o", out, "--width", 10), ("not an image",)),
        (("resize", SAMPLE, "-o", out, "--width", 0), ("positive",)),
        (("resize", SAMPLE, "-o", out, "--size=-5x100"), ("positive",)),
        (("resize", SAMPLE, "-o", out, "--size", "100000x100"), ("too large",)),
        (("resize", SAMPLE, "-o", out, "--size", "axb"), ("expected wxh",)),
        (("resize", SAMPLE, "-o", out, "--width", 200, "--cell", 400), ("at least 2x2",)),
        (("resize", SAMPLE, "-o", out, "--width", 200, "--protect", tmp_path / "small_mask.png"),
         ("must match",)),
        (("resize", SAMPLE, "-o", tmp_path / "nofolder" / "o.png", "--width", 200),
         ("does not exist",)),
        (("resize", SAMPLE, "-o", tmp_path / "o.gif", "--width", 200), ("unknown image type",)),
        (("resize", SAMPLE, "-o", out), ("required",)),
        (("resize", SAMPLE, "-o", out, "--width", 200, "--gamma", "nan"), ("finite",)),
    ]
    for args, words in cases:
        code, err = run_cli(*args)
        one_line_error(code, err, *words)
    assert not out.exists()


def test_decompression_bomb_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)
    code, err = run_cli("resize", SAMPLE, "-o", tmp_path / "o.png", "--width", 100)
    one_line_error(code, err, "too large", "decompression")


def test_existing_output_is_never_half_written(tmp_path, monkeypatch):
    out = tmp_path / "o.png"
    out.write_bytes(b"previous contents")

    def failing_save(self, fp, *a, **k):
        with open(fp, "wb") as fh:
            fh.write(b"partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Image.Image, "save", failing_save)
    code, err = run_cli("resize", SAMPLE, "-o", out, "--width", 300)
    one_line_error(code, err, "no space left")
    assert out.read_bytes() == b"previous contents"
    assert [p.name for p in tmp_path.iterdir()] == ["o.png"]


def test_outputs_get_ordinary_permissions(tmp_path):
    out = tmp_path / "out.png"
    code, err = run_cli("resize", ROOT / "assets" / "chelsea.png", "-o", out, "--width", "200")
    assert code == 0, err
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_the_shared_parser_keeps_nothing_from_an_earlier_run():
    """The command line's parser is built once per process: a run's options are not the
    next run's, which parses as a freshly built parser does."""
    from ebd.cli import build_parser

    parser = build_parser()
    assert build_parser() is parser
    parser.parse_args(["resize", "a.png", "-o", "b.png", "--width", "900", "--cell", "8"])
    parser.parse_args(["deform", "p.ebd.json", "-o", "b.png", "--method", "arap",
                       "--background", "original", "--mesh-out", "m.json"])
    for args in (["resize", "a.png", "-o", "c.png", "--height", "300"],
                 ["deform", "p.ebd.json", "-o", "c.png"]):
        assert vars(parser.parse_args(args)) == vars(build_parser.__wrapped__().parse_args(args))
