"""A project's timeline: keyframes, their interpolation and the animation they make."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.io.values import number, point, whole
from ebd.project.bones import Bone, sample_targets, within_limits
from ebd.project.channels import (
    BONE,
    HANDLE,
    PIN,
    Channels,
    Key,
    legacy_keys,
    tracks,
    value_at,
)
from ebd.solver.animation import INTERPOLATIONS, Keyframe, interpolate_targets
from ebd.solver.limits import MAX_FRAMES

#: Frame rates an export accepts, in frames per second.
FPS_RANGE = (0.1, 240.0)


@dataclass
class Timeline:
    """Frame rate, length and interpolation: what an animation's objects share."""

    fps: float = defaults.FPS
    frames: int = defaults.FRAMES
    interpolation: str = defaults.INTERPOLATION

    def to_json(self) -> dict:
        return {"fps": self.fps, "frames": self.frames, "interpolation": self.interpolation}


@dataclass
class ObjectAnimation:
    """One object's channels: a track per handle (its position), per bone (its angle) and
    per pinned handle (its angle); a channel without keys holds the still value."""

    still: np.ndarray  # (H, 2) the handles' still targets
    channels: Channels
    bones: tuple[Bone, ...] = ()
    bone_rest: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    bone_owners: list[int] = field(default_factory=list)
    pins: tuple[float | None, ...] = ()  # the handles' still pinned angles
    #: Handles whose tracks have the same frames and easings, eased together as one array
    #: (the same arithmetic, element by element): (handle ids, the track or None where
    #: they hold still, the stacked values at each key).
    groups: list[tuple[np.ndarray, list[Key] | None, list[np.ndarray]]] = field(
        init=False, repr=False)
    #: Whether keys turn a pinned angle over time (from its still angle).
    turns_pins: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.turns_pins = any(
            kind == PIN and len({k.value for k in track} | {(self.pins[which],)}) > 1
            for (kind, which), track in self.channels.by_channel.items())
        shapes: dict = {}
        for h in range(len(self.still)):
            track = self.channels.by_channel.get((HANDLE, h))
            shapes.setdefault(track and tuple((k.frame, k.easing) for k in track), []).append(h)
        self.groups = []
        for shape, handles in shapes.items():
            if not shape:
                self.groups.append((np.array(handles), None, [self.still[handles]]))
                continue
            track = self.channels.by_channel[(HANDLE, handles[0])]
            values = [np.stack([self.channels.values[(HANDLE, h)][j] for h in handles])
                      for j in range(len(track))]
            self.groups.append((np.array(handles), track, values))

    def pose(self, frame: float) -> dict[str, float]:
        """Every bone's angle at ``frame`` (degrees; angles run on unwrapped), held within
        its limits (a key or an easing's overshoot past them stops there)."""
        return {b.name: within_limits(
            b, float(self.channels.value((BONE, b.name), frame, [b.angle])[0]))
            for b in self.bones}

    def angles(self, frame: float) -> np.ndarray:
        """The handles' pinned angles at ``frame`` (degrees, NaN: none), then the bone
        points' (none: NaN), as the solve takes them."""
        own = [math.nan if p is None else
               float(self.channels.value((PIN, h), frame, [p])[0])
               for h, p in enumerate(self.pins)]
        return np.concatenate([own, np.full(len(self.bone_rest), math.nan)])

    def targets(self, frame: float) -> np.ndarray:
        """The handles' targets at ``frame``, then the bone points' (the solve's request)."""
        own = np.empty((len(self.still), 2))
        for handles, track, values in self.groups:
            own[handles] = values[0] if track is None else value_at(track, frame, values)
        if not self.bones:
            return own
        bones = sample_targets(self.bones, self.bone_rest, self.bone_owners, self.pose(frame))
        return np.concatenate([own, bones])


@dataclass
class Animation(Timeline):
    """A timeline and one track of keyframes per object (each at least one key); with
    ``objects``, each object's channels (:class:`ObjectAnimation`) give the frames."""

    tracks: list[list[Keyframe]] = field(default_factory=list)
    objects: list[ObjectAnimation] | None = None

    def targets(self, frame: float) -> np.ndarray:
        """Every object's handle targets at a frame, in object order."""
        if self.objects is not None:
            return np.concatenate([o.targets(frame) for o in self.objects]).reshape(-1, 2)
        return np.concatenate([interpolate_targets(t, frame, self.interpolation)
                               for t in self.tracks]).reshape(-1, 2)

    @property
    def whole_pose(self) -> bool:
        """Whether the frames are whole-pose keyframes of the one interpolation (no bones,
        no keys per channel): what a Spine export may key at the keyframes alone."""
        return self.objects is None or all(o.channels.legacy for o in self.objects)

    @property
    def turns_pins(self) -> bool:
        """Whether keys turn some object's pinned angle over time."""
        return any(o.turns_pins for o in self.objects or ())

    def angles(self, frame: float) -> np.ndarray:
        """Every object's handle angles at ``frame`` (:meth:`ObjectAnimation.angles`), in
        object order: with the targets, a frame's request where keys turn pins."""
        return np.concatenate([o.angles(frame) for o in self.objects or ()])

    def request(self, frame: float) -> tuple[np.ndarray, np.ndarray | None]:
        """A frame's solve request: its targets, and its handles' angles where keys turn
        pins (else None: each handle's one pinned angle)."""
        return self.targets(frame), (self.angles(frame) if self.turns_pins else None)

    def rig_document(self) -> dict:
        """The bones of every object and their angles at every frame, for MESH.json
        (empty without bones)."""
        bones = [dict(b.to_json(), object=i, angles=[o.pose(f)[b.name]
                                                    for f in range(self.frames)])
                 for i, o in enumerate(self.objects or ()) for b in o.bones]
        return {"bones": bones} if bones else {}


def keyframes_json(keys: list[Keyframe]) -> list[dict]:
    return [{"frame": int(k.frame), "targets": np.asarray(k.targets).tolist()}
            for k in sorted(keys, key=lambda k: k.frame)]


def parse_timeline(doc) -> Timeline:
    """Check a project's ``animation`` section (its keyframes aside); a UserError names
    any problem."""
    if not isinstance(doc, dict):
        raise UserError("the project's 'animation' must be an object")
    fps = number(doc.get("fps", defaults.FPS), "animation.fps")
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise UserError(f"animation.fps must be in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} "
                        f"(got {fps:g})")
    frames = whole(doc.get("frames"), "animation.frames", 1, MAX_FRAMES,
                   default=defaults.FRAMES)
    mode = doc.get("interpolation", defaults.INTERPOLATION)
    if mode not in INTERPOLATIONS:
        raise UserError(f"unknown interpolation {mode!r} (choose from {', '.join(INTERPOLATIONS)})")
    return Timeline(fps, frames, mode)


def parse_keyframes(keys_doc, n_handles: int, frames: int, owner: str = "project"
                    ) -> list[Keyframe]:
    """Check one object's keyframes (one target per handle of the ``owner``, frames in
    0..frames-1)."""
    if not isinstance(keys_doc, list):
        raise UserError("keyframes must be a list")
    keys, seen = [], set()
    for i, k in enumerate(keys_doc):
        if not isinstance(k, dict) or "frame" not in k or "targets" not in k:
            raise UserError(f"keyframe {i + 1} must be an object with 'frame' and 'targets'")
        f = k["frame"]
        if not isinstance(f, int) or isinstance(f, bool) or not 0 <= f < frames:
            raise UserError(f"keyframe {i + 1}: frame {f!r} is outside 0..{frames - 1}")
        if f in seen:
            raise UserError(f"keyframe {i + 1}: frame {f} has two keyframes")
        seen.add(f)
        t = k["targets"]
        if not isinstance(t, list) or len(t) != n_handles:
            got = len(t) if isinstance(t, list) else "no"
            raise UserError(f"keyframe {i + 1} (frame {f}) has {got} targets; "
                            f"the {owner} has {n_handles} handles")
        pts = [point(p, f"keyframe {i + 1} target") for p in t]
        keys.append(Keyframe(f, np.asarray(pts, dtype=np.float64).reshape(-1, 2)))
    return sorted(keys, key=lambda k: k.frame)


def object_animation(obj, interpolation: str) -> ObjectAnimation:
    """A project object's channels: its keys, or its whole-pose keyframes read as keys on
    every handle (:func:`ebd.project.channels.legacy_keys`)."""
    legacy = not obj.keys and not obj.bones
    keys: tuple[Key, ...] = obj.keys or legacy_keys(obj.keyframes, interpolation)
    still = np.array([h.target for h in obj.handles], dtype=np.float64).reshape(-1, 2)
    rest, owners = obj.bone_points() if obj.bones else (np.zeros((0, 2)), [])
    return ObjectAnimation(still, Channels(tracks(keys), legacy), obj.bones, rest, owners,
                           tuple(h.angle for h in obj.handles))


def project_animation(project) -> Animation:
    """A project's animation; an object without keyframes holds its handle targets."""
    timeline = project.timeline or Timeline()
    tracks = [o.keyframes or [Keyframe(0, o.targets())] for o in project.objects]
    return Animation(timeline.fps, timeline.frames, timeline.interpolation, tracks,
                     [object_animation(o, timeline.interpolation) for o in project.objects])
