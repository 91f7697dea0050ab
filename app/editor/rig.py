"""The rig's side of the editor: the bone tool, the dope sheet and the curve editor as
docks, auto-key, and copy and paste of keys and of whole poses. Every edit is one undo
step, made with the Qt-free rules of :mod:`ebd.project.keying` and
:mod:`ebd.project.rigging`.
"""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QAction
from PySide6.QtWidgets import (
    QDockWidget,
    QHBoxLayout,
    QPushButton,
    QScrollArea,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from ebd.editor.bone_tool import BoneTool
from ebd.editor.curve_editor import CurveEditor
from ebd.editor.dope_sheet import DopeSheet
from ebd.editor.host import EditorWindow
from ebd.project import keying
from ebd.project.channels import HANDLE, PIN, Key
from ebd.project.easing import Easing
from ebd.project.edits import EditState

#: The dope sheet's row names of handle channels (a bone's row is its name).
ROW_NAMES = {HANDLE: "handle {}", PIN: "pin {}"}


class RigController:
    """Bones, keys per channel and their docks for the window's document."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc
        window.tools["bones"] = BoneTool(window)
        self.clip: list[Key] = []
        self.pose_clip: keying.Pose | None = None
        self.auto_key_action = QAction("&Auto-Key", window)
        self.auto_key_action.setCheckable(True)
        self.auto_key_action.setStatusTip("Key what a move of handles or bones moved, at the "
                                          "current frame")
        self.doc.auto_key = self.auto_key
        self.sheet = DopeSheet()
        self.curves = CurveEditor()
        self.dope_dock = self._dock("Dope Sheet", "dope_sheet", self._sheet_panel(),
                                    Qt.BottomDockWidgetArea)
        self.curve_dock = self._dock("Curve Editor", "curve_editor", self.curves,
                                     Qt.RightDockWidgetArea)
        # tabs beside the timeline and the energy plot, shown with the Bones tool or from
        # the View menu: the window keeps its layout and its smallest size until then
        window.tabifyDockWidget(window.timeline_dock, self.dope_dock)
        window.tabifyDockWidget(window.plot_dock, self.curve_dock)
        window.timeline_dock.raise_()
        window.plot_dock.raise_()
        self.dope_dock.hide()
        self.curve_dock.hide()
        self.sheet.scrubbed.connect(lambda f: self.w.timeline.set_frame(f))
        self.sheet.moved.connect(self.move_keys)
        self.sheet.delete_requested.connect(self.delete_keys)
        self.sheet.copy_requested.connect(self.copy_keys)
        self.sheet.paste_requested.connect(self.paste_keys)
        self.sheet.selection_changed.connect(self.show_curve)
        self.curves.changed.connect(self.set_easing)
        self.doc.state_changed.connect(self.refresh)
        self.w.timeline.frame_changed.connect(self.show_frame)

    def show_docks(self, on: bool = True) -> None:
        """Bring the dope sheet and the curve editor to the front (the Bones tool does)."""
        if on:
            for dock in (self.dope_dock, self.curve_dock):
                dock.show()
                dock.raise_()

    def _sheet_panel(self) -> QWidget:
        box = QWidget()
        auto = QToolButton()
        auto.setDefaultAction(self.auto_key_action)
        self.copy_pose_button = QPushButton("Copy pose")
        self.copy_pose_button.clicked.connect(self.copy_pose)
        self.paste_pose_button = QPushButton("Paste pose")
        self.paste_pose_button.clicked.connect(self.paste_pose)
        row = QHBoxLayout()
        for widget in (auto, self.copy_pose_button, self.paste_pose_button):
            row.addWidget(widget)
        row.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(self.sheet)
        col = QVBoxLayout(box)
        col.setContentsMargins(2, 2, 2, 2)
        col.addLayout(row)
        col.addWidget(scroll, 1)
        return box

    def _dock(self, title: str, name: str, widget: QWidget, area) -> QDockWidget:
        dock = QDockWidget(title, self.w)
        dock.setObjectName(name)
        dock.setWidget(widget)
        self.w.addDockWidget(area, dock)
        return dock

    # --- what the docks show ---------------------------------------------------------
    @property
    def frame(self) -> int:
        return self.w.keyframes.current_frame

    def refresh(self) -> None:
        """Show the active object's rows and keys, and the selected key's easing."""
        s = self.doc.state
        o = s.objects[s.active]
        rows = [(ROW_NAMES[c[0]].format(c[1] + 1) if c[0] in ROW_NAMES else c[1], c)
                for c in keying.channel_rows(o)]
        keys: dict[tuple, dict[int, str]] = {}
        for k in keying.object_keys(o, s.interpolation):
            keys.setdefault(k.channel, {})[k.frame] = k.easing.kind
        self.sheet.show_keys(rows, keys, s.n_frames, self.w.timeline.bar.frame)
        self.show_curve()

    def show_frame(self, frame: int) -> None:
        """Move the dope sheet's playhead (a frame of playback changes no keys)."""
        self.sheet.frame = frame
        self.sheet.update()

    def curve_key(self) -> keying.KeyId | None:
        """The key the curve editor shows: the first selected (by frame)."""
        chosen = sorted(self.sheet.selected, key=lambda k: (k[1], str(k[0])))
        return chosen[0] if chosen else None

    def show_curve(self) -> None:
        s = self.doc.state
        o, key = s.objects[s.active], self.curve_key()
        found = None if key is None else keying.key_at(o, key, s.interpolation)
        if found is None:
            self.curves.show_key(None, "")
            return
        after = keying.next_key(o, key, s.interpolation)
        kind, which = key[0]
        name = f"handle {which + 1}" if kind == HANDLE else which
        span = f"frame {key[1]} to {after.frame}" if after else f"frame {key[1]} (the last key)"
        self.curves.show_key(found.easing, f"{name}: {span}")

    # --- edits ----------------------------------------------------------------------
    def _edit(self, text: str, change) -> bool:
        """One undo step of ``change(object, state)`` on the active object; the current
        frame then shows the new keys' pose."""
        def apply(s: EditState) -> None:
            change(s.objects[s.active], s)
            s.show_frame(self.frame)
        return self.w.objects.edit(text, apply)

    def move_keys(self, by: int) -> None:
        chosen = set(self.sheet.selected)
        n = len(chosen)
        if self._edit(f"Move {n} key{'s' * (n != 1)}", lambda o, s: keying.move_keys(
                o, chosen, by, s.interpolation, s.n_frames)):
            self.sheet.select({(c, f + by) for c, f in chosen})
        self.sheet.update()

    def delete_keys(self) -> None:
        chosen = set(self.sheet.selected)
        n = len(chosen)
        self._edit(f"Delete {n} key{'s' * (n != 1)}", lambda o, s: keying.delete_keys(
            o, chosen, s.interpolation, s.n_frames))

    def copy_keys(self) -> None:
        s = self.doc.state
        self.clip = keying.copy_keys(s.objects[s.active], self.sheet.selected, s.interpolation)
        self.w.note(f"Copied {len(self.clip)} keys")

    def paste_keys(self) -> None:
        if not self.clip:
            self.w.note("Copy keys first (select them, Ctrl+C)")
            return
        clip, frame = list(self.clip), self.frame
        if self._edit(f"Paste {len(clip)} keys at frame {frame}", lambda o, s: keying.paste_keys(
                o, clip, frame, s.interpolation, s.n_frames)):
            self.sheet.select({(k.channel, k.frame + frame) for k in clip})

    def set_easing(self, easing: Easing) -> None:
        key = self.curve_key()
        if key is None:
            return
        self._edit(f"Easing {easing.kind}", lambda o, s: keying.set_easing(
            o, key, easing, s.interpolation, s.n_frames))

    def copy_pose(self) -> None:
        s = self.doc.state
        self.pose_clip = keying.copy_pose(s.objects[s.active])
        self.w.note("Copied the pose")

    def paste_pose(self) -> None:
        if self.pose_clip is None:
            self.w.note("Copy a pose first")
            return
        before = self.doc.snapshot()
        s = self.doc.state
        try:
            keying.paste_pose(s.objects[s.active], self.pose_clip)
        except keying.EditError as exc:
            self.w.note(str(exc))
            return
        self.doc.commit_pose(before, "Paste pose")

    def auto_key(self, before: EditState) -> None:
        """With auto-key on, key at the current frame what the edit from ``before`` moved."""
        s = self.doc.state
        if not self.auto_key_action.isChecked() or len(before.objects) != len(s.objects):
            return
        for old, new in zip(before.objects, s.objects):
            try:
                keying.auto_key(old, new, self.frame, s.interpolation, s.n_frames)
            except keying.EditError as exc:
                self.w.note(str(exc))
