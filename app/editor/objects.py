"""The editor's objects: new, next, delete, their depth, and outlines made from the
image's pixels (its alpha, GrabCut, a Photoshop file's layers)."""
from __future__ import annotations

from PySide6.QtWidgets import QMessageBox
from superqt.utils import WorkerBase, create_worker

from ebd.editor.host import EditorWindow
from ebd.editor.layers import LayerDialog
from ebd.editor.worker import first_line
from ebd.errors import UserError
from ebd.model.outline import alpha_channel, grabcut_outline, trace_alpha, trace_layer
from ebd.project.edits import EditError


class ObjectsController:
    """Edits of the document's objects, each one undo step."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc
        self.outline_job: WorkerBase | None = None  # GrabCut or alpha tracing under way

    def reset_pose(self) -> None:
        """Put every handle back at its rest point (one undo step): the rest picture."""
        self.edit("Reset pose", lambda s: s.reset_pose())

    def clear_contour(self) -> None:
        self.edit("Clear contour", lambda s: s.clear_contour())
        self.w.set_tool("contour")

    # --- objects and pins -----------------------------------------------------------------
    def new_object(self) -> None:
        """Start another object: its contour is drawn next."""
        if self.edit("New object", lambda s: s.add_object()):
            self.w.set_tool("contour")
            self.w.note(f"Object {self.doc.state.active + 1}: draw its contour")

    def next_object(self) -> None:
        s = self.doc.state
        if len(s.objects) > 1:
            self.select_object((s.active + 1) % len(s.objects))

    def select_object(self, index: int) -> None:
        if self.edit(f"Select object {index + 1}", lambda s: s.select_object(index)):
            self.w.rig.object_chosen()
            self.w.tools["handles"].selected = set()
            self.w.note(f"Object {index + 1} of {len(self.doc.state.objects)}")
            self.w.show_active_vertices()

    def delete_object(self) -> None:
        n = self.doc.state.active + 1
        self.edit(f"Delete object {n}", lambda s: s.delete_object())
        self.w.tools["handles"].selected = set()

    def move_in_depth(self, step: float) -> None:
        """Bring the selected handles (all the object's with none selected) forward
        (``step`` > 0) or send them backward: an overlap shows what is in front."""
        chosen = set(self.w.tools["handles"].selected)
        text = "Bring forward" if step > 0 else "Send backward"
        self.edit(text, lambda s: s.move_in_depth(chosen, step))

    # --- objects from pixels -------------------------------------------------------------
    def object_from_alpha(self) -> None:
        """Trace the image's opaque region (with its holes) as the object, in a worker
        thread; one undo step."""
        self.w.alpha_button.hide()
        if self.doc.image is None:
            return
        try:
            alpha = alpha_channel(self.doc.image, self.doc.has_alpha)
        except UserError as exc:
            self.w.note(str(exc))
            return
        self._propose_outline("Object from alpha", trace_alpha, alpha)

    def grabcut_object(self, rect=None, lasso=None) -> None:
        """Let GrabCut outline the object in a rough rectangle (x0, y0, x1, y1) or lasso,
        in a worker thread; the outline becomes the closed contour (one undo step)."""
        if self.doc.image is not None:
            self._propose_outline("Select object", grabcut_outline, self.doc.image, rect, lasso)

    def _propose_outline(self, text: str, make, *args) -> None:
        """Run ``make(*args)`` (an Outline) in a worker with the busy indicator, then make
        it the shape; a UserError goes to the status bar and the state stays as it was."""
        if self.outline_job is not None:
            self.w.note("An outline is still being made")
            return
        image = self.doc.image
        worker = create_worker(make, *args, _start_thread=False, _ignore_errors=True)
        self.outline_job = worker

        def done(outline) -> None:
            if self.w.session.closed or self.doc.image is not image:
                return  # another image was opened meanwhile
            if self.edit(text, lambda s: s.set_outline(outline.contour, outline.holes,
                                                        self.doc.size)):
                holes = len(outline.holes)
                self.w.note(f"{text}: {len(outline.contour)} points"
                          + (f", {holes} hole{'s' if holes > 1 else ''}" if holes else ""))
                self.w.tool_done("select")

        def failed(exc: Exception) -> None:
            if not self.w.session.closed:
                self.w.statusBar().showMessage(f"{text}: {first_line(exc)}", 8000)

        def ended() -> None:
            self.outline_job = None
            if not self.w.session.closed:
                self.w.busy.hide()
        worker.returned.connect(done)
        worker.errored.connect(failed)
        worker.finished.connect(ended)
        self.w.keep_job(worker)
        self.w.busy.show()
        self.w.statusBar().showMessage(f"{text}…")
        worker.start()

    def objects_from_layers(self, names: list[str] | None = None) -> bool:
        """Make layers of the open Photoshop file the objects (``names``: which, bottom to
        top; None: ask), each traced from its alpha, over the composite of the others;
        one undo step. True when made."""
        self.w.layers_button.hide()
        if not self.doc.layer_names:
            self.w.note("Only a Photoshop file (.psd) has layers")
            return False
        if names is None:
            dialog = LayerDialog(self.doc.layer_names, self.w)
            if dialog.exec() != LayerDialog.Accepted:
                return False
            names = dialog.chosen()
        try:
            pictures = self.doc.layer_pictures(tuple(names))
            outlines = [(name, trace_layer(name, pictures.alphas[name])) for name in names]
        except UserError as exc:
            QMessageBox.warning(self.w, "Objects from layers", str(exc))
            return False
        if not self.edit("Objects from layers",
                          lambda s: s.set_layer_objects(outlines, self.doc.size)):
            return False
        self.w.note(f"Objects from layers: {', '.join(names)}")
        return True

    def offer_layers(self) -> None:
        """Offer a Photoshop file's layers as objects while it has none."""
        self.w.layers_action.setEnabled(bool(self.doc.layer_names))
        offer = bool(self.doc.layer_names) and not self.doc.state.layers()
        self.w.layers_button.setVisible(offer)
        if offer:
            self.w.statusBar().showMessage("This file has layers: Use layers as objects makes "
                                         "some of them the objects", 15000)

    def offer_alpha(self) -> None:
        """Offer an image's opaque region as the object when it has a transparent part
        and an opaque one and no contour is drawn yet."""
        image, s = self.doc.image, self.doc.state
        usable = (self.doc.has_alpha and image is not None and image.shape[2] == 4)
        self.w.alpha_action.setEnabled(usable)
        alpha = image[..., 3] if usable else None
        offer = usable and not s.contour and bool((alpha > 0).any()) and not bool(
            (alpha > 0).all())
        self.w.alpha_button.setVisible(offer)
        if offer:
            self.w.statusBar().showMessage("This image has transparency: Use opaque region "
                                         "makes its opaque part the object", 15000)

    def edit(self, text: str, change, pose: bool = False) -> bool:
        """Apply ``change(state)`` as one undo step (a ``pose``: keyed first when auto-key
        is on); a refusal goes to the status bar and leaves the state as it was. True when
        the edit was made."""
        before = self.doc.snapshot()
        try:
            change(self.doc.state)
        except EditError as exc:
            self.doc.set_state(before)  # a change refused part way leaves nothing behind
            self.w.statusBar().showMessage(str(exc), 5000)
            return False
        (self.doc.commit_pose if pose else self.doc.commit)(before, text)
        return True

