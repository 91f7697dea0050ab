"""Fuzzing with Hypothesis: hostile projects, keyframes and command-line flags.

Every command-line run must end with exit 0 and a valid output (read back with
Pillow, or imageio for MP4), or with exit 2 and exactly one line on stderr. A
traceback, a warning (numpy's included), a run past ``CASE_SECONDS``, a signal
or a change to any file but the run's own outputs is a failure. Runs are
in-process (``run_cli``), each in a fresh folder. The budget comes from the
Hypothesis profile in tests/conftest.py: "ci" by default, or
``HYPOTHESIS_PROFILE=long`` by hand. The counts of outcomes are printed at the end.

Work that is legitimate but only slow is left out of the strategies, as it tests
speed, not robustness: outputs between 4 megapixels and the pixel cap, and cells
that give grids between 100,000 vertices and the grid cap. Frame rates are not
fuzzed here (their checks belong to the writers).
"""
from __future__ import annotations

import collections
import contextlib
import copy
import json
import math
import signal
import warnings
from pathlib import Path
from typing import Any
from unittest import mock

import moderngl
import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.jobs.resizing import target_size
from ebd.project.document import load_project
from ebd.render.platform import NoOpenGL, thread_context
from ebd.solver.animation import INTERPOLATIONS, Keyframe, interpolate_targets
from ebd.solver.limits import MAX_OUTPUT_PIXELS

from .conftest import BUDGET, ROOT, run_cli

#: A run longer than this is a hang.
CASE_SECONDS = 30
SAMPLE = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
OUTCOMES: collections.Counter = collections.Counter()
DELETE = "<delete>"


class CaseTimeout(BaseException):
    """A command-line case ran past ``CASE_SECONDS`` (not an Exception: nothing may catch it)."""


@pytest.fixture(scope="module", autouse=True)
def _report_outcomes(request):
    """Print how many cases ran and how they ended."""
    yield
    plugins = request.config.pluginmanager
    reporter, capture = plugins.get_plugin("terminalreporter"), plugins.get_plugin("capturemanager")
    if reporter is not None and capture is not None and OUTCOMES:
        total = sum(OUTCOMES.values())
        parts = ", ".join(f"{k}: {v}" for k, v in sorted(OUTCOMES.items()))
        with capture.global_and_fixture_disabled():
            reporter.write_line(f"\nfuzz: {total} command-line cases ({parts})")


# --- strategies ------------------------------------------------------------------

hostile_numbers = st.one_of(
    st.sampled_from([0, -1, 1, 0.5, 1e-300, 5e-324, 1e6, 1e100, 1e200, 1e308, -1e308, 2 ** 63,
                     10 ** 30, 10 ** 400, math.nan, math.inf, -math.inf]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-10 ** 25, 10 ** 25),
    st.floats(-100, 800),  # plausible pixels, so some mutants succeed
)
wrong_types = st.one_of(st.none(), st.booleans(), st.text(max_size=4), st.builds(list),
                        st.builds(dict), st.lists(st.integers(-3, 3), max_size=3))
values = st.one_of(hostile_numbers, wrong_types)
plausible = st.tuples(st.floats(250, 400), st.floats(100, 420)).map(list)
points = st.one_of(st.lists(values, max_size=3),
                   st.tuples(hostile_numbers, hostile_numbers).map(list), plausible)
handles = st.fixed_dictionaries({"rest": points}, optional={"target": points})
index = st.integers(0, 12)
coordinate = st.integers(0, 1)
BIG = ("<10000-point contour>", "<30000-point contour>", "<20000 handles>", "<sliver>")
big_lists = st.sampled_from(BIG)


def _path(*parts) -> st.SearchStrategy[tuple]:
    return st.tuples(*[p if isinstance(p, st.SearchStrategy) else st.just(p) for p in parts])


mutations = st.one_of(
    st.tuples(_path("contour"), st.one_of(wrong_types, st.lists(points, max_size=8), big_lists)),
    st.tuples(_path("contour", index), points),
    st.tuples(_path("contour", index, coordinate), values),
    st.tuples(_path("handles"), st.one_of(wrong_types, st.lists(handles, max_size=6), big_lists)),
    st.tuples(_path("handles", index), st.one_of(wrong_types, handles, st.just(DELETE))),
    st.tuples(_path("handles", index, st.sampled_from(["rest", "target"])),
              st.one_of(points, st.just(DELETE))),
    st.tuples(_path("handles", index, st.sampled_from(["rest", "target"]), coordinate), values),
    st.tuples(_path(st.sampled_from(["mesh", "saliency", "params", "animation"])),
              st.one_of(wrong_types, st.just(DELETE))),
    st.tuples(_path("mesh", "max_area"), st.one_of(values, st.floats(0.01, 1000))),
    st.tuples(_path("saliency", "enabled"), values),
    st.tuples(_path("params", st.sampled_from(["lambda_s", "lambda_r", "eta"])),
              st.one_of(values, st.floats(0, 1))),
    st.tuples(_path("image"), st.one_of(wrong_types, st.sampled_from(
        ["", "missing.png", ".", "..", "p.ebd.json", "rocket.jpg/x", "/", "rocket.jpg\x00"]))),
    st.tuples(_path("animation", "frames"), st.one_of(values, st.integers(1, 6))),
    st.tuples(_path("animation", "interpolation"),
              st.one_of(wrong_types, st.sampled_from(INTERPOLATIONS))),
    st.tuples(_path("animation", "keyframes"), st.one_of(wrong_types, st.lists(wrong_types))),
    st.tuples(_path("animation", "keyframes", index, "frame"),
              st.one_of(values, st.integers(0, 5))),
    st.tuples(_path("animation", "keyframes", index, "targets"),
              st.one_of(wrong_types, st.lists(points, max_size=6))),
    st.tuples(_path("animation", "keyframes", index, "targets", index, coordinate), values),
    st.tuples(_path(), wrong_types),
    # plausible edits, so that some mutants get as far as a picture
    st.tuples(_path("handles", index, "target"), plausible),
    st.tuples(_path("animation", "keyframes", index, "targets", index), plausible),
    st.tuples(_path("mesh", "max_area"), st.floats(5, 500)),
)
#: Edits of the JSON text itself: deep nesting, a 5,000-digit number, truncation.
text_edits = st.one_of(st.none(), st.sampled_from(["deep", "digits"]), st.floats(0, 1))


def _big(name: str) -> Any:
    """The large lists that ``big_lists`` names, built here rather than drawn."""
    if name == "<sliver>":
        return [[300, 200], [500, 200], [500, 200.0001], [300, 200.0001]]
    if name == "<20000 handles>":
        rng = np.random.default_rng(0)
        return [{"rest": p, "target": p} for p in (rng.random((20_000, 2)) * 20 + 310).tolist()]
    n = 10_000 if name.startswith("<10000") else 30_000
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([320 + 100 * np.cos(a), 210 + 100 * np.sin(a)], axis=1).tolist()


def _mutate(doc: Any, path: tuple, value: Any) -> Any:
    """``doc`` with the value at ``path`` replaced (or deleted); a path through something
    that is no longer a container, or a list index past its end, changes nothing."""
    value = _big(value) if isinstance(value, str) and value in BIG else value
    if not path:
        return value
    node = doc
    for key in path[:-1]:
        if isinstance(node, dict) and isinstance(key, str) and key in node:
            node = node[key]
        elif isinstance(node, list) and isinstance(key, int) and node:
            node = node[key % len(node)]
        else:
            return doc
    last = path[-1]
    if isinstance(node, dict) and isinstance(last, str):
        if value == DELETE:
            node.pop(last, None)
        else:
            node[last] = value
    elif isinstance(node, list) and isinstance(last, int) and node:
        if value == DELETE:
            del node[last % len(node)]
        else:
            node[last % len(node)] = value
    return doc


def _project_text(base: dict, edits: list, text_edit) -> str:
    doc = copy.deepcopy(base)
    for path, value in edits:
        doc = _mutate(doc, path, copy.deepcopy(value))
    text = json.dumps(doc)
    if text_edit == "deep":
        text = text.replace('"mesh"', '"deep": ' + "[" * 10_000 + "]" * 10_000 + ', "mesh"', 1)
    elif text_edit == "digits":
        text = text.replace("[[", "[[1" + "0" * 5000 + ", ", 1)
    elif isinstance(text_edit, float):
        text = text[: int(len(text) * text_edit)]
    return text


def _animation_base() -> dict:
    """The sample project with its animation cut to 4 frames (three of its keyframes)."""
    doc = copy.deepcopy(SAMPLE)
    keys = doc["animation"]["keyframes"]
    doc["animation"].update(frames=4, keyframes=[dict(keys[0], frame=0), dict(keys[1], frame=2),
                                                 dict(keys[2], frame=3)])
    return doc


# --- running one case ------------------------------------------------------------------

def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file() or p.is_dir()}


def _strict_json(path: Path) -> Any:
    def refuse(name):
        raise AssertionError(f"{path.name} holds {name}")
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def _check_output(path: Path) -> None:
    """The output of a successful run is there and readable."""
    if path.suffix in (".png", ".jpg"):
        with Image.open(path) as im:
            im.load()
            assert im.width * im.height <= MAX_OUTPUT_PIXELS
    elif path.suffix == ".gif":
        with Image.open(path) as im:
            assert im.n_frames >= 1
            im.seek(im.n_frames - 1)
            im.load()
    elif path.suffix == ".mp4":
        import imageio.v2 as imageio

        with imageio.get_reader(path, "ffmpeg") as reader:
            assert reader.get_data(0).ndim == 3
    elif path.suffix == ".json":
        _strict_json(path)
    elif path.suffix in (".glb", ".gltf"):
        from .test_mesh_exports import read_gltf

        doc, blob = read_gltf(path)
        assert doc["asset"]["version"] == "2.0" and len(blob) == doc["buffers"][0]["byteLength"]
    elif path.suffix in (".bin", ".atlas"):  # beside a .gltf, a Spine skeleton
        assert path.stat().st_size > 0
    else:  # a folder of PNG frames, and the export's manifest naming them
        from ebd.exports.frames import MANIFEST

        frames = sorted(f for f in path.iterdir() if f.name != MANIFEST)
        assert frames and all(f.name.startswith("frame_") for f in frames)
        listed = json.loads((path / MANIFEST).read_text())["frames"]
        assert sorted(listed) == [f.name for f in frames]
        for f in frames:
            with Image.open(f) as im:
                im.load()


def run_case(folder: Path, args: list, outputs: list[Path]) -> int:
    """Run one command line in ``folder``; check the outcome rules; return the exit code."""
    before = _snapshot(folder)

    def timeout(signum, frame):
        raise CaseTimeout(f"ebd {' '.join(map(str, args))} ran past {CASE_SECONDS} s")

    contexts = []

    def tracked_context(*a, **k):
        contexts.append(create_context(*a, **k))
        return contexts[-1]

    create_context = moderngl.create_standalone_context
    with contextlib.suppress(NoOpenGL):  # the thread's shared one made first, so that it
        thread_context()  # is not taken for a command's own and released
    previous = signal.signal(signal.SIGALRM, timeout)
    signal.setitimer(signal.ITIMER_REAL, CASE_SECONDS)
    try:
        with warnings.catch_warnings(record=True) as caught, \
                mock.patch.object(moderngl, "create_standalone_context", tracked_context):
            warnings.simplefilter("always")
            code, err = run_cli(*args)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        for ctx in contexts:  # a command's process ends with it; in-process they would pile up
            ctx.release()
    assert not caught, f"warnings: {[str(w.message) for w in caught]}"
    after = _snapshot(folder)
    names = {str(p.relative_to(folder)) for p in outputs}
    changed = {k for k in before.keys() | after.keys() if before.get(k) != after.get(k)}
    strays = {k for k in changed if not any(k == n or k.startswith(n + "/") for n in names)}
    assert not strays, f"changed outside the outputs: {sorted(strays)}"
    OUTCOMES[f"{args[0]} exit {code}"] += 1
    if code == 0:
        for path in outputs:
            if path.exists() or path.suffix != ".json":  # a report or mesh only when asked
                _check_output(path)
        return code
    lines = err.strip().splitlines()
    assert code == 2, f"exit {code}: {err}"
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("ebd"), lines[0]
    assert not changed, f"a failed run changed {sorted(changed)}"
    return code


def _case_folder(tmp_path_factory, name: str, project: str | None = None) -> Path:
    folder = tmp_path_factory.mktemp(name)
    (folder / "rocket.jpg").write_bytes((ROOT / "assets" / "rocket.jpg").read_bytes())
    if project is not None:
        (folder / "p.ebd.json").write_text(project, encoding="utf-8")
    return folder


# --- projects ------------------------------------------------------------------

@settings(max_examples=BUDGET * 4)
@given(edits=st.lists(mutations, min_size=1, max_size=3), text_edit=text_edits,
       method=st.sampled_from(["ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls"]),
       background=st.sampled_from(["transparent", "original"]), documents=st.booleans())
@example(edits=[(("handles", 1, "target", 0), 1e100)], text_edit=None, method="ebd",
         background="transparent", documents=True)
@example(edits=[(("handles", 1, "target", 1), 1e200)], text_edit=None, method="ebd",
         background="transparent", documents=True)
@example(edits=[(("contour",), "<sliver>")], text_edit=None, method="ebd",
         background="transparent", documents=False)
@example(edits=[(("contour",), "<10000-point contour>"), (("handles",), [])], text_edit=None,
         method="ebd", background="original", documents=False)
@example(edits=[(("handles",), "<20000 handles>")], text_edit=None, method="ebd",
         background="transparent", documents=False)
@example(edits=[], text_edit="deep", method="ebd", background="transparent", documents=False)
@example(edits=[], text_edit="digits", method="ebd", background="transparent", documents=False)
@example(edits=[(("mesh", "max_area"), 1e-300)], text_edit=None, method="ebd",
         background="transparent", documents=False)
@example(edits=[(("contour", 0, 0), 10 ** 400)], text_edit=None, method="ebd",
         background="transparent", documents=False)
@example(edits=[(("params", "lambda_s"), 0.9)], text_edit=None, method="ebd",
         background="transparent", documents=False)
@example(edits=[(("handles", 1, "rest"), [0, 1e200])], text_edit=None, method="ebd",
         background="transparent", documents=False)
@example(edits=[(("image",), "\r")], text_edit=None, method="ebd", background="transparent",
         documents=False)
def test_deform_survives_hostile_projects(tmp_path_factory, edits, text_edit, method, background,
                                          documents):
    folder = _case_folder(tmp_path_factory, "deform", _project_text(SAMPLE, edits, text_edit))
    out = folder / "out.png"
    args = ["deform", folder / "p.ebd.json", "-o", out, "--method", method,
            "--background", background]
    outputs = [out]
    if documents:
        args += ["--report", folder / "r.json", "--mesh-out", folder / "m.json"]
        outputs += [folder / "r.json", folder / "m.json"]
    if run_case(folder, args, outputs) == 0 and documents:
        report = _strict_json(folder / "r.json")
        assert report["handle_error_px"] < 1e-6 or method in ("mls", "arap-imh05")


@settings(max_examples=BUDGET * 2)
@given(edits=st.lists(mutations, min_size=1, max_size=3), text_edit=text_edits,
       output=st.sampled_from(["a.gif", "frames/", "a.mp4"]),
       background=st.sampled_from(["auto", "transparent", "original"]))
@example(edits=[(("animation", "keyframes", 1, "targets", 0, 0), 1e200)], text_edit=None,
         output="frames/", background="auto")
@example(edits=[(("animation", "interpolation"), "catmull-rom"),
                (("animation", "keyframes", 2, "targets", 1, 1), 1e308)], text_edit=None,
         output="a.gif", background="auto")
def test_animate_survives_hostile_projects(tmp_path_factory, edits, text_edit, output, background):
    text = _project_text(_animation_base(), edits, text_edit)
    folder = _case_folder(tmp_path_factory, "animate", text)
    out = folder / output
    run_case(folder, ["animate", folder / "p.ebd.json", "-o", out, "--background", background],
             [folder / output.rstrip("/")])


@settings(max_examples=BUDGET * 5)
@given(edits=st.lists(mutations, min_size=1, max_size=4), text_edit=text_edits)
def test_the_project_loader_raises_only_user_errors(tmp_path_factory, edits, text_edit):
    folder = tmp_path_factory.getbasetemp() / "loader"
    folder.mkdir(exist_ok=True)
    path = folder / "p.ebd.json"
    path.write_text(_project_text(_animation_base(), edits, text_edit), encoding="utf-8")
    try:
        project = load_project(path)
    except UserError as exc:
        assert "\n" not in str(exc)
        return
    assert all(math.isfinite(v) for p in project.objects[0].contour for v in p)
    assert all(math.isfinite(v) for h in project.objects[0].handles for v in (*h.rest, *h.target))


# --- keyframes ------------------------------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=BUDGET * 5)
@given(frames=st.lists(st.integers(0, 100), min_size=1, max_size=6, unique=True),
       data=st.data(), mode=st.sampled_from(INTERPOLATIONS), at=st.floats(-10, 110))
@example(frames=[0, 10, 20], data=None, mode="catmull-rom", at=15.0)
def test_interpolation_of_finite_keys_is_finite(frames, data, mode, at):
    if data is None:  # the pinned case: keys near the largest double overflowed to infinity
        top = np.finfo(np.float64).max
        targets = [np.array([[top, -top]]), np.array([[-top, top]]), np.array([[top, -top]])]
    else:
        targets = [np.array(data.draw(st.lists(st.tuples(finite, finite), min_size=2,
                                                  max_size=2)), dtype=np.float64)
                   for _ in frames]
    keys = [Keyframe(f, t) for f, t in zip(frames, targets)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = interpolate_targets(keys, at, mode)
    assert np.isfinite(out).all()
    for f, t in zip(frames, targets):
        assert np.array_equal(interpolate_targets(keys, f, mode), t)


# --- command-line flags ------------------------------------------------------------------

number_texts = st.one_of(
    st.sampled_from(["0", "-1", "1", "2", "16", "1e-300", "1e308", "nan", "inf", "-inf", "1e400",
                     "0x10", "1_0", " 3", "\u0663", "", "abc", "-0", "5e-324"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10 ** 6, 10 ** 6).map(str),
)


def _not_just_slow(size: tuple[int, int]) -> bool:
    return not 4_000_000 < size[0] * size[1] <= MAX_OUTPUT_PIXELS


size_texts = st.one_of(
    st.sampled_from(["16384x16384", "16385x10", "0x10", "10x0", "-5x10", "axb", "10x", "x10",
                     "10x10x10", "1e3x10", "nanxnan", "16384x1", "1x1", "64X48", " 64x48",
                     "99999999999999999999x1"]),
    st.tuples(st.integers(-10, 20_000), st.integers(-10, 20_000)).filter(_not_just_slow)
    .map(lambda s: f"{s[0]}x{s[1]}"),
)
side_texts = st.one_of(number_texts, st.integers(1, 20_000).map(str))


def _not_a_slow_grid(cell: str) -> bool:
    """Cells from 0.09 to 0.6 px give 10^4 to 5x10^5 vertices on the 64x48 image: slow only."""
    try:
        return not 0.09 <= float(cell) <= 0.6
    except ValueError:
        return True


def _seam_work(size: tuple[str, str]) -> float:
    """Seams times pixels of a seam carving of the 64x48 test image, when the size parses."""
    flag, text = size
    try:
        if flag == "--size":
            w, h = target_size(64, 48, text, None, None)
        else:
            side = int(text)
            w, h = target_size(64, 48, None, side if flag == "--width" else None,
                               side if flag == "--height" else None)
    except (UserError, ValueError):  # refused before any carving
        return 0.0
    return (abs(w - 64) + abs(h - 48)) * max(w, 64) * max(h, 48)


@settings(max_examples=BUDGET * 4)
@given(size=st.one_of(st.tuples(st.just("--size"), size_texts),
                      st.tuples(st.sampled_from(["--width", "--height"]), side_texts)),
       method=st.sampled_from(["ebd", "ebd-global", "uniform", "oss", "seam", "bogus"]),
       options=st.dictionaries(
           st.sampled_from(["--cell", "--gamma", "--beta", "--max-iterations", "--solver",
                            "--amount"]),
           st.one_of(number_texts.filter(_not_a_slow_grid), st.sampled_from(["paper", "x"])),
           max_size=3),
       documents=st.booleans())
@example(size=("--width", "5"), method="ebd", options={"--cell": "2"}, documents=False)
@example(size=("--width", "5"), method="ebd", options={"--cell": "1e-300"}, documents=False)
@example(size=("--size", "16384x1"), method="ebd", options={"--cell": "5e-324"}, documents=False)
@example(size=("--size", "16384x16384"), method="ebd", options={}, documents=False)
@example(size=("--width", "20000"), method="seam", options={}, documents=False)
@example(size=("--size", "1000x10000"), method="seam", options={}, documents=False)
@example(size=("--size", "134x100"), method="seam", options={}, documents=False)
@example(size=("--width", "100"), method="ebd", options={"--gamma": "1e308", "--beta": "1e308"},
         documents=True)
def test_resize_survives_hostile_flags(tmp_path_factory, size, method, options, documents):
    if method == "seam":
        assume(_seam_work(size) <= 1e9)  # more is only slow (tests/test_bounds.py: the cap)
    folder = _case_folder(tmp_path_factory, "resize")
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (48, 64, 3), np.uint8)).save(folder / "in.png")
    if options.get("--cell") == "2":
        Image.fromarray(rng.integers(0, 255, (2, 2, 3), np.uint8)).save(folder / "in.png")
    out = folder / "out.png"
    args = ["resize", folder / "in.png", "-o", out, f"{size[0]}={size[1]}", "--method", method]
    for flag, value in options.items():
        args.append(f"{flag}={value}")
    outputs = [out]
    if documents:
        args += ["--report", folder / "r.json"]
        outputs.append(folder / "r.json")
    run_case(folder, args, outputs)


@settings(max_examples=BUDGET * 2)
@given(command=st.sampled_from(["deform", "animate"]),
       method=st.sampled_from(["ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls", "x"]),
       background=st.sampled_from(["auto", "transparent", "original", "x"]),
       size=st.one_of(st.none(), size_texts), output=st.sampled_from(["o.png", "o.jpg", "a.gif",
                                                                      "frames/", "a.mp4", "o.txt"]))
@example(command="animate", method="ebd", background="auto", size="16384x10932", output="a.gif")
def test_deform_and_animate_survive_hostile_flags(tmp_path_factory, command, method, background,
                                                  size, output):
    folder = _case_folder(tmp_path_factory, command, json.dumps(_animation_base()))
    out = folder / output
    args = [command, folder / "p.ebd.json", "-o", out, "--method", method,
            "--background", background]
    if size is not None:
        args.append(f"--size={size}")
    run_case(folder, args, [folder / output.rstrip("/")])
