"""Bones as the editor edits them, without Qt: drawing a bone inside an object (a child
where it starts at a bone's tail), deleting one, and posing a chain by forward kinematics
(turning a bone) or inverse kinematics (dragging a chain's end).

A bone is drawn on the rest shape: its head and tail are rest points. A child's tail is
drawn where its parent is posed now and carried back to rest by the parent's motion, so
that what the user draws is where the bone lies on screen.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ebd.errors import UserError
from ebd.project.bones import (
    MAX_BONES,
    MIN_BONE_LENGTH,
    Bone,
    check_bones,
    forward,
    rotate,
    screen_direction,
    solve_ik,
    within_limits,
)
from ebd.project.channels import BONE, key_values, tracks
from ebd.project.document import check_bones_inside
from ebd.project.easing import shorter_turn
from ebd.project.keying import EditError, with_angles
from ebd.project.objects import ObjectState, Point, as_point
from ebd.solver.limits import MAX_ANGLE


def bone_name(bones: Sequence[Bone]) -> str:
    """A new bone's name: ``bone-N``, the first N not taken."""
    taken = {b.name for b in bones}
    return next(f"bone-{n}" for n in range(1, len(bones) + 2) if f"bone-{n}" not in taken)


def posed_tails(bones: Sequence[Bone]) -> dict[str, np.ndarray]:
    """Every bone's posed tail in the bones' own (still) pose."""
    placed = forward(bones)
    return {b.name: placed[b.name].apply(b.head, b.tail) for b in bones}


def posed_heads(bones: Sequence[Bone]) -> dict[str, np.ndarray]:
    placed = forward(bones)
    return {b.name: placed[b.name].head for b in bones}


#: Why a bone of no length is not drawn.
NO_LENGTH = "A bone needs a length: drag from its head to its tail"


def add_bone(obj: ObjectState, head: Point, tail: Point, parent: str | None = None) -> str:
    """Draw a bone from ``head`` to ``tail`` (as shown: a child's from its parent's posed
    tail) inside the object's closed shape; returns its name. Refuses a bone outside the
    object and one of zero length, changing nothing."""
    if not obj.closed:
        raise EditError("Close the object's contour before drawing bones in it")
    if len(obj.bones) >= MAX_BONES:
        raise EditError(f"An object holds at most {MAX_BONES} bones")
    if math.dist(head, tail) < MIN_BONE_LENGTH:
        raise EditError(NO_LENGTH)
    if parent is not None:
        up = next(b for b in obj.bones if b.name == parent)
        turn = forward(obj.bones)[parent].turn
        shown_head = posed_tails(obj.bones)[parent]
        # back to rest through the parent's motion: the child joins the parent's rest tail
        head = as_point(up.tail)
        tail = as_point(np.asarray(up.tail) + rotate(np.subtract(tail, shown_head), -turn))
    bone = Bone(bone_name(obj.bones), as_point(head), as_point(tail), parent)
    bones = tuple(obj.bones) + (bone,)
    try:
        check_bones(bones)
        check_bones_inside(dataclasses.replace(obj.to_object(), bones=bones))
    except UserError as exc:
        raise EditError(_sentence(str(exc))) from None
    obj.bones = bones
    return bone.name


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:]


def descendants(bones: Sequence[Bone], name: str) -> set[str]:
    """The bone ``name`` and every bone below it."""
    out, grew = {name}, True
    while grew:
        more = {b.name for b in bones if b.parent in out} - out
        grew = bool(more)
        out |= more
    return out


def delete_bone(obj: ObjectState, name: str) -> int:
    """Remove the bone ``name`` with the bones below it, and their keys; how many bones
    went."""
    gone = descendants(obj.bones, name)
    obj.bones = tuple(b for b in obj.bones if b.name not in gone)
    obj.keys = tuple(k for k in obj.keys if not (k.channel[0] == BONE and k.channel[1] in gone))
    return len(gone)


def turn_bone(obj: ObjectState, name: str, start: Sequence[Bone], p0: Point, p: Point) -> None:
    """Forward kinematics: the bone ``name`` of the pose ``start`` turned about its head
    by the turn from ``p0`` to ``p`` (a drag of its tail), its children with it."""
    head = forward(start)[name].head
    turn = screen_direction(np.subtract(p, head)) - screen_direction(np.subtract(p0, head))
    angle = next(b.angle for b in start if b.name == name) + math.remainder(turn, 360.0)
    obj.bones = with_angles(start, {name: angle})


def drag_chain(obj: ObjectState, end: str, target: Point) -> None:
    """Inverse kinematics: the chain from the root to bone ``end`` posed to put ``end``'s
    tail at ``target`` (as near as its lengths and limits allow)."""
    pose = solve_ik(obj.bones, end, target)
    obj.bones = with_angles(obj.bones, pose)


def set_limits(obj: ObjectState, name: str, limits: tuple[float, float] | None) -> None:
    """Give the bone ``name`` the angle limits ``(min, max)`` in degrees (None: none): its
    still angle is brought within them, and its keys, where they or their easing pass
    them, are held at them when played (:meth:`ebd.project.timeline.ObjectAnimation.pose`).
    Refuses limits that are not numbers, past the angles' bound or of min greater than
    max, changing nothing."""
    if limits is not None:
        low, high = (float(v) for v in limits)
        if not all(math.isfinite(v) and abs(v) <= MAX_ANGLE for v in (low, high)):
            raise EditError(f"A bone's angle limits are degrees within +-{MAX_ANGLE:g}")
        if low > high:
            raise EditError(f"The bone's angle limit has min {low:g} greater than max "
                            f"{high:g}")
        limits = (low, high)
    bones = tuple(dataclasses.replace(b, limits=limits) if b.name == name else b
                  for b in obj.bones)
    obj.bones = with_angles(bones, {})  # the still angle within the limits


def keys_past_limits(obj: ObjectState, name: str) -> list[int]:
    """The frames of the bone ``name``'s keys whose angles lie past its limits (they play
    at the limit: :func:`set_limits`)."""
    bone = next((b for b in obj.bones if b.name == name), None)
    track = tracks(obj.keys).get((BONE, name))
    if bone is None or bone.limits is None or not track:
        return []
    played = [float(v[0]) for v in key_values(track)]  # the angles as they play, unwrapped
    # held at a limit, not only taken round by whole turns
    return [k.frame for k, a in zip(track, played)
            if abs(shorter_turn(a, within_limits(bone, a)) - a) > 1e-9]


def past_limits_words(name: str, frames: Sequence[int]) -> str:
    """The status bar's note on keys past a bone's limits."""
    shown = ", ".join(map(str, frames[:6])) + (", …" if len(frames) > 6 else "")
    keys = "a key" if len(frames) == 1 else f"{len(frames)} keys"
    many = len(frames) > 1
    return (f"Bone {name}: {keys} past its limits (frame{'s' * many} {shown}) "
            f"play{'s' * (not many)} at the limit; key the bone there again to keep what "
            "plays")


def bone_at(bones: Sequence[Bone], p: Point, radius: float) -> str | None:
    """The posed bone nearest ``p`` within ``radius`` of its segment (None: none)."""
    heads, tails = posed_heads(bones), posed_tails(bones)
    best, best_d = None, radius
    q = np.asarray(p, float)
    for b in bones:
        a, c = heads[b.name], tails[b.name]
        d = c - a
        s = float(np.clip(np.dot(q - a, d) / max(float(np.dot(d, d)), 1e-12), 0.0, 1.0))
        gap = float(np.linalg.norm(q - (a + s * d)))
        if gap <= best_d:
            best, best_d = b.name, gap
    return best


def tail_at(bones: Sequence[Bone], p: Point, radius: float) -> str | None:
    """The bone whose posed tail lies nearest ``p`` within ``radius``."""
    tails = posed_tails(bones)
    near = [(float(np.linalg.norm(t - np.asarray(p, float))), n) for n, t in tails.items()]
    near = [(d, n) for d, n in near if d <= radius]
    return min(near)[1] if near else None
