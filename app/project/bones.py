"""Bones: an object's skeleton, its forward and inverse kinematics, and the points along
each bone that hold the mesh to it.

A bone is a segment from ``head`` to ``tail`` at rest, in image pixels, with an optional
``parent`` of the same object. A pose gives each bone an angle: degrees counter-clockwise
on screen, the bone's turn from its rest direction relative to its parent's. A bone turns
about its head, which its parent carries: the posed bone is its rest segment moved by its
parent's motion, then turned by its own angle. Angles add up a chain, so turning a bone
turns its children.

Every function here is pure: poses are mappings from bone names to angles, and new poses
are new dicts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ebd.errors import UserError
from ebd.io.values import number, point
from ebd.solver.limits import MAX_ANGLE

Point = tuple[float, float]
Pose = Mapping[str, float]
#: The most bones an object may have, and the longest bone name.
MAX_BONES = 256
MAX_BONE_NAME = 64
#: Bones shorter than this (px) have no direction.
MIN_BONE_LENGTH = 1e-6
#: Most points a bone holds the mesh by; and the fewest (its head and tail).
MAX_SAMPLES_PER_BONE = 64
#: Inverse kinematics: sweeps of cyclic coordinate descent, and the distance (px) that ends
#: them early.
IK_SWEEPS = 1000
IK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Bone:
    """A bone at rest, its angle in the still pose and its optional angle limits
    (degrees, min <= max, relative to its parent like its angle)."""

    name: str
    head: Point
    tail: Point
    parent: str | None = None
    angle: float = 0.0
    limits: tuple[float, float] | None = None

    @property
    def length(self) -> float:
        return math.dist(self.head, self.tail)

    def to_json(self) -> dict:
        doc: dict = {"name": self.name, "head": list(map(float, self.head)),
                     "tail": list(map(float, self.tail))}
        if self.parent is not None:
            doc["parent"] = self.parent
        if self.angle:
            doc["angle"] = float(self.angle)
        if self.limits is not None:
            doc["limits"] = list(map(float, self.limits))
        return doc


def rotate(vector, degrees: float) -> np.ndarray:
    """(x, y) vectors (..., 2) turned by ``degrees`` counter-clockwise on screen (y down)."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    v = np.asarray(vector, dtype=np.float64)
    return np.stack([c * v[..., 0] + s * v[..., 1], c * v[..., 1] - s * v[..., 0]], axis=-1)


def screen_direction(vector) -> float:
    """A vector's direction in degrees counter-clockwise on screen from +x."""
    return math.degrees(math.atan2(-float(vector[1]), float(vector[0])))


def parse_bones(doc, what: str = "bones") -> tuple[Bone, ...]:
    """An object's ``bones``, checked (:func:`check_bones`); a UserError names any
    problem."""
    if not isinstance(doc, list) or len(doc) > MAX_BONES:
        raise UserError(f"'{what}' must be a list of at most {MAX_BONES} bones")
    bones = []
    for i, b in enumerate(doc):
        if not isinstance(b, dict) or not {"name", "head", "tail"} <= b.keys():
            raise UserError(f"bone {i + 1} must be an object with 'name', 'head' and 'tail'")
        name = b["name"]
        if not (isinstance(name, str) and 0 < len(name) <= MAX_BONE_NAME):
            raise UserError(f"bone {i + 1}: 'name' must be 1 to {MAX_BONE_NAME} characters")
        if not _is_unicode(name):  # Spine's JSON and glTF's write it as UTF-8
            raise UserError(f"bone {i + 1}: 'name' {ascii(name)[:60]} holds a lone "
                            "surrogate, which is no character")
        parent = b.get("parent")
        if parent is not None and not isinstance(parent, str):
            raise UserError(f"bone {name!r}: 'parent' must be a bone's name")
        angle = number(b.get("angle"), f"bone {name!r} angle", 0.0, -MAX_ANGLE,
                       MAX_ANGLE)
        limits = b.get("limits")
        if limits is not None:
            if not isinstance(limits, list) or len(limits) != 2:
                raise UserError(f"bone {name!r}: 'limits' must be [min, max] in degrees")
            limits = tuple(number(v, f"bone {name!r} limit", low=-MAX_ANGLE,
                                  high=MAX_ANGLE) for v in limits)
        bones.append(Bone(name, point(b["head"], f"bone {name!r} head"),
                          point(b["tail"], f"bone {name!r} tail"), parent, angle, limits))
    check_bones(bones)
    return tuple(bones)


def _is_unicode(text: str) -> bool:
    """Whether ``text`` is Unicode text: no lone surrogate, which no UTF-8 can hold."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def check_bones(bones: Sequence[Bone]) -> None:
    """Refuse two bones of one name, a bone of zero length, a parent that is not a bone
    of the same object, a parent cycle, and limits of min > max or that leave out the
    bone's still angle."""
    names = [b.name for b in bones]
    twice = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if twice is not None:
        raise UserError(f"two bones are named {twice!r}")
    by_name = {b.name: b for b in bones}
    for b in bones:
        if b.length < MIN_BONE_LENGTH:
            raise UserError(f"bone {b.name!r} has zero length (its head is its tail)")
        if b.parent is not None and b.parent not in by_name:
            raise UserError(f"bone {b.name!r}: its parent {b.parent[:MAX_BONE_NAME]!r} is not "
                            "a bone of the same object")
        if b.limits is not None:
            low, high = b.limits
            if low > high:
                raise UserError(f"bone {b.name!r}: its angle limit has min {low:g} greater "
                                f"than max {high:g}")
            if not low <= b.angle <= high:
                raise UserError(f"bone {b.name!r}: its angle {b.angle:g} is outside its "
                                f"limits {low:g}..{high:g}")
    for b in bones:
        seen, up = {b.name}, b.parent
        while up is not None:
            if up in seen:
                raise UserError(f"bone {b.name!r}: its parents run in a cycle through {up!r}")
            seen.add(up)
            up = by_name[up].parent


def chain_order(bones: Sequence[Bone]) -> list[Bone]:
    """The bones with every parent before its children (bones as checked)."""
    by_name = {b.name: b for b in bones}
    depth: dict[str, int] = {}

    def level(b: Bone) -> int:
        if b.name not in depth:
            depth[b.name] = 0 if b.parent is None else level(by_name[b.parent]) + 1
        return depth[b.name]
    return sorted(bones, key=level)


def pose_of(bones: Sequence[Bone], pose: Pose | None = None) -> dict[str, float]:
    """Every bone's angle: ``pose``'s where it has one, else the bone's still angle."""
    pose = pose or {}
    return {b.name: float(pose.get(b.name, b.angle)) for b in bones}


@dataclass(frozen=True)
class Placed:
    """A posed bone: its world turn (degrees, from rest), and where its rest head goes."""

    turn: float
    head: np.ndarray

    def apply(self, rest_head: Point, points) -> np.ndarray:
        """Rest ``points`` carried by the bone (of rest head ``rest_head``)."""
        return self.head + rotate(np.asarray(points, float) - np.asarray(rest_head), self.turn)


def forward(bones: Sequence[Bone], pose: Pose | None = None) -> dict[str, Placed]:
    """Forward kinematics: every bone placed by ``pose`` (missing angles: still angles)."""
    angles = pose_of(bones, pose)
    by_name = {b.name: b for b in bones}
    placed: dict[str, Placed] = {}
    for b in chain_order(bones):
        if b.parent is None:
            placed[b.name] = Placed(angles[b.name], np.asarray(b.head, dtype=np.float64))
            continue
        up = placed[b.parent]
        head = up.apply(by_name[b.parent].head, b.head)
        placed[b.name] = Placed(up.turn + angles[b.name], head)
    return placed


def posed_segments(bones: Sequence[Bone], pose: Pose | None = None) -> np.ndarray:
    """The posed bones as (B, 2, 2) head-tail segments, in ``bones``' order."""
    placed = forward(bones, pose)
    return np.array([[placed[b.name].head, placed[b.name].apply(b.head, b.tail)]
                     for b in bones]).reshape(-1, 2, 2)


def sample_spacing(max_area: float) -> float:
    """The spacing (px) of the points along a bone: about a mesh edge (the edge of an
    equilateral triangle of ``max_area``)."""
    return math.sqrt(4.0 * max_area / math.sqrt(3.0))


def bone_samples(bones: Sequence[Bone], spacing: float) -> tuple[np.ndarray, list[int]]:
    """The points that hold the mesh to the bones: each bone's head, tail and points
    between at most ``spacing`` apart (at most :data:`MAX_SAMPLES_PER_BONE`), a point two
    bones share (a joint) once, for the first of them in ``bones``' order; and the bone of
    each point (its index in ``bones``)."""
    points, owners, seen = [], [], set()
    for i, b in enumerate(bones):
        n = min(MAX_SAMPLES_PER_BONE - 1, max(1, math.ceil(b.length / spacing)))
        head, tail = np.asarray(b.head, float), np.asarray(b.tail, float)
        for k in range(n + 1):
            p = head if k == 0 else tail if k == n else head + (tail - head) * (k / n)
            key = (float(p[0]), float(p[1]))
            if key not in seen:
                seen.add(key)
                points.append(key)
                owners.append(i)
    return np.array(points, dtype=np.float64).reshape(-1, 2), owners


def sample_targets(bones: Sequence[Bone], rest: np.ndarray, owners: Sequence[int],
                   pose: Pose | None = None) -> np.ndarray:
    """Where the bones of ``pose`` carry the points ``rest`` (:func:`bone_samples`)."""
    placed = forward(bones, pose)
    out = np.empty_like(rest)
    owner = np.asarray(owners, dtype=np.int64)
    for i, b in enumerate(bones):
        mine = np.flatnonzero(owner == i)
        if len(mine):
            out[mine] = placed[b.name].apply(b.head, rest[mine])
    return out


def chain(bones: Sequence[Bone], end: str, length: int | None = None) -> list[str]:
    """The names of the chain ending at bone ``end``, root first: ``length`` bones (None:
    up to the root)."""
    by_name = {b.name: b for b in bones}
    names, up = [], end
    while up is not None and (length is None or len(names) < length):
        names.append(up)
        up = by_name[up].parent
    return names[::-1]


def within_limits(bone: Bone, angle: float) -> float:
    """``angle`` held within the bone's limits (as it is where it has none, or where it is
    within them): as an angle, so by whole turns first where that brings it within them
    (190 is -170 in -180..180), else at the limit nearest it around the circle."""
    if bone.limits is None:
        return angle
    low, high = bone.limits
    if low <= angle <= high:
        return angle
    wrapped = angle - 360.0 * round((angle - 0.5 * (low + high)) / 360.0)
    return min(max(wrapped, low), high)


def end_point(bones: Sequence[Bone], end: str, pose: Pose | None = None) -> np.ndarray:
    """The posed tail of bone ``end``."""
    b = next(b for b in bones if b.name == end)
    return forward(bones, pose)[end].apply(b.head, b.tail)


def solve_ik(bones: Sequence[Bone], end: str, target: Point, pose: Pose | None = None,
             length: int | None = None) -> dict[str, float]:
    """Inverse kinematics: a new pose whose chain ending at ``end`` (``length`` bones, None:
    to the root) puts ``end``'s tail at ``target``, or as near as its lengths and limits
    allow; the other bones keep their angles. Two bones of a joined chain (the child's head
    at the parent's tail) without limits are solved exactly (the law of cosines, bending the
    way they bend now); other chains by cyclic coordinate descent, within each bone's
    limits."""
    angles = pose_of(bones, pose)
    names = chain(bones, end, length)
    by_name = {b.name: b for b in bones}
    goal = np.asarray(target, dtype=np.float64)
    links = [by_name[n] for n in names]
    if (len(links) == 2 and all(b.limits is None for b in links)
            and np.array_equal(links[1].head, links[0].tail)):
        return _two_bone(bones, links, goal, angles)
    last = by_name[end]
    for _ in range(IK_SWEEPS):
        for b in reversed(links):
            placed = forward(bones, angles)
            pivot = placed[b.name].head
            tip = placed[end].apply(last.head, last.tail)
            if np.linalg.norm(tip - pivot) < MIN_BONE_LENGTH or np.linalg.norm(
                    goal - pivot) < MIN_BONE_LENGTH:
                continue
            turn = math.remainder(screen_direction(goal - pivot)
                                  - screen_direction(tip - pivot), 360.0)
            angles[b.name] = within_limits(b, angles[b.name] + turn)
        if np.linalg.norm(end_point(bones, end, angles) - goal) < IK_TOLERANCE:
            break
    return angles


def _two_bone(bones: Sequence[Bone], links: list[Bone], goal: np.ndarray,
              angles: dict[str, float]) -> dict[str, float]:
    """:func:`solve_ik` of a joined two-bone chain without limits, exactly."""
    upper, lower = links
    l1, l2 = upper.length, lower.length
    placed = forward(bones, angles)
    root, base = placed[upper.name].head, placed[upper.name].turn - angles[upper.name]
    to_goal = goal - root
    d = min(max(float(np.linalg.norm(to_goal)), abs(l1 - l2)), l1 + l2)
    # the bend at the joint now decides which of the two solutions to take
    rest_bend = math.remainder(screen_direction(np.subtract(lower.tail, lower.head))
                               - screen_direction(np.subtract(upper.tail, upper.head)), 360.0)
    bend_now = math.remainder(rest_bend + angles[lower.name], 360.0)
    side = -1.0 if bend_now < 0 else 1.0
    cos_inner = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d) if d > 0 else 1.0
    inner = math.degrees(math.acos(min(1.0, max(-1.0, cos_inner))))
    cos_joint = (l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2)
    joint = 180.0 - math.degrees(math.acos(min(1.0, max(-1.0, cos_joint))))
    direction = screen_direction(to_goal) if d > 0 else screen_direction(
        np.subtract(upper.tail, upper.head))
    upper_world = direction - side * inner
    rest_upper = screen_direction(np.subtract(upper.tail, upper.head))
    out = dict(angles)
    out[upper.name] = math.remainder(upper_world - rest_upper - base, 360.0)
    out[lower.name] = math.remainder(side * joint - rest_bend, 360.0)
    return out
