"""Sizes are bounded before any work: meshes, grids, contours, handles, pictures, seam carving."""
import json
import tracemalloc
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from PIL import Image

from ebd.solver.grid import GridError, check_grid, make_grid
from ebd.solver.limits import (
    MAX_CONTOUR_POINTS,
    MAX_GRID_VERTICES,
    MAX_HANDLES,
    MAX_OUTPUT_PIXELS,
    MAX_STEINER_POINTS,
)
from ebd.solver.resize import build_resize_solver
from ebd.solver.trimesh import (
    ContourError,
    estimate_vertices,
    triangulate,
    validate_contour,
)

from .conftest import ROOT, one_line_error, run_cli


@contextmanager
def peak_memory() -> Iterator[list[int]]:
    """The most bytes Python and numpy held at once inside the block (tracemalloc), in a
    list that holds it once the block ends: work bounded by its allocations, not by a
    clock."""
    peak: list[int] = []
    tracemalloc.start()
    try:
        yield peak
    finally:
        peak.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()


def triangle_calls(monkeypatch) -> list[str]:
    """The option strings of every call into the Triangle library, recorded."""
    import triangle

    from ebd.solver import trimesh

    calls: list[str] = []
    real = triangle.triangulate

    def spy(shape, opts=""):
        calls.append(opts)
        return real(shape, opts)

    monkeypatch.setattr(trimesh.tr, "triangulate", spy)
    return calls


def _circle(n: int, radius: float = 200.0, centre: float = 300.0) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([centre + radius * np.cos(a), centre + radius * np.sin(a)], axis=1)


@pytest.mark.parametrize("thickness", [1e-6, 1e-4])
def test_a_sliver_is_refused_at_once_with_its_numbers(thickness, monkeypatch):
    # 200 px long: the old guard passed it, then Triangle took all memory (1e-6) or
    # ran for minutes (1e-4)
    sliver = [[10, 10], [210, 10], [210, 10 + thickness], [10, 10 + thickness]]
    calls = triangle_calls(monkeypatch)
    refusal = rf"about [\d.e+]+ vertices.*at most {MAX_STEINER_POINTS}"
    with pytest.raises(ContourError, match=refusal):
        triangulate(sliver, (), 60.0)
    assert calls == []  # refused from the estimate, before Triangle runs


def test_a_thin_neck_the_estimate_misses_stops_at_the_vertex_cap(monkeypatch):
    from ebd.solver import trimesh

    cap = 30_000  # a smaller cap than the real one: the same refusal, a tenth of the work
    monkeypatch.setattr(trimesh, "MAX_STEINER_POINTS", cap)
    a = np.linspace(0.01, 2 * np.pi - 0.01, 200)
    disc = np.stack([500 + 300 * np.cos(a), 500 + 300 * np.sin(a)], axis=1)
    half = 0.15e-3
    neck = [[799.9, 500 - half], [1000, 500 - half], [1000, 500 + half], [799.9, 500 + half]]
    poly = np.vstack([disc, neck])
    assert estimate_vertices(poly, 60.0) < cap  # a fat shape with a thin part
    calls = triangle_calls(monkeypatch)
    with pytest.raises(ContourError, match=f"needs more than {cap} vertices"):
        triangulate(poly, (), 60.0)
    # one run of Triangle, told to add at most the cap of points: that bounds its work
    assert len(calls) == 1 and f"S{cap}" in calls[0]


def test_the_vertex_estimate_is_close_for_strips():
    for width in (0.1, 1.0):
        strip = np.array([[0, 0], [200, 0], [200, width], [0, width]], float)
        real = len(triangulate(strip, (), 60.0).points)
        assert 0.5 < estimate_vertices(strip, 60.0) / real < 2.0


def test_a_10000_point_contour_and_many_handles_are_quick():
    contour = _circle(10_000)
    with peak_memory() as peak:
        mesh = triangulate(contour, (), 60.0)
    assert peak[0] < 64e6  # 6.5 MB here; was 24 s and 6.3 GB for the contour alone
    every = np.arange(len(mesh.points))[:: len(mesh.points) // MAX_HANDLES][:MAX_HANDLES]
    handles = mesh.points[every]  # the most handles, each at its own vertex
    with peak_memory() as peak:
        attached = mesh.with_handles(handles)
    assert peak[0] < 64e6  # 3.2 MB here: no handles x vertices table
    assert np.array_equal(attached.handles, every)


def test_too_many_points_or_handles_are_refused_with_the_cap():
    with pytest.raises(ContourError, match=f"at most {MAX_CONTOUR_POINTS}"):
        validate_contour(_circle(MAX_CONTOUR_POINTS + 1))
    handles = np.random.default_rng(1).random((20_000, 2)) * 100 + 250  # ran out of memory
    with pytest.raises(ContourError, match=f"20000 handles; at most {MAX_HANDLES}"):
        triangulate(_circle(100), handles, 60.0)


def test_contour_checks_still_find_self_contact_and_repeats():
    square = [[0, 0], [10, 0], [10, 10], [0, 10]]
    assert validate_contour(square).shape == (4, 2)
    with pytest.raises(ContourError, match="intersects itself"):
        validate_contour([[0, 0], [10, 0], [0, 10], [12, 14]])  # a bow tie
    with pytest.raises(ContourError, match="intersects itself"):  # its signed areas cancel
        validate_contour([[0, 0], [10, 10], [10, 0], [0, 10]])  # a symmetric bow tie
    with pytest.raises(ContourError, match="encloses no area"):
        validate_contour([[0, 0], [10, 0], [20, 0], [5, 0]])  # on one line, doubling back
    with pytest.raises(ContourError, match="intersects itself"):
        validate_contour([[0, 0], [20, 0], [20, 20], [10, 0], [0, 20]])  # touches an edge
    with pytest.raises(ContourError, match="repeats a point"):
        validate_contour([[0, 0], [20, 0], [10, 10], [20, 20], [0, 20], [10, 10]])
    with pytest.raises(ContourError, match="intersects itself"):
        validate_contour([[0, 0], [20, 0], [10, 0], [10, 10]])  # doubles back on an edge


def test_duplicate_handles_among_many_share_their_vertex():
    handles = [[250 + i % 30, 250 + i // 30] for i in range(900)] + [[251, 250]]
    mesh = triangulate(_circle(100), handles, 60.0)
    assert mesh.handles[1] == mesh.handles[900]


# 0.1 and 1e-300 grew past 4.9 GB; 5e-324 (found by tests/test_fuzz.py) was an OverflowError
@pytest.mark.parametrize("cell", [0.1, 1e-300, 5e-324])
def test_a_tiny_cell_is_refused_before_the_grid_is_built(cell):
    with pytest.raises(GridError, match=f"at most {MAX_GRID_VERTICES} vertices"):
        check_grid(640, 427, cell)
    saliency = np.zeros((427, 640))
    with peak_memory() as peak, pytest.raises(GridError):
        build_resize_solver(saliency, cell)
    assert peak[0] < 1e6  # refused before any array of the grid's size


@pytest.mark.parametrize("size,cell", [((2, 2), 2.0), ((640, 427), 300.0)])
def test_a_cell_too_big_for_the_image_is_refused_clearly(size, cell):
    with pytest.raises(GridError, match="at least 2x2 are needed"):
        make_grid(*size, cell)
    assert min(check_grid(*size, min(size) / 2)) == 2


def test_the_largest_suggested_cell_works_on_a_tiny_image(tmp_path):
    Image.fromarray(np.random.default_rng(2).integers(0, 255, (2, 2, 3), np.uint8)).save(
        tmp_path / "tiny.png")
    code, err = run_cli("resize", tmp_path / "tiny.png", "-o", tmp_path / "o.png", "--width",
                        "3", "--cell", "1")
    assert code == 0, err
    assert Image.open(tmp_path / "o.png").size == (3, 2)


@pytest.mark.parametrize("cell,words", [("0.1", ("at most 500000 vertices",)),
                                        ("1e-300", ("at most 500000 vertices",)),
                                        ("300", ("at least 2x2", "640x427")),
                                        ("2", ("at least 2x2", "2x2 image"))])
def test_resize_cell_errors_are_one_line(tmp_path, cell, words):
    image = tmp_path / "in.png"
    side = (2, 2) if cell == "2" else (427, 640)
    Image.fromarray(np.full((*side, 3), 128, np.uint8)).save(image)
    code, err = run_cli("resize", image, "-o", tmp_path / "o.png", "--width", "5", "--cell", cell)
    one_line_error(code, err, *words)
    assert not (tmp_path / "o.png").exists()


def test_a_sliver_project_gives_one_line(tmp_path):
    Image.new("RGB", (300, 100), "grey").save(tmp_path / "img.png")
    doc = {"image": "img.png", "contour": [[10, 10], [210, 10], [210, 10.000001], [10, 10.000001]]}
    (tmp_path / "p.ebd.json").write_text(json.dumps(doc))
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "o.png")
    one_line_error(code, err, "vertices", f"at most {MAX_STEINER_POINTS}")


def _sample_like_project(tmp_path: Path, size: tuple[int, int] = (640, 427)) -> Path:
    """A project over a grey image of ``size``, with the sample's rocket contour and handles."""
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    Image.new("RGB", size, "grey").save(tmp_path / "img.png")
    doc["image"] = "img.png"
    path = tmp_path / "p.ebd.json"
    path.write_text(json.dumps(doc))
    return path


def test_animate_at_a_size_past_the_limits_is_refused_in_one_line(tmp_path, monkeypatch):
    # ended in moderngl's "framebuffer not complete"
    from ebd.jobs import animating

    project = _sample_like_project(tmp_path)
    solved = []
    monkeypatch.setattr(animating, "write_frames", lambda *a, **k: solved.append(a))
    code, err = run_cli("animate", project, "-o", tmp_path / "a.gif", "--size", "16384x10932")
    one_line_error(code, err, "the frame is 16384x10932", f"at most {MAX_OUTPUT_PIXELS}")
    assert solved == []  # refused before any frame is solved or drawn
    assert not (tmp_path / "a.gif").exists()


def test_deform_on_an_image_wider_than_the_renderer_is_refused(tmp_path):
    from ebd.render.platform import headless_max_side

    width = headless_max_side() + 616  # 17,000 px here
    Image.new("RGB", (width, 20), "grey").save(tmp_path / "wide.png")
    doc = {"image": "wide.png", "contour": [[10, 2], [16_000, 2], [16_000, 18], [10, 18]]}
    (tmp_path / "p.ebd.json").write_text(json.dumps(doc))
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "o.png")
    one_line_error(code, err, f"the image is {width}x20 px", "at most")
    assert not (tmp_path / "o.png").exists()


def test_resize_to_more_pixels_than_ebd_reads_is_refused_before_any_work(tmp_path):
    # took 87 s and 3.8 GB, then wrote a PNG that ebd itself refused to read
    Image.new("RGB", (64, 64), "grey").save(tmp_path / "in.png")
    with peak_memory() as peak:
        code, err = run_cli("resize", tmp_path / "in.png", "-o", tmp_path / "o.png", "--size",
                            "16384x16384")
    one_line_error(code, err, "the output is 16384x16384 = 268435456 pixels",
                   f"at most {MAX_OUTPUT_PIXELS}")
    assert peak[0] < 16e6  # the output alone would be 1 GB
    assert not (tmp_path / "o.png").exists()


def test_the_output_cap_is_what_the_loader_reads():
    assert MAX_OUTPUT_PIXELS <= Image.MAX_IMAGE_PIXELS


def test_a_framebuffer_the_driver_refuses_is_a_user_error(gl_context, monkeypatch):
    import moderngl

    from ebd.errors import UserError
    from ebd.render.renderer import MeshRenderer

    renderer = MeshRenderer(gl_context)
    renderer.set_image(np.zeros((8, 8, 4), np.uint8))
    renderer.set_mesh(np.array([[0, 0], [8, 0], [0, 8]], float), np.array([[0, 1, 2]]))

    def refuse(*args, **kwargs):
        raise moderngl.Error("framebuffer not complete\nmore detail")

    monkeypatch.setattr(type(gl_context), "framebuffer", refuse)
    with pytest.raises(UserError, match=r"cannot make a 9x9 picture \(4 samples\): "
                                        r"framebuffer not complete$"):
        renderer.render((9, 9), samples=4)
    monkeypatch.undo()
    assert renderer.render((9, 9), samples=4).shape == (9, 9, 4)  # nothing half-made is kept


@pytest.mark.parametrize("flag,value,words", [("--gamma", "1e308", "gamma must be from 1 to 100"),
                                              ("--beta", "1e308", "beta must be from 0 to 10000")])
def test_huge_gamma_or_beta_is_refused_before_it_overflows(tmp_path, flag, value, words):
    # found by tests/test_fuzz.py: numpy overflow warnings in the local step, then exit 0
    Image.new("RGB", (64, 48), "grey").save(tmp_path / "in.png")
    code, err = run_cli("resize", tmp_path / "in.png", "-o", tmp_path / "o.png", "--width",
                        "100", flag, value)
    one_line_error(code, err, words)


def test_seam_carving_past_its_work_cap_is_refused_at_once(tmp_path):
    # found by tests/test_fuzz.py: 64x48 to 426x3641 ran for 90 s
    Image.new("RGB", (64, 48), "grey").save(tmp_path / "in.png")
    with peak_memory() as peak:
        code, err = run_cli("resize", tmp_path / "in.png", "-o", tmp_path / "o.png", "--size",
                            "1000x10000", "--method", "seam")
    one_line_error(code, err, "moves 10888 seams over up to 10000000 pixels", "at most 2e+10")
    assert peak[0] < 16e6  # the output alone would be 40 MB


def test_an_error_naming_a_file_with_a_newline_stays_on_one_line(tmp_path):
    # found by tests/test_fuzz.py: a project whose image is "\r" printed two lines
    Image.new("RGB", (64, 48), "grey").save(tmp_path / "img.png")
    doc = {"image": "bad\nname\u2028.png", "contour": [[1, 1], [60, 1], [60, 40]]}
    (tmp_path / "p.ebd.json").write_text(json.dumps(doc))
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "o.png")
    line = one_line_error(code, err, "no such file")
    assert "bad\\nname\\u2028.png" in line


@pytest.mark.parametrize("rest", [(0.0, 1e200), (1e300, 1e300), (-1e10, 5.0)])
def test_a_handle_rest_far_away_is_outside_the_contour(rest):
    # found by tests/test_fuzz.py: (0, 1e200) gave the nearest-edge search an infinite
    # distance and a garbage index (IndexError), and a neighbour of it crashed Triangle
    with pytest.raises(ContourError, match="handle 2 at .* lies outside the contour"):
        triangulate(_circle(50), [(300, 300), rest], 60.0)


def test_a_contour_beyond_the_coordinate_cap_is_refused():
    with pytest.raises(ContourError, match="beyond 1e\\+09 px"):
        validate_contour([[0, 0], [1e200, 0], [0, 1e200]])


def test_subnormal_coordinates_do_not_crash_triangle():
    # found by fuzzing triangulate in child processes: Triangle's quality refinement died of a
    # segmentation fault on the first contour, which doubles back along x = 0 though its
    # 5e-324 (subnormal) hid that from the old checks; run in a child in case it comes back
    import subprocess
    import sys

    code = ("from solver.trimesh import ContourError, triangulate\n"
            "for c in ([(355.6185436795507, 300.0), (0.0, 57.531376958410625), (5e-324, 640.0),"
            " (5e-324, 299.99967328178565)], [(5e-324, 0), (100, 0), (100, 80), (0, 80)]):\n"
            "    try:\n"
            "        print(len(triangulate(c, c, 1e300).points))\n"
            "    except ContourError as exc:\n"
            "        print(exc)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == "the contour intersects itself"
    assert int(done.stdout.splitlines()[1]) >= 4


def test_a_mesh_the_machine_cannot_factor_is_refused_in_one_line(tmp_path, monkeypatch):
    """The memory a mesh needs is estimated from its contour and density before anything is
    made, and compared with what the machine has free (here pretended to be 64 MB)."""
    import ebd.model.prepare

    monkeypatch.setattr(ebd.model.prepare, "available_memory", lambda: 64 * 2 ** 20)
    Image.new("RGB", (800, 600), "grey").save(tmp_path / "im.png")
    project = tmp_path / "p.ebd.json"
    project.write_text(json.dumps({"image": "im.png", "contour": [[10, 10], [790, 10],
                                                                  [790, 590], [10, 590]],
                                   "mesh": {"max_area": 2.0}}))
    code, err = run_cli("deform", project, "-o", tmp_path / "o.png")
    line = one_line_error(code, err, "vertices", "GB to factor", "larger maximum area")
    assert "0.1 GB free" in line
    assert not (tmp_path / "o.png").exists()
    project.write_text(json.dumps({"image": "im.png", "contour": [[10, 10], [790, 10],
                                                                  [790, 590], [10, 590]],
                                   "mesh": {"max_area": 400.0}}))
    assert run_cli("deform", project, "-o", tmp_path / "o.png")[0] == 0


def test_a_100_megapixel_image_is_refused_before_it_is_decoded(tmp_path, monkeypatch):
    """11648x8736 (a 100-megapixel camera's) is over the largest image ebd reads and
    writes (Pillow's decompression-bomb limit, MAX_OUTPUT_PIXELS): one line, from the
    file's header, without decoding a pixel."""
    Image.new("1", (11648, 8736)).save(tmp_path / "big.png")
    (tmp_path / "p.ebd.json").write_text(json.dumps(
        {"image": "big.png", "contour": [[10, 10], [900, 10], [900, 900]]}))

    def decode(*args, **kwargs):
        raise AssertionError("pixels were decoded")

    monkeypatch.setattr(Image.Image, "load", decode)
    for args in (("resize", tmp_path / "big.png", "-o", tmp_path / "o.jpg", "--width", "9000"),
                 ("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "o.jpg")):
        code, err = run_cli(*args)
        one_line_error(code, err, "too large", f"{Image.MAX_IMAGE_PIXELS} pixels")
    assert not (tmp_path / "o.jpg").exists()


def test_a_job_bigger_than_the_available_memory_is_refused_before_loading(tmp_path,
                                                                          monkeypatch):
    """The peak memory is estimated from the sizes in the header (limits.py's measured
    bytes a pixel) and compared with what the machine has available."""
    from ebd.io import files
    from ebd.jobs import deforming
    from ebd.render import platform

    Image.new("RGB", (600, 400), "grey").save(tmp_path / "in.png")
    (tmp_path / "p.ebd.json").write_text(json.dumps(
        {"image": "in.png", "contour": [[10, 10], [500, 10], [300, 300]]}))
    for module in (files, deforming):
        monkeypatch.setattr(module, "load_image", lambda *a: pytest.fail("the image was loaded"))
    assert platform.memory_needed((600, 400), (9000, 400)) > platform.memory_needed(
        (600, 400), (600, 400)) > platform.memory_needed((60, 40), (60, 40))
    monkeypatch.setattr(platform, "available_memory", lambda: 100_000_000)
    code, err = run_cli("resize", tmp_path / "in.png", "-o", tmp_path / "o.png", "--width", "9000")
    one_line_error(code, err, "resizing 600x400 to 9000x400 needs about",
                   "GB of memory and")
    code, err = run_cli("deform", tmp_path / "p.ebd.json", "-o", tmp_path / "o.png")
    one_line_error(code, err, "deforming in.png (600x400) needs about")
    assert not (tmp_path / "o.png").exists()
