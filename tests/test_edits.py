"""The editor's state and its edits, without Qt: handles, keyframes, contour, brush, rules."""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ebd import defaults
from ebd.errors import UserError
from ebd.project.document import load_project
from ebd.project.edits import EditError, EditState
from ebd.project.objects import ObjectState
from ebd.project.picking import (
    band_selection,
    click_selection,
    contour_click,
    extend_lasso,
    paint_segment,
    pick,
    rest_point,
)

from .conftest import ROOT

SQUARE = [(10.0, 10.0), (90.0, 10.0), (90.0, 90.0), (10.0, 90.0)]
coord = st.floats(0, 100, allow_nan=False).map(lambda v: round(v, 3))
point = st.tuples(coord, coord)


@st.composite
def states(draw, max_handles: int = 6) -> EditState:
    """A closed square with handles (at distinct rest points) and keyframes."""
    n = draw(st.integers(0, max_handles))
    rest = [(12.0 + 12 * i, 50.0) for i in range(n)]
    targets = draw(st.lists(point, min_size=n, max_size=n))
    frames = draw(st.lists(st.integers(0, 47), unique=True, max_size=5)) if n else []
    keys = sorted((f, tuple(draw(st.lists(point, min_size=n, max_size=n)))) for f in frames)
    return EditState.single(contour=list(SQUARE), closed=True, rest=rest, targets=targets,
                     keyframes=keys)


def check_consistent(s: EditState) -> None:
    """Every keyframe has one target per handle; keyframes are sorted and unique."""
    assert len(s.rest) == len(s.targets)
    assert all(len(t) == len(s.rest) for _, t in s.keyframes)
    frames = [f for f, _ in s.keyframes]
    assert frames == sorted(set(frames))


def test_defaults_live_in_one_module():
    s = EditState()
    assert (s.lambda_s, s.lambda_r, s.cell, s.gamma, s.max_area, s.fps, s.n_frames) == (
        defaults.LAMBDA_S, defaults.LAMBDA_R, defaults.CELL, defaults.GAMMA, defaults.MAX_AREA,
        defaults.FPS, defaults.FRAMES)


def test_edits_import_no_qt():
    code = ("import sys, ebd.project.edits, ebd.defaults, ebd.project.document;"
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('PySide6', 'superqt', 'pyqtgraph', 'moderngl')]; print(bad); assert not bad")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


# --- handles -------------------------------------------------------------------------------


@given(states(), st.data())
def test_removing_handles_reindexes_keyframes(s, data):
    gone = data.draw(st.sets(st.integers(0, max(len(s.rest) - 1, 0))) if s.rest else st.just(set()))
    before = s.copy()
    s.remove_handles(gone)
    keep = [i for i in range(len(before.rest)) if i not in gone]
    assert s.rest == [before.rest[i] for i in keep]
    assert s.targets == [before.targets[i] for i in keep]
    assert s.keyframes == [(f, tuple(t[i] for i in keep)) for f, t in before.keyframes]
    check_consistent(s)


@given(states(max_handles=5), point)
def test_adding_a_handle_adds_it_to_every_keyframe(s, target):
    before = s.copy()
    i = s.add_handle((80.0, 20.0), target)
    assert i == len(before.rest) and s.rest[i] == (80.0, 20.0) and s.targets[i] == target
    assert [(f, t[:-1]) for f, t in s.keyframes] == before.keyframes
    assert all(t[-1] == target for _, t in s.keyframes)
    check_consistent(s)
    s.remove_handles({i})  # and removing it gives the state back
    assert s.same(before)


def test_a_handle_on_another_is_refused():
    s = EditState.single(rest=[(50.0, 50.0)], targets=[(60.0, 60.0)])
    before = s.copy()
    with pytest.raises(EditError):
        s.add_handle((50.5, 50.2), (0, 0))
    assert s.same(before)


@given(states(), st.data())
def test_dragging_moves_only_the_selection(s, data):
    if not s.rest:
        return
    sel = data.draw(st.sets(st.integers(0, len(s.rest) - 1), min_size=1))
    start = list(s.targets)
    s.drag_handles(start, sel, (3.0, -2.0))
    for i, (a, b) in enumerate(zip(start, s.targets)):
        assert np.allclose(b, np.add(a, (3.0, -2.0)) if i in sel else a)


def test_reset_pose_puts_handles_pins_and_bones_at_rest():
    """The rest picture: handles at rest, a pinned angle at 0 (still pinned), a free one
    free, and bones at rest (within their limits), with or without handles."""
    from ebd.project.bones import Bone

    bones = (Bone("upper", (0.0, 0.0), (10.0, 0.0), angle=30.0),
             Bone("lower", (10.0, 0.0), (20.0, 0.0), "upper", angle=25.0, limits=(10.0, 40.0)))
    s = EditState.single(rest=[(1.0, 2.0), (3.0, 4.0)], targets=[(5.0, 6.0), (7.0, 8.0)],
                         angles=[180.0, None], bones=bones)
    s.reset_pose()
    o = s.objects[0]
    assert s.targets == s.rest and o.angles == [0.0, None]
    assert [b.angle for b in o.bones] == [0.0, 10.0]
    s = EditState.single(bones=bones)
    s.reset_pose()
    assert [b.angle for b in s.objects[0].bones] == [0.0, 10.0]
    with pytest.raises(EditError, match="no handles or bones"):
        EditState().reset_pose()


# --- keyframes -----------------------------------------------------------------------------


@given(states(), st.lists(st.tuples(st.sampled_from(["set", "delete", "move"]),
                                    st.integers(0, 47), st.integers(0, 47)), max_size=12))
def test_keyframe_edits_keep_the_timeline_consistent(s, ops):
    for op, a, b in ops:
        before = s.copy()
        try:
            if op == "set":
                s.set_keyframe(a)
                assert dict(s.keyframes)[a] == tuple(s.targets)
            elif op == "delete":
                s.delete_keyframe(a)
                assert not s.has_keyframe(a)
                assert len(s.keyframes) == len(before.keyframes) - 1
            else:
                s.move_keyframe(a, b)
                assert dict(s.keyframes)[b] == dict(before.keyframes)[a]
                assert len(s.keyframes) == len(before.keyframes)
        except EditError:
            assert s.same(before)  # a refused edit changes nothing
            refused = {"set": not s.targets, "delete": not s.has_keyframe(a),
                       "move": not s.has_keyframe(a) or (a != b and s.has_keyframe(b))}[op]
            assert refused
        check_consistent(s)


def test_scrubbing_interpolates_between_keys():
    s = EditState.single(rest=[(0.0, 0.0)], targets=[(0.0, 0.0)])
    assert not s.show_frame(3)  # no keyframes: the targets stay
    s.set_keyframe(0)
    s.targets = [(10.0, 20.0)]
    s.set_keyframe(10)
    assert s.show_frame(5) and np.allclose(s.targets, [(5.0, 10.0)])


def test_a_shorter_timeline_drops_later_keys():
    s = EditState.single(rest=[(0.0, 0.0)], targets=[(0.0, 0.0)])
    for f in (0, 20, 40):
        s.set_keyframe(f)
    s.set_param("n_frames", 30)
    assert [f for f, _ in s.keyframes] == [0, 20]


# --- parameters ----------------------------------------------------------------------------


@given(st.lists(st.tuples(st.sampled_from(["lambda_s", "lambda_r"]),
                          st.floats(0.0, 1.0).map(lambda v: round(v, 2))), max_size=10))
def test_lambda_s_stays_below_lambda_r(changes):
    s = EditState()
    for name, value in changes:
        before = s.copy()
        try:
            s.set_param(name, value)
            assert getattr(s, name) == value
        except EditError:
            assert s.same(before)
        assert s.lambda_s < s.lambda_r


def test_unknown_parameters_are_refused():
    with pytest.raises(KeyError):
        EditState().set_param("contour", [])


# --- the contour ---------------------------------------------------------------------------


def test_contour_points_are_added_removed_and_moved():
    s = EditState()
    for p in SQUARE[:3]:
        s.add_contour_point(p)
    s.remove_last_contour_point()
    assert s.contour == SQUARE[:2]
    s.add_contour_point(SQUARE[2])
    s.add_contour_point(SQUARE[3])
    s.close_contour(s.contour, (100, 100))
    with pytest.raises(EditError):
        s.add_contour_point((5, 5))
    with pytest.raises(EditError):
        s.remove_last_contour_point()
    s.move_contour_point(1, (95.0, 5.0))
    s.check_contour()
    s.move_contour_point(1, (10.0, 95.0))  # crosses the opposite side
    with pytest.raises(EditError, match="intersects itself"):
        s.check_contour()


def test_closing_clips_to_the_image_and_drops_outside_handles():
    s = EditState.single(rest=[(30.0, 70.0), (70.0, 30.0)], targets=[(30.0, 70.0), (75.0, 35.0)],
                  keyframes=[(0, ((1.0, 1.0), (2.0, 2.0)))])
    s.close_contour([(-10, -10), (120, -10), (120, 120)], (100, 100))
    assert s.closed and s.contour == [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0)]
    assert s.rest == [(70.0, 30.0)] and s.targets == [(75.0, 35.0)]
    assert s.keyframes == [(0, ((2.0, 2.0),))]
    bow_tie = EditState()
    with pytest.raises(EditError, match="intersects itself"):
        bow_tie.close_contour([(0, 0), (20, 0), (2, 20), (20, 16)], (30, 30))
    assert not bow_tie.closed and bow_tie.contour == []


def test_clearing_the_contour_clears_handles_and_keys():
    s = EditState.single(contour=list(SQUARE), closed=True, rest=[(50.0, 50.0)],
                  targets=[(50.0, 50.0)], keyframes=[(0, ((50.0, 50.0),))])
    s.clear_contour()
    assert s.same(EditState())


def test_contour_click_closes_on_the_first_point():
    assert contour_click(SQUARE[:2], SQUARE[0], 5) == "add"  # too few points
    assert contour_click(SQUARE, (11, 12), 5) == "close"
    assert contour_click(SQUARE, (50, 50), 5) == "add"


def test_a_lasso_starts_after_a_step_and_samples_every_step():
    press = (0.0, 0.0)
    assert extend_lasso(None, press, (2.0, 0.0), 4.0, True) is None
    assert extend_lasso(None, press, (5.0, 0.0), 4.0, False) is None  # a contour exists
    lasso = extend_lasso(None, press, (5.0, 0.0), 4.0, True)
    assert lasso == [(0.0, 0.0), (5.0, 0.0)]
    assert extend_lasso(lasso, press, (7.0, 0.0), 4.0, True) == [(0.0, 0.0), (5.0, 0.0)]
    assert extend_lasso(lasso, press, (9.0, 0.0), 4.0, True)[-1] == (9.0, 0.0)


# --- selection -----------------------------------------------------------------------------


def test_pick_finds_the_nearest_point_within_the_radius():
    pts = [(0, 0), (10, 0), (10.5, 0)]
    assert pick(pts, (10.4, 1), 3) == 2
    assert pick(pts, (5, 5), 3) is None
    assert pick([], (0, 0), 3) is None


def test_clicks_select_like_a_drawing_program():
    assert click_selection({1, 2}, 3, toggle=False) == {3}
    assert click_selection({1, 2}, 2, toggle=False) == {1, 2}  # a drag moves both
    assert click_selection({1, 2}, 2, toggle=True) == {1}
    assert click_selection({1}, 2, toggle=True) == {1, 2}


@given(st.lists(point, max_size=20), point, point)
def test_a_rubber_band_selects_the_points_inside(points, a, b):
    inside = band_selection(points, a, b)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    for i, p in enumerate(points):
        assert (i in inside) == bool(np.all((lo <= p) & (p <= hi)))
    assert band_selection(points, b, a) == inside


# --- the protect brush -----------------------------------------------------------------------


@settings(max_examples=40)
@given(point, point, st.floats(0.5, 20), st.booleans())
def test_a_brush_stroke_sets_the_pixels_within_its_radius(a, b, radius, value):
    mask = np.full((60, 80), not value)
    paint_segment(mask, a, b, radius, value)
    ys, xs = np.mgrid[0:60, 0:80]
    px = np.stack([xs + 0.5, ys + 0.5], axis=-1)
    ab = np.subtract(b, a)
    t = np.clip(((px - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
    d = np.linalg.norm(px - (np.asarray(a) + t[..., None] * ab), axis=-1)
    assert np.array_equal(mask == value, d <= radius)


@settings(max_examples=40)
@given(point, point, st.floats(0.5, 20), st.floats(0.0, 1.0), st.booleans())
def test_a_feathered_stroke_falls_off_from_its_hard_core(a, b, radius, hardness, erase):
    """A weight mask's stroke is full within hardness * radius, nothing beyond radius,
    linear between; painting keeps the larger weight, erasing the smaller."""
    rng = np.random.default_rng(0)
    mask = rng.integers(0, 256, (60, 80)).astype(np.uint8)
    before = mask.copy()
    paint_segment(mask, a, b, radius, not erase, hardness)
    ys, xs = np.mgrid[0:60, 0:80]
    px = np.stack([xs + 0.5, ys + 0.5], axis=-1)
    ab = np.subtract(b, a)
    t = np.clip(((px - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
    d = np.linalg.norm(px - (np.asarray(a) + t[..., None] * ab), axis=-1)
    soft = max(radius * (1 - hardness), 1e-9)
    stroke = np.round(255 * np.clip((radius - d) / soft, 0, 1))
    expected = np.minimum(before, 255 - stroke) if erase else np.maximum(before, stroke)
    assert np.array_equal(mask, expected)
    assert np.array_equal(mask[d > radius], before[d > radius])
    core = d <= hardness * radius
    assert np.all(mask[core] == (0 if erase else 255))


def test_painting_leaves_masks_handed_out_before():
    s = EditState()
    first = s.mask_to_paint((8, 6))
    assert first.shape == (6, 8) and not first.any()
    paint_segment(first, (2, 2), (2, 2), 1.0, True)
    handed_out = s.protect  # to a solver, say
    second = s.mask_to_paint((8, 6))
    paint_segment(second, (6, 4), (6, 4), 1.0, True)
    assert second is s.protect and second is not handed_out
    assert not handed_out[4, 6] and second[4, 6] and second[2, 2]


# --- the rest point under a click ---------------------------------------------------------------


def grid_mesh(n: int = 4, size: float = 40.0) -> tuple[np.ndarray, np.ndarray]:
    """A square of n x n cells, two triangles each."""
    xs = np.linspace(0, size, n + 1)
    rest = np.array([(x, y) for y in xs for x in xs])
    tris = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            tris += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    return rest, np.array(tris)


@given(st.floats(-1.0, 1.0), st.floats(0.5, 2.0), st.tuples(coord, coord),
       st.tuples(st.floats(1, 39), st.floats(1, 39)))
def test_the_rest_point_undoes_the_shown_deformation(angle, scale, shift, r):
    rest, tris = grid_mesh()
    c, s = np.cos(angle) * scale, np.sin(angle) * scale
    a = np.array([[c, -s], [s, c]])
    shown = rest @ a.T + shift
    p = np.asarray(r) @ a.T + shift
    assert np.allclose(rest_point(p, shown, tris, rest), r, atol=1e-6)
    far = np.asarray(shift) + a @ [80.0, 80.0]
    assert rest_point(far, shown, tris, rest) is None


def test_inside_needs_a_closed_contour():
    s = EditState.single(contour=list(SQUARE))
    assert not s.inside((50, 50))
    s.closed = True
    assert s.inside((50, 50)) and not s.inside((95, 50))


def test_the_keys_around_a_frame():
    s = EditState.single(rest=[(0.0, 0.0)], targets=[(0.0, 0.0)])
    assert s.neighbouring_keys(5) == (None, None)
    for f in (0, 10, 20):
        s.set_keyframe(f)
    assert s.neighbouring_keys(10) == (0, 20)
    assert s.neighbouring_keys(25) == (20, None)
    # another object's keys count too, and each object's targets come from its own track
    s.objects.append(ObjectState(contour=list(SQUARE), closed=True, rest=[(5.0, 5.0)],
                                 targets=[(5.0, 5.0)], keyframes=[(12, ((9.0, 5.0),))]))
    s.objects[0].closed, s.objects[0].contour = True, list(SQUARE)
    assert s.neighbouring_keys(10) == (0, 12)
    s.objects[0].keyframes[1] = (10, ((4.0, 0.0),))
    assert s.scene_targets_at(10).tolist() == [[4.0, 0.0], [9.0, 5.0]]
    assert s.scene_targets_at(5).tolist() == [[2.0, 0.0], [9.0, 5.0]]


# --- project files ---------------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(states(), st.sampled_from(["deform", "resize"]), st.booleans(),
       st.tuples(st.integers(1, 400), st.integers(1, 300)), st.integers(2, 100))
def test_a_state_survives_its_project_file(s, mode, protect, out_size, n_frames):
    s.out_size, s.n_frames = out_size, n_frames
    s.keyframes = [(f, t) for f, t in s.keyframes if f < n_frames]
    s.lambda_s, s.gamma, s.resize_method, s.eta = 0.25, 3.5, "oss", 1.7
    if protect:
        s.protect = np.zeros((100, 120), np.uint8)
        paint_segment(s.protect, (10, 10), (60, 40), 6.0, True, hardness=0.3)
        s.keep = np.zeros((100, 120), np.uint8)
        paint_segment(s.keep, (90, 10), (90, 80), 9.0, True)
        s.amount = 0.4
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "p.ebd.json"
        s.to_project(Path(folder) / "image.png", mode, {"note": 1}).save(path)
        loaded, loaded_mode, extra = EditState.from_project(load_project(path), (120, 100), path)
    assert loaded.same(s) and loaded_mode == mode and extra == {"note": 1}


def test_bad_editor_sections_name_the_problem(tmp_path):
    path = tmp_path / "p.ebd.json"
    for section, message in (({"mode": "sculpt"}, "unknown mode"),
                             ({"resize": {"size": [0, 5]}}, "resize.size must be a whole number"),
                             ({"resize": {"protect_png": "eA=="}}, "not a readable PNG"),
                             ({"method": "magic"}, "unknown deformation method")):
        path.write_text(json.dumps({"image": "x.png", "contour": SQUARE, **section}))
        with pytest.raises(UserError, match=message):
            EditState.from_project(load_project(path), (100, 100), path)


def test_the_grid_key_follows_the_masks_version_not_their_bytes():
    """A resize precompute's key names the masks' content by a version number (no hash of
    24 MB a slider tick): painting or clearing gives a new one, a copy keeps it, and a
    mask undone then painted differently never gets an old number back."""
    s = EditState()
    s.out_size = (120, 100)
    before = s.grid_key()
    assert s.grid_key() == before  # nothing changed: the same key, nothing read
    mask = s.mask_to_paint((120, 100))
    paint_segment(mask, (10, 10), (60, 40), 6.0, True)
    painted = s.grid_key()
    assert painted != before
    copy = s.copy()
    assert copy.grid_key() == painted and copy.same(s)
    s.clear_masks()
    cleared = s.grid_key()
    assert cleared not in (before, painted)
    again = EditState()
    assert again.grid_key() not in (before, painted, cleared)


def test_a_file_naming_ebd_fold_free_opens_with_ebd(tmp_path):
    """ebd-fold-free, the fold-free stage's name while it was a method of its own, is ebd."""
    path = tmp_path / "p.ebd.json"
    path.write_text(json.dumps({"image": "x.png", "contour": SQUARE, "method": "ebd-fold-free"}))
    state, _, extra = EditState.from_project(load_project(path), (100, 100), path)
    assert state.deform_method == "ebd" and "method" not in extra
