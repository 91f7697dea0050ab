"""The bones of a Spine export: each object's bones under ``root`` in its setup pose, and
their rotate timelines (Spine 4.x JSON).

A bone's setup pose is its rest pose, y up: ``x`` and ``y`` its head in its parent's
frame, ``rotation`` its direction less its parent's, ``length`` its length. A rotate key's
``value`` is Spine's offset from the setup rotation, which is the bone's angle here (both
counter-clockwise on screen, relative to the parent). Between keys Spine interpolates
linearly, holds (``"curve": "stepped"``) or follows a cubic Bezier given as
``[cx1, cy1, cx2, cy2]`` in seconds and degrees. Every easing here is such a Bezier
(:func:`ebd.project.easing.bezier_controls`); since Spine's runtimes draw a Bezier as ten
straight pieces, an eased stretch gets a key at every frame, each with its own piece of
the curve (:func:`ebd.project.easing.split_bezier`), so the angle is the project's at
every frame and between frames within a few thousandths of a degree. A bone whose keys or
easing pass its limits, where the project holds it at the limit, gets a linear key at
every frame instead: the project's angle at every frame, held.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from ebd.project.bones import Bone, chain_order, screen_direction, within_limits
from ebd.project.channels import BONE, Key, value_at
from ebd.project.easing import bezier_controls, bezier_parameter, shorter_turn, split_bezier
from ebd.project.timeline import ObjectAnimation

#: Decimals of written angles (degrees) and times (seconds).
ANGLE_DECIMALS, TIME_DECIMALS = 6, 9


def bone_names(rigs: Mapping[str, ObjectAnimation]) -> dict[tuple[str, str], str]:
    """The Spine name of each (object, bone), unique in the skeleton: the bone's own where
    no other object has a bone of that name, else ``OBJECT/BONE``, with ``-2``, ``-3``...
    where a bone's own name is that already."""
    counts: dict[str, int] = {}
    for rig in rigs.values():
        for b in rig.bones:
            counts[b.name] = counts.get(b.name, 0) + 1
    own = {(obj, b.name): b.name for obj, rig in rigs.items() for b in rig.bones
           if counts[b.name] == 1 and b.name != "root"}
    used = {"root", *own.values()}
    names = {}
    for obj, rig in rigs.items():
        for b in rig.bones:
            name = own.get((obj, b.name))
            if name is None:
                base = name = f"{obj}/{b.name}"
                n = 1
                while name in used:
                    n += 1
                    name = f"{base}-{n}"
                used.add(name)
            names[(obj, b.name)] = name
    return names


def _up(point, height: float) -> np.ndarray:
    return np.array([point[0], height - point[1]], dtype=np.float64)


def _turn_up(vector, degrees: float) -> np.ndarray:
    """A y-up vector turned counter-clockwise by ``degrees``."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])


def setup_bones(rigs: Mapping[str, ObjectAnimation], height: float, root: str,
                still: bool) -> list[dict]:
    """The bones of every object's rig in Spine's setup pose (parents first); with
    ``still``, turned by their angles at the first frame."""
    names = bone_names(rigs)
    out = []
    for obj, rig in rigs.items():
        by_name = {b.name: b for b in rig.bones}
        pose = rig.pose(0) if still else {}
        for b in chain_order(rig.bones):
            world = screen_direction(np.subtract(b.tail, b.head))
            head = _up(b.head, height)
            if b.parent is None:
                parent, x, y, rotation = root, head[0], head[1], world
            else:
                up = by_name[b.parent]
                up_world = screen_direction(np.subtract(up.tail, up.head))
                parent = names[(obj, up.name)]
                x, y = _turn_up(head - _up(up.head, height), -up_world)
                rotation = world - up_world
            out.append({"name": names[(obj, b.name)], "parent": parent,
                        "length": round(b.length, 6), "x": round(float(x), 6),
                        "y": round(float(y), 6),
                        "rotation": round(rotation + pose.get(b.name, 0.0), ANGLE_DECIMALS)})
    return out


def rotate_timelines(rigs: Mapping[str, ObjectAnimation], fps: float, frames: int
                     ) -> dict[str, dict]:
    """Every bone's rotate timeline over ``frames`` frames at ``fps``."""
    names = bone_names(rigs)
    out = {}
    for obj, rig in rigs.items():
        for b in rig.bones:
            track = rig.channels.by_channel.get((BONE, b.name), [])
            values = rig.channels.values.get((BONE, b.name), [])
            out[names[(obj, b.name)]] = {"rotate": rotate_keys(b, track, values, fps, frames)}
    return out


def rotate_keys(bone: Bone, track: Sequence[Key], values: Sequence[np.ndarray], fps: float,
                frames: int) -> list[dict]:
    """A bone's rotate keys: its still angle without keys; else a key at time 0, at each of
    its keys, and at every frame of an eased stretch (see the module's docstring)."""
    if not track:
        return [{"time": 0, "value": round(float(bone.angle), ANGLE_DECIMALS)}]
    keys: list[dict] = []

    def key(frame: float, value: float, curve=None) -> None:
        doc: dict = {"time": round(frame / fps, TIME_DECIMALS),
                     "value": round(float(value), ANGLE_DECIMALS)}
        if curve is not None:
            doc["curve"] = curve
        keys.append(doc)

    if bone.limits is not None:
        free = [float(value_at(track, f, list(values))[0]) for f in range(frames)]
        held = [within_limits(bone, a) for a in free]
        for f in range(frames):  # turning on from the frame before, not by a whole turn
            held[f] = shorter_turn(free[0] if f == 0 else held[f - 1], held[f])
        if held != free:
            for f, a in enumerate(held):
                key(f, a)
            return keys

    if track[0].frame > 0:
        key(0, values[0][0])
    for i, k in enumerate(track[:-1]):
        a, b = float(values[i][0]), float(values[i + 1][0])
        start, end = k.frame, track[i + 1].frame
        spline = k.easing.kind == "catmull-rom" and len(track) >= 3
        if k.easing.kind == "step":
            key(start, a, "stepped")
            continue
        if k.easing.kind == "linear" or (k.easing.kind == "catmull-rom" and not spline):
            key(start, a)
            continue
        before = float(values[i - 1][0]) if i > 0 else a
        after = float(values[i + 2][0]) if i + 2 < len(values) else b
        tx1, v1, tx2, v2 = bezier_controls(k.easing, a, b, before if spline else None,
                                           after if spline else None)
        span = end - start
        points = [(start, a), (start + tx1 * span, v1), (start + tx2 * span, v2), (end, b)]
        s = [bezier_parameter(tx1, tx2, (f - start) / span) if 0 < f - start < span else
             float(f > start) for f in range(start, end + 1)]
        for j, f in enumerate(range(start, end)):
            piece = split_bezier(points, s[j], s[j + 1])
            curve = [round(piece[1][0] / fps, TIME_DECIMALS),
                     round(piece[1][1], ANGLE_DECIMALS),
                     round(piece[2][0] / fps, TIME_DECIMALS),
                     round(piece[2][1], ANGLE_DECIMALS)]
            key(f, value_at(track, f, list(values))[0], curve)
    key(track[-1].frame, values[-1][0])
    return keys
