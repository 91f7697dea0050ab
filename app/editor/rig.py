"""The rig's side of the editor: the bone tool, the dope sheet and the curve editor as
docks, auto-key, and copy and paste of keys and of whole poses. Every edit is one undo
step, made with the Qt-free rules of :mod:`ebd.project.keying` and
:mod:`ebd.project.rigging`.
"""
from __future__ import annotations

import dataclasses

from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QAction
from PySide6.QtWidgets import (
    QDockWidget,
    QHBoxLayout,
    QPushButton,
    QScrollArea,
    QTabBar,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from ebd.editor.bone_tool import BoneTool
from ebd.editor.curve_editor import CURVE_TIMES, CurveEditor
from ebd.editor.dope_sheet import DopeSheet
from ebd.editor.host import EditorWindow
from ebd.project import keying
from ebd.project.channels import BONE, Key
from ebd.project.easing import Easing
from ebd.project.edits import EditState

#: How many of its rows the dope sheet shows at least when the Bones tool brings it up.
ROWS_SHOWN = 6


def row_name(channel) -> str:
    """A channel's row in the dope sheet: a bone by its name, a handle or pin by number."""
    return channel[1] if channel[0] == BONE else keying.channel_name(channel)


def identity(obj) -> tuple:
    """What tells an object from the others while keys copied from it wait to be pasted:
    its outline and its handles' rest points."""
    return tuple(map(tuple, obj.contour)), tuple(map(tuple, obj.rest))


class RigController:
    """Bones, keys per channel and their docks for the window's document."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc
        window.tools["bones"] = BoneTool(window)
        #: Copied keys, each with the object it came from (:func:`identity`), and whether
        #: an object has been made active since they were copied.
        self.clip: list[tuple[tuple, Key]] = []
        self.chosen_since_copy = False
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
        for dock in (self.dope_dock, self.curve_dock):  # from the View menu: in front
            dock.toggleViewAction().triggered.connect(
                lambda on, dock=dock: self.bring_up(dock) if on else None)
        self.sheet.scrubbed.connect(lambda f: self.w.timeline.set_frame(f))
        self.sheet.moved.connect(self.move_keys)
        self.sheet.delete_requested.connect(self.delete_keys)
        self.sheet.copy_requested.connect(self.copy_keys)
        self.sheet.paste_requested.connect(self.paste_keys)
        self.sheet.selection_changed.connect(self.show_curve)
        self.curves.changed.connect(self.set_easing)
        self.doc.state_changed.connect(self.refresh)
        self.w.timeline.frame_changed.connect(self.show_frame)

    def object_chosen(self) -> None:
        """An object was made the active one (keys of one object paste onto it now)."""
        self.chosen_since_copy = True

    def start_over(self) -> None:
        """A new document's rig view: Auto-Key off (a first move must not key what another
        file's session chose), no selection, the dope sheet scrolled to its top."""
        self.auto_key_action.setChecked(False)
        self.sheet.select(set())
        self.scroll.verticalScrollBar().setValue(0)

    def show_docks(self, on: bool = True) -> None:
        """Bring the dope sheet and the curve editor to the front (the Bones tool does)."""
        if on:
            for dock in (self.dope_dock, self.curve_dock):
                self.bring_up(dock)

    def bring_up(self, dock: QDockWidget) -> None:
        """Show ``dock`` as the front tab of its group (the timeline's or the energy
        plot's); the dope sheet tall enough for its rows."""
        dock.show()
        dock.raise_()
        if dock is self.dope_dock:
            QTimer.singleShot(0, self._show_rows)  # once the raised tab is laid out

    def _show_rows(self) -> None:
        """Make the dope sheet tall enough for :data:`ROWS_SHOWN` of its rows (it had
        opened with the timeline's height, about two), a third of the window at most."""
        rows = min(max(len(self.sheet.rows), 1), ROWS_SHOWN)
        wanted = self.sheet.RULER + self.sheet.ROW * rows + 4
        short = wanted - self.scroll.viewport().height()
        if short > 0:  # a size for the dock area, which holds the docks' tab bar too
            tabs = sum(bar.height() for bar in self.w.findChildren(QTabBar)
                       if bar.isVisible() and self.dope_dock.windowTitle()
                       in (bar.tabText(i) for i in range(bar.count())))
            height = min(self.dope_dock.height() + tabs + short, self.w.height() // 3)
            self.w.resizeDocks([self.dope_dock], [height], Qt.Vertical)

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
        self.scroll = scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(self.sheet)
        # the ruler is drawn where the view's top is: redrawn, not scrolled away
        scroll.verticalScrollBar().valueChanged.connect(self.sheet.update)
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
        """Show every object's rows and keys (under a row naming the object, where there are
        several), and the selected key's easing. A row's channel is the object's index
        and its own channel."""
        s = self.doc.state
        rows: list[tuple[str, tuple]] = []
        keys: dict[tuple, dict[int, str]] = {}
        several = len(s.objects) > 1
        for i, o in enumerate(s.objects):
            if several:
                rows.append((f"Object {i + 1}", None))
            prefix = f"{i + 1}: " if several else ""  # still named when scrolled apart
            rows += [(prefix + row_name(c), (i, c)) for c in keying.channel_rows(o)]
            for k in keying.object_keys(o, s.interpolation):
                keys.setdefault((i, k.channel), {})[k.frame] = k.easing.kind
        before = len(self.sheet.rows)
        if [c for _, c in rows] != [c for _, c in self.sheet.rows]:
            self.sheet.select(set())  # rows renumbered (an object or handle gone): a key
            # selected before may now name another
        self.sheet.show_keys(rows, keys, s.n_frames, self.w.timeline.bar.frame)
        if before < len(rows) and before < ROWS_SHOWN and self.dope_dock.isVisible():
            QTimer.singleShot(0, self._show_rows)  # a row added (a bone): still in sight
        self.show_curve()

    def show_frame(self, frame: int) -> None:
        """Move the dope sheet's playhead (a frame of playback changes no keys)."""
        self.sheet.frame = frame
        self.sheet.update()

    def curve_key(self) -> tuple[int, keying.KeyId] | None:
        """The key the curve editor shows, as (object, key): the first selected (by frame,
        then object and channel)."""
        chosen = sorted(self.sheet.selected, key=lambda k: (k[1], k[0][0], str(k[0][1])))
        if not chosen:
            return None
        (index, channel), frame = chosen[0]
        return index, (channel, frame)

    def show_curve(self) -> None:
        s = self.doc.state
        picked = self.curve_key()
        found = None
        if picked is not None and picked[0] < len(s.objects):
            o, key = s.objects[picked[0]], picked[1]
            found = keying.key_at(o, key, s.interpolation)
        if found is None:
            self.curves.show_key(None, "")
            return
        after = keying.next_key(o, key, s.interpolation)
        name = row_name(key[0])
        if len(s.objects) > 1:
            name = f"object {picked[0] + 1}, {name}"
        span = f"frame {key[1]} to {after.frame}" if after else f"frame {key[1]} (the last key)"
        shape = (keying.span_progress(o, key, s.interpolation, CURVE_TIMES)
                 if found.easing.kind == "catmull-rom" else None)
        self.curves.show_key(found.easing, f"{name}: {span}", shape)

    # --- edits ----------------------------------------------------------------------
    def by_object(self, chosen) -> dict[int, set[keying.KeyId]]:
        """The dope sheet's keys ``chosen`` ((object, channel), frame), by object."""
        out: dict[int, set[keying.KeyId]] = {}
        for (index, channel), frame in chosen:
            out.setdefault(index, set()).add((channel, frame))
        return dict(sorted(out.items()))

    def _edit(self, text: str, changes: dict[int, object]) -> bool:
        """One undo step of ``change(object, state)`` on each object named in ``changes``
        (by index; all or none of them: a refusal leaves the state as it was); the current
        frame then shows the new keys' pose."""
        def apply(s: EditState) -> None:
            for index, change in changes.items():
                try:
                    change(s.objects[index], s)
                except keying.EditError as exc:
                    if len(s.objects) == 1:
                        raise
                    raise keying.EditError(f"Object {index + 1}: {exc}") from None
            s.show_frame(self.frame)
        return self.w.objects.edit(text, apply)

    def move_keys(self, by: int) -> None:
        chosen = set(self.sheet.selected)
        n = len(chosen)
        if self._edit(f"Move {n} key{'s' * (n != 1)}", {
                i: lambda o, s, ids=ids: keying.move_keys(o, ids, by, s.interpolation,
                                                          s.n_frames)
                for i, ids in self.by_object(chosen).items()}):
            self.sheet.select({(c, f + by) for c, f in chosen})
        self.sheet.update()

    def delete_keys(self) -> None:
        chosen = set(self.sheet.selected)
        if not chosen:
            self.w.statusBar().showMessage(
                "No keys are selected: click a key, or drag a box around keys, to select "
                "them", 5000)
            return
        n = len(chosen)
        self._edit(f"Delete {n} key{'s' * (n != 1)}", {
            i: lambda o, s, ids=ids: keying.delete_keys(o, ids, s.interpolation, s.n_frames)
            for i, ids in self.by_object(chosen).items()})

    def copy_keys(self) -> None:
        """Copy the selected keys, their frames counted from the first of them in any
        object, so that a paste keeps their timing across objects."""
        s = self.doc.state
        chosen = self.by_object(self.sheet.selected)
        if not chosen:
            self.clip = []
            self.w.note("Copied no keys")
            return
        first = min(f for ids in chosen.values() for _, f in ids)
        self.clip = [(identity(s.objects[i]),
                      dataclasses.replace(k, frame=k.frame + min(f for _, f in ids) - first))
                     for i, ids in chosen.items()
                     for k in keying.copy_keys(s.objects[i], ids, s.interpolation)]
        self.chosen_since_copy = False
        n = len(self.clip)
        self.w.note(f"Copied {n} key{'s' * (n != 1)}")

    def paste_keys(self) -> None:
        """Paste the copied keys at the playhead onto the objects they came from (found by
        their outline and handles, wherever they now are in the list); keys of one object,
        where another object has been made active since the copy, onto that one."""
        if not self.clip:
            self.w.note("Copy keys first (select them, Ctrl+C)")
            return
        frame, s = self.frame, self.doc.state
        sources = {source for source, _ in self.clip}
        found = {identity(o): i for i, o in enumerate(s.objects)}
        if len(sources) > 1 and not sources <= found.keys():
            self.w.note("An object the keys were copied from has changed or is gone: copy "
                        "them again")
            return
        clips: dict[int, list[Key]] = {}
        for source, k in self.clip:
            home = s.active if len(sources) == 1 and (
                self.chosen_since_copy or source not in found) else found[source]
            clips.setdefault(home, []).append(k)
        n = len(self.clip)
        if self._edit(f"Paste {n} key{'s' * (n != 1)} at frame {frame}", {
                i: lambda o, s, clip=clip: keying.paste_keys(o, clip, frame, s.interpolation,
                                                             s.n_frames)
                for i, clip in clips.items()}):
            self.sheet.select({((i, k.channel), k.frame + frame)
                               for i, clip in clips.items() for k in clip})
            self.w.note(f"Pasted {n} key{'s' * (n != 1)} at frame {frame}" + (
                f" onto object {next(iter(clips)) + 1}" if len(clips) == 1 else ""))

    def set_easing(self, easing: Easing) -> None:
        """Give every selected key the curve editor's easing, in one undo step."""
        chosen = self.by_object(self.sheet.selected)
        if not chosen:
            return

        def change(o, s, ids) -> None:
            for key in sorted(ids, key=lambda k: (k[1], str(k[0]))):
                keying.set_easing(o, key, easing, s.interpolation, s.n_frames)
        n = sum(len(ids) for ids in chosen.values())
        self._edit(f"Easing {easing.kind}" + (f" of {n} keys" if n > 1 else ""),
                   {i: lambda o, s, ids=ids: change(o, s, ids) for i, ids in chosen.items()})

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
        obj, keyed = s.objects[s.active], self.auto_key_action.isChecked()
        try:
            keying.paste_pose(obj, self.pose_clip)
            if keyed:  # the whole pose, as Spine keys it: unchanged channels too
                keying.set_keys(obj, keying.pose_channels(obj, self.pose_clip), self.frame,
                                s.interpolation, s.n_frames)
        except keying.EditError as exc:
            self.doc.set_state(before)
            self.w.note(str(exc))
            return
        self.doc.commit(before, "Paste pose")
        self.w.note(f"Pasted the pose, keyed at frame {self.frame}" if keyed else
                    "Pasted the pose (Auto-Key is off: not keyed)")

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
