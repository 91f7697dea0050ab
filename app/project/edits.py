"""The editor's state and the rules for editing it, without Qt."""
from __future__ import annotations

import copy
import dataclasses
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.io.values import number, whole
from ebd.project import keying
from ebd.project.channels import PIN
from ebd.project.document import MAX_DEPTH, Project
from ebd.project.keying import EditError, KeyframeEdits
from ebd.project.masks import MASK_VERSIONS, MASKS, MaskEdits, mask_from_png, mask_to_png
from ebd.project.objects import ActiveAttribute, ObjectState, Point, as_point, hole_fits
from ebd.project.timeline import Animation, Timeline, object_animation
from ebd.solver.deform import ALIASES as DEFORM_ALIASES
from ebd.solver.deform import METHODS as DEFORM_METHODS
from ebd.solver.limits import MAX_GAMMA, MAX_OBJECTS, MAX_SIDE
from ebd.solver.resize import METHODS as RESIZE_METHODS
from ebd.solver.trimesh import (
    ContourError,
    point_in_polygon,
    validate_contour,
    validate_holes,
)

if TYPE_CHECKING:
    from ebd.model.outline import Outline


#: Handles closer than this (px, on the rest shape) to an existing one are not added.
MIN_HANDLE_GAP = 1.0


#: The editor's modes, as a project file names them.
MODES = ("deform", "resize")


#: The parameters :meth:`EditState.set_param` changes.
PARAMS = ("deform_method", "max_area", "expansion", "saliency_enabled", "lambda_s", "lambda_r",
          "out_size", "resize_method", "gamma", "cell", "fps", "n_frames", "interpolation",
          "amount", "fill")


@dataclass
class EditState(MaskEdits, KeyframeEdits):
    """What undo and redo restore: the objects, which one the tools edit, and the
    settings the objects share. ``contour``, ``rest``, ``targets``, ``keyframes`` and
    the active object's other attributes read and set that object's."""

    objects: list[ObjectState] = field(default_factory=lambda: [ObjectState()])
    active: int = 0
    lambda_s: float = defaults.LAMBDA_S
    lambda_r: float = defaults.LAMBDA_R
    eta: float = defaults.ETA  # not shown in the editor, but kept from the project
    deform_method: str = defaults.DEFORM_METHOD
    out_size: tuple[int, int] = (0, 0)
    resize_method: str = defaults.RESIZE_METHOD
    gamma: float = defaults.GAMMA
    cell: float = defaults.CELL
    protect: np.ndarray | None = None  # (H, W) uint8 weights, 255 = fully protected
    fps: float = defaults.FPS
    n_frames: int = defaults.FRAMES
    interpolation: str = defaults.INTERPOLATION
    keep: np.ndarray | None = None  # (H, W) uint8 keep-size weights, like protect
    amount: float = 1.0  # resize: 0 uniform scaling .. 1 the method's own
    fill: str = defaults.FILL  # of the areas the objects leave (defaults.FILLS)
    #: Which content the masks have: a new number whenever they change (copies share it)
    mask_version: int = field(default_factory=lambda: next(MASK_VERSIONS), compare=False)

    contour = ActiveAttribute()
    closed = ActiveAttribute()
    holes = ActiveAttribute()
    rest = ActiveAttribute()
    targets = ActiveAttribute()
    depths = ActiveAttribute()
    angles = ActiveAttribute()
    max_area = ActiveAttribute()
    expansion = ActiveAttribute()
    saliency_enabled = ActiveAttribute()
    keyframes = ActiveAttribute()

    @classmethod
    def single(cls, **fields) -> EditState:
        """A state of one object, given the object's attributes and the shared settings
        by name."""
        own = {f.name for f in dataclasses.fields(ObjectState)}
        obj = ObjectState(**{k: v for k, v in fields.items() if k in own})
        return cls([obj], **{k: v for k, v in fields.items() if k not in own})

    @classmethod
    def for_image(cls, size: tuple[int, int], display_scale: float = 1.0) -> EditState:
        """A new document's state on an image of ``size`` (w, h) shown at ``display_scale``
        display pixels per image pixel: the mesh density and the grid's cell are the
        defaults' sizes on the display (at most the defaults in image pixels), so that a
        big photograph's object gets as many vertices as a small one's of the same size
        on screen, not tens of thousands."""
        scale = min(1.0, display_scale)
        w, h = int(size[0]), int(size[1])
        cell = max(1, min(round(defaults.CELL / scale), min(w, h) // 2))  # 2x2 cells at least
        return cls([ObjectState(max_area=round(defaults.MAX_AREA / scale ** 2, 1))],
                   out_size=(w, h), cell=float(cell))

    @classmethod
    def from_project(cls, project: Project, size: tuple[int, int],
                     path: Path) -> tuple[EditState, str, dict]:
        """The state a project file describes, for an image of ``size`` (w, h), with the
        editor's mode and the file's other keys; a UserError names any problem in the
        file ``path``. Besides the project, the file may hold the editor's ``mode``,
        ``method``, ``contour_closed`` (an object's) and a ``resize`` section (output
        size, method, parameters and the protect mask as an embedded PNG)."""
        extra = dict(project.extra)
        w, h = size
        mode = extra.pop("mode", "deform")
        if mode not in MODES:
            raise UserError(f"project {path}: unknown mode {mode!r}")
        method = extra.pop("method", defaults.DEFORM_METHOD)
        method = DEFORM_ALIASES.get(method, method) if isinstance(method, str) else method
        if method not in DEFORM_METHODS:
            raise UserError(f"project {path}: unknown deformation method {method!r}")
        single_closed = extra.pop("contour_closed", None)
        resize = extra.pop("resize", {}) or {}
        if not isinstance(resize, dict):
            raise UserError(f"project {path}: 'resize' must be an object")
        out_size = resize.get("size", [w, h])
        if not isinstance(out_size, list) or len(out_size) != 2:
            raise UserError(f"project {path}: resize.size must be two positive numbers")
        try:
            out_size = tuple(whole(v, "resize.size", 1, MAX_SIDE) for v in out_size)
            gamma = number(resize.get("gamma"), "resize.gamma", defaults.GAMMA, low=1.0,
                           high=MAX_GAMMA)
            cell = number(resize.get("cell"), "resize.cell", defaults.CELL, low=1e-3)
            amount = number(resize.get("amount"), "resize.amount", 1.0, low=0.0, high=1.0)
            project.check_targets((w, h))
        except UserError as exc:
            raise UserError(f"project {path}: {exc}") from None
        r_method = resize.get("method", defaults.RESIZE_METHOD)
        if r_method not in RESIZE_METHODS:
            raise UserError(f"project {path}: unknown resize method {r_method!r}")
        masks = {name: mask_from_png(resize[f"{name}_png"], (w, h), path, name)
                 if resize.get(f"{name}_png") else None for name in MASKS}
        objects = []
        for obj in project.objects:
            closed = obj.extra.get("contour_closed", single_closed)
            objects.append(ObjectState.from_object(
                obj, bool(len(obj.contour) >= 3 if closed is None else closed)))
        timeline = project.timeline or Timeline()
        state = cls(
            objects, fps=timeline.fps, n_frames=timeline.frames,
            interpolation=timeline.interpolation,
            lambda_s=project.lambda_s, lambda_r=project.lambda_r, eta=project.eta,
            deform_method=method, fill=project.fill,
            out_size=out_size, resize_method=r_method, gamma=gamma, cell=cell, amount=amount,
            **masks)
        return state, mode, extra

    def to_project(self, image: Path, mode: str, extra: dict) -> Project:
        """The state as a project on ``image`` in ``mode``, keeping the other keys
        ``extra`` of the file it came from (see :meth:`from_project`)."""
        extra = dict(extra)
        extra["mode"] = mode
        extra["method"] = self.deform_method
        resize = {"size": list(map(int, self.out_size)), "method": self.resize_method,
                  "gamma": self.gamma, "cell": self.cell, "amount": self.amount}
        for name in MASKS:
            mask = getattr(self, name)
            if mask is not None and mask.any():
                resize[f"{name}_png"] = mask_to_png(mask)
        extra["resize"] = resize
        timeline = Timeline(self.fps, self.n_frames, self.interpolation)
        return Project(image=image, objects=[o.to_object() for o in self.objects],
                       lambda_s=self.lambda_s, lambda_r=self.lambda_r, eta=self.eta,
                       timeline=timeline if self.animated or timeline != Timeline() else None,
                       extra=extra, fill=self.fill)

    def animation(self, objects: Sequence[int] | None = None) -> Animation:
        """The timeline and the tracks of ``objects`` (indices; all by default) as an
        :class:`ebd.animation.Animation`."""
        chosen = range(len(self.objects)) if objects is None else objects
        scene = [self.objects[i].to_object() for i in chosen]
        return Animation(self.fps, self.n_frames, self.interpolation,
                         [self.objects[i].track() for i in chosen],
                         [object_animation(o, self.interpolation) for o in scene])

    def copy(self) -> EditState:
        """A copy sharing the masks: a state's mask is never painted into once handed out
        (:meth:`mask_to_paint`), and a photograph's is tens of megabytes."""
        return copy.deepcopy(self, {id(self.protect): self.protect, id(self.keep): self.keep})

    def same(self, other: EditState) -> bool:
        """Whether two states are equal (masks compared by value, not by version)."""
        a, b = vars(self).copy(), vars(other).copy()
        a.pop("mask_version"), b.pop("mask_version")
        for name in MASKS:
            pa, pb = a.pop(name), b.pop(name)
            if (pa is None) != (pb is None) or (
                    pa is not None and pa is not pb and not np.array_equal(pa, pb)):
                return False
        return a == b

    def mesh_key(self) -> tuple:
        """What the objects' meshes and factorisations depend on (the handles excluded)."""
        return (tuple(o.mesh_key() for o in self.objects), self.lambda_s, self.lambda_r,
                self.eta, self.deform_method)

    # --- objects ----------------------------------------------------------------------
    def add_object(self) -> int:
        """A new, empty object after the others, made the active one (its mesh settings
        those of the active object). Returns its index."""
        if not self.closed:
            raise EditError("Close this object's contour before adding another")
        if len(self.objects) >= MAX_OBJECTS:
            raise EditError(f"A project holds at most {MAX_OBJECTS} objects")
        self.objects.append(ObjectState(max_area=self.max_area, expansion=self.expansion,
                                        saliency_enabled=self.saliency_enabled))
        self.active = len(self.objects) - 1
        return self.active

    def layers(self) -> tuple[str, ...]:
        """The Photoshop layers the objects are, in object order."""
        return tuple(o.layer for o in self.objects if o.layer is not None)

    def set_layer_objects(self, outlines: Sequence[tuple[str, Outline]],
                          size: tuple[int, int]) -> None:
        """Make each (layer name, outline) an object of that layer in place of the
        objects there were (with the active one's mesh settings); the state is kept
        when an outline is refused."""
        if not outlines:
            raise EditError("Choose a layer")
        if len(outlines) > MAX_OBJECTS:
            raise EditError(f"A project holds at most {MAX_OBJECTS} objects")
        before = (self.objects, self.active)
        settings = {"max_area": self.max_area, "expansion": self.expansion,
                    "saliency_enabled": self.saliency_enabled}
        self.objects = []
        try:
            for name, outline in outlines:
                self.objects.append(ObjectState(layer=name, **settings))
                self.active = len(self.objects) - 1
                try:
                    self.set_outline(outline.contour, outline.holes, size)
                except EditError as exc:
                    raise EditError(f"Layer {name!r}: {exc}") from None
        except EditError:
            self.objects, self.active = before
            raise
        self.active = 0

    def select_object(self, index: int) -> None:
        if not 0 <= index < len(self.objects):
            raise EditError(f"There is no object {index + 1}")
        self.active = index

    def delete_object(self) -> None:
        """Remove the active object (the last one left is emptied instead)."""
        if len(self.objects) == 1:
            self.clear_contour()
            return
        del self.objects[self.active]
        self.active = min(self.active, len(self.objects) - 1)

    def object_at(self, p) -> int | None:
        """The object whose closed contour holds ``p`` (the active one first)."""
        order = [self.active] + [i for i in range(len(self.objects)) if i != self.active]
        for i in order:
            o = self.objects[i]
            if o.closed and point_in_polygon(np.array([p], float),
                                             np.asarray(o.contour, float))[0]:
                return i
        return None

    def ready_objects(self) -> list[int]:
        """The objects with a closed contour (those meshed and solved), in order."""
        return [i for i, o in enumerate(self.objects) if o.closed and len(o.contour) >= 3]

    def scene_targets(self) -> np.ndarray:
        """The handle targets of the ready objects, in order: the scene's request."""
        return np.array([t for i in self.ready_objects()
                         for t in self.objects[i].solve_targets()],
                        dtype=np.float64).reshape(-1, 2)

    def grid_key(self) -> tuple:
        """What a resizing precompute depends on (the output size excluded)."""
        return (self.resize_method, self.gamma, self.cell, self.mask_version, self.amount)

    # --- parameters -----------------------------------------------------------------
    def set_param(self, name: str, value) -> None:
        """Set one of :data:`PARAMS`; lambda_s must stay below lambda_r, and keyframes
        beyond a shortened timeline go."""
        if name not in PARAMS:
            raise KeyError(f"unknown parameter {name!r}")
        lambda_s = value if name == "lambda_s" else self.lambda_s
        lambda_r = value if name == "lambda_r" else self.lambda_r
        if not lambda_s < lambda_r:
            raise EditError("lambda_s must stay below lambda_r")
        setattr(self, name, value)
        if name == "n_frames":  # every object's keys past the end go
            for o in self.objects:
                o.keyframes = [(f, t) for f, t in o.keyframes if f < value]
                o.keys = tuple(k for k in o.keys if k.frame < value)

    # --- handles ----------------------------------------------------------------------
    def add_handle(self, rest, target) -> int:
        """Add a handle at ``rest`` on the rest shape, dragged to ``target``; every
        keyframe gets it at ``target``. Returns its index."""
        r = np.asarray(rest, float)
        if any(np.hypot(*(np.asarray(q) - r)) < MIN_HANDLE_GAP for q in self.rest):
            raise EditError("a handle is already there")
        t = as_point(target)
        self.rest.append(as_point(r))
        self.targets.append(t)
        self.depths.append(0.0)
        self.angles.append(None)
        self.keyframes = [(f, tuple(k) + (t,)) for f, k in self.keyframes]
        return len(self.rest) - 1

    def repin_handle(self, index: int, rest, target) -> None:
        """Move handle ``index`` to another point of the shape: its rest point to ``rest``
        and its target to ``target`` (its keyframes keep their targets)."""
        r = np.asarray(rest, float)
        if any(np.hypot(*(np.asarray(q) - r)) < MIN_HANDLE_GAP
               for k, q in enumerate(self.rest) if k != index):
            raise EditError("a handle is already there")
        self.rest[index] = as_point(r)
        self.targets[index] = as_point(target)

    def remove_handles(self, indices: Iterable[int]) -> None:
        """Remove handles, and their targets from every keyframe."""
        gone = set(indices)
        self._keep_handles([i for i in range(len(self.rest)) if i not in gone])

    def _keep_handles(self, keep: Sequence[int]) -> None:
        self.rest = [self.rest[i] for i in keep]
        self.targets = [self.targets[i] for i in keep]
        self.depths = [self.depths[i] for i in keep]
        self.angles = [self.angles[i] for i in keep]
        self.keyframes = [(f, tuple(t[i] for i in keep)) for f, t in self.keyframes]
        self.objects[self.active].keys = keying.kept_handles(self.objects[self.active].keys,
                                                             keep)

    def drag_handles(self, start: Sequence[Point], indices: Iterable[int], offset) -> None:
        """Targets ``start`` with the handles ``indices`` moved by ``offset``."""
        t = np.asarray(start, float).reshape(-1, 2).copy()
        t[sorted(indices)] += np.asarray(offset, float)
        self.targets = [as_point(q) for q in t]

    def move_in_depth(self, indices: Iterable[int], step: float) -> None:
        """Bring handles forward (``step`` > 0) or send them backward by ``step``; with
        no ``indices``, all of the object's handles (the whole object)."""
        chosen = sorted(indices) or list(range(len(self.rest)))
        if not chosen:
            raise EditError("Add handles to set the object's depth")
        depths = self.objects[self.active].pins()[0]
        for i in chosen:
            depths[i] = float(np.clip(depths[i] + step, -MAX_DEPTH, MAX_DEPTH))
        self.depths = depths

    def set_angle(self, index: int, degrees: float | None) -> None:
        """Fix handle ``index``'s rotation at ``degrees`` counter-clockwise on screen,
        or free it (None), and with it the keys of its angle."""
        if degrees is not None and not np.isfinite(degrees):
            raise EditError("A handle's angle must be a finite number")
        o = self.objects[self.active]
        angles = o.pins()[1]
        angles[index] = None if degrees is None else float(degrees)
        self.angles = angles
        if degrees is None:
            o.keys = tuple(k for k in o.keys if k.channel != (PIN, index))

    def reset_pose(self) -> None:
        """The active object's rest picture: every handle at its rest point, every pinned
        handle's angle at 0 (still pinned) and every bone at rest (within its limits)."""
        o = self.objects[self.active]
        if not self.rest and not o.bones:
            raise EditError("There are no handles or bones to reset")
        self.targets = list(self.rest)
        self.angles = [None if a is None else 0.0 for a in o.pins()[1]]
        o.bones = keying.with_angles(o.bones, {b.name: 0.0 for b in o.bones})

    def inside(self, p) -> bool:
        """Whether ``p`` lies inside the closed contour and outside its holes."""
        at = np.array([p], float)
        return (self.closed and bool(point_in_polygon(at, np.asarray(self.contour, float))[0])
                and not any(point_in_polygon(at, np.asarray(h, float))[0] for h in self.holes))

    # --- the contour ------------------------------------------------------------------
    def add_contour_point(self, p) -> None:
        if self.closed:
            raise EditError("the contour is closed")
        self.contour.append(as_point(p))

    def remove_last_contour_point(self) -> None:
        if self.closed or not self.contour:
            raise EditError("there is no open contour point to remove")
        self.contour.pop()

    def move_contour_point(self, i: int, p) -> None:
        """Move a point (a drag moves it live; :meth:`check_contour` judges the end)."""
        self.contour[i] = as_point(p)

    def check_contour(self) -> None:
        """Raise EditError unless the contour is a simple polygon; holes no longer inside
        it go."""
        try:
            poly = validate_contour(self.contour)
        except ContourError as exc:
            raise EditError(str(exc)) from None
        self.holes = [h for h in self.holes if hole_fits(h, poly)]

    def close_contour(self, points: Sequence, size: tuple[int, int]) -> None:
        """Make ``points`` the closed contour, clipped to the image of ``size`` (w, h);
        handles outside the new shape go."""
        try:
            poly = validate_contour(points)
        except ContourError as exc:
            raise EditError(str(exc)) from None
        w, h = size
        poly[:, 0] = np.clip(poly[:, 0], 0, w)
        poly[:, 1] = np.clip(poly[:, 1], 0, h)
        from ebd.model.prepare import check_separate

        others = [np.asarray(o.contour, float) for k, o in enumerate(self.objects)
                  if k != self.active and o.closed]
        try:
            check_separate(others + [poly], size)
        except UserError:
            raise EditError("The contour reaches into another object; objects must not "
                            "overlap") from None
        self.contour = [as_point(q) for q in poly]
        self.closed = True
        self.holes = [h for h in self.holes if hole_fits(h, poly)]
        self._keep_handles([i for i, r in enumerate(self.rest) if self.inside(r)])

    def set_outline(self, contour, holes, size: tuple[int, int]) -> None:
        """Make ``contour`` with its ``holes`` the closed shape (an object traced from alpha
        or proposed by GrabCut), clipped to the image of ``size``; handles outside the
        new shape go."""
        try:
            poly = validate_contour(contour)
            gaps = validate_holes(list(holes), poly)
        except ContourError as exc:
            raise EditError(str(exc)) from None
        before = self.holes
        self.holes = [[as_point(q) for q in h] for h in gaps]
        try:
            self.close_contour(poly, size)
        except EditError:
            self.holes = before
            raise

    def clear_contour(self) -> None:
        """No contour, and so no holes, handles or keyframes."""
        o = self.objects[self.active]
        o.contour, o.closed, o.holes, o.keyframes = [], False, [], []
        o.bones, o.keys = (), ()
        o.rest, o.targets, o.depths, o.angles = [], [], [], []
