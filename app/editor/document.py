"""The editor's document: an image, what the user drew and set, undo snapshots.

Everything undoable lives in :class:`ebd.edits.EditState`; an undo step stores the
state before and after a change (a whole drag is one step). The document reads
and writes project files through ``EditState.from_project`` and ``to_project``, and
keeps the fingerprint of the project file as it last read or wrote it, so that a save
over a file another editor has changed since can be asked about.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from ebd.errors import UserError
from ebd.io.files import load_image
from ebd.io.paths import shown
from ebd.io.psd import Pictures, is_psd, layer_names, load_psd
from ebd.io.values import parse_json
from ebd.jobs.deforming import load_traced
from ebd.project.document import (
    UNKNOWN_FINGERPRINT,
    Project,
    bytes_fingerprint,
    file_fingerprint,
    load_project,
)
from ebd.project.edits import EditState
from ebd.project.keying import PlayRange, parse_play_range


class _Snapshot(QUndoCommand):
    def __init__(self, doc: "Document", before: EditState, after: EditState, text: str,
                 merge_id: int):
        super().__init__(text)
        self.doc, self.before, self.after, self._id = doc, before, after, merge_id
        # the frames its states were made at (a merged step's last at the last one's)
        self.before_frame = self.after_frame = doc.current_frame()
        #: whether undo and redo move the playhead to the frame of the state they show (a
        #: reload's: each state is the pose at its own frame)
        self.moves_playhead = False
        self._first = True

    def id(self) -> int:  # noqa: A003 - Qt API
        return self._id

    def mergeWith(self, other) -> bool:  # noqa: N802 - Qt API
        if other.id() != self._id or self._id < 0:
            return False
        self.after, self.after_frame = other.after, other.after_frame
        return True

    def redo(self) -> None:
        if self._first:  # the change is already applied when the step is pushed
            self._first = False
            return
        if self.moves_playhead:
            self.doc.move_playhead(self.after_frame)
        self.doc.set_state(self.after, self.after_frame)

    def undo(self) -> None:
        if self.moves_playhead:
            self.doc.move_playhead(self.before_frame)
        self.doc.set_state(self.before, self.before_frame)


class Document(QObject):
    """The open image and its editable state."""

    #: the state changed by undo, redo, loading or a committed edit
    state_changed = Signal()
    #: the image changed (a new file, or a Photoshop file's objects made of other layers)
    image_changed = Signal()
    #: a new document: an image or a project opened, or work restored (before
    #: image_changed)
    opened = Signal()

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.image: np.ndarray | None = None
        self.has_alpha = False
        self.image_path: Path | None = None
        #: for layered input (a Photoshop file's layers as objects), what they are drawn
        #: over: the composite of the other layers; None for a flat picture
        self.backdrop: np.ndarray | None = None
        #: a Photoshop file's visible pixel layers (the objects it offers), else empty
        self.layer_names: list[str] = []
        self._pictures: dict[tuple[str, ...], Pictures] = {}  # of this file, by layers
        self._layers: tuple[str, ...] = ()  # the layers the pictures are for
        self.path: Path | None = None  # the project file, once saved or opened
        #: the fingerprint of that file as this document read or last wrote it (None: the
        #: file did not exist)
        self.disk_fingerprint: str | None = None
        self.mode = "deform"
        self.play_range = PlayRange()  # kept with the project as its playback
        self.state = EditState()
        self.undo_stack = QUndoStack(self)
        self.extra: dict = {}
        #: keys what a pose edit moved (the rig's auto-key, when on), or None
        self.auto_key: Callable[[EditState], None] | None = None
        #: told of each edit recorded, with the state before (the keys' notes), or None
        self.after_edit: Callable[[EditState], None] | None = None
        #: the playhead's frame, and what poses a state at a frame (at its keys' pose
        #: there, where it has keys): what set_state shows of a step made at another frame
        self.current_frame: Callable[[], int] = lambda: 0
        self.pose_at: Callable[[EditState, int], None] = lambda state, frame: None
        #: moves the playhead to a frame without posing the state there
        self.move_playhead: Callable[[int], None] = lambda frame: None

    # --- state --------------------------------------------------------------------
    @property
    def size(self) -> tuple[int, int]:
        return (0, 0) if self.image is None else (self.image.shape[1], self.image.shape[0])

    def snapshot(self) -> EditState:
        """A copy of the state, to pass to :meth:`commit` after an edit."""
        return self.state.copy()

    def commit(self, before: EditState, text: str, merge_id: int = -1,
               shown_at: int | None = None) -> bool:
        """Record the edit from ``before`` to the current state as one undo step;
        ``shown_at``: the frame the new state is the pose of (a reload's), which its redo
        shows it at, as its undo shows ``before`` at the frame it was made at."""
        if before.same(self.state):
            return False
        step = _Snapshot(self, before, self.state.copy(), text, merge_id)
        if shown_at is not None:
            step.after_frame, step.moves_playhead = shown_at, True
        self.undo_stack.push(step)
        self._follow_layers()
        self.state_changed.emit()
        if self.after_edit is not None:
            self.after_edit(before)
        return True

    def commit_pose(self, before: EditState, text: str) -> bool:
        """Record a move of handles or bones as one undo step, keyed at the current frame
        first when auto-key is on (:attr:`auto_key`, called with the state before)."""
        if self.auto_key is not None:
            self.auto_key(before)
        return self.commit(before, text)

    def set_state(self, state: EditState, made_at: int | None = None) -> None:
        """Replace the state (undo, redo, restore) and announce it; a step's state
        (undone or redone) ``made_at`` another frame than the playhead's is posed at the
        playhead's, as a scrub there shows it (an unkeyed pose was the frame's it was
        made at)."""
        self.state = state.copy()
        frame = self.current_frame()
        if made_at is not None and made_at != frame:
            self.pose_at(self.state, frame)
        self._follow_layers()
        self.state_changed.emit()

    def layer_pictures(self, layers: tuple[str, ...]) -> Pictures:
        """The open Photoshop file's pictures with ``layers`` as the objects (the
        flattened picture for none), read once for each set of layers."""
        if layers not in self._pictures:
            if len(self._pictures) >= 4:
                self._pictures.pop(next(iter(self._pictures)))
            self._pictures[layers] = load_psd(self.image_path, layers)
        return self._pictures[layers]

    def _follow_layers(self) -> None:
        """Make the pictures those of the state's layers (a Photoshop file's objects:
        their pixels over the composite of the other layers), announcing a new image."""
        layers = self.state.layers()
        if not self.layer_names or layers == self._layers:
            return
        pictures = self.layer_pictures(layers)
        self._set_image(pictures, self.image_path, layers)
        self.image_changed.emit()

    @property
    def dirty(self) -> bool:
        return not self.undo_stack.isClean()

    # --- files ----------------------------------------------------------------------
    def open_image(self, path: str | Path,
                   display_scale: Callable[[tuple[int, int]], float] | None = None) -> None:
        """Start a new document on an image file, with the mesh density and grid cell of
        the view that shows it: ``display_scale(size)`` display pixels per image pixel
        (none: at full size); raises UserError and keeps the current document when the
        file cannot be read."""
        path = Path(path)
        if is_psd(path):
            names = layer_names(path)
            pictures = load_psd(path)
        else:
            names, pictures = [], Pictures(*load_image(path))
        self._set_image(pictures, path, (), names)
        self.path, self.disk_fingerprint = None, None
        self.extra, self.play_range = {}, PlayRange()
        scale = 1.0 if display_scale is None else display_scale(self.size)
        self.state = EditState.for_image(self.size, scale)
        self.undo_stack.clear()
        self.opened.emit()
        self.image_changed.emit()
        self.state_changed.emit()

    def open_project(self, path: str | Path, project: Project | None = None,
                     fingerprint: str | None = None) -> None:
        """Open a project file (``project``: its contents, when already read, and
        ``fingerprint`` the file's, taken before it was read); raises UserError and keeps
        the current document on failure."""
        path = Path(path)
        if project is None:
            fingerprint = file_fingerprint(path)
            project = load_project(path)
        self._show(project, path, path)
        self.disk_fingerprint = fingerprint

    def restore(self, project: Project, source: Path, path: Path | None,
                base: str | None) -> None:
        """Show work read from the autosave file ``source`` as unsaved changes to the
        project file ``path`` (None: never saved) as it was when its fingerprint was
        ``base``; raises UserError as open_project."""
        self._show(project, source, path)
        self.disk_fingerprint = base
        self.undo_stack.resetClean()

    def disk_changed(self) -> bool:
        """Whether the project file is no longer the one this document read or last wrote:
        another writer changed, replaced or deleted it since (a UserError when it is no
        longer a regular file)."""
        return self.path is not None and file_fingerprint(self.path) != self.disk_fingerprint

    def reload(self, project: Project, fingerprint: str | None, replace: bool) -> bool:
        """Replace the work with the project file's ``project`` as just read again (its
        ``fingerprint`` taken before), as one undo step when it is of the same image;
        otherwise only with ``replace``, as a new document. False when nothing changed
        (an undo step could not hold it and ``replace`` was not given)."""
        if Path(project.image).resolve() != self.image_path:
            if not replace:
                return False
            self.open_project(self.path, project, fingerprint)
            return True
        pictures = load_traced(project)
        size = (pictures.image.shape[1], pictures.image.shape[0])
        if size != self.size:
            if not replace:
                return False
            self._show(project, self.path, self.path, pictures)
        else:
            state, mode, extra = EditState.from_project(project, size, self.path)
            play_range = self._play_range(extra, self.path)
            self.mode, self.extra, self.play_range = mode, extra, play_range
            before, self.state = self.state, state
            self.commit(before, "Reload from disk",
                        shown_at=min(play_range.frame, state.n_frames - 1))
        self.disk_fingerprint = fingerprint
        self.undo_stack.setClean()
        return True

    def _show(self, project: Project, source: Path, path: Path | None,
              pictures: Pictures | None = None) -> None:
        if pictures is None:
            pictures = load_traced(project)
        rgba = pictures.image
        state, mode, extra = EditState.from_project(project, (rgba.shape[1], rgba.shape[0]),
                                                    source)
        play_range = self._play_range(extra, source)
        image = Path(project.image)
        self._set_image(pictures, image, state.layers(),
                        layer_names(image) if is_psd(image) else [])
        self.path, self.mode, self.extra, self.play_range = path, mode, extra, play_range
        self.state = state
        self.undo_stack.clear()
        self.opened.emit()
        self.image_changed.emit()
        self.state_changed.emit()

    def _set_image(self, pictures: Pictures, path: Path, layers: tuple[str, ...],
                   names: list[str] | None = None) -> None:
        """Show ``pictures`` of the file ``path`` with ``layers`` as objects (``names``: a
        new file's layers offered; None: the same file's)."""
        resolved = path.resolve()  # first: a failure changes nothing
        if names is not None:
            self.layer_names, self._pictures = names, {layers: pictures}
        self.image, self.has_alpha = pictures.image, pictures.has_alpha
        self.backdrop, self._layers = pictures.backdrop, layers
        self.image_path = resolved

    @staticmethod
    def _play_range(extra: dict, path: Path) -> PlayRange:
        """The ``playback`` of a project file ``path``'s other keys ``extra`` (taken out
        of them)."""
        try:
            return parse_play_range(extra.pop("playback", None))
        except UserError as exc:
            raise UserError(f"project {shown(path)}: {exc}") from None

    def to_project(self) -> Project:
        """The document as a project (image path absolute; made relative on save)."""
        extra = dict(self.extra)
        playback = dataclasses.replace(self.play_range, frame=self.current_frame()).to_json()
        if playback is not None:
            extra["playback"] = playback
        return self.state.to_project(self.image_path, self.mode, extra)

    def save(self, path: str | Path) -> None:
        """Write the project atomically, keep the fingerprint of what was written, and mark
        the document clean."""
        if self.image is None:
            raise UserError("there is no image to save a project for")
        path, project = Path(path), self.to_project()
        project.save(path)
        self.path, self.disk_fingerprint = path, written_fingerprint(path, project)
        self.undo_stack.setClean()


def written_fingerprint(path: Path, project: Project) -> str:
    """The fingerprint of the project file just written at ``path``, read back: when it no
    longer holds ``project`` (another writer replaced it at once), one no file has."""
    try:
        data = path.read_bytes()
        held = parse_json(data.decode("utf-8"))
    except (OSError, ValueError, UserError):  # UnicodeDecodeError is a ValueError
        return UNKNOWN_FINGERPRINT
    ours = parse_json(json.dumps(project.to_json(path)))
    return bytes_fingerprint(data) if held == ours else UNKNOWN_FINGERPRINT
