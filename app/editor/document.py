"""The editor's document: an image, what the user drew and set, undo snapshots.

Everything undoable lives in :class:`ebd.edits.EditState`; an undo step stores the
state before and after a change (a whole drag is one step). The document reads
and writes project files through ``EditState.from_project`` and ``to_project``.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from ..edits import EditState
from ..errors import UserError
from ..files import load_image
from ..outline import trace_alpha_objects
from ..project import Project, load_project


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
    def open_image(self, path: str | Path,
                   display_scale: Callable[[tuple[int, int]], float] | None = None) -> None:
        """Start a new document on an image file, with the mesh density and grid cell of
        the view that shows it: ``display_scale(size)`` display pixels per image pixel
        (none: at full size); raises UserError and keeps the current document when the
        file cannot be read."""
        rgba, has_alpha = load_image(path)
        self._set_image(rgba, has_alpha, Path(path))
        self.path = None
        self.extra = {}
        scale = 1.0 if display_scale is None else display_scale(self.size)
        self.state = EditState.for_image(self.size, scale)
        self.undo_stack.clear()
        self.image_changed.emit()
        self.state_changed.emit()

    def open_project(self, path: str | Path, project: Project | None = None) -> None:
        """Open a project file (``project``: its contents, when already read); raises
        UserError and keeps the current document on failure."""
        path = Path(path)
        self._show(project or load_project(path), path, path)

    def restore(self, project: Project, source: Path, path: Path | None) -> None:
        """Show work read from the autosave file ``source`` as unsaved changes to the
        project file ``path`` (None: never saved); raises UserError as open_project."""
        self._show(project, source, path)
        self.undo_stack.resetClean()

    def _show(self, project: Project, source: Path, path: Path | None) -> None:
        rgba, has_alpha = load_image(project.image)
        trace_alpha_objects(project, rgba, has_alpha)
        state, mode, extra = EditState.from_project(project, (rgba.shape[1], rgba.shape[0]),
                                                    source)
        self._set_image(rgba, has_alpha, Path(project.image))
        self.path, self.mode, self.extra = path, mode, extra
        self.state = state
        self.undo_stack.clear()
        self.image_changed.emit()
        self.state_changed.emit()

    def _set_image(self, rgba: np.ndarray, has_alpha: bool, path: Path) -> None:
        self.image, self.has_alpha, self.image_path = rgba, has_alpha, path.resolve()

    def to_project(self) -> Project:
        """The document as a project (image path absolute; made relative on save)."""
        return self.state.to_project(self.image_path, self.mode, self.extra)

    def save(self, path: str | Path) -> None:
        """Write the project atomically and mark the document clean."""
        if self.image is None:
            raise UserError("there is no image to save a project for")
        self.to_project().save(path)
        self.path = Path(path)
        self.undo_stack.setClean()
