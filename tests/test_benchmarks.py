"""The scaling benchmark runs end to end at its smallest size (no timings are checked)."""
from __future__ import annotations

import importlib.util

import pytest

ARGS = ["--sizes", "1k", "--repeats", "1", "--steps", "2"]


@pytest.fixture
def bench():
    from benchmarks import bench_scaling
    return bench_scaling


def row_cells(out: str, label: str) -> list[str]:
    [line] = [line for line in out.splitlines() if line.startswith(f"| {label} |")]
    return [cell.strip() for cell in line.strip("|").split("|")]


def check_ebd_columns(cells: list[str]) -> None:
    vertices, triangles = int(cells[1]), int(cells[2])
    assert 800 <= vertices <= 1200 and vertices < triangles < 2 * vertices
    w, h = map(int, cells[3].split("x"))
    assert abs(w / h - 1.5) < 0.01  # the photograph, scaled with the cup
    precompute, iteration, drag, render, peak = (float(cells[i]) for i in (4, 5, 6, 8, 9))
    settle, settle_iterations = cells[7].split()
    assert min(precompute, iteration, drag, float(settle), render, peak) > 0
    assert int(settle_iterations.strip("()")) > 0
    over_import, before_render = cells[10].split()
    assert 0 <= float(before_render.strip("()")) <= float(over_import) < peak


def test_smallest_size_with_libigl_when_installed(bench, capsys):
    assert bench.main(ARGS) == 0
    out = capsys.readouterr().out
    cells = row_cells(out, "1k")
    assert len(cells) == 15
    check_ebd_columns(cells)
    if importlib.util.find_spec("igl") is None:
        assert bench.INSTALL_LIBIGL in out and cells[11:] == ["-"] * 4
    else:
        assert bench.INSTALL_LIBIGL not in out
        assert all(float(c) > 0 for c in cells[11:])
    assert bench.GOAL in out


def test_without_libigl_it_says_how_to_install_it_and_keeps_ebd_columns(bench, monkeypatch,
                                                                      capsys):
    monkeypatch.setattr(bench, "libigl_installed", lambda: False)
    assert bench.main(ARGS) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == bench.INSTALL_LIBIGL
    cells = row_cells(out, "1k")
    check_ebd_columns(cells)
    assert cells[11:] == ["-"] * 4
