"""The editor's rules for keys per channel and bones, without Qt: refusals keep the
object as it was, old keyframes turn into keys, a removed handle's keys go, the playback
order over a range, and an edited rig saves as a project that loads back."""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from ebd.project import keying, rigging
from ebd.project.bones import end_point
from ebd.project.channels import BONE, HANDLE, PIN, Key, parse_keys
from ebd.project.document import load_project
from ebd.project.easing import Easing
from ebd.project.edits import EditError, EditState
from ebd.project.objects import ObjectState
from ebd.project.timeline import object_animation

SQUARE = [(0.0, 0.0), (200.0, 0.0), (200.0, 100.0), (0.0, 100.0)]


def rigged() -> ObjectState:
    o = ObjectState(contour=list(SQUARE), closed=True, rest=[(180.0, 50.0), (190.0, 20.0)],
                    targets=[(180.0, 50.0), (190.0, 20.0)], max_area=200.0)
    rigging.add_bone(o, (20, 50), (80, 50))
    rigging.add_bone(o, (80, 50), (140, 50), parent="bone-1")
    return o


def test_bones_refused_outside_or_of_no_length_and_deleted_with_children():
    o = rigged()
    assert [(b.name, b.parent) for b in o.bones] == [("bone-1", None), ("bone-2", "bone-1")]
    for head, tail, words in [((20, 50), (20, 50), "length"), ((20, 50), (260, 50), "outside")]:
        with pytest.raises(EditError, match=words):
            rigging.add_bone(o, head, tail)
        assert len(o.bones) == 2
    o.keys = (Key((BONE, "bone-2"), 3, (10.0,)), Key((HANDLE, 0), 3, (1.0, 2.0)))
    assert rigging.delete_bone(o, "bone-1") == 2
    assert o.bones == () and [k.channel for k in o.keys] == [(HANDLE, 0)]


def test_a_child_drawn_from_a_posed_tail_joins_its_parent_at_rest():
    o = rigged()
    rigging.drag_chain(o, "bone-2", (120.0, 80.0))
    assert np.linalg.norm(end_point(o.bones, "bone-2") - (120, 80)) < 1e-9
    tail = rigging.posed_tails(o.bones)["bone-2"]
    name = rigging.add_bone(o, tail, tail + (20.0, 0.0), parent="bone-2")
    child = o.bones[-1]
    assert child.name == name and child.head == o.bones[1].tail
    # posed, it lies where it was drawn
    assert np.allclose(rigging.posed_tails(o.bones)[name], tail + (20.0, 0.0))


def test_key_edits_refuse_collisions_and_keep_the_keys():
    o, h0, h1 = rigged(), (HANDLE, 0), (HANDLE, 1)
    keying.set_keys(o, [h0, h1], 0, "linear", 24)
    o.targets[0] = (170.0, 40.0)
    keying.set_keys(o, [h0], 10, "linear", 24)
    kept = o.keys
    with pytest.raises(EditError, match="^The handle 1 already has a key at frame 10$"):
        keying.move_keys(o, [(h0, 0)], 10, "linear", 24)
    with pytest.raises(EditError, match="outside the timeline"):
        keying.move_keys(o, [(h0, 10)], 20, "linear", 24)
    with pytest.raises(EditError, match="no handle 6 to paste"):  # counted from 1, as rows
        keying.paste_keys(o, [Key((HANDLE, 5), 0, (0.0, 0.0))], 3, "linear", 24)
    assert o.keys == kept
    clip = keying.copy_keys(o, [(h0, 0), (h0, 10)], "linear")
    keying.paste_keys(o, clip, 12, "linear", 24)
    assert sorted(k.frame for k in o.keys if k.channel == h0) == [0, 10, 12, 22]


def test_a_channel_first_keyed_after_the_rest_of_the_pose_is_found():
    """A value holds before its first key: a pin keyed first at frame 12, after handle
    keys from frame 0, holds its angle back over frames 0-11; a first key at the object's
    first keyed frame, a later key of an already keyed channel, or an object keyed nowhere
    else holds nothing back."""
    o, h0, p1 = rigged(), (HANDLE, 0), (PIN, 1)
    o.angles = [None, 0.0]
    before = copy.deepcopy(o)
    keying.set_keys(o, [h0], 0, "linear", 24)
    assert keying.held_back(before, o, "linear") == []  # the first key of all
    keying.set_keys(o, [h0], 6, "linear", 24)
    before = copy.deepcopy(o)
    o.angles = [None, 45.0]
    keying.set_keys(o, [p1], 12, "linear", 24)
    assert keying.held_back(before, o, "linear") == [(p1, 12, 0)]
    assert keying.held_back_words([(p1, 12, 0)]) == (
        "Pin 2 is first keyed at frame 12, after keys from frame 0: before it, it holds "
        "that key's value. Key it at frame 0 to keep its value there.")
    before = copy.deepcopy(o)
    keying.set_keys(o, [p1], 18, "linear", 24)  # not its first key
    assert keying.held_back(before, o, "linear") == []
    keying.move_keys(o, [(p1, 12)], -12, "linear", 24)
    before = copy.deepcopy(o)
    keying.move_keys(o, [(p1, 0)], 3, "linear", 24)  # its first key moved later
    assert keying.held_back(before, o, "linear") == [(p1, 3, 0)]
    alone = rigged()
    before = copy.deepcopy(alone)
    keying.set_keys(alone, [h0], 9, "linear", 24)
    assert keying.held_back(before, alone, "linear") == []


def test_a_pin_keyed_after_whole_pose_keyframes_is_found():
    """An older project's whole-pose keyframes read as keys on every handle at their
    frames: a pin first keyed at frame 8 of keyframes from frame 2 holds back to frame 2,
    and a key at a keyframe's own frame holds nothing back."""
    o, p1 = rigged(), (PIN, 1)
    o.keyframes = [(2, ((180.0, 50.0), (190.0, 20.0))), (16, ((170.0, 50.0), (150.0, 20.0)))]
    o.angles = [None, 30.0]
    at_keyframe = copy.deepcopy(o)
    keying.set_keys(at_keyframe, [p1], 2, "ease", 24)
    assert keying.held_back(o, at_keyframe, "ease") == []
    later = copy.deepcopy(o)
    keying.set_keys(later, [p1], 8, "ease", 24)
    assert later.keyframes == [] and keying.held_back(o, later, "ease") == [(p1, 8, 2)]

def test_keyframes_turn_into_keys_and_a_removed_handle_takes_its_keys():
    s = EditState([ObjectState(contour=list(SQUARE), closed=True,
                               rest=[(50.0, 50.0), (150.0, 50.0)],
                               targets=[(50.0, 50.0), (150.0, 50.0)])])
    s.set_keyframe(0)
    s.targets = [(60.0, 50.0), (150.0, 70.0)]
    s.set_keyframe(8)
    o = s.objects[0]
    keying.set_easing(o, ((HANDLE, 1), 0), Easing("ease-in"), s.interpolation, 24)
    assert o.keyframes == [] and len(o.keys) == 4
    assert s.scene_targets_at(4).tolist() == [[55.0, 50.0], [150.0, 55.0]]  # t^2 at t=1/2
    s.remove_handles([0])
    assert {k.channel for k in o.keys} == {(HANDLE, 0)}
    assert sorted(k.value for k in o.keys) == [(150.0, 50.0), (150.0, 70.0)]


def test_set_keyframe_keys_a_pinned_angle_too():
    """K (Set keyframe) on an object with a pinned handle keys its angle as well as the
    targets: frame 8 keeps its 180 degrees after frame 0 is keyed at 0 (a whole-pose
    keyframe held the targets alone, and frame 8 showed the angle last set)."""
    s = EditState([ObjectState(contour=list(SQUARE), closed=True,
                               rest=[(50.0, 50.0), (150.0, 50.0)],
                               targets=[(50.0, 50.0), (150.0, 50.0)], angles=[None, 180.0])])
    s.set_keyframe(8)
    s.angles = [None, 0.0]
    s.set_keyframe(0)
    o = s.objects[0]
    assert {k.channel for k in o.keys} == {(HANDLE, 0), (HANDLE, 1), (PIN, 1)}
    s.show_frame(8)
    assert o.angles == [None, 180.0]
    s.show_frame(0)
    assert o.angles == [None, 0.0]


@pytest.mark.parametrize("interpolation", ["linear", "ease", "catmull-rom"])
def test_set_keyframe_between_keyframes_moves_as_a_whole_pose_keyframe(interpolation):
    """K between two whole-pose keyframes of an object with a pinned handle (which keys per
    channel): every frame's targets as the same K on the object unpinned (a whole-pose
    keyframe) gives them; its new keys had been linear."""
    def state(angle):
        s = EditState([ObjectState(contour=list(SQUARE), closed=True,
                                   rest=[(50.0, 50.0), (150.0, 50.0)],
                                   targets=[(50.0, 50.0), (150.0, 50.0)], angles=[angle, None],
                                   keyframes=[(0, ((50.0, 50.0), (150.0, 50.0))),
                                              (12, ((80.0, 60.0), (150.0, 90.0))),
                                              (24, ((50.0, 90.0), (120.0, 50.0)))])])
        s.interpolation = interpolation
        s.show_frame(18)
        s.targets = [(70.0, 85.0), (140.0, 60.0)]
        s.set_keyframe(18)
        return s

    pinned, whole = state(30.0), state(None)
    assert pinned.objects[0].keys and not whole.objects[0].keys
    for f in range(24):
        assert np.allclose(pinned.scene_targets_at(f), whole.scene_targets_at(f)), f


def test_an_edited_rig_saves_and_loads_back(tmp_path):
    image = tmp_path / "a.png"
    Image.new("RGB", (200, 100)).save(image)
    o = rigged()
    keying.set_keys(o, keying.channel_rows(o), 0, "linear", 24)
    rigging.turn_bone(o, "bone-1", o.bones, (80, 50), (80, 20))
    keying.set_keys(o, [(BONE, "bone-1")], 12, "linear", 24)
    s = EditState([o])
    path = tmp_path / "a.ebd.json"
    s.to_project(image, "deform", {}).save(path)
    back = load_project(path).objects[0]
    assert back.bones == o.bones and back.keys == o.keys
    turned = o.bones[0].angle
    s.show_frame(6)  # halfway between the keys
    assert s.objects[0].bones[0].angle == pytest.approx(turned / 2)


@pytest.mark.parametrize("mode, expected", [
    ("loop", [5, 6, 2, 3, 4, 5, 6, 2]),
    ("ping-pong", [5, 6, 5, 4, 3, 2, 3, 4]),
])
def test_playback_order_over_a_range(mode, expected):
    frame, step, seen = 4, 1, []
    for _ in range(8):
        frame, step = keying.next_play_frame(frame, step, 2, 6, mode)
        seen.append(frame)
    assert seen == expected
    assert keying.next_play_frame(20, 1, 2, 6, mode)[0] in (2, 6)  # outside: back into it


def test_auto_key_keys_the_bones_an_ik_drag_turned():
    before = rigged()
    after = rigged()
    rigging.drag_chain(after, "bone-2", (120.0, 80.0))
    assert keying.auto_key(before, after, 5, "linear", 24) == [(BONE, "bone-1"), (BONE, "bone-2")]
    assert {(k.channel, k.frame) for k in after.keys} == {((BONE, "bone-1"), 5),
                                                          ((BONE, "bone-2"), 5)}
    assert keying.auto_key(after, after, 5, "linear", 24) == []  # nothing moved


edits = st.lists(st.tuples(st.sampled_from(["move", "delete", "paste", "easing"]),
                           st.integers(-30, 30), st.integers(0, 2 ** 16)), max_size=12)


@given(edits)
def test_fuzzed_key_edits_keep_the_keys_valid_and_refusals_change_nothing(steps):
    """Whatever a run of key edits does, the keys stay one per channel and frame, inside
    the timeline, on channels the object has; a refused edit leaves them as they were;
    and the project they make loads back."""
    o = rigged()
    rows = keying.channel_rows(o)
    keying.set_keys(o, rows, 0, "linear", 24)
    keying.set_keys(o, rows[:2], 9, "linear", 24)
    for kind, by, pick in steps:
        keys = sorted(o.keys, key=lambda k: (k.frame, str(k.channel)))
        chosen = {(k.channel, k.frame) for i, k in enumerate(keys) if pick >> i & 1}
        before = o.keys
        try:
            if kind == "move":
                keying.move_keys(o, chosen, by, "linear", 24)
            elif kind == "delete":
                keying.delete_keys(o, chosen, "linear", 24)
            elif kind == "paste":
                keying.paste_keys(o, keying.copy_keys(o, chosen, "linear"), by, "linear", 24)
            elif chosen:
                keying.set_easing(o, min(chosen, key=str), Easing("ease-out"), "linear", 24)
        except EditError:
            assert o.keys == before
        spots = [(k.channel, k.frame) for k in o.keys]
        assert len(spots) == len(set(spots))
        assert all(0 <= k.frame < 24 and k.channel in rows for k in o.keys)
    parse_keys([k.to_json() for k in o.keys], len(o.rest), [b.name for b in o.bones], 24,
               [i for i, a in enumerate(o.angles) if a is not None])


ANGLES = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(low=ANGLES, high=ANGLES, keyed=st.lists(st.floats(-720, 720), min_size=1, max_size=4))
def test_bone_limits_hold_the_angle_and_every_frame_or_change_nothing(low, high, keyed):
    """Any limits are refused in one line with the object unchanged (not numbers, past the
    angles' bound, min greater than max), or give the bone them: its still angle, its
    pose after an IK drag and its pose at every frame within them, its keys as written."""
    o = rigged()
    o.bones = keying.with_angles(o.bones, {"bone-1": keyed[0]})
    o.keys = tuple(Key((BONE, "bone-1"), 4 * f, (a,)) for f, a in enumerate(keyed)) + (
        Key((BONE, "bone-2"), 0, (500.0,)),)
    bones, keys = o.bones, o.keys
    try:
        rigging.set_limits(o, "bone-1", (low, high))
    except EditError as exc:
        assert "\n" not in str(exc) and (o.bones, o.keys) == (bones, keys)
        assert not (np.isfinite([low, high]).all() and abs(low) <= 36_000
                    and abs(high) <= 36_000 and low <= high)
        return
    first = o.bones[0]
    assert first.limits == (low, high) and low <= first.angle <= high
    assert o.keys == keys
    anim = object_animation(o.to_object(), "linear")
    assert all(low <= anim.pose(f)["bone-1"] <= high for f in range(4 * len(keyed)))
    rigging.drag_chain(o, "bone-2", (60.0, 150.0))
    assert low <= o.bones[0].angle <= high
    rigging.set_limits(o, "bone-1", None)
    assert o.bones[0].limits is None


def test_limits_keep_a_turn_within_them_as_it_was():
    """Keys 0 then 350 turn the shorter way (to -10): limits of -20..15 leave that turn as
    it was, where clamping the written 350 would have turned it the other way."""
    o = rigged()
    o.keys = (Key((BONE, "bone-1"), 0, (0.0,)), Key((BONE, "bone-1"), 10, (350.0,)))
    before = [object_animation(o.to_object(), "linear").pose(f)["bone-1"] for f in range(11)]
    rigging.set_limits(o, "bone-1", (-20.0, 15.0))
    after = [object_animation(o.to_object(), "linear").pose(f)["bone-1"] for f in range(11)]
    assert after == before and after[5] == -5.0


def test_a_frame_shown_past_the_angles_bound_is_saved_as_the_same_turn(tmp_path):
    """A long turn unwraps a frame's angle past +-36000 degrees: the frame shown keeps it
    as the same turn within the bound, so the saved project loads."""
    o = rigged()
    o.angles = [35990.0, None]
    o.bones = keying.with_angles(o.bones, {"bone-1": 35990.0})
    o.keys = (Key((PIN, 0), 0, (35990.0,)), Key((PIN, 0), 8, (-35990.0,)),
              Key((BONE, "bone-1"), 0, (35990.0,)), Key((BONE, "bone-1"), 8, (-35990.0,)))
    s = EditState([o])
    assert s.show_frame(8)
    assert o.angles[0] == 10.0 and o.bones[0].angle == 10.0  # 36010: the same turn
    image, path = tmp_path / "img.png", tmp_path / "p.ebd.json"
    Image.new("RGB", (200, 100)).save(image)
    s.to_project(image, "deform", {}).save(path)
    loaded = load_project(path).objects[0]
    assert loaded.handles[0].angle == 10.0 and loaded.bones[0].angle == 10.0


def test_a_catmull_rom_spans_progress_is_the_spline_between_its_keys():
    """The curve editor draws a Catmull-Rom key as its span plays: the uniform spline
    through the keys around it (by hand: 0.5 (2 P1 + (P2 - P0) t + ...)), as the share of
    the way from the key's value to the next along the line between them."""
    o = rigged()
    o.keys = tuple(Key((HANDLE, 0), f, (x, 50.0 + x / 10), Easing("catmull-rom"))
                   for f, x in ((0, 0.0), (10, 10.0), (20, 40.0), (30, 50.0)))
    t = np.linspace(0, 1, 9)
    p0, p1, p2, p3 = 0.0, 10.0, 40.0, 50.0
    x = 0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
               + (-p0 + 3 * p1 - 3 * p2 + p3) * t ** 3)
    shape = keying.span_progress(o, ((HANDLE, 0), 10), "linear", t)
    assert np.allclose(shape, (x - p1) / (p2 - p1), atol=1e-12)
    assert not np.allclose(shape, t)  # not the straight line it had been drawn as
    assert keying.span_progress(o, ((HANDLE, 0), 30), "linear", t) is None  # the last key


def test_keys_a_whole_turn_from_within_limits_are_not_named_past_them():
    """Keys 170.1 then -170.1 the shorter way play 170.1 to 189.9, which limits of
    -180..180 take round to -170.1: within them, so not named as past them."""
    o = rigged()
    o.bones = tuple(dataclasses.replace(b, limits=(-180.0, 180.0)) if b.name == "bone-1"
                    else b for b in o.bones)
    o.keys = (Key((BONE, "bone-1"), 0, (170.1,)), Key((BONE, "bone-1"), 8, (-170.1,)))
    assert rigging.keys_past_limits(o, "bone-1") == []
    o.bones = tuple(dataclasses.replace(b, limits=(-30.0, 30.0)) if b.name == "bone-1"
                    else b for b in o.bones)
    assert rigging.keys_past_limits(o, "bone-1") == [0, 8]
