"""The hint line: the status bar's left part says what to do next, and keeps saying it
until the user has done it (passing messages cover it for a moment; the mesh's and the
solver's figures have labels of their own)."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QSizePolicy

from ebd.editor.host import EditorWindow

OPEN = "Open an image (Ctrl+O), or drop one here"
DRAW = "Draw a contour (C)"
ADD = "Click inside to add handles (V)"
DRAG = "Drag a handle to bend the object; the ring round a selected handle turns it"

#: What each tool does, said once its step is done (or before a step, after a colon).
TOOL_HINTS = {
    "contour": "click points around the object (Enter or the first point closes, Backspace "
               "removes the last), or drag a lasso",
    "select": "drag a rectangle around the object (Shift: a lasso) for GrabCut to outline it",
    "handles": "drag handles to deform; Shift or a rubber band selects several, Del deletes, "
               "K keeps a keyframe",
    "bones": "drag inside the object to draw a bone (Shift from a bone's tail: a child); drag "
             "a tail to turn it, Ctrl-drag a chain's end to pose it",
    "brush": "paint regions to protect (left button), erase (right button); B or Escape puts "
             "the brush down",
}
RESIZE = "Drag the aspect slider or type a size; B paints regions that keep their shape"


def next_step(window: EditorWindow) -> str:
    """What the user is to do next in ``window``, in words."""
    doc, s = window.doc, window.doc.state
    tool = next((k for k, t in window.tools.items() if t is window.canvas.tool), "none")
    detail = TOOL_HINTS.get(tool, "")
    if doc.image is None:
        return OPEN
    if doc.mode == "resize":
        return f"Protect brush: {detail}" if tool == "brush" else RESIZE
    if not s.closed:
        if tool == "select":
            return f"Select an object: {detail}"
        return f"{DRAW}: {TOOL_HINTS['contour']}" if tool == "contour" else DRAW
    if tool == "bones":
        return f"Bones: {detail}"
    if not s.rest:
        return ADD
    if all(tuple(r) == tuple(t) for r, t in zip(s.rest, s.targets)):
        return DRAG
    return f"Handles: {detail}" if tool == "handles" else ""


class ElidedLabel(QLabel):
    """A status bar label elided to the room it has (whole in its tooltip): it never
    widens the window, and shares a narrow one."""

    def __init__(self):
        super().__init__()
        self.whole = ""
        self.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Preferred)

    def set_whole(self, text: str) -> None:
        self.whole = text
        self.setToolTip(text)
        self._elide()

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        self._elide()

    def _elide(self) -> None:
        self.setText(self.fontMetrics().elidedText(self.whole, Qt.ElideRight, self.width()))


class HintLine(ElidedLabel):
    """The status bar's hint, refreshed by :meth:`refresh` from the window's state."""

    def __init__(self, window: EditorWindow):
        super().__init__()
        self.window_ = window
        window.statusBar().insertWidget(0, self, 2)  # left of the mesh's figures

    @property
    def hint(self) -> str:
        return self.whole

    def refresh(self) -> None:
        self.set_whole(next_step(self.window_))
