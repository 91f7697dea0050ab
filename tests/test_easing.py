"""Keys per channel with their own easing: each easing against its formula, Bezier easing
monotone in time, angles the shorter way, and older projects' whole-pose keyframes read as
keys on every handle, giving the same targets bit for bit."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ebd.errors import UserError
from ebd.project.channels import (
    BONE,
    HANDLE,
    Channels,
    Key,
    key_values,
    legacy_keys,
    tracks,
    value_at,
)
from ebd.project.document import PROJECT_VERSION, load_project
from ebd.project.easing import (
    EASINGS,
    Easing,
    bezier_controls,
    bezier_parameter,
    cubic,
    parse_easing,
    progress,
    split_bezier,
)
from ebd.project.timeline import ObjectAnimation, project_animation
from ebd.solver.animation import INTERPOLATIONS, Keyframe, interpolate_targets

from .conftest import ROOT

TIMES = np.linspace(0.0, 1.0, 11)
FORMULAS = {"step": lambda t: 0.0, "linear": lambda t: t, "ease-in": lambda t: t ** 2,
            "ease-out": lambda t: 1 - (1 - t) ** 2,
            "ease-in-out": lambda t: 3 * t ** 2 - 2 * t ** 3}


@pytest.mark.parametrize("kind", sorted(FORMULAS))
def test_each_easing_follows_its_formula(kind):
    for t in TIMES:
        assert progress(Easing(kind), t) == pytest.approx(FORMULAS[kind](t), abs=1e-15)
    # between two keys 10 frames apart, from 0 to 10
    track = [Key((HANDLE, 0), 0, (0.0, 0.0), Easing(kind)), Key((HANDLE, 0), 10, (10.0, 20.0))]
    for f in range(11):
        expected = 10 * FORMULAS[kind](f / 10) if f < 10 else 10.0
        assert value_at(track, f) == pytest.approx([expected, 2 * expected])


def test_a_bezier_easing_is_the_curve_at_its_time_and_runs_forward():
    easing = Easing("bezier", (0.8, -0.3, 0.2, 1.4))
    s = np.linspace(0, 1, 101)
    xs = [cubic(0, 0.8, 0.2, 1, v) for v in s]
    ys = [cubic(0, -0.3, 1.4, 1, v) for v in s]
    for x, y in zip(xs, ys):
        assert progress(easing, x) == pytest.approx(y, abs=1e-12)
    # x1, x2 in [0, 1]: time runs forward, so progress is a function of time
    assert np.all(np.diff(xs) >= 0)
    # the CSS "ease" curve: monotone in time and value
    css = Easing("bezier", (0.25, 0.1, 0.25, 1.0))
    values = [progress(css, t) for t in np.linspace(0, 1, 201)]
    assert values[0] == 0 and values[-1] == pytest.approx(1) and np.all(np.diff(values) > 0)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 1), st.floats(0, 1))
def test_every_easing_is_its_own_bezier(y1, y2, x1, x2):
    """The Bezier an easing is written as (the Spine export's curve) gives its values."""
    for kind in EASINGS:
        if kind in ("step", "catmull-rom"):
            continue
        easing = Easing(kind, (x1, y1, x2, y2) if kind == "bezier" else None)
        tx1, v1, tx2, v2 = bezier_controls(easing, 2.0, 7.0)
        for t in (0.1, 0.5, 0.9):
            s = bezier_parameter(tx1, tx2, t)
            assert cubic(2.0, v1, v2, 7.0, s) == pytest.approx(
                2 + 5 * progress(easing, t), abs=1e-8)


def test_catmull_rom_keys_and_their_bezier_agree():
    track = [Key((BONE, "a"), f, (v,), Easing("catmull-rom"))
             for f, v in ((0, 0.0), (4, 30.0), (8, -10.0), (12, 5.0))]
    _, v1, _, v2 = bezier_controls(track[1].easing, 30.0, -10.0, 0.0, 5.0)
    for f in (5, 6, 7):
        assert value_at(track, f)[0] == pytest.approx(cubic(30.0, v1, v2, -10.0, (f - 4) / 4))


def test_split_bezier_is_the_same_curve():
    points = [(0.0, 0.0), (0.1, 2.0), (0.7, -1.0), (1.0, 1.0)]
    part = split_bezier(points, 0.25, 0.6)
    for u in (0.0, 0.3, 1.0):
        s = 0.25 + u * 0.35
        for i in range(2):
            assert cubic(*(p[i] for p in part), u) == pytest.approx(
                cubic(*(p[i] for p in points), s))


def test_angles_turn_the_shorter_way_unless_a_key_says_otherwise():
    short = [Key((BONE, "a"), 0, (170.0,)), Key((BONE, "a"), 10, (-170.0,))]
    assert value_at(short, 5)[0] == pytest.approx(180.0)  # through 180, not through 0
    assert key_values(short)[1][0] == pytest.approx(190.0)  # unwrapped: runs on
    written = [Key((BONE, "a"), 0, (0.0,), shorter=False), Key((BONE, "a"), 10, (720.0,))]
    assert value_at(written, 5)[0] == pytest.approx(360.0)  # two whole turns


@pytest.mark.parametrize("doc, message", [
    ({"easing": "wobble"}, "unknown easing"),
    ({"easing": "bezier", "curve": [1.2, 0, 0.5, 1]}, "run backwards in time"),
    ({"easing": "bezier", "curve": [0.2, 0, -0.1, 1]}, "run backwards in time"),
    ({"easing": "bezier"}, "needs 'curve'"),
    ({"easing": "linear", "curve": [0, 0, 1, 1]}, "only a bezier"),
])
def test_bad_easings_are_refused_in_a_line(doc, message):
    with pytest.raises(UserError, match=message):
        parse_easing(doc, "key 1")


@given(st.lists(st.integers(0, 60), min_size=1, max_size=6, unique=True),
       st.sampled_from(INTERPOLATIONS), st.integers(1, 4), st.randoms(use_true_random=False))
def test_whole_pose_keyframes_read_as_keys_give_the_same_targets_bit_for_bit(
        frames, mode, handles, rnd):
    keys = [Keyframe(f, np.array([[rnd.uniform(-1e3, 1e3), rnd.uniform(-1e3, 1e3)]
                                  for _ in range(handles)])) for f in frames]
    channels = legacy_keys(keys, mode)
    anim = ObjectAnimation(keys[0].targets, Channels(tracks(channels), True))
    for frame in range(-1, 62):
        old = interpolate_targets(keys, frame, mode)
        new = np.array([value_at(sorted((k for k in channels if k.channel == (HANDLE, h)),
                                        key=lambda k: k.frame), frame) for h in range(handles)])
        assert old.tobytes() == new.tobytes() == anim.targets(frame).tobytes()


@pytest.mark.parametrize("mode", INTERPOLATIONS)
def test_a_bundled_project_animates_as_before_bit_for_bit(tmp_path, mode):
    """The rocket's sway (an older project) reads as keys per handle; every frame's
    targets, and so every solved frame, are today's."""
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    doc["image"] = str(ROOT / "assets" / "rocket.jpg")
    doc["animation"]["interpolation"] = mode
    path = tmp_path / "sway.ebd.json"
    path.write_text(json.dumps(doc))
    project = load_project(path)
    anim = project_animation(project)
    assert anim.objects is not None and anim.whole_pose
    for f in range(anim.frames):
        old = np.concatenate([interpolate_targets(t, f, mode) for t in anim.tracks])
        assert anim.targets(f).tobytes() == old.tobytes()
    project.save(tmp_path / "again.ebd.json")
    assert "version" not in json.loads((tmp_path / "again.ebd.json").read_text())


def test_keys_per_channel_round_trip_as_version_2(tmp_path):
    doc = json.loads((ROOT / "assets" / "rocket-sway.ebd.json").read_text())
    doc["image"] = str(ROOT / "assets" / "rocket.jpg")
    del doc["animation"]["keyframes"]
    doc["keys"] = [
        {"channel": "handle", "handle": 4, "frame": 0, "value": [322, 140], "easing": "step"},
        {"channel": "handle", "handle": 4, "frame": 10, "value": [340, 150],
         "easing": "bezier", "curve": [0.3, 0.0, 0.7, 1.2]},
        {"channel": "handle", "handle": 4, "frame": 20, "value": [300, 150]}]
    path = tmp_path / "keys.ebd.json"
    path.write_text(json.dumps(doc))
    project = load_project(path)
    project.save(tmp_path / "again.ebd.json")
    saved = json.loads((tmp_path / "again.ebd.json").read_text())
    assert saved["version"] == PROJECT_VERSION and saved["keys"] == doc["keys"][:1] + [
        dict(doc["keys"][1], value=[340.0, 150.0]), dict(doc["keys"][2], easing="linear")]
    anim = project_animation(load_project(tmp_path / "again.ebd.json"))
    assert not anim.whole_pose
    assert anim.targets(5)[4].tolist() == [322, 140]  # stepped
    assert anim.targets(15)[4][0] == pytest.approx(340 - 40 * progress(
        Easing("bezier", (0.3, 0.0, 0.7, 1.2)), 0.5))
    assert anim.targets(15)[:4].tolist() == [h["target"] for h in doc["handles"][:4]]
