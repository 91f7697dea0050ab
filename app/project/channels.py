"""Animation channels: keys on one handle's position, one bone's angle or one handle's
pinned angle, each key with its own easing to the next (:mod:`ebd.project.easing`).

A project stores an object's keys as ``keys``, a list of
``{"channel": "handle"|"bone"|"pin", "handle": INDEX | "bone": NAME, "frame": F,
"value": [x, y] | DEGREES, "easing": ..., "curve": [x1, y1, x2, y2], "turn": ...}``.
Angles interpolate as angles: ``"turn": "shorter"`` (the default) turns the shorter way
to the next key, ``"as-written"`` by the difference of the written values (a key of 0
then 720 turns twice). The whole-pose keyframes of older projects read as keys on every
handle at their frames, with the project's one interpolation (:func:`legacy_keys`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from ebd.errors import UserError
from ebd.io.values import number, point
from ebd.project.easing import (
    LINEAR,
    Easing,
    legacy_easing,
    parse_easing,
    progress,
    shorter_turn,
)
from ebd.solver.animation import catmull_rom_span, span_at
from ebd.solver.limits import MAX_ANGLE

HANDLE, BONE, PIN = "handle", "bone", "pin"
CHANNELS = (HANDLE, BONE, PIN)
TURNS = ("shorter", "as-written")
#: The most keys an object may hold.
MAX_KEYS = 100_000

#: A channel: (kind, handle index or bone name).
Channel = tuple[str, "int | str"]


@dataclass(frozen=True)
class Key:
    """A key of a channel: its frame, value ((x, y) of a handle, (degrees,) of an angle),
    easing to the next key and, for an angle, whether it turns the shorter way."""

    channel: Channel
    frame: int
    value: tuple[float, ...]
    easing: Easing = LINEAR
    shorter: bool = True

    def to_json(self) -> dict:
        kind, which = self.channel
        doc: dict = {"channel": kind, "bone" if kind == BONE else "handle": which,
                     "frame": int(self.frame),
                     "value": list(self.value) if kind == HANDLE else self.value[0]}
        doc.update(self.easing.to_json())
        if kind != HANDLE and not self.shorter:
            doc["turn"] = "as-written"
        return doc


def parse_keys(doc, handles: int, bones: Sequence[str], frames: int,
               pinned: Iterable[int] = ()) -> tuple[Key, ...]:
    """An object's ``keys`` on a timeline of ``frames``, for its ``handles`` (a count),
    ``bones`` (names) and ``pinned`` handles (those with an angle); a UserError names any
    problem (a key on a channel the object does not have, a pin's key on a handle without
    an angle, two keys on one frame of a channel, a bad value or easing)."""
    pinned = set(pinned)
    if not isinstance(doc, list) or len(doc) > MAX_KEYS:
        raise UserError(f"'keys' must be a list of at most {MAX_KEYS} keys")
    keys, seen = [], set()
    for i, k in enumerate(doc):
        what = f"key {i + 1}"
        if not isinstance(k, dict) or not {"channel", "frame", "value"} <= k.keys():
            raise UserError(f"{what} must be an object with 'channel', 'frame' and 'value'")
        kind = k["channel"]
        if kind not in CHANNELS:
            raise UserError(f"{what}: unknown channel {str(kind)[:40]!r} (choose from "
                            f"{', '.join(CHANNELS)})")
        if kind == BONE:
            which = k.get("bone")
            if which not in bones:
                raise UserError(f"{what}: a key on bone {str(which)[:64]!r}, which the object "
                                "does not have")
        else:
            which = k.get("handle")
            if not isinstance(which, int) or isinstance(which, bool) or not 0 <= which < handles:
                raise UserError(f"{what}: a key on handle {str(which)[:20]!r}, which the object "
                                f"does not have (it has handles 0..{handles - 1})")
            if kind == PIN and which not in pinned:
                raise UserError(f"{what}: a key on the pinned angle of handle {which}, which "
                                "has no 'angle' (give the handle one to key its turn)")
        f = k["frame"]
        if not isinstance(f, int) or isinstance(f, bool) or not 0 <= f < frames:
            shown = f if isinstance(f, int) and not isinstance(f, bool) else repr(str(f)[:20])
            raise UserError(f"{what}: frame {shown} is outside 0..{frames - 1}")
        if (kind, which, f) in seen:
            raise UserError(f"{what}: the {kind} {which!r} has two keys at frame {f}")
        seen.add((kind, which, f))
        if kind == HANDLE:
            value = point(k["value"], f"{what} value")
        else:
            value = (number(k["value"], f"{what} value (degrees)", low=-MAX_ANGLE,
                            high=MAX_ANGLE),)
        turn = k.get("turn", "shorter")
        if turn not in TURNS or (turn != "shorter" and kind == HANDLE):
            raise UserError(f"{what}: 'turn' is {' or '.join(TURNS)}, on angles only")
        keys.append(Key((kind, which), f, value, parse_easing(k, what), turn == "shorter"))
    return tuple(keys)


def legacy_keys(keyframes: Sequence, interpolation: str) -> tuple[Key, ...]:
    """Whole-pose keyframes (each with one target per handle) as keys on every handle at
    their frames, each eased by the one ``interpolation`` of the older projects."""
    easing = legacy_easing(interpolation)
    return tuple(Key((HANDLE, h), int(k.frame), (float(p[0]), float(p[1])), easing)
                 for k in keyframes for h, p in enumerate(np.asarray(k.targets, float)))


def tracks(keys: Iterable[Key]) -> dict[Channel, list[Key]]:
    """Keys by channel, each channel's in frame order."""
    out: dict[Channel, list[Key]] = {}
    for k in keys:
        out.setdefault(k.channel, []).append(k)
    return {c: sorted(ks, key=lambda k: k.frame) for c, ks in out.items()}


def key_values(track: Sequence[Key]) -> list[np.ndarray]:
    """A track's values as arrays; an angle channel's unwrapped, each key's next value
    moved by whole turns as its ``turn`` says (the angles then run continuously)."""
    values = [np.asarray(k.value, dtype=np.float64) for k in track]
    if track[0].channel[0] == HANDLE:
        return values
    for i in range(1, len(values)):
        if track[i - 1].shorter:
            values[i] = np.array([shorter_turn(float(values[i - 1][0]), float(values[i][0]))])
        else:
            values[i] = values[i - 1] + (values[i] - np.asarray(track[i - 1].value))
    return values


def value_at(track: Sequence[Key], frame: float, values: list[np.ndarray] | None = None
             ) -> np.ndarray:
    """A track's value at ``frame``: a key's own on its frame (an angle unwrapped as
    :func:`key_values` does), held before the first key and after the last, else eased by
    the key before (``values``: the track's :func:`key_values`, if known)."""
    pts = key_values(track) if values is None else values
    if frame <= track[0].frame:
        return pts[0].copy()
    if frame >= track[-1].frame:
        return pts[-1].copy()
    i, t = span_at([k.frame for k in track], frame)
    easing = track[i].easing
    if easing.kind != "catmull-rom" or len(track) < 3:
        p = progress(easing, t)
        return (1.0 - p) * pts[i] + p * pts[i + 1]
    return catmull_rom_span(pts, i, t)


@dataclass
class Channels:
    """An object's tracks (channel -> keys in frame order), with their unwrapped values
    computed once."""

    by_channel: dict[Channel, list[Key]]
    legacy: bool = False  # whole-pose keyframes of the one interpolation
    values: dict[Channel, list[np.ndarray]] = field(init=False)

    def __post_init__(self) -> None:
        self.values = {c: key_values(t) for c, t in self.by_channel.items()}

    def value(self, channel: Channel, frame: float, still: Sequence[float]) -> np.ndarray:
        """``channel``'s value at ``frame``; ``still`` where it has no keys."""
        track = self.by_channel.get(channel)
        if not track:
            return np.asarray(still, dtype=np.float64)
        return value_at(track, frame, self.values[channel])
