"""The comparison baselines: seam carving, Optimized Scale-and-Stretch, ``ebd compare``."""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ebd.jobs import compare
from ebd.solver.local_global import StopCriterion
from ebd.solver.oss import OSSSolver
from ebd.solver.resize import build_resize_solver
from ebd.solver.saliency import saliency_map

from .conftest import ROOT, run_cli


@pytest.fixture(scope="module")
def small_cat(tmp_path_factory):
    """A small photograph, so that seam carving stays quick."""
    path = tmp_path_factory.mktemp("img") / "cat.png"
    Image.open(ROOT / "assets" / "chelsea.png").convert("RGB").resize((150, 100)).save(path)
    return path


@pytest.mark.parametrize("method", ["seam", "oss"])
def test_baselines_give_the_requested_size(small_cat, tmp_path, method):
    out = tmp_path / "out.png"
    code, err = run_cli("resize", small_cat, "-o", out, "--size", "210x80", "--method", method,
                        "--report", tmp_path / "r.json")
    assert code == 0, err
    assert Image.open(out).size == (210, 80)


def test_seam_carving_is_imported_under_a_lock_it_does_without(small_cat, tmp_path):
    """The lock its first import (a compile) is taken under, when it is a FIFO: no hang,
    no error, the picture all the same."""
    import os

    lock = Path(os.environ["XDG_CACHE_HOME"]) / "ebd" / "compile.lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    lock.unlink(missing_ok=True)
    os.mkfifo(lock)
    try:
        code, err = run_cli("resize", small_cat, "-o", tmp_path / "o.png", "--width", "100",
                            "--method", "seam")
    finally:
        lock.unlink()
    assert code == 0, err
    assert Image.open(tmp_path / "o.png").size == (100, 100)


def test_seam_has_no_mesh_to_write(small_cat, tmp_path):
    code, err = run_cli("resize", small_cat, "-o", tmp_path / "o.png", "--width", "100",
                        "--method", "seam", "--mesh-out", tmp_path / "m.json")
    assert code == 2 and "no mesh" in err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def oss_solver(sample_images):
    return build_resize_solver(saliency_map(sample_images["coffee.jpg"][..., :3]), 16.0, "oss")


def test_oss_energy_never_increases_and_borders_are_exact(oss_solver):
    assert isinstance(oss_solver, OSSSolver)
    res = oss_solver.solve((1440, 400))
    e = np.array([res.initial_energy] + res.energies)
    assert np.all(np.diff(e) <= 1e-9 * e[0])
    assert res.converged and e[-1] < e[0]
    b = oss_solver.grid.border_vertices()
    f = res.vertices
    assert np.abs(f[b["left"], 0]).max() <= 1e-6 and np.abs(f[b["right"], 0] - 1440).max() <= 1e-6
    assert np.abs(f[b["top"], 1]).max() <= 1e-6 and np.abs(f[b["bottom"], 1] - 400).max() <= 1e-6


def test_oss_uniform_target_and_direct_versus_indirect(oss_solver):
    grid = oss_solver.grid
    res = oss_solver.solve((grid.width * 0.6, grid.height * 0.6))
    assert np.abs(res.vertices - grid.rest * 0.6).max() <= 1e-6
    # at the minimum (the published 0.5 px rule stops 1-2 px short of it)
    k, tight = 0.6, StopCriterion("relative", 1e-4, 16.0, 3000, 1e-7)
    direct = oss_solver.solve((grid.width * k, grid.height), stop=tight).vertices
    tall = oss_solver.solve((grid.width, grid.height / k), stop=tight).vertices
    assert np.abs(direct - tall * k).max() <= 0.5


def test_seam_carving_keeps_a_protected_region_intact(small_cat, tmp_path):
    img = np.asarray(Image.open(small_cat).convert("RGB"))
    mask = np.zeros(img.shape[:2], dtype=bool)
    y0, y1, x0, x1 = 30, 60, 60, 100
    mask[y0:y1, x0:x1] = True
    mask_path = tmp_path / "protect.png"
    Image.fromarray(mask.astype(np.uint8) * 255).save(mask_path)
    out_path = tmp_path / "out.png"
    code, err = run_cli("resize", small_cat, "-o", out_path, "--width", "90", "--method", "seam",
                        "--protect", mask_path)
    assert code == 0, err
    out = np.asarray(Image.open(out_path).convert("RGB"))
    assert out.shape == (100, 90, 3)
    shifts = set()
    for y in range(y0, y1):  # each protected row survives whole, in order
        segment = img[y, x0:x1]
        hits = [x for x in range(out.shape[1] - (x1 - x0) + 1)
                if np.array_equal(out[y, x:x + x1 - x0], segment)]
        assert hits, f"row {y} of the protected block was carved"
        shifts.add(x0 - hits[0])
    # and without protection the block is carved through
    code, _ = run_cli("resize", small_cat, "-o", tmp_path / "free.png", "--width", "90",
                      "--method", "seam")
    free = np.asarray(Image.open(tmp_path / "free.png").convert("RGB"))
    intact = sum(any(np.array_equal(free[y, x:x + x1 - x0], img[y, x0:x1])
                     for x in range(free.shape[1] - (x1 - x0) + 1)) for y in range(y0, y1))
    assert intact < y1 - y0


def picture_columns(fig: np.ndarray, top: int, height: int) -> int:
    """Runs of figure columns holding picture content in one row band."""
    band = fig[top:top + height, 150:, :3].astype(int)
    busy = (np.abs(band - 250).sum(axis=2) > 30).any(axis=0)
    return int(np.count_nonzero(busy[1:] & ~busy[:-1]) + busy[0])


def test_compare_resizing_figure_and_table(small_cat, tmp_path):
    fig_path, md, csv_path = tmp_path / "fig.png", tmp_path / "t.md", tmp_path / "t.csv"
    code, err = run_cli("compare", small_cat, small_cat, "-o", fig_path, "--table", md,
                        "--csv", csv_path, "--scale", "1.5x1")
    assert code == 0, err
    fig = np.asarray(Image.open(fig_path))
    assert fig.shape[0] == 30 + 2 * (200 + 22 + 8) + 8
    for row in range(2):
        assert picture_columns(fig, 30 + row * 230, 200) == len(compare.RESIZE_METHODS)
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert [r["method"] for r in rows[:5]] == list(compare.RESIZE_METHODS)
    assert tuple(rows[0].keys()) == compare.COLUMNS
    for r in rows:
        assert r["output"] == "225x100" and float(r["time_s"]) > 0
        if r["method"] != "seam":
            assert r["foldovers"] != "" and r["iterations"] != "" and float(r["distortion"]) >= 0
    by = {r["method"]: r for r in rows[:5]}
    assert float(by["ebd"]["distortion"]) < float(by["uniform"]["distortion"])
    text = md.read_text()
    assert text.splitlines()[0] == "| " + " | ".join(compare.COLUMNS) + " |"
    assert len(text.splitlines()) == 2 + 10


def test_compare_deformation_has_every_method(tmp_path):
    fig_path, csv_path = tmp_path / "fig.png", tmp_path / "t.csv"
    code, err = run_cli("compare", ROOT / "assets" / "rocket-bend.ebd.json", "-o", fig_path,
                        "--csv", csv_path)
    assert code == 0, err
    fig = np.asarray(Image.open(fig_path))
    assert picture_columns(fig, 30, 200) == len(compare.DEFORM_COMPARE)
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert [r["method"] for r in rows] == list(compare.DEFORM_COMPARE)
    assert all(r["foldovers"] == "0" for r in rows if r["method"] == "ebd")
    assert all(float(r["rigidity"]) >= 0 for r in rows)


def test_compare_refuses_mixed_inputs_and_unknown_methods(small_cat, tmp_path):
    code, err = run_cli("compare", small_cat, ROOT / "assets" / "rocket-bend.ebd.json",
                        "-o", tmp_path / "f.png")
    assert code == 2 and "not both" in err
    code, err = run_cli("compare", small_cat, "-o", tmp_path / "f.png", "--methods", "ebd,magic")
    assert code == 2 and "unknown resize method 'magic'" in err
    assert list(tmp_path.iterdir()) == []
