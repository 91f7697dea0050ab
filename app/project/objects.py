"""The objects of the editor's state: outlines, handles, mesh settings and keyframes, each
object's own."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ebd import defaults
from ebd.project.bones import Bone, bone_samples, sample_spacing, sample_targets
from ebd.project.channels import Key as ChannelKey
from ebd.project.document import Handle, SceneObject
from ebd.solver.animation import Keyframe
from ebd.solver.trimesh import ContourError, validate_holes

Point = tuple[float, float]


#: a keyframe: (frame, one target per handle)
Key = tuple[int, tuple[Point, ...]]


def as_point(p) -> Point:
    return float(p[0]), float(p[1])


def hole_fits(hole, contour: np.ndarray) -> bool:
    """Whether a hole lies inside ``contour`` as a mesh needs it (validate_holes)."""
    try:
        validate_holes([hole], contour)
    except ContourError:
        return False
    return True


@dataclass
class ObjectState:
    """One object: its outline, its handles (rest points, targets, depths and angles,
    in step), its mesh settings and its keyframes."""

    contour: list[Point] = field(default_factory=list)
    closed: bool = False
    holes: list[list[Point]] = field(default_factory=list)
    rest: list[Point] = field(default_factory=list)
    targets: list[Point] = field(default_factory=list)
    depths: list[float] = field(default_factory=list)
    angles: list[float | None] = field(default_factory=list)  # degrees; None: free
    max_area: float = defaults.MAX_AREA
    expansion: float = defaults.EXPANSION
    saliency_enabled: bool = True
    keyframes: list[Key] = field(default_factory=list)  # sorted by frame
    layer: str | None = None  # the Photoshop layer whose pixels the object is
    bones: tuple[Bone, ...] = ()  # with their still angles
    keys: tuple[ChannelKey, ...] = ()  # per channel (ebd.project.channels)

    def __post_init__(self) -> None:
        self.depths, self.angles = self.pins()

    def pins(self) -> tuple[list[float], list[float | None]]:
        """The handles' depths and angles, one each: handles given by their points
        alone (set without :meth:`ebd.project.edits.EditState.add_handle`) are at depth 0
        and turn freely."""
        k = len(self.rest)
        depths = list(self.depths[:k]) + [0.0] * (k - len(self.depths))
        angles = list(self.angles[:k]) + [None] * (k - len(self.angles))
        return depths, angles

    @classmethod
    def from_object(cls, obj: SceneObject, closed: bool) -> ObjectState:
        return cls(contour=[tuple(p) for p in obj.contour], closed=closed,
                   holes=[[tuple(p) for p in hole] for hole in obj.holes],
                   rest=[tuple(h.rest) for h in obj.handles],
                   targets=[tuple(h.target) for h in obj.handles],
                   depths=[h.depth for h in obj.handles], angles=[h.angle for h in obj.handles],
                   max_area=obj.max_area, expansion=obj.expansion,
                   saliency_enabled=obj.saliency_enabled,
                   keyframes=[(k.frame, tuple(map(tuple, k.targets))) for k in obj.keyframes],
                   layer=obj.layer, bones=tuple(obj.bones), keys=tuple(obj.keys))

    def to_object(self) -> SceneObject:
        handles = [Handle(tuple(r), tuple(t), d, a)
                   for r, t, d, a in zip(self.rest, self.targets, *self.pins())]
        keys = [Keyframe(f, np.asarray(t, float).reshape(-1, 2)) for f, t in self.keyframes]
        return SceneObject(list(self.contour), handles, [list(h) for h in self.holes],
                           self.max_area, self.expansion, self.saliency_enabled, keyframes=keys,
                           extra={"contour_closed": self.closed}, layer=self.layer,
                           bones=self.bones, keys=self.keys)

    def solve_targets(self) -> list[Point]:
        """The solve's targets: the handles', then the bone points' of the still pose
        (:meth:`ebd.project.document.SceneObject.targets`)."""
        if not self.bones:
            return list(self.targets)
        rest, owners = bone_samples(self.bones, sample_spacing(self.max_area))
        return list(self.targets) + [as_point(p) for p in
                                     sample_targets(self.bones, rest, owners)]

    def mesh_key(self) -> tuple:
        """What the object's mesh depends on (the handles and the pose excluded)."""
        return (tuple(self.contour), tuple(map(tuple, self.holes)), self.closed, self.max_area,
                self.expansion, self.saliency_enabled,
                tuple((b.head, b.tail) for b in self.bones))  # the bones' points are vertices

    def track(self) -> list[Keyframe]:
        """The keyframes, or one key of the targets when there are none."""
        if not self.keyframes:
            return [Keyframe(0, np.asarray(self.targets, float).reshape(-1, 2))]
        return [Keyframe(f, np.asarray(t, float).reshape(-1, 2)) for f, t in self.keyframes]


class ActiveAttribute:
    """An attribute of the active object, read and set as the state's own."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, state, owner=None):
        return self if state is None else getattr(state.objects[state.active], self.name)

    def __set__(self, state, value) -> None:
        setattr(state.objects[state.active], self.name, value)
