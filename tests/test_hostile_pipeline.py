"""The new pipelines attacked: hostile Photoshop files and projects, outputs that would
replace the inputs, export names a reader cannot follow, scenes with holes in the mesh
exports, and ``ebd compare`` of layered and alpha-traced projects. Each refusal is one
line with exit code 2 and leaves every file as it was."""
from __future__ import annotations

import csv
import io
import json
import struct
import zipfile
from collections import Counter
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd import defaults
from ebd.errors import UserError
from ebd.jobs import compare, deforming
from ebd.project.document import load_project

from .conftest import ROOT, one_line_error, run_cli
from .test_mesh_exports import read_gltf, validate
from .test_psd import (
    H,
    W,
    background_pixels,
    ball_layer,
    box_layer,
    layered_doc,
    make_psd,
    write_project,
)


def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` by its relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture
def layered(tmp_path) -> Path:
    """The two-layer Photoshop file of tests/test_psd.py and its project beside it."""
    make_psd(tmp_path / "art.psd")
    return write_project(tmp_path, layered_doc())


# --- Photoshop headers: what the header says decides, in one line -----------------------

def with_header(path: Path, **fields) -> Path:
    """``path``'s file with header fields (``mode``, ``depth`` at their offsets) set."""
    raw = bytearray(path.read_bytes())
    offsets = {"mode": 24, "depth": 22}
    for name, value in fields.items():
        struct.pack_into(">H", raw, offsets[name], value)
    path.write_bytes(bytes(raw))
    return path


@pytest.mark.parametrize("fields, words", [
    ({"mode": 0, "depth": 1}, ("a bitmap", "RGB")),
    ({"mode": 2}, ("an indexed", "RGB")),
    ({"mode": 7}, ("a multichannel",)),
    ({"mode": 8}, ("a duotone",)),
    ({"mode": 9}, ("a Lab",)),
    ({"depth": 32}, ("32 bits",)),
])
def test_photoshop_modes_ebd_does_not_read_are_named(tmp_path, layered, fields, words):
    with_header(tmp_path / "art.psd", **fields)
    before = listing(tmp_path)
    one_line_error(*run_cli("deform", layered, "-o", tmp_path / "out.ora"), *words)
    assert listing(tmp_path) == before


# --- outputs never replace the inputs ----------------------------------------------------

@pytest.mark.parametrize("args", [
    ("deform", "{project}", "-o", "out.ora", "--mesh-out", "art.psd"),
    ("deform", "{project}", "-o", "out.png", "--report", "{project}"),
    ("deform", "{project}", "-o", "out.glb", "--mesh-out", "{project}"),
    ("animate", "{project}", "-o", "out.gif", "--mesh-out", "art.psd"),
    ("animate", "{project}", "-o", "out.glb", "--mesh-out", "{project}"),
])
def test_no_output_replaces_the_project_or_its_image(tmp_path, layered, args):
    before = listing(tmp_path)
    argv = [str(tmp_path / a.format(project=layered.name)) if i > 1 and not a.startswith("-")
            else a.format(project=layered) for i, a in enumerate(args)]
    one_line_error(*run_cli(*argv), "same file")
    assert listing(tmp_path) == before


def test_a_picture_never_replaces_the_image_it_deforms(tmp_path):
    image = tmp_path / "rocket.jpg"
    image.write_bytes((ROOT / "assets" / "rocket.jpg").read_bytes())
    doc = json.loads((ROOT / "assets" / "rocket-bend.ebd.json").read_text())
    project = write_project(tmp_path, doc, "bend.ebd.json")
    before = listing(tmp_path)
    for out in ("rocket.jpg", "bend.ebd.json"):
        one_line_error(*run_cli("deform", project, "-o", tmp_path / out))
    assert listing(tmp_path) == before


# --- Spine names an atlas reader cannot follow -------------------------------------------

@pytest.mark.parametrize("name", ["a\nb.spine.json", " lead.spine.json", "tab\t.spine.json"])
def test_spine_exports_refuse_names_the_atlas_cannot_hold(tmp_path, layered, name):
    """Spine's atlas reader takes a page's name from its own line, trimmed: a name with a
    line break or other control character, or that starts with a space, names no file."""
    before = listing(tmp_path)
    one_line_error(*run_cli("deform", layered, "-o", tmp_path / name), "atlas")
    assert listing(tmp_path) == before


def test_spine_and_gltf_take_other_odd_names(tmp_path, layered):
    for name in ("a b#%20?.gltf", "trailing .spine.json", "ünï.spine.json"):
        code, err = run_cli("deform", layered, "-o", tmp_path / name)
        assert code == 0, err
    doc, blob = read_gltf(tmp_path / "a b#%20?.gltf")
    assert doc["buffers"][0]["uri"] == "a%20b%23%2520%3F.bin" and len(blob)
    atlas = (tmp_path / "ünï.atlas").read_text(encoding="utf-8")
    assert atlas.splitlines()[0].strip() == "ünï.spine.png"
    assert (tmp_path / "ünï.spine.png").is_file()


# --- hostile layer names into OpenRaster -------------------------------------------------

def named_layers_psd(path: Path, names: tuple[str, str]) -> Path:
    from psd_tools import PSDImage
    from psd_tools.api.layers import PixelLayer

    psd = PSDImage.new("RGBA", (W, H), color=0)
    PixelLayer.frompil(Image.fromarray(background_pixels(), "RGBA"), psd, "background")
    PixelLayer.frompil(ball_layer(), psd, names[0], top=30, left=20)
    PixelLayer.frompil(box_layer(), psd, names[1], top=25, left=95)
    psd.save(path)
    return path


def test_layer_names_with_separators_and_controls_stay_names(tmp_path):
    names = ("../../etc/passwd", "x" * 200 + "\n\x07/\\")
    named_layers_psd(tmp_path / "art.psd", names)
    doc = layered_doc()
    for obj, name in zip(doc["objects"], names):
        obj["layer"] = name
    project = write_project(tmp_path, doc)
    code, err = run_cli("deform", project, "-o", tmp_path / "out.ora")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["art.psd", "layers.ebd.json",
                                                         "out.ora"]
    with zipfile.ZipFile(tmp_path / "out.ora") as z:
        entries = z.namelist()
        stack = ElementTree.fromstring(z.read("stack.xml")).find("stack")
    assert all(e.startswith(("data/layer", "Thumbnails/")) or e in (
        "mimetype", "stack.xml", "mergedimage.png") for e in entries), entries
    written = [el.get("name") for el in stack]
    assert names[0] in written
    # XML cannot hold the bell: the name is written with its control characters escaped
    assert "x" * 200 + "\\n\\x07/\\" in written
    # the project keeps the names as they are, and loads again
    again = load_project(project)
    assert [o.layer for o in again.objects] == list(names)


# --- project fields of the wrong type ----------------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=12) | st.sampled_from(defaults.FILLS),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                              max_size=3), max_leaves=6)


@settings(max_examples=60)
@given(field=st.sampled_from(["fill", "layer"]), value=json_values)
def test_fill_and_layer_of_any_json_value_load_or_are_one_line(tmp_path_factory, field, value):
    folder = tmp_path_factory.mktemp("field")
    doc = layered_doc()
    if field == "fill":
        doc["fill"] = value
    else:
        doc["objects"][0]["layer"] = value
    path = write_project(folder, doc)
    try:
        project = load_project(path)
    except UserError as exc:
        assert "\n" not in str(exc)
        good = value in defaults.FILLS if field == "fill" else (
            isinstance(value, str) and value and value != "box")
        assert not good, exc
        return
    if field == "fill":
        assert project.fill == value in defaults.FILLS
    else:
        assert project.objects[0].layer == value and isinstance(value, str)


# --- scenes with holes in the mesh exports -----------------------------------------------

def square(x0: float, y0: float, side: float) -> list[list[float]]:
    return [[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side]]


def holes_project(folder: Path) -> Path:
    """Two squares of the rocket photograph with holes (one and two), both moving."""
    doc = {"image": str(ROOT / "assets" / "rocket.jpg"),
           "animation": {"fps": 12, "frames": 3, "interpolation": "linear"},
           "objects": [
               {"contour": square(100, 100, 120), "holes": [square(140, 140, 40)],
                "mesh": {"max_area": 80},
                "handles": [{"rest": [110, 110]}, {"rest": [210, 210]}],
                "keyframes": [{"frame": 0, "targets": [[110, 110], [210, 210]]},
                              {"frame": 2, "targets": [[110, 110], [235, 200]]}]},
               {"contour": square(300, 100, 120),
                "holes": [square(320, 120, 30), square(370, 170, 30)],
                "mesh": {"max_area": 80},
                "handles": [{"rest": [305, 105]}, {"rest": [415, 215]}],
                "keyframes": [{"frame": 0, "targets": [[305, 105], [415, 215]]},
                              {"frame": 2, "targets": [[305, 105], [430, 230]]}]}]}
    return write_project(folder, doc, "holes.ebd.json")


def test_spine_hull_is_the_outer_boundary_of_a_mesh_with_holes(tmp_path):
    code, err = run_cli("animate", holes_project(tmp_path), "-o", tmp_path / "h.spine.json",
                        "--allow-outside")
    assert code == 0, err
    skeleton = json.loads((tmp_path / "h.spine.json").read_text())
    for slot, holes in zip(skeleton["slots"], (1, 2)):
        mesh = skeleton["skins"][0]["attachments"][slot["name"]][slot["name"]]
        triangles = np.array(mesh["triangles"]).reshape(-1, 3)
        points = np.array(mesh["vertices"]).reshape(-1, 2)
        edges = Counter(tuple(sorted(e)) for t in triangles.tolist()
                        for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])))
        boundary = {e for e, n in edges.items() if n == 1}
        hull = mesh["hull"]
        # the first `hull` vertices walk the boundary edge by edge, around the square
        assert all(tuple(sorted((i, (i + 1) % hull))) in boundary for i in range(hull))
        x, y = points[:hull, 0], points[:hull, 1]
        area = abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))) / 2
        assert area == pytest.approx(120 * 120, rel=1e-6)
        # every other boundary edge is a hole's, among the vertices after the hull
        inner = boundary - {tuple(sorted((i, (i + 1) % hull))) for i in range(hull)}
        assert inner and min(min(e) for e in inner) >= hull
        assert len({v for e in inner for v in e}) == len(inner)  # closed loops
        assert holes == _loops(inner)


def _loops(edges: set[tuple[int, int]]) -> int:
    """How many closed loops the undirected ``edges`` form."""
    neighbours: dict[int, set[int]] = {}
    for a, b in edges:
        neighbours.setdefault(a, set()).add(b)
        neighbours.setdefault(b, set()).add(a)
    seen, loops = set(), 0
    for start in neighbours:
        if start in seen:
            continue
        loops += 1
        todo = [start]
        while todo:
            v = todo.pop()
            if v not in seen:
                seen.add(v)
                todo += neighbours[v] - seen
    return loops


@pytest.mark.parametrize("name", ["h.glb", "h.gltf"])
def test_gltf_of_objects_with_holes_passes_the_khronos_validator(tmp_path, name):
    code, err = run_cli("animate", holes_project(tmp_path), "-o", tmp_path / name,
                        "--allow-outside")
    assert code == 0, err
    doc, _ = read_gltf(tmp_path / name)
    assert len(doc["nodes"]) == 2
    issues = validate(tmp_path / name)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]


# --- ebd compare of layered and alpha-traced projects ------------------------------------

def test_compare_reads_a_layered_project(tmp_path, layered):
    code, err = run_cli("compare", layered, "-o", tmp_path / "fig.png", "--methods",
                        "lscm,ebd", "--csv", tmp_path / "t.csv")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO((tmp_path / "t.csv").read_text())))
    assert [r["method"] for r in rows] == ["lscm", "ebd"]
    # the same traced mesh as ebd deform's, over the same backdrop (the other layer)
    project = load_project(layered)
    pictures = deforming.load_traced(project)
    comp = compare.compare_deform("art", project, pictures.image, ("ebd",), pictures.backdrop)
    job = deforming.solve_project(load_project(layered))
    assert np.array_equal(comp.rest, job.mesh.points)
    assert np.array_equal(comp.background, background_pixels())
    assert np.allclose(comp.entries[0].vertices, job.result.vertices, atol=1e-6)


def test_compare_reads_a_project_traced_from_alpha(tmp_path):
    doc = {"image": str(ROOT / "assets" / "rocket-cutout.png"), "contour": "alpha",
           "mesh": {"max_area": 60},
           "handles": [{"rest": [57, 290], "target": [57, 290]},
                       {"rest": [57, 100], "target": [70, 104]}]}
    project = write_project(tmp_path, doc, "cutout.ebd.json")
    code, err = run_cli("compare", project, "-o", tmp_path / "fig.png", "--methods",
                        "ebd", "--allow-outside")
    assert code == 0, err
    assert Image.open(tmp_path / "fig.png").size[0] > 0


def test_an_export_over_symlinks_replaces_the_links_not_what_they_name(tmp_path, layered):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    for link in ("link.ora", "x.bin", "s.atlas", "l.png"):
        (tmp_path / link).symlink_to(victim.name)
    for out in ("x.gltf", "s.spine.json"):  # side files ebd did not write: refused
        one_line_error(*run_cli("deform", layered, "-o", tmp_path / out), "did not write")
    for out in ("link.ora", "x.gltf", "s.spine.json", "l.png"):
        code, err = run_cli("deform", layered, "-o", tmp_path / out, "--replace-side-files")
        assert code == 0, err
    assert victim.read_text() == "precious"
    assert not any((tmp_path / link).is_symlink() for link in ("link.ora", "x.bin", "s.atlas"))
    with zipfile.ZipFile(tmp_path / "link.ora") as z:
        assert z.read("mimetype") == b"image/openraster"
    assert Image.open(tmp_path / "l.png").size == (W, H)
