"""Deformation and resize problems as frozen values: the state a picture is a function of."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ebd import defaults


def _frozen(value, dtype=np.float64, shape=None) -> np.ndarray:
    """A read-only copy (so no later edit of the caller's array reaches a problem)."""
    arr = np.array(value, dtype=dtype)
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class DeformProblem:
    """An object to deform: the image, its contour, handle rest points, mesh and energy,
    the holes its mesh leaves out and how far (px) the mesh reaches beyond the contour.

    ``image`` is (H, W, 3 or 4) uint8 and is not copied (callers replace images, they do
    not paint into them); the contour, holes and rest points are copied, read-only.
    """

    image: np.ndarray
    contour: np.ndarray  # (C, 2)
    rest: np.ndarray  # (K, 2) handle rest points
    max_area: float = defaults.MAX_AREA
    saliency_enabled: bool = True
    lambda_s: float = defaults.LAMBDA_S
    lambda_r: float = defaults.LAMBDA_R
    eta: float = defaults.ETA
    method: str = defaults.DEFORM_METHOD
    angles: np.ndarray = ()  # (K,) degrees, NaN: none; empty: none at all
    depths: np.ndarray = ()  # (K,) higher in front; empty: all 0
    holes: tuple[np.ndarray, ...] = ()  # each (K, 2)
    expansion: float = 0.0
    fill: str = defaults.FILL  # of the area the object leaves (FILLS); not the mesh's
    inner: np.ndarray = ()  # (P, 2) points the mesh passes through (along the bones)
    inner_bones: tuple[str, ...] = ()  # each inner point's bone, by name; empty: unnamed

    def __post_init__(self) -> None:
        object.__setattr__(self, "contour", _frozen(self.contour, shape=(-1, 2)))
        object.__setattr__(self, "rest", _frozen(self.rest, shape=(-1, 2)))
        object.__setattr__(self, "holes", tuple(_frozen(h, shape=(-1, 2)) for h in self.holes))
        object.__setattr__(self, "inner", _frozen(self.inner, shape=(-1, 2)))
        object.__setattr__(self, "inner_bones", tuple(map(str, self.inner_bones)))
        k = len(self.rest)
        angles = np.full(k, np.nan) if len(self.angles) == 0 else self.angles
        depths = np.zeros(k) if len(self.depths) == 0 else self.depths
        object.__setattr__(self, "angles", _frozen(angles, shape=(-1,)))
        object.__setattr__(self, "depths", _frozen(depths, shape=(-1,)))
        if len(self.angles) != k or len(self.depths) != k:
            raise ValueError("one angle and one depth per handle")

    @classmethod
    def from_object(cls, obj, project, image: np.ndarray, method: str | None = None,
                    fill: str | None = None) -> "DeformProblem":
        """One object of a project (``project``: what holds the shared ``lambda_s``,
        ``lambda_r``, ``eta`` and ``fill``, a Project or the editor's state; the default
        method unless ``method`` is given, the project's fill unless ``fill`` is)."""
        inner, owners = obj.bone_points() if obj.bones else ((), ())
        return cls(image, obj.contour, obj.rest_points(), obj.max_area, obj.saliency_enabled,
                   project.lambda_s, project.lambda_r, project.eta,
                   method or defaults.DEFORM_METHOD, obj.angles(), obj.depths(),
                   tuple(np.asarray(h, float) for h in obj.holes), obj.expansion,
                   fill or project.fill, inner, tuple(obj.bones[i].name for i in owners))

    @property
    def ready(self) -> bool:
        """Whether there is a shape to mesh (a contour still being drawn has none)."""
        return len(self.contour) >= 3


@dataclass(frozen=True, eq=False)
class SceneProblem:
    """The objects of one image, each deformed on its own mesh and all drawn together
    in their depth order; its request is every object's handle targets, in order.

    ``backdrop`` (H, W, 4), where given, is what they are drawn over (layered input:
    the other layers; not copied); else the image with the objects' areas inpainted.
    """

    objects: tuple[DeformProblem, ...]
    backdrop: np.ndarray | None = None
    #: each object's number (from 0) in its document, where that has objects not in the
    #: scene (the editor's objects still being drawn); empty: in order
    numbers: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "numbers", tuple(int(n) for n in self.numbers))
        if not self.objects:
            raise ValueError("a scene needs an object")
        if len({o.fill for o in self.objects}) > 1:
            raise ValueError("a scene's vacated areas are filled together, by one fill")

    @classmethod
    def from_project(cls, project, image: np.ndarray, method: str | None = None,
                     fill: str | None = None, backdrop: np.ndarray | None = None
                     ) -> "SceneProblem":
        """A project's objects (the default method unless ``method`` is given, the
        project's fill unless ``fill`` is), over ``backdrop`` if given."""
        return cls(tuple(DeformProblem.from_object(o, project, image, method, fill)
                         for o in project.objects), backdrop)

    @property
    def image(self) -> np.ndarray:
        return self.objects[0].image

    @property
    def method(self) -> str:
        return self.objects[0].method

    @property
    def fill(self) -> str:
        """How the vacated areas are filled (all objects' together, so one fill)."""
        return self.objects[0].fill

    @property
    def ready(self) -> bool:
        return all(o.ready for o in self.objects)

    def with_method(self, method: str) -> "SceneProblem":
        return dataclasses.replace(self, objects=tuple(
            dataclasses.replace(o, method=method) for o in self.objects))


@dataclass(frozen=True, eq=False)
class ResizeProblem:
    """An image to resize on a quad grid, with its masks and parameters.

    ``protect`` and ``keep`` are (H, W) weights in [0, 1] (bool is taken as 0 or 1,
    uint8 as 0 to 255, the editor's masks), copied as float32: protected regions keep
    their shape (they may scale uniformly), kept ones their size too. ``amount`` blends
    the result with the uniform scaling (0: uniform, 1: the method's own).
    """

    image: np.ndarray
    protect: np.ndarray | None = None  # (H, W) float32 in [0, 1], copied
    cell: float = defaults.CELL
    gamma: float = defaults.GAMMA
    beta: float = defaults.BETA
    method: str = defaults.RESIZE_METHOD
    keep: np.ndarray | None = None  # (H, W) float32 in [0, 1], copied
    amount: float = 1.0

    def __post_init__(self) -> None:
        for name in ("protect", "keep"):
            mask = getattr(self, name)
            if mask is not None:
                mask = np.asarray(mask)
                if mask.dtype == np.uint8:
                    mask = mask * np.float32(1.0 / 255.0)
                object.__setattr__(self, name, _frozen(mask, dtype=np.float32))

    ready = True
