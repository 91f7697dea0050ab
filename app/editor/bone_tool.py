"""The bone tool: draw bones inside the active object, select and delete them, and pose
them by forward kinematics (drag a bone's tail) or inverse kinematics (Ctrl-drag a
chain's end).

Press at a bone's head and release at its tail to draw it (Shift-press at a bone's tail:
a child of that bone). A click on a bone selects it; Delete removes it with the bones
below it; Escape cancels a drag. The rules are :mod:`ebd.project.rigging`'s; each
gesture is one undo step, and a pose goes through
:meth:`ebd.editor.document.Document.commit_pose` (auto-key).
"""
from __future__ import annotations

import math
from collections.abc import Callable

import moderngl
import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication

from ebd.editor.bone_overlay import bone_overlays
from ebd.editor.tools import Tool, ToolHost, colours, resting_handles
from ebd.project import rigging
from ebd.project.keying import EditError

DRAFT = (1.0, 1.0, 1.0, 0.8)


class BoneTool(Tool):
    """Draw, select, delete and pose the active object's bones."""

    def __init__(self, editor: ToolHost):
        super().__init__(editor)
        self._selected: str | None = None
        #: Called with the selected bone's name (None: none) when the selection changes.
        self.selection_changed: list[Callable[[str | None], None]] = []
        self._draw: tuple[np.ndarray, str | None] | None = None  # head, parent
        self._cursor: np.ndarray | None = None
        self._turn: tuple[str, tuple, np.ndarray] | None = None  # bone, start pose, press
        self._ik: str | None = None  # the chain's end bone
        self._before = None

    @property
    def selected(self) -> str | None:
        """The selected bone's name (None: none)."""
        return self._selected

    @selected.setter
    def selected(self, name: str | None) -> None:
        if name != self._selected:
            self._selected = name
            for call in self.selection_changed:
                call(name)

    @property
    def obj(self):
        s = self.doc.state
        return s.objects[s.active]

    def press(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        p = np.asarray(p, float)
        o, radius = self.obj, self.canvas.pick_radius()
        mods = event.modifiers()
        self._before = self.doc.snapshot()
        tail = rigging.tail_at(o.bones, p, radius)
        if tail is not None and mods & Qt.ControlModifier:
            self._ik = self.selected = tail
        elif tail is not None and mods & Qt.ShiftModifier:
            self._draw = (rigging.posed_tails(o.bones)[tail], tail)
        elif tail is not None:
            self.selected = tail
            self._turn = (tail, o.bones, p)
        else:
            hit = rigging.bone_at(o.bones, p, radius)
            if hit is not None:
                self.selected = hit
            else:
                self.selected = None
                self._draw = (p, None)
        self._cursor = p
        self.canvas.update()

    def move(self, p, event) -> None:
        p = np.asarray(p, float)
        self._cursor = p
        o = self.obj
        if self._turn is not None:
            name, start, p0 = self._turn
            rigging.turn_bone(o, name, start, p0, p)
            self.editor.sync()
        elif self._ik is not None:
            rigging.drag_chain(o, self._ik, p)
            self.editor.sync()
        self.canvas.update()

    def release(self, p, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        if self._turn is not None:
            self._turn = None
            self.doc.commit_pose(self._before, "Turn bone")
        elif self._ik is not None:
            self._ik = None
            self.doc.commit_pose(self._before, "Pose chain")
        elif self._draw is not None:
            head, parent = self._draw
            self._draw = None
            click = QApplication.startDragDistance() / self.canvas.zoom  # scene units
            if math.dist(head, p) < max(click, rigging.MIN_BONE_LENGTH):
                if parent is not None:  # a Shift-click on a tail: no child of a pixel
                    self.editor.note(rigging.NO_LENGTH)
                self.canvas.update()  # a click on the canvas: it only took the selection
                return
            try:
                self.selected = rigging.add_bone(self.obj, head, p, parent)
            except EditError as exc:
                self.editor.note(str(exc))  # the work is kept: nothing changed
            else:
                self.doc.commit(self._before, "Add bone")
        self.canvas.update()

    def delete_selected(self) -> None:
        if self.selected is None or all(b.name != self.selected for b in self.obj.bones):
            return
        before = self.doc.snapshot()
        n = rigging.delete_bone(self.obj, self.selected)
        self.selected = None
        self.doc.commit(before, "Delete bone" if n == 1 else f"Delete {n} bones")

    def key(self, event) -> bool:
        if event.key() in (Qt.Key_Delete, Qt.Key_Backspace):
            self.delete_selected()
            return True
        if event.key() == Qt.Key_Escape and (self._draw or self._turn or self._ik):
            if self._turn or self._ik:  # the pose goes back to where the drag began
                self.doc.set_state(self._before)
            self._draw = self._turn = self._ik = None
            self.canvas.update()
            return True
        return False

    def overlays(self) -> list:
        out = resting_handles(self.editor) + bone_overlays(self.obj.bones, self.selected)
        if self._draw is not None and self._cursor is not None:
            draft = np.array([self._draw[0], self._cursor])
            out.append((draft, colours(DRAFT, 2), moderngl.LINES, 1.0))
        return out
