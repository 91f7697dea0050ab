"""Project files (``*.ebd.json``): an image and its objects, each with a contour,
handles, mesh settings and keyframes, and the settings they share.

Two forms load: the single-object form (``contour``, ``handles``, ``mesh``,
``saliency`` and ``animation.keyframes`` at the top level) and the ``objects``
form (a list of such objects, each with its own ``keyframes``). A project is
written back in the single-object form when it holds one object, so files of
one object keep their shape.

An object may have ``bones`` (:mod:`ebd.project.bones`) and ``keys`` on channels
(:mod:`ebd.project.channels`) instead of whole-pose ``keyframes``. A project with either
is written with ``"version": 2`` (:data:`PROJECT_VERSION`); one without is written as
before, without a version (version 1), so older readers still read it.
"""
from __future__ import annotations

import hashlib
import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.io.files import save_json
from ebd.io.paths import check_name, shown
from ebd.io.psd import is_psd
from ebd.io.values import check_near_image, number, point, read_json
from ebd.project.bones import Bone, bone_samples, parse_bones, sample_spacing, sample_targets
from ebd.project.channels import HANDLE, Key, parse_keys
from ebd.project.timeline import (
    Timeline,
    keyframes_json,
    parse_keyframes,
    parse_timeline,
)
from ebd.solver.animation import Keyframe
from ebd.solver.limits import MAX_ANGLE, MAX_CONTOUR_POINTS, MAX_HANDLES, MAX_HOLES, MAX_OBJECTS
from ebd.solver.trimesh import (
    ContourError,
    check_handle_points,
    validate_contour,
    validate_holes,
)

Point = tuple[float, float]
#: A contour that is traced from the image's alpha channel when the image is loaded.
ALPHA = "alpha"
#: The keys of an object; in the single-object form they sit at the top level.
OBJECT_KEYS = ("contour", "holes", "handles", "mesh", "saliency", "keyframes", "layer",
               "bones", "keys")
#: The project format's version: 2 added bones and keys per channel (files without a
#: version are version 1).
PROJECT_VERSION = 2
#: The longest layer name (Photoshop's own limit is 255 characters).
MAX_LAYER_NAME = 255
#: Pin depths and angles are bounded so that their arithmetic stays exact and finite.
MAX_DEPTH = 1e6


@dataclass
class Handle:
    """A control point: where it sits on the rest shape and where it is dragged; its
    ``depth`` (higher in front) and its ``angle`` (degrees counter-clockwise on
    screen; None: the triangles around it turn freely)."""

    rest: Point
    target: Point
    depth: float = 0.0
    angle: float | None = None


@dataclass
class SceneObject:
    """One object: its outline (``contour`` and ``holes``; with ``from_alpha``, traced
    from the image's alpha channel instead), handles, mesh settings and keyframes; with
    a ``layer`` (of a Photoshop image), its pixels are that layer's; its ``bones`` and
    its ``keys`` per channel.

    The solve's handles are the object's handles followed by the points that hold the
    mesh to its bones (:meth:`bone_points`): :meth:`rest_points`, :meth:`targets`,
    :meth:`depths` and :meth:`angles` give them all."""

    contour: list[Point]
    handles: list[Handle] = field(default_factory=list)
    holes: list[list[Point]] = field(default_factory=list)
    max_area: float = defaults.MAX_AREA
    expansion: float = 0.0
    saliency_enabled: bool = True
    from_alpha: bool = False
    keyframes: list[Keyframe] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    layer: str | None = None
    bones: tuple[Bone, ...] = ()
    keys: tuple[Key, ...] = ()

    def bone_points(self) -> tuple[np.ndarray, list[int]]:
        """The points along the bones that hold the mesh, and each one's bone
        (:func:`ebd.project.bones.bone_samples`, about a mesh edge apart)."""
        return bone_samples(self.bones, sample_spacing(self.max_area))

    def rest_points(self) -> np.ndarray:
        own = np.array([h.rest for h in self.handles], dtype=np.float64).reshape(-1, 2)
        return np.concatenate([own, self.bone_points()[0]]) if self.bones else own

    def targets(self, pose: dict[str, float] | None = None) -> np.ndarray:
        """The handles' targets, then the bone points' where the bones of ``pose``
        (default: their still angles) carry them."""
        own = np.array([h.target for h in self.handles], dtype=np.float64).reshape(-1, 2)
        if not self.bones:
            return own
        rest, owners = self.bone_points()
        return np.concatenate([own, sample_targets(self.bones, rest, owners, pose)])

    def depths(self) -> np.ndarray:
        own = np.array([h.depth for h in self.handles], dtype=np.float64)
        return np.concatenate([own, np.zeros(self.solve_handles() - len(own))])

    def angles(self) -> np.ndarray:
        """The handles' angles in degrees, NaN where a handle has none (a bone point
        has none: the mesh turns freely around it)."""
        own = np.array([math.nan if h.angle is None else h.angle for h in self.handles],
                       dtype=np.float64)
        return np.concatenate([own, np.full(self.solve_handles() - len(own), math.nan)])

    def solve_handles(self) -> int:
        """How many handles the solve has: the object's and its bone points."""
        return len(self.handles) + (len(self.bone_points()[0]) if self.bones else 0)

    def to_json(self) -> dict:
        doc = dict(self.extra)
        doc["contour"] = ALPHA if self.from_alpha else [list(map(float, p)) for p in self.contour]
        if self.holes and not self.from_alpha:
            doc["holes"] = [[list(map(float, p)) for p in hole] for hole in self.holes]
        doc["handles"] = [_handle_json(h) for h in self.handles]
        doc["mesh"] = {"max_area": float(self.max_area), "expansion": float(self.expansion)}
        doc["saliency"] = {"enabled": bool(self.saliency_enabled)}
        if self.layer is not None:
            doc["layer"] = self.layer
        if self.bones:
            doc["bones"] = [b.to_json() for b in self.bones]
        if self.keys:
            doc["keys"] = [k.to_json() for k in self.keys]
        return doc


def _handle_json(h: Handle) -> dict:
    doc = {"rest": list(map(float, h.rest)), "target": list(map(float, h.target))}
    if h.depth:
        doc["depth"] = float(h.depth)
    if h.angle is not None:
        doc["angle"] = float(h.angle)
    return doc


@dataclass
class Project:
    """The contents of a project file; ``image`` is resolved against the file's folder."""

    image: Path
    objects: list[SceneObject]
    lambda_s: float = defaults.LAMBDA_S
    lambda_r: float = defaults.LAMBDA_R
    eta: float = defaults.ETA
    timeline: Timeline | None = None  # None: no animation section (the defaults)
    extra: dict = field(default_factory=dict)
    fill: str = defaults.FILL  # how the areas the objects leave are filled (defaults.FILLS)

    def rest_points(self) -> np.ndarray:
        """Every object's handle rest points, in object order."""
        return np.concatenate([o.rest_points() for o in self.objects]).reshape(-1, 2)

    def targets(self) -> np.ndarray:
        """Every object's handle targets, in object order (a scene's request)."""
        return np.concatenate([o.targets() for o in self.objects]).reshape(-1, 2)

    def check_targets(self, size: tuple[int, int]) -> None:
        """Refuse handle targets and keyframes far outside the ``size`` = (W, H) image."""
        for i, obj in enumerate(self.objects):
            of = "" if len(self.objects) == 1 else f"object {i + 1}: "
            owners = obj.bone_points()[1] if obj.bones else []
            check_near_image(obj.targets(), size, f"{of}handle target",
                             [str(j + 1) for j in range(len(obj.handles))]
                             + [f"on bone {obj.bones[b].name}" for b in owners])
            for key in obj.keyframes:
                check_near_image(key.targets, size, f"keyframe at frame {key.frame}: target")
            moves = [(j, k) for j, k in enumerate(obj.keys) if k.channel[0] == HANDLE]
            if moves:
                check_near_image(np.array([k.value for _, k in moves]), size,
                                 "key" if len(self.objects) == 1 else f"object {i + 1}: key",
                                 [f"{j + 1} (handle {k.channel[1]}, frame {k.frame})"
                                  for j, k in moves])

    def to_json(self, path: Path) -> dict:
        """The document written to ``path`` (the image path made relative to it)."""
        try:
            image = Path(os.path.relpath(Path(self.image).resolve(), path.resolve().parent))
        except ValueError:  # another drive
            image = Path(self.image).resolve()
        doc = dict(self.extra)
        doc["image"] = image.as_posix()
        animation = None if self.timeline is None else self.timeline.to_json()
        if len(self.objects) == 1:
            obj = self.objects[0]
            doc.update(obj.to_json())
            if obj.keyframes:
                animation = animation or Timeline().to_json()
                animation["keyframes"] = keyframes_json(obj.keyframes)
        else:
            doc["objects"] = [dict(o.to_json(), keyframes=keyframes_json(o.keyframes))
                              for o in self.objects]
        doc["params"] = {"lambda_s": self.lambda_s, "lambda_r": self.lambda_r, "eta": self.eta}
        doc["fill"] = self.fill
        if animation is not None:
            doc["animation"] = animation
        if any(o.bones or o.keys for o in self.objects):
            doc["version"] = PROJECT_VERSION
        return doc

    def save(self, path: str | Path) -> None:
        """Write the project atomically."""
        path = Path(path)
        save_json(path, self.to_json(path))


def load_project(path: str | Path) -> Project:
    """Read and check a project file; a UserError names any problem."""
    path = Path(path)
    doc = read_json(path, "project")
    if not isinstance(doc, dict):
        raise UserError(f"project {path} must hold a JSON object")
    if "image" not in doc:
        raise UserError(f"project {path} has no 'image'")
    if not isinstance(doc["image"], str) or not doc["image"]:
        raise UserError("the project's 'image' must be a file path")
    image = check_name(path.parent / doc["image"], f"project {shown(path)}'s image")
    version = doc.get("version", 1)
    if version not in (1, PROJECT_VERSION) or isinstance(version, bool):
        raise UserError(f"project {shown(path)} is of version {str(version)[:20]!r}; this ebd "
                        f"reads versions 1 and {PROJECT_VERSION}")
    params = doc.get("params") or {}
    if not isinstance(params, dict):
        raise UserError("the project's 'params' must be an object")
    lambda_s = number(params.get("lambda_s"), "params.lambda_s", defaults.LAMBDA_S)
    lambda_r = number(params.get("lambda_r"), "params.lambda_r", defaults.LAMBDA_R)
    if not 0 < lambda_s < lambda_r <= 1:
        raise UserError(f"params need 0 < lambda_s < lambda_r <= 1 (got {lambda_s:g} and "
                        f"{lambda_r:g})")
    eta = number(params.get("eta"), "params.eta", defaults.ETA)
    if not eta > 0:
        raise UserError("params.eta must be positive")
    fill = doc.get("fill", defaults.FILL)
    if fill not in defaults.FILLS:
        raise UserError(f"the project's 'fill' must be one of {', '.join(defaults.FILLS)} "
                        f"(got {str(fill)[:40]!r})")
    anim_doc = doc.get("animation")
    timeline = None if anim_doc is None else parse_timeline(anim_doc)
    frames = (timeline or Timeline()).frames
    if "objects" in doc:
        if "contour" in doc:
            raise UserError("the project has both 'objects' and a top-level 'contour'")
        if not isinstance(doc["objects"], list) or not doc["objects"]:
            raise UserError("the project's 'objects' must be a non-empty list")
        if len(doc["objects"]) > MAX_OBJECTS:
            raise UserError(f"the project has {len(doc['objects'])} objects; at most "
                            f"{MAX_OBJECTS} are allowed")
        if isinstance(anim_doc, dict) and anim_doc.get("keyframes"):
            raise UserError("with 'objects', keyframes belong to each object, not to "
                            "'animation'")
        objects = []
        for i, obj in enumerate(doc["objects"]):
            if not isinstance(obj, dict):
                raise UserError(f"object {i + 1} must be a JSON object")
            try:
                objects.append(parse_object(obj, obj.get("keyframes", []), frames, True))
            except UserError as exc:
                raise UserError(f"object {i + 1}: {exc}") from None
    else:
        keys = anim_doc.get("keyframes", []) if isinstance(anim_doc, dict) else []
        objects = [parse_object(doc, keys, frames, False)]
    extra = {k: v for k, v in doc.items() if k not in
             ("image", "objects", "params", "animation", "fill", "version") + OBJECT_KEYS}
    check_layers(objects, doc["image"])
    count = sum(o.solve_handles() for o in objects)
    if count > MAX_HANDLES:
        raise UserError(f"the project has {count} handles and bone points; at most "
                        f"{MAX_HANDLES} are allowed")
    return Project(image=image, objects=objects, lambda_s=lambda_s,
                   lambda_r=lambda_r, eta=eta, timeline=timeline, extra=extra, fill=fill)


def _points(value, what: str) -> list[Point]:
    if not isinstance(value, list):
        raise UserError(f"the {what} must be a list of [x, y] points")
    if len(value) > MAX_CONTOUR_POINTS + 1:
        raise UserError(f"the {what} has {len(value)} points; at most "
                        f"{MAX_CONTOUR_POINTS} are allowed")
    return [point(p, f"{what} point {i + 1}") for i, p in enumerate(value)]


def parse_object(doc: dict, keys_doc, frames: int, own_keys: bool) -> SceneObject:
    """One object's keys (``doc``) and its keyframes (``keys_doc``, on a timeline of
    ``frames``); its other keys are kept with it when ``own_keys`` (in the ``objects``
    form; in the single-object form they are the project's). A UserError names any
    problem."""
    layer = doc.get("layer")
    if layer is not None and not (isinstance(layer, str) and 0 < len(layer) <= MAX_LAYER_NAME):
        raise UserError(f"'layer' must be a layer's name, 1 to {MAX_LAYER_NAME} characters")
    if "contour" not in doc and layer is None:
        raise UserError("no 'contour' (a list of points, or \"alpha\") and no 'layer'")
    from_alpha = doc.get("contour", ALPHA) == ALPHA
    contour = [] if from_alpha else _points(doc["contour"], "contour")
    holes_doc = doc.get("holes", [])
    if not isinstance(holes_doc, list) or len(holes_doc) > MAX_HOLES:
        raise UserError(f"'holes' must be a list of at most {MAX_HOLES} point lists")
    if holes_doc and from_alpha:
        raise UserError("a contour traced from alpha has its own holes; drop 'holes'")
    holes = [_points(h, f"hole {i + 1}") for i, h in enumerate(holes_doc)]
    handles_doc = doc.get("handles", [])
    if not isinstance(handles_doc, list):
        raise UserError("'handles' must be a list")
    if len(handles_doc) > MAX_HANDLES:
        raise UserError(f"{len(handles_doc)} handles; at most {MAX_HANDLES} are allowed")
    handles = [_parse_handle(h, i) for i, h in enumerate(handles_doc)]
    mesh, sal = doc.get("mesh") or {}, doc.get("saliency") or {}
    if not all(isinstance(v, dict) for v in (mesh, sal)):
        raise UserError("'mesh' and 'saliency' must be objects")
    max_area = number(mesh.get("max_area"), "mesh.max_area", defaults.MAX_AREA)
    if max_area <= 0:
        raise UserError("mesh.max_area must be positive")
    # a file from before the expansion existed keeps its picture: no expansion
    expansion = number(mesh.get("expansion"), "mesh.expansion",
                       defaults.EXPANSION if from_alpha else 0.0, low=0.0,
                       high=defaults.MAX_EXPANSION)
    keyframes = parse_keyframes(keys_doc, len(handles), frames,
                                "object" if own_keys else "project")
    bones = parse_bones(doc.get("bones", []))
    keys = parse_keys(doc.get("keys", []), len(handles), [b.name for b in bones], frames,
                      [i for i, h in enumerate(handles) if h.angle is not None])
    if keys and keyframes:
        raise UserError("an object has whole-pose 'keyframes' or 'keys' per channel, not "
                        "both")
    extra = {k: v for k, v in doc.items() if k not in OBJECT_KEYS} if own_keys else {}
    obj = SceneObject(contour, handles, holes, max_area, expansion,
                      bool(sal.get("enabled", True)), from_alpha, keyframes, extra, layer,
                      bones, keys)
    if not from_alpha:
        check_bones_inside(obj)
    return obj


def check_bones_inside(obj: SceneObject) -> None:
    """Refuse a bone reaching outside its object's contour or into a hole (its points
    that hold the mesh are checked as handles are)."""
    if not obj.bones:
        return
    try:  # the outline's own faults first: a bone cannot lie inside a broken outline
        validate_holes(obj.holes, validate_contour(obj.contour))
    except ContourError as exc:
        raise UserError(str(exc)) from None
    contour = np.asarray(obj.contour, dtype=np.float64)
    holes = tuple(np.asarray(h, float) for h in obj.holes)
    rest, owners = obj.bone_points()
    for i, bone in enumerate(obj.bones):
        mine = rest[[k for k, o in enumerate(owners) if o == i]]
        try:
            check_handle_points(mine, contour, holes=holes)
        except ContourError:
            raise UserError(f"bone {bone.name!r} lies outside its object") from None


def check_layers(objects: list[SceneObject], image: str) -> None:
    """Refuse layers on an image that has none, an object without a layer beside
    objects with one, and two objects of one layer."""
    named = [o.layer for o in objects if o.layer is not None]
    if not named:
        return
    if not is_psd(image):
        raise UserError(f"'layer' needs a Photoshop image (.psd or .psb), not {image}")
    if len(named) < len(objects):
        raise UserError("with layers, every object needs its 'layer': the others' pixels "
                        "are the background")
    twice = next((name for i, name in enumerate(named) if name in named[:i]), None)
    if twice is not None:
        raise UserError(f"two objects take layer {twice!r}; a layer is one object")


def _parse_handle(doc, i: int) -> Handle:
    if not isinstance(doc, dict) or "rest" not in doc:
        raise UserError(f"handle {i + 1} must be an object with 'rest' and 'target'")
    rest = point(doc["rest"], f"handle {i + 1} rest")
    target = point(doc.get("target", doc["rest"]), f"handle {i + 1} target")
    depth = number(doc.get("depth"), f"handle {i + 1} depth", 0.0, -MAX_DEPTH, MAX_DEPTH)
    angle = doc.get("angle")
    if angle is not None:
        angle = number(angle, f"handle {i + 1} angle", low=-MAX_ANGLE, high=MAX_ANGLE)
    return Handle(rest, target, depth, angle)


def image_outside(project_path: str | Path, image: str | Path) -> bool:
    """Whether a project's image (``image`` as :attr:`Project.image` holds it, joined to the
    project's folder) lies outside that folder: an absolute or ``..`` path leading
    elsewhere, or a symlink (the file's or a folder's on the way) pointing elsewhere.
    Loading such an image needs the user's consent: a shared project could otherwise
    pull any file the user can read into its pictures."""
    real = Path(os.path.realpath(image))  # a symlink loop stays where it is (not outside)
    return not real.is_relative_to(os.path.realpath(Path(project_path).parent))


#: The hash of a file's fingerprint.
FINGERPRINT = "sha256"
#: A fingerprint that no file has: of a file that is not known.
UNKNOWN_FINGERPRINT = "unknown"


def file_fingerprint(path: str | Path) -> str | None:
    """The SHA-256 of a file's bytes (hex), or None when there is no file at ``path``: what
    a writer compares to learn whether the file is still the one it read or wrote. A
    UserError refuses what is not a regular file (opened without waiting on a FIFO)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise UserError(f"{path} is not a regular file")
    with os.fdopen(fd, "rb") as f:
        return hashlib.file_digest(f, FINGERPRINT).hexdigest()


def bytes_fingerprint(data: bytes) -> str:
    """The fingerprint :func:`file_fingerprint` gives a file of ``data``."""
    return hashlib.new(FINGERPRINT, data).hexdigest()
