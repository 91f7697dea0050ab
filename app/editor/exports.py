"""The editor's exports: the dialogs for a picture or a mesh and for an animation, each
run as the command line runs it, in a worker thread with a progress dialog."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFileDialog, QMessageBox, QProgressDialog

from ebd.editor.exporter import STILL, check_export_paths, export_picture, picture_job
from ebd.editor.exporter import export_animation as run_animation_export
from ebd.editor.host import EditorWindow
from ebd.editor.words import counted
from ebd.errors import UserError
from ebd.exports.kinds import LAYERED, MESH, MESH_JSON, PICTURE, output_kind
from ebd.io.files import image_format
from ebd.jobs.deforming import default_canvas

#: The export dialogs' file types.
ANIMATION_FILTERS = ("Animated GIF (*.gif);;MP4 video (*.mp4);;PNG frames, a folder (*);;"
                     "glTF binary (*.glb);;glTF with its .bin (*.gltf);;"
                     "Spine JSON with its atlas (*.spine.json);;Mesh animation JSON (*.json)")
IMAGE_FILTERS = ("PNG (*.png);;JPEG (*.jpg *.jpeg);;OpenRaster, a layer per object (*.ora);;"
                 "glTF binary (*.glb);;glTF with its .bin (*.gltf);;"
                 "Spine JSON with its atlas (*.spine.json);;Mesh JSON (*.json)")


def filter_of(path: str, filters: str) -> str:
    """The file type of ``filters`` (Qt's ``;;``-separated list) that names ``path``: the
    longest pattern its name ends with (``.spine.json`` before ``.json``), a folder's
    (``*``) for a name without a suffix or ending in a slash."""
    name = path.lower()
    best, best_length = "", -1
    for entry in filters.split(";;"):
        for pattern in entry[entry.rindex("(") + 1:-1].split():
            suffix = pattern.removeprefix("*")
            if (name.endswith(suffix) if suffix else name.endswith("/")
                    or not Path(name).suffix) and len(suffix) > best_length:
                best, best_length = entry, len(suffix)
    return best


class ExportsController:
    """Exports of the window's document and its solved picture."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc, self.session = window, window.doc, window.session
        #: the last export of each kind ("animation", "image-deform", "image-resize"): its
        #: document and its path as chosen (a folder of frames with its slash)
        self._last: dict[str, tuple[Path | None, str]] = {}

    def _start(self, kind: str, name: str) -> str:
        """Where an export dialog of ``kind`` starts: the document's last export of that
        kind, else ``name`` in the last export's folder (another document's), else in the
        document's folder."""
        document = self.doc.path or self.doc.image_path
        last = self._last.get(kind)
        if last is not None and Path(last[1]).parent.is_dir():
            return last[1] if last[0] == document else str(Path(last[1]).parent / name)
        return str(self.w.files.last_dir() / name)

    def _remember(self, kind: str, path: str | Path) -> None:
        self._last[kind] = (self.doc.path or self.doc.image_path, str(path))

    def _stem(self) -> str:
        """An export's first name: the project's (without ``.ebd.json``), else the
        image's."""
        if self.doc.path is not None:
            return self.doc.path.name.removesuffix(".json").removesuffix(".ebd")
        return self.doc.image_path.stem if self.doc.image_path else "untitled"

    def export_animation_dialog(self) -> None:
        if self.doc.image is None:
            return
        start = self._start("animation", f"{self._stem()}.gif")
        path, chosen = QFileDialog.getSaveFileName(
            self.w, "Export animation", start, ANIMATION_FILTERS,
            filter_of(start, ANIMATION_FILTERS))
        if not path:
            return
        if chosen.startswith("PNG frames"):
            path = path.rstrip("/") + "/"
        if self.export_animation(path):
            self._remember("animation", path)

    def export_animation(self, path: str | Path) -> bool:
        """Export the timeline (every frame solved from its own targets) with a progress dialog."""
        s = self.doc.state
        if self.doc.mode != "deform" or self.session.mesh is None:
            QMessageBox.warning(self.w, "Cannot export", "Draw a contour and add handles first.")
            return False
        anim = s.animation(s.ready_objects())
        error, note = run_animation_export(self.w, path, anim, self.session.deform_problem(),
                                           self.w.deform_panel.params["canvas"], parent=self.w)
        if note == STILL:
            done = f"Exported the still pose to {path}: {note}"
        else:
            done = f"Exported {counted(anim.frames, 'frame')} to {path}" + (
                f"; {note}" if note else "")
        return self._exported(error, done)

    def _exported(self, error: str | None, done: str) -> bool:
        """Say how an export ended (``error``: what went wrong, "cancelled" or None, then
        ``done`` is said); true when it succeeded."""
        if error == "cancelled":
            self.w.statusBar().showMessage("Export cancelled; nothing was written", 5000)
            return False
        if error is not None:
            QMessageBox.warning(self.w, "Cannot export", error)
            return False
        self.w.statusBar().showMessage(done, 5000)
        return True

    def export_dialog(self) -> None:
        if self.doc.image is None:
            return
        start = self._start(f"image-{self.doc.mode}", f"{self._stem()}-{self.doc.mode}.png")
        path, _ = QFileDialog.getSaveFileName(self.w, "Export image", start, IMAGE_FILTERS,
                                              filter_of(start, IMAGE_FILTERS))
        if path and self.export(path):
            self._remember(f"image-{self.doc.mode}", path)

    def export(self, path: str | Path) -> bool:
        """Export the settled picture at full resolution (PNG keeps alpha) or its mesh
        (``.json``, MESH.json; a deformation's also as glTF or Spine), drawn in a worker
        thread as ``ebd deform`` or ``ebd resize`` draws it, with a progress dialog that
        can cancel."""
        path = Path(path)
        try:
            kind = output_kind(path, (PICTURE, MESH_JSON, LAYERED, MESH))
            if kind == MESH and self.doc.mode != "deform":
                raise UserError("glTF and Spine exports hold a deformed object's mesh: "
                                "switch to Deform mode")
            if kind == LAYERED and self.doc.mode != "deform":
                raise UserError("an OpenRaster file holds a deformation's objects: export it "
                                "in Deform mode")
            plan = check_export_paths(self.doc, path, self.w)
        except UserError as exc:
            return self._exported(str(exc), "")
        if self.session.mesh is None:
            QMessageBox.warning(self.w, "Cannot export", "There is nothing to export yet: "
                                "draw a contour (Deform) or choose a size (Resize).")
            return False
        if not self._await_settled():
            return False
        transparent = ((kind == LAYERED or kind == PICTURE and image_format(path) == "PNG")
                       and self.w.deform_panel.params["background"] == "transparent")
        background = "transparent" if transparent else "original"
        prepared = self.session.mesh.prepared
        job = picture_job(prepared, self.doc.to_project(), self.session.last_frame,
                          self.doc.has_alpha, background)
        if prepared.kind == "triangle":
            canvas = self.w.deform_panel.params["canvas"]
            if canvas == "auto":  # a mesh is in the image's coordinates unless told
                canvas = ("image" if kind == MESH else
                          default_canvas(background, prepared.problem))
            try:
                job.fit(canvas)
            except UserError as exc:
                return self._exported(str(exc), "")
        error = export_picture(self.w, path, job, background, parent=self.w)
        if error is None:
            plan.remember()
        return self._exported(error, f"Exported {path}")

    def _await_settled(self) -> bool:
        """Wait for the settled picture, in a progress dialog that can cancel; false when
        cancelled."""
        if self.session.settled():
            return True
        progress = QProgressDialog("Waiting for the solver to converge…", "Cancel", 0, 0, self.w)
        progress.setWindowModality(Qt.WindowModal)

        def shown(_) -> None:  # after _frame, which keeps the frame as last_frame
            if self.session.settled():
                progress.done(0)
        self.session.worker.signals.frame.connect(shown)
        progress.exec()
        self.session.worker.signals.frame.disconnect(shown)
        return self.session.settled()

