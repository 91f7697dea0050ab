"""The editor's parameters: a panel's change as an undo step, and the protect mask's
automatic fills."""
from __future__ import annotations

from ebd.editor.host import EditorWindow
from ebd.project.edits import EditError

#: Parameters whose changes in a row merge into one undo step (a slider's drag).
MERGED_PARAMS = ("max_area", "lambda_s", "lambda_r", "out_size", "gamma", "cell", "fps",
                 "n_frames", "expansion")


#: The words of the parameters no panel's row names: the resize's size (its width and
#: height rows) and the timeline's.
OTHER_WORDS = {"out_size": "size", "n_frames": "length", "fps": "frame rate"}


def _key_count(state) -> int:
    """The keys and whole-pose keyframes of every object."""
    return sum(len(o.keys) + len(o.keyframes) for o in state.objects)


class ParamsController:
    """Changes of the document's parameters and masks, each one undo step."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc

    def param_changed(self, name: str, value) -> None:
        before = self.doc.snapshot()
        try:
            self.doc.state.set_param(name, value)
            if name == "n_frames":  # the playhead, brought within it, shows the new keys
                self.doc.state.show_frame(min(self.w.current_frame, value - 1))
        except EditError as exc:
            self.w.statusBar().showMessage(str(exc), 5000)
            self.w.show_panels()
            return
        # a slider's drag is one undo step; a shorter timeline that drops keys is its own
        merge = MERGED_PARAMS.index(name) + 1 if name in MERGED_PARAMS else -1
        if name == "n_frames" and _key_count(self.doc.state) < _key_count(before):
            merge = -1
        self.doc.commit(before, f"Change {self.words(name)}", merge)

    def words(self, name: str) -> str:
        """A parameter as its panel names it ("rigid from", not "lambda r")."""
        for panel in (self.w.deform_panel, self.w.resize_panel):
            title = panel.params.title(name)
            if title is not None:
                return title[0].lower() + title[1:]
        return OTHER_WORDS.get(name, name.replace("_", " "))

    def clear_protect(self) -> None:
        before = self.doc.snapshot()
        self.doc.state.clear_masks()
        self.doc.commit(before, "Clear protection")

    def protect_automatically(self, what: str) -> None:
        """Paint the image's faces (``faces``) or skin tones (``skin``) into the protect
        mask, one undo step; no face found is a note in the status bar."""
        if self.doc.image is None:
            return
        from ebd.model.protection import face_mask, skin_mask

        if what == "faces":
            weights, count = face_mask(self.doc.image)
            if count == 0:
                self.w.note("No faces found; nothing was protected")
                return
            label, message = "Protect faces", f"Protected {count} face{'s' * (count > 1)}"
        else:
            weights = skin_mask(self.doc.image)
            if not weights.any():
                self.w.note("No skin tones found; nothing was protected")
                return
            label, message = "Protect skin tones", "Protected the skin tones"
        before = self.doc.snapshot()
        self.doc.state.add_to_mask(weights)
        self.doc.commit(before, label)
        self.w.note(message)
