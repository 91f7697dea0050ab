"""The editor's document: an image, what the user drew and set, undo snapshots.

Everything undoable lives in :class:`EditState`; an undo step stores the
state before and after a change (a whole drag is one step). The document
reads and writes DESIGN.md's project files, extended with the editor's
``mode`` and a ``resize`` section (output size, method, parameters and the
protect mask as an embedded PNG).
"""
from __future__ import annotations

import base64
import copy
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from solver.animation import Keyframe
from solver.deform import METHODS as DEFORM_METHODS
from solver.limits import MAX_GAMMA, MAX_SIDE
from solver.resize import METHODS as RESIZE_METHODS

from ..animation import Animation, check_keyframes, parse_animation
from ..errors import UserError
from ..files import load_image
from ..project import DEFAULT_MAX_AREA, Handle, Project, load_project
from ..values import number, whole

MODES = ("deform", "resize")


@dataclass
class EditState:
    """What undo and redo restore."""

    contour: list[tuple[float, float]] = field(default_factory=list)
    closed: bool = False
    rest: list[tuple[float, float]] = field(default_factory=list)
    targets: list[tuple[float, float]] = field(default_factory=list)
    max_area: float = DEFAULT_MAX_AREA
    saliency_enabled: bool = True
    lambda_s: float = 0.33
    lambda_r: float = 0.75
    deform_method: str = "ebd"
    out_size: tuple[int, int] = (0, 0)
    resize_method: str = "ebd"
    gamma: float = 2.0
    cell: float = 16.0
    protect: np.ndarray | None = None  # (H, W) bool
    keyframes: list[tuple[int, tuple]] = field(default_factory=list)  # (frame, targets)
    fps: float = 24.0
    n_frames: int = 48
    interpolation: str = "linear"

    def animation(self) -> Animation:
        """The timeline as an :class:`app.animation.Animation`."""
        keys = [Keyframe(f, np.asarray(t, float).reshape(-1, 2)) for f, t in self.keyframes]
        return Animation(self.fps, self.n_frames, self.interpolation, keys)

    def copy(self) -> "EditState":
        return copy.deepcopy(self)

    def same(self, other: "EditState") -> bool:
        """Whether two states are equal (masks compared by value)."""
        a, b = vars(self).copy(), vars(other).copy()
        pa, pb = a.pop("protect"), b.pop("protect")
        if (pa is None) != (pb is None) or (pa is not None and not np.array_equal(pa, pb)):
            return False
        return a == b

    def mesh_key(self) -> tuple:
        """What a deformation precompute depends on (targets excluded)."""
        return (tuple(self.contour), self.closed, tuple(self.rest), self.max_area,
                self.saliency_enabled, self.lambda_s, self.lambda_r, self.deform_method)

    def grid_key(self) -> tuple:
        """What a resizing precompute depends on (the output size excluded)."""
        mask = None if self.protect is None else self.protect.tobytes()
        return (self.resize_method, self.gamma, self.cell, hash(mask))


class _Snapshot(QUndoCommand):
    def __init__(self, doc: "Document", before: EditState, after: EditState, text: str,
                 merge_id: int):
        super().__init__(text)
        self.doc, self.before, self.after, self._id = doc, before, after, merge_id
        self._first = True

    def id(self) -> int:  # noqa: A003 - Qt API
        return self._id

    def mergeWith(self, other) -> bool:  # noqa: N802 - Qt API
        if other.id() != self._id or self._id < 0:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        if self._first:  # the change is already applied when the step is pushed
            self._first = False
            return
        self.doc.set_state(self.after)

    def undo(self) -> None:
        self.doc.set_state(self.before)


class Document(QObject):
    """The open image and its editable state."""

    #: the state changed by undo, redo, loading or a committed edit
    state_changed = Signal()
    #: the image changed (a new file)
    image_changed = Signal()

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.image: np.ndarray | None = None
        self.has_alpha = False
        self.image_path: Path | None = None
        self.path: Path | None = None  # the project file, once saved or opened
        self.mode = "deform"
        self.state = EditState()
        self.undo_stack = QUndoStack(self)
        self.extra: dict = {}

    # --- state --------------------------------------------------------------------
    @property
    def size(self) -> tuple[int, int]:
        return (0, 0) if self.image is None else (self.image.shape[1], self.image.shape[0])

    def snapshot(self) -> EditState:
        """A copy of the state, to pass to :meth:`commit` after an edit."""
        return self.state.copy()

    def commit(self, before: EditState, text: str, merge_id: int = -1) -> bool:
        """Record the edit from ``before`` to the current state as one undo step."""
        if before.same(self.state):
            return False
        self.undo_stack.push(_Snapshot(self, before, self.state.copy(), text, merge_id))
        self.state_changed.emit()
        return True

    def set_state(self, state: EditState) -> None:
        """Replace the state (undo, redo, restore) and announce it."""
        self.state = state.copy()
        self.state_changed.emit()

    @property
    def dirty(self) -> bool:
        return not self.undo_stack.isClean()

    # --- files ----------------------------------------------------------------------
    def open_image(self, path: str | Path) -> None:
        """Start a new document on an image file; raises UserError and keeps the
        current document when the file cannot be read."""
        rgba, has_alpha = load_image(path)
        self._set_image(rgba, has_alpha, Path(path))
        self.path = None
        self.extra = {}
        self.state = EditState(out_size=self.size)
        self.undo_stack.clear()
        self.image_changed.emit()
        self.state_changed.emit()

    def open_project(self, path: str | Path) -> None:
        """Open a project file; raises UserError and keeps the current document on failure."""
        project = load_project(path)
        rgba, has_alpha = load_image(project.image)
        state, mode, extra = _state_from_project(project, rgba, Path(path))
        self._set_image(rgba, has_alpha, Path(project.image))
        self.path, self.mode, self.extra = Path(path), mode, extra
        self.state = state
        self.undo_stack.clear()
        self.image_changed.emit()
        self.state_changed.emit()

    def _set_image(self, rgba: np.ndarray, has_alpha: bool, path: Path) -> None:
        self.image, self.has_alpha, self.image_path = rgba, has_alpha, path.resolve()

    def to_project(self) -> Project:
        """The document as a project (image path absolute; made relative on save)."""
        s = self.state
        extra = dict(self.extra)
        extra["mode"] = self.mode
        extra["method"] = s.deform_method
        extra["contour_closed"] = s.closed
        resize = {"size": list(map(int, s.out_size)), "method": s.resize_method,
                  "gamma": s.gamma, "cell": s.cell}
        if s.protect is not None and s.protect.any():
            resize["protect_png"] = _mask_to_png(s.protect)
        extra["resize"] = resize
        if s.keyframes:
            extra["animation"] = s.animation().to_json()
        else:
            extra.pop("animation", None)
        return Project(image=self.image_path, contour=list(s.contour),
                       handles=[Handle(tuple(r), tuple(t)) for r, t in zip(s.rest, s.targets)],
                       max_area=s.max_area, saliency_enabled=s.saliency_enabled,
                       lambda_s=s.lambda_s, lambda_r=s.lambda_r, extra=extra)

    def save(self, path: str | Path) -> None:
        """Write the project atomically and mark the document clean."""
        if self.image is None:
            raise UserError("there is no image to save a project for")
        self.to_project().save(path)
        self.path = Path(path)
        self.undo_stack.setClean()


def _state_from_project(project: Project, rgba: np.ndarray, path: Path):
    extra = dict(project.extra)
    h, w = rgba.shape[:2]
    mode = extra.pop("mode", "deform")
    if mode not in MODES:
        raise UserError(f"project {path}: unknown mode {mode!r}")
    method = extra.pop("method", "ebd")
    if method not in DEFORM_METHODS:
        raise UserError(f"project {path}: unknown deformation method {method!r}")
    closed = extra.pop("contour_closed", len(project.contour) >= 3)
    resize = extra.pop("resize", {}) or {}
    if not isinstance(resize, dict):
        raise UserError(f"project {path}: 'resize' must be an object")
    size = resize.get("size", [w, h])
    if not isinstance(size, list) or len(size) != 2:
        raise UserError(f"project {path}: resize.size must be two positive numbers")
    try:
        size = tuple(whole(v, "resize.size", 1, MAX_SIDE) for v in size)
        gamma = number(resize.get("gamma"), "resize.gamma", 2.0, low=1.0, high=MAX_GAMMA)
        cell = number(resize.get("cell"), "resize.cell", 16.0, low=1e-3)
        project.check_targets((w, h))
        anim = parse_animation(extra.pop("animation", {}) or {}, len(project.handles))
        check_keyframes(anim, (w, h))
    except UserError as exc:
        raise UserError(f"project {path}: {exc}") from None
    r_method = resize.get("method", "ebd")
    if r_method not in RESIZE_METHODS:
        raise UserError(f"project {path}: unknown resize method {r_method!r}")
    protect = None
    if resize.get("protect_png"):
        protect = _mask_from_png(resize["protect_png"], (w, h), path)
    state = EditState(
        keyframes=[(k.frame, tuple(map(tuple, k.targets))) for k in anim.keyframes],
        fps=anim.fps, n_frames=anim.frames, interpolation=anim.interpolation,
        contour=[tuple(p) for p in project.contour], closed=bool(closed),
        rest=[tuple(hd.rest) for hd in project.handles],
        targets=[tuple(hd.target) for hd in project.handles],
        max_area=project.max_area, saliency_enabled=project.saliency_enabled,
        lambda_s=project.lambda_s, lambda_r=project.lambda_r, deform_method=method,
        out_size=size, resize_method=r_method, gamma=gamma, cell=cell, protect=protect)
    return state, mode, extra


def _mask_to_png(mask: np.ndarray) -> str:
    buf = io.BytesIO()
    Image.fromarray(mask.astype(np.uint8) * 255).save(buf, "PNG", optimize=True)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _mask_from_png(text: str, size: tuple[int, int], path: Path) -> np.ndarray:
    try:
        im = Image.open(io.BytesIO(base64.b64decode(text, validate=True)))
        im.load()
    except Exception:
        raise UserError(f"project {path}: the protect mask is not a readable PNG") from None
    if im.size != size:
        raise UserError(f"project {path}: the protect mask is {im.size[0]}x{im.size[1]}, "
                        f"the image {size[0]}x{size[1]}")
    return np.asarray(im.convert("L")) > 127
