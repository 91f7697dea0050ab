"""Keys per channel as the editor edits them, without Qt: an object's rows (a handle's
position, a bone's angle), setting, deleting, moving, copying and pasting keys, their
easing, whole poses, the auto-key of a move, and the playback order over a range.

The rules work on one :class:`ebd.project.objects.ObjectState` and the timeline's length.
An object keyed by whole-pose keyframes (an older project) has its keyframes read as keys
on every handle, with the project's one interpolation, the first time a key of its own is
edited (:func:`own_keys`); it then holds ``keys`` and no ``keyframes``.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ebd.errors import UserError
from ebd.io.values import whole
from ebd.project.bones import Bone, within_limits
from ebd.project.channels import (
    BONE,
    HANDLE,
    PIN,
    Channel,
    Key,
    key_values,
    legacy_keys,
    tracks,
    value_at,
)
from ebd.project.easing import LINEAR, Easing, legacy_easing
from ebd.project.objects import ObjectState, as_point
from ebd.solver.animation import Keyframe
from ebd.solver.limits import MAX_ANGLE, MAX_FRAMES

#: A key as the dope sheet names it: its channel and frame.
KeyId = tuple[Channel, int]
#: Playback over a range: round and round, or forth and back.
PLAY_MODES = ("loop", "ping-pong")


class EditError(ValueError):
    """An edit the rules refuse; the message says why, for the status bar (the editor's
    rules in :mod:`ebd.project.edits` raise it too)."""


def channel_name(channel: Channel) -> str:
    """A channel as messages name it: ``handle 2``, ``pin 1`` (counted from 1, as the dope
    sheet's rows), ``bone arm``."""
    kind, which = channel
    return f"{kind} {which + 1}" if kind in (HANDLE, PIN) else f"{kind} {which}"


def channel_rows(obj: ObjectState) -> list[Channel]:
    """The object's channels, one row each: its handles' positions, its pinned handles'
    angles, then its bones' angles."""
    angles = obj.pins()[1]
    return ([(HANDLE, i) for i in range(len(obj.rest))]
            + [(PIN, i) for i, a in enumerate(angles) if a is not None]
            + [(BONE, b.name) for b in obj.bones])


def object_keys(obj: ObjectState, interpolation: str) -> tuple[Key, ...]:
    """The object's keys: its own, or its whole-pose keyframes read as keys."""
    if obj.keys or not obj.keyframes:
        return tuple(obj.keys)
    frames = [Keyframe(f, np.asarray(t, float).reshape(-1, 2)) for f, t in obj.keyframes]
    return legacy_keys(frames, interpolation)


def own_keys(obj: ObjectState, interpolation: str) -> list[Key]:
    """The object's keys as a list to edit (its keyframes read as keys; :func:`store`
    makes the edited list the object's, in place of both)."""
    return list(object_keys(obj, interpolation))


def store(obj: ObjectState, keys: Iterable[Key], frames: int) -> None:
    """Make ``keys`` the object's, refusing a frame outside the timeline and two keys on
    one frame of a channel."""
    keys = sorted(keys, key=lambda k: (k.channel[0], str(k.channel[1]), k.frame))
    seen = set()
    for k in keys:
        if not 0 <= k.frame < frames:
            raise EditError(f"Frame {k.frame} is outside the timeline (0..{frames - 1})")
        if (k.channel, k.frame) in seen:
            raise EditError(f"The {channel_name(k.channel)} already has a key at frame "
                            f"{k.frame}")
        seen.add((k.channel, k.frame))
    obj.keys, obj.keyframes = tuple(keys), []


def kept_handles(keys: Iterable[Key], keep: Sequence[int]) -> tuple[Key, ...]:
    """Keys after the handles ``keep`` (old indices, in order) stay and the others go: the
    gone handles' keys go, the kept handles' are renumbered."""
    new = {old: i for i, old in enumerate(keep)}
    return tuple(dataclasses.replace(k, channel=(k.channel[0], new[k.channel[1]]))
                 if k.channel[0] != BONE else k for k in keys
                 if k.channel[0] == BONE or k.channel[1] in new)


def current_value(obj: ObjectState, channel: Channel) -> tuple[float, ...]:
    """The channel's value as the object stands: a handle's target, a pin's or a bone's
    angle."""
    kind, which = channel
    if kind == HANDLE:
        return as_point(obj.targets[which])
    if kind == PIN:
        return (float(obj.pins()[1][which]),)
    return (float(next(b.angle for b in obj.bones if b.name == which)),)


def set_keys(obj: ObjectState, channels: Iterable[Channel], frame: int, interpolation: str,
             frames: int) -> None:
    """Key ``channels`` at ``frame`` with their current values (a key there is replaced,
    keeping its easing; a new key of an object keyed by whole-pose keyframes until now is
    eased as they were, by the one ``interpolation``, else linearly)."""
    new_easing = legacy_easing(interpolation) if obj.keyframes and not obj.keys else LINEAR
    keys = own_keys(obj, interpolation)
    chosen = set(channels)
    old = {(k.channel, k.frame): k for k in keys}
    keys = [k for k in keys if not (k.frame == frame and k.channel in chosen)]
    for c in chosen:
        was = old.get((c, frame))
        easing = was.easing if was is not None else new_easing
        keys.append(Key(c, frame, current_value(obj, c), easing))
    store(obj, keys, frames)


def delete_keys(obj: ObjectState, ids: Iterable[KeyId], interpolation: str,
                frames: int) -> int:
    """Remove the keys ``ids``; how many went."""
    gone = set(ids)
    keys = own_keys(obj, interpolation)
    kept = [k for k in keys if (k.channel, k.frame) not in gone]
    store(obj, kept, frames)
    return len(keys) - len(kept)


def move_keys(obj: ObjectState, ids: Iterable[KeyId], offset: int, interpolation: str,
              frames: int) -> None:
    """Move the keys ``ids`` by ``offset`` frames, refusing a move off the timeline or onto
    another key of the same channel."""
    chosen = set(ids)
    keys = own_keys(obj, interpolation)
    moved = [dataclasses.replace(k, frame=k.frame + offset) if (k.channel, k.frame) in chosen
             else k for k in keys]
    store(obj, moved, frames)


def copy_keys(obj: ObjectState, ids: Iterable[KeyId], interpolation: str) -> list[Key]:
    """The keys ``ids``, their frames counted from the first of them (a clip to paste)."""
    chosen = set(ids)
    keys = [k for k in object_keys(obj, interpolation) if (k.channel, k.frame) in chosen]
    if not keys:
        return []
    first = min(k.frame for k in keys)
    return [dataclasses.replace(k, frame=k.frame - first) for k in keys]


def paste_keys(obj: ObjectState, clip: Sequence[Key], frame: int, interpolation: str,
               frames: int) -> None:
    """Put a clip's keys at ``frame`` on, replacing keys there; refuse keys on channels the
    object does not have, or that fall off the timeline."""
    rows = set(channel_rows(obj))
    missing = [k.channel for k in clip if k.channel not in rows]
    if missing:
        raise EditError(f"This object has no {channel_name(missing[0])} to paste a key on")
    landed = [dataclasses.replace(k, frame=k.frame + frame) for k in clip]
    spots = {(k.channel, k.frame) for k in landed}
    keys = [k for k in own_keys(obj, interpolation) if (k.channel, k.frame) not in spots]
    store(obj, keys + landed, frames)


def set_easing(obj: ObjectState, key: KeyId, easing: Easing, interpolation: str,
               frames: int) -> None:
    """Give the key ``key`` the easing to its next key."""
    keys = own_keys(obj, interpolation)
    if not any((k.channel, k.frame) == key for k in keys):
        raise EditError(f"There is no key at frame {key[1]} of that row")
    store(obj, [dataclasses.replace(k, easing=easing) if (k.channel, k.frame) == key else k
                for k in keys], frames)


def key_at(obj: ObjectState, key: KeyId, interpolation: str) -> Key | None:
    return next((k for k in object_keys(obj, interpolation) if (k.channel, k.frame) == key),
                None)


def next_key(obj: ObjectState, key: KeyId, interpolation: str) -> Key | None:
    """The key after ``key`` on its channel (the end of its easing), if any."""
    later = [k for k in object_keys(obj, interpolation)
             if k.channel == key[0] and k.frame > key[1]]
    return min(later, key=lambda k: k.frame) if later else None


def span_progress(obj: ObjectState, key: KeyId, interpolation: str, t: np.ndarray
                  ) -> np.ndarray | None:
    """How far the value has gone from ``key``'s to the next key's at the times ``t``
    (0..1) of their span, as the timeline plays it (a Catmull-Rom span bends with the
    keys around it): along the line between the two values. None without a next key, or
    where the two values are one."""
    after = next_key(obj, key, interpolation)
    if after is None:
        return None
    track = tracks(object_keys(obj, interpolation))[key[0]]
    values = key_values(track)
    i = [k.frame for k in track].index(key[1])
    start, chord = values[i], values[i + 1] - values[i]
    length = float(chord @ chord)
    if length == 0.0:
        return None
    frames = key[1] + np.asarray(t, float) * (after.frame - key[1])
    return np.array([float((value_at(track, f, values) - start) @ chord) / length
                     for f in frames])


# --- poses ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Pose:
    """A whole pose of an object: its handles' targets and its bones' angles."""

    targets: tuple[tuple[float, float], ...]
    angles: Mapping[str, float]


def copy_pose(obj: ObjectState) -> Pose:
    return Pose(tuple(as_point(t) for t in obj.targets), {b.name: b.angle for b in obj.bones})


def with_angles(bones: Sequence[Bone], angles: Mapping[str, float]) -> tuple[Bone, ...]:
    """The bones with the angles of ``angles`` (others kept), each within its limits."""
    return tuple(dataclasses.replace(b, angle=within_limits(b, float(angles.get(b.name, b.angle))))
                 for b in bones)


def paste_pose(obj: ObjectState, pose: Pose) -> None:
    """Give the object a copied pose: the targets when it has as many handles, the angles
    of its bones of the same names."""
    if len(pose.targets) != len(obj.targets):
        raise EditError(f"The pose has {len(pose.targets)} handles; this object has "
                        f"{len(obj.targets)}")
    obj.targets = list(pose.targets)
    obj.bones = with_angles(obj.bones, pose.angles)


def pose_channels(obj: ObjectState, pose: Pose) -> list[Channel]:
    """The channels a pasted ``pose`` gives the object: every handle, and its bones that
    the pose names."""
    return [(HANDLE, i) for i in range(len(obj.targets))] + [
        (BONE, b.name) for b in obj.bones if b.name in pose.angles]


def moved_channels(before: ObjectState, after: ObjectState) -> list[Channel]:
    """The channels an edit moved: handles whose targets changed, pins and bones whose
    angles changed (none when the handles or bones themselves changed, or a pin was fixed
    or freed)."""
    if before.rest != after.rest or [b.name for b in before.bones] != [
            b.name for b in after.bones]:
        return []
    was, now = before.pins()[1], after.pins()[1]
    if [a is None for a in was] != [a is None for a in now]:
        return []
    moved: list[Channel] = [(HANDLE, i) for i, (a, b) in
                            enumerate(zip(before.targets, after.targets)) if a != b]
    moved += [(PIN, i) for i, (a, b) in enumerate(zip(was, now)) if a != b]
    moved += [(BONE, b.name) for a, b in zip(before.bones, after.bones) if a.angle != b.angle]
    return moved


def auto_key(before: ObjectState, after: ObjectState, frame: int, interpolation: str,
             frames: int) -> list[Channel]:
    """Key at ``frame`` what an edit from ``before`` to ``after`` moved; the channels
    keyed."""
    moved = moved_channels(before, after)
    if moved:
        set_keys(after, moved, frame, interpolation, frames)
    return moved


def first_keys(obj: ObjectState, interpolation: str) -> dict[Channel, int]:
    """Each keyed channel's first key frame."""
    firsts: dict[Channel, int] = {}
    for k in object_keys(obj, interpolation):
        firsts[k.channel] = min(firsts.get(k.channel, k.frame), k.frame)
    return firsts


def held_back(before: ObjectState, after: ObjectState, interpolation: str
              ) -> list[tuple[Channel, int, int]]:
    """The channels whose first key an edit from ``before`` made (or moved later) after
    another channel's first key: ``(channel, its first frame, the object's first keyed
    frame)``. A value holds before its first key (as in Spine and After Effects), so the
    frames before show that key's value, whatever was keyed on the rest of the pose there."""
    if before.keys == after.keys and before.keyframes == after.keyframes:
        return []  # most edits (a slider's every step) key nothing: read no keys
    old, new = first_keys(before, interpolation), first_keys(after, interpolation)
    if not new:
        return []
    start = min(new.values())
    return [(c, f, start) for c, f in new.items()
            if f > start and (c not in old or f > old[c])]


def held_back_words(held: Sequence[tuple[Channel, int, int]]) -> str:
    """What :func:`held_back` found, in one line for the status bar."""
    c, f, start = held[0]
    more = f" (and {len(held) - 1} more)" if len(held) > 1 else ""
    name = channel_name(c)
    return (f"{name[0].upper()}{name[1:]}{more} is first keyed at frame {f}, after keys from "
            f"frame {start}: before it, it holds that key's value. Key it at frame {start} "
            "to keep its value there.")


def still_angle(angle: float) -> float:
    """A frame's angle (unwrapped, which a long turn takes past a still angle's bound) as
    a still angle: itself within the bound, else the same turn within half a turn."""
    angle = float(angle)
    return angle if abs(angle) <= MAX_ANGLE else math.remainder(angle, 360.0)


# --- playback ------------------------------------------------------------------------
@dataclass(frozen=True)
class PlayRange:
    """How the editor plays: ``mode`` (:data:`PLAY_MODES`) over the frames ``first`` to
    ``last`` (None: to the end, however long the timeline becomes), kept as set even
    where the timeline is shorter (:meth:`bounds` plays within it), and the playhead's
    ``frame`` when it was saved (the project's pose is the pose shown there). A project
    keeps it as its ``playback`` (:meth:`to_json`, :func:`parse_play_range`)."""

    mode: str = PLAY_MODES[0]
    first: int = 0
    last: int | None = None
    frame: int = 0

    def bounds(self, n_frames: int) -> tuple[int, int]:
        """The first and last frames played within a timeline of ``n_frames``."""
        last = n_frames - 1 if self.last is None else min(self.last, n_frames - 1)
        return min(self.first, last), last

    def to_json(self) -> dict | None:
        """The project's ``playback`` (None: the whole timeline in a loop, which a project
        leaves out)."""
        if self == PlayRange():
            return None
        return {"mode": self.mode, "in": self.first, "out": self.last, "frame": self.frame}


def _brief(value) -> str:
    """A value as a message quotes it, cut short."""
    text = repr(value)
    return text if len(text) <= 40 else text[:39] + "…"


def parse_play_range(doc) -> PlayRange:
    """A project's ``playback`` (None: the default); frames past the project's timeline
    are kept, and played within it. A UserError names what is wrong."""
    if doc is None:
        return PlayRange()
    if not isinstance(doc, dict):
        raise UserError("playback must be an object with mode, in, out and frame")
    unknown = sorted(set(doc) - {"mode", "in", "out", "frame"}, key=str)
    if unknown:
        raise UserError(f"playback has an unknown field {_brief(unknown[0])} (it has mode, "
                        "in, out and frame)")
    mode = doc.get("mode", PLAY_MODES[0])
    if mode not in PLAY_MODES:
        raise UserError(f"unknown playback mode {_brief(mode)} (choose from "
                        f"{', '.join(PLAY_MODES)})")
    first = whole(doc.get("in"), "playback.in", 0, MAX_FRAMES - 1, 0)
    last = None if doc.get("out") is None else whole(doc["out"], "playback.out", first,
                                                      MAX_FRAMES - 1)
    frame = whole(doc.get("frame"), "playback.frame", 0, MAX_FRAMES - 1, 0)
    return PlayRange(mode, first, last, frame)


def next_play_frame(frame: int, step: int, first: int, last: int, mode: str
                    ) -> tuple[int, int]:
    """The frame after ``frame`` playing over ``first..last`` by ``step`` (+1 or -1), and
    the step after it: ``loop`` goes round, ``ping-pong`` turns at each end."""
    if last <= first:
        return first, 1
    if not first <= frame <= last:
        return (first, 1) if mode == "loop" or frame < first else (last, -1)
    if mode == "loop":
        return (first if frame >= last else frame + 1), 1
    nxt = frame + step
    if nxt > last or nxt < first:
        step = -step
        nxt = frame + step
    return nxt, step


class KeyframeEdits:
    """The keyframe edits of the editor's state (:class:`ebd.project.edits.EditState`,
    which takes them in, with its ``animation()`` and ``ready_objects()``): keys at a frame
    of the active object, and the pose shown at a frame."""

    objects: list[ObjectState]
    active: int
    interpolation: str
    n_frames: int
    targets: list
    keyframes: list

    def has_keyframe(self, frame: int) -> bool:
        """Whether the active object has a keyframe, or a key of a channel, at ``frame``."""
        o = self.objects[self.active]
        return any(f == frame for f, _ in o.keyframes) or any(k.frame == frame for k in o.keys)

    def set_keyframe(self, frame: int) -> None:
        """Store the current targets as the keyframe at ``frame`` (replacing one there); an
        object keyed per channel, with bones or with pinned handles gets a key on every
        channel there (its pins' angles too: a whole-pose keyframe holds targets alone)."""
        o = self.objects[self.active]
        if o.keys or o.bones or any(a is not None for a in o.pins()[1]):
            set_keys(o, channel_rows(o), frame, self.interpolation, self.n_frames)
            return
        if not self.targets:
            raise EditError("Add handles before setting keyframes")
        keys = [(f, t) for f, t in self.keyframes if f != frame]
        self.keyframes = sorted(keys + [(frame, tuple(self.targets))])

    def delete_keyframe(self, frame: int) -> None:
        """Remove the keyframe at ``frame`` (of an object keyed per channel: its keys
        there)."""
        if not self.has_keyframe(frame):
            raise EditError(f"Frame {frame} has no keyframe")
        o = self.objects[self.active]
        if o.keys:
            delete_keys(o, [(k.channel, frame) for k in o.keys if k.frame == frame],
                               self.interpolation, self.n_frames)
            return
        self.keyframes = [(f, t) for f, t in self.keyframes if f != frame]

    def move_keyframe(self, src: int, dst: int) -> None:
        """Move the keyframe at ``src`` to ``dst`` (of an object keyed per channel: its keys
        there, refused where a channel has a key at ``dst``)."""
        if not self.has_keyframe(src):
            raise EditError(f"Frame {src} has no keyframe")
        o = self.objects[self.active]
        if o.keys:
            move_keys(o, [(k.channel, src) for k in o.keys if k.frame == src],
                             dst - src, self.interpolation, self.n_frames)
            return
        if src != dst and self.has_keyframe(dst):
            raise EditError(f"Frame {dst} already has a keyframe")
        self.keyframes = sorted((dst if f == src else f, t) for f, t in self.keyframes)

    def neighbouring_keys(self, frame: int) -> tuple[int | None, int | None]:
        """The last frame before ``frame`` where any object has a keyframe, and the first
        after it (None: there is none)."""
        keyed = {f for o in self.objects for f, _ in o.keyframes} | {
            k.frame for o in self.objects for k in o.keys}
        before = [f for f in keyed if f < frame]
        after = [f for f in keyed if f > frame]
        return (max(before) if before else None), (min(after) if after else None)

    def scene_targets_at(self, frame: float) -> np.ndarray:
        """The scene's handle targets at ``frame`` (as :meth:`scene_targets`)."""
        return self.animation(self.ready_objects()).targets(frame)

    @property
    def animated(self) -> bool:
        """Whether some object has keyframes or keys."""
        return any(o.keyframes or o.keys for o in self.objects)

    def show_frame(self, frame: int) -> bool:
        """Set each keyed object's targets (and its bones' and pins' angles) to its
        tracks' at ``frame``; false when no object has keyframes."""
        keyed = [i for i, o in enumerate(self.objects) if o.keyframes or o.keys]
        for i in keyed:
            o, animation = self.objects[i], self.animation([i])
            o.targets = [as_point(q) for q in animation.targets(frame)[:len(o.rest)]]
            if animation.objects[0].turns_pins:
                turned = animation.objects[0].angles(frame)[:len(o.rest)]
                o.angles = [None if math.isnan(a) else still_angle(a) for a in turned]
            if o.bones:
                o.bones = with_angles(o.bones, {n: still_angle(a) for n, a in
                                                animation.objects[0].pose(frame).items()})
        return bool(keyed)
