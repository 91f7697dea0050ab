"""The editor's timeline: scrubbing, keyframes, and the onion skin of the keyframes
around the current frame."""
from __future__ import annotations

from PySide6.QtCore import QTimer

from ebd.editor.host import EditorWindow
from ebd.project import keying
from ebd.project.edits import EditState

#: Outline colours of the keyframes before and after the current frame.
ONION_COLOURS = ((1.0, 0.4, 0.4, 0.55), (0.4, 1.0, 0.5, 0.55))


class KeyframesController:
    """The current frame and the keyframes of the window's document."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc, self.session = window, window.doc, window.session
        timeline = window.timeline
        timeline.frame_changed.connect(self.scrub)
        timeline.set_key.connect(self.set_keyframe)
        timeline.delete_key.connect(self.delete_current_keyframe)
        timeline.bar.key_deleted.connect(self.delete_keyframe)
        timeline.bar.key_moved.connect(self.move_keyframe)
        timeline.onion.toggled.connect(lambda _: self.update_onion(request=True))
        self.session.poses_ready.connect(self.update_onion)
        self.doc.current_frame = lambda: self.current_frame
        self.doc.pose_at = self._pose_at
        self.doc.after_edit = self.note_held_back

    @property
    def current_frame(self) -> int:
        """The playhead's frame (kept within the timeline as its length changes)."""
        return self.w.timeline.bar.frame

    def scrub(self, frame: int) -> None:
        """Show a frame: the handle targets interpolated between the keyframes, and the
        pins' and bones' angles (which the solver takes as a new setup on the same mesh)."""
        s = self.doc.state
        self.w.timeline.del_button.setEnabled(s.has_keyframe(frame))
        if self.doc.mode == "deform" and s.show_frame(frame):
            self.session.sync()
        self.update_onion()
        self.w.canvas.update()

    def note_held_back(self, before: EditState) -> None:
        """Say where an edit keyed a channel first after the rest of its object's pose:
        that key's value holds over the frames before it (:func:`keying.held_back`)."""
        s = self.doc.state
        if len(before.objects) != len(s.objects):
            return
        for i, (old, new) in enumerate(zip(before.objects, s.objects)):
            held = keying.held_back(old, new, s.interpolation)
            if held:
                where = f"Object {i + 1}: " if len(s.objects) > 1 else ""
                self._note_after_edit(where + keying.held_back_words(held))
                return

    def _note_after_edit(self, text: str) -> None:
        """Say ``text`` once the edit's own caller has spoken ("Pasted 2 keys…" would
        replace it at once), after its words."""
        bar = self.w.statusBar()
        earlier = bar.currentMessage()

        def say() -> None:
            now = bar.currentMessage().rstrip(".")
            self.w.note(f"{now}. {text}" if now and now != earlier.rstrip(".") else text)
        QTimer.singleShot(0, self.w, say)  # dropped with the window

    def _pose_at(self, state: EditState, frame: int) -> None:
        state.show_frame(frame)  # in Resize mode too: the pose Deform mode then shows

    def step_frame(self, step: int) -> None:
        """Go ``step`` frames on (back when negative)."""
        self.w.timeline.set_frame(self.current_frame + step)

    def set_keyframe(self) -> None:
        """Store the current handle targets as the keyframe at the current frame."""
        frame = self.current_frame
        self.w.objects.edit(f"Set keyframe {frame}", lambda s: s.set_keyframe(frame))

    def delete_current_keyframe(self) -> None:
        self.delete_keyframe(self.current_frame)

    def delete_keyframe(self, frame: int) -> None:
        if self.doc.state.has_keyframe(frame):
            self._edit_keys(f"Delete keyframe {frame}", lambda s: s.delete_keyframe(frame))

    def move_keyframe(self, src: int, dst: int) -> None:
        if not self._edit_keys(f"Move keyframe {src} to {dst}",
                               lambda s: s.move_keyframe(src, dst)):
            self.w.timeline.show_state(self.doc.state)  # the diamond goes back

    def _edit_keys(self, text: str, change) -> bool:
        """Change the keyframes as one undo step, the targets with them: the current
        frame then shows the new keys' pose, as a scrub to it would."""
        def keys_and_pose(s) -> None:
            change(s)
            s.show_frame(self.current_frame)
        return self.w.objects.edit(text, keys_and_pose)

    def update_onion(self, request: bool = False) -> None:
        """Outlines of the scene at the keyframes before and after the current frame (of
        any object; each object at its own track's targets there)."""
        s, poses = self.doc.state, self.session.poses
        keyed = sorted({f for o in s.objects for f, _ in o.keyframes}
                       | {k.frame for o in s.objects for k in o.keys})
        if not (self.w.timeline.onion.isChecked() and keyed and self.session.mesh is not None):
            self._show_onion([])
            return
        anim = s.animation(s.ready_objects())
        requests = {f: anim.request(f) for f in keyed}  # with the pins' angles they key
        keys = {f: (f, t.tobytes(), b"" if a is None else a.tobytes())
                for f, (t, a) in requests.items()}
        missing = {keys[f]: r for f, r in requests.items() if keys[f] not in poses}
        if request and missing:  # each keyframe's pose is solved once per mesh
            self.session.post_poses(missing)
        onion = []
        for frame, colour in zip(s.neighbouring_keys(self.current_frame), ONION_COLOURS):
            pose = None if frame is None else poses.get(keys[frame])
            if pose is not None:
                onion.append((pose, colour))
        self._show_onion(onion)

    def _show_onion(self, onion: list) -> None:
        """Repaint for new outlines only (a slider step must not cost a second frame)."""
        def key(outlines):
            return [(id(pose), colour) for pose, colour in outlines]
        canvas = self.w.canvas
        if key(onion) != key(canvas.onion):
            canvas.onion = onion
            canvas.update()
