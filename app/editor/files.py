"""The editor's files: open, save, save as, recent files, the autosave and its recovery,
and the question when a project file changed on disk."""
from __future__ import annotations

import time
from pathlib import Path

from PySide6.QtWidgets import QCheckBox, QFileDialog, QMenu, QMessageBox

from ebd.editor import recovery
from ebd.editor.host import EditorWindow
from ebd.editor.settings import (
    outside_image_answer,
    recent_files,
    remember_outside_image_answer,
    remember_recent,
)
from ebd.editor.worker import first_line
from ebd.errors import UserError
from ebd.io.files import check_writable
from ebd.project.document import file_fingerprint, image_outside, load_project
from ebd.resources import asset_path

IMAGE_FILTER = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.webp *.psd *.psb)"
PROJECT_FILTER = "Projects (*.ebd.json)"
SAMPLE = "rocket-bend.ebd.json"
#: What opening a file can raise for a bad file or name: a UserError, or what the system
#: and pathlib raise for names over the limit, with a NUL or a lone surrogate, and for
#: symlink loops (RuntimeError before Python 3.13).
OPEN_ERRORS = (UserError, OSError, ValueError, UnicodeError, RuntimeError)


def one_line(exc: BaseException) -> str:
    """An error's message as one line that can be shown and printed (a lone surrogate in a
    name escaped)."""
    return first_line(exc).encode("utf-8", "backslashreplace").decode("utf-8")


class FilesController:
    """The window's document on disk: its project file, recent files and recovery file."""

    def __init__(self, window: EditorWindow):
        self.w, self.doc = window, window.doc
        self.recent_menu = QMenu("Open &Recent", window)
        #: where this window autosaves its document (None until the first autosave)
        self.recovery_slot: recovery.Slot | None = None
        #: the document's changes so far, and how many the recovery file holds (-1: none;
        #: a count, not the undo position: an undo and a new edit give the same position
        #: to other work)
        self._changes, self._autosaved_changes = 0, -1
        self.doc.state_changed.connect(self._changed)

    def open_sample(self) -> None:
        """Open the sample project (after asking about unsaved changes)."""
        if self.maybe_save():
            self.open_path(asset_path(SAMPLE))

    def maybe_save(self) -> bool:
        """Ask about unsaved changes; false means the user cancelled."""
        if not self.doc.dirty:
            return True
        answer = QMessageBox.question(
            self.w, "Unsaved changes", "Save the changes to this project first?",
            QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, QMessageBox.Save)
        if answer == QMessageBox.Save:
            return self.save()
        return answer == QMessageBox.Discard

    def open_dialog(self) -> None:
        if not self.maybe_save():
            return
        path, _ = QFileDialog.getOpenFileName(
            self.w, "Open image or project", str(self.last_dir()),
            f"Images and projects (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.webp *.psd *.psb "
            f"*.ebd.json);;"
            f"{PROJECT_FILTER};;{IMAGE_FILTER};;All files (*)")
        if path:
            self.open_path(path)

    def open_path(self, path: str | Path) -> bool:
        """Open an image or a project, offering first the unsaved work of an editor that
        did not close on it; a message names any problem and the work is kept. False
        when nothing was opened."""
        try:
            return self.load_path(path)
        except OPEN_ERRORS as exc:
            QMessageBox.warning(self.w, "Cannot open", one_line(exc))
            return False

    def load_path(self, path: str | Path) -> bool:
        """:meth:`open_path` raising what it would show, as a UserError."""
        path = Path(path)
        try:
            return self._load(path)
        except OPEN_ERRORS as exc:
            if isinstance(exc, UserError):
                raise
            raise UserError(f"cannot open {path}: {one_line(exc)}") from exc

    def _load(self, path: Path) -> bool:
        if path.name.endswith(".json"):
            slot = self._offer_recovery(self._orphans(path))
            if slot is None and not self._open_project(path):
                return False
        else:
            self.doc.open_image(path, self.w.canvas.display_scale)
            slot = None
        self.replace_slot(slot)
        self.update_title()
        return True

    def _open_project(self, path: Path) -> bool:
        """Open a project, asking first when its image lies outside its folder; false
        when the user declined."""
        fingerprint = file_fingerprint(path)  # before the read: a change since is seen
        project = load_project(path)
        if not self._image_allowed(path, project):
            return False
        self.doc.open_project(path, project, fingerprint)
        return True

    def _image_allowed(self, path: Path, project) -> bool:
        """Whether to load the image of the project file ``path``: asked when it lies
        outside the project's folder."""
        if not image_outside(path, project.image):
            return True
        image = Path(project.image)
        kept = outside_image_answer(path, image)
        if kept is not None:
            return kept
        allowed, remember = ask_image_outside(self.w, path, image)
        if remember:
            remember_outside_image_answer(path, image, allowed)
        return allowed

    def save(self) -> bool:
        if self.doc.path is None or not self.doc.path.name.endswith(".ebd.json"):
            return self.save_as()
        return self.save_to(self.doc.path)

    def save_as(self) -> bool:
        if self.doc.image is None:
            return False
        stem = self.doc.image_path.stem if self.doc.image_path else "untitled"
        start = self.doc.path or (self.last_dir() / f"{stem}.ebd.json")
        path, _ = QFileDialog.getSaveFileName(self.w, "Save project", str(start), PROJECT_FILTER)
        if not path:
            return False
        if not path.endswith(".ebd.json"):
            path = path.removesuffix(".json") + ".ebd.json"
        return self.save_to(Path(path))

    def save_to(self, path: Path) -> bool:
        """Save the project to ``path``; over its own file, once that file changed on disk
        since it was read or written here, only after asking. False when not saved."""
        try:
            check_writable(path)
            if self._own_file(path) and self.doc.disk_changed():
                answer = self.ask_changed_on_disk(path)
                if answer == "save as":
                    return self.save_as()
                if answer == "reload":
                    self.reload_from_disk()
                    return False
                if answer != "overwrite":
                    return False
            self.doc.save(path)
        except OPEN_ERRORS as exc:
            QMessageBox.warning(self.w, "Cannot save", one_line(exc))
            return False
        self.replace_slot(None)
        self.remember_recent(path)
        self.w.statusBar().showMessage(f"Saved {path}", 4000)
        self.update_title()
        return True

    def _own_file(self, path: Path) -> bool:
        """Whether ``path`` is the document's own project file."""
        return self.doc.path is not None and path.resolve() == self.doc.path.resolve()

    def ask_changed_on_disk(self, path: Path) -> str:
        """Ask what to do with work whose project file ``path`` another writer changed or
        deleted: "overwrite", "save as", "reload" (when it still exists) or "cancel"."""
        gone = not path.exists()
        text = (f"{path.name} was deleted or moved since this editor opened or saved it. "
                f"Save it there again?" if gone else
                f"{path.name} has changed on disk since this editor opened or saved it: "
                f"another editor or program wrote it. Overwrite it with this work, save "
                f"this work under another name, or reload the file from disk (Edit > Undo "
                f"brings this work back)?")
        box = QMessageBox(QMessageBox.Warning, "Changed on disk", text, QMessageBox.NoButton,
                          self.w)
        answers = {box.addButton("Save" if gone else "Overwrite",
                                 QMessageBox.DestructiveRole): "overwrite",
                   box.addButton("Save As…", QMessageBox.AcceptRole): "save as"}
        if not gone:
            answers[box.addButton("Reload", QMessageBox.ResetRole)] = "reload"
        box.setDefaultButton(box.addButton(QMessageBox.Cancel))
        box.exec()
        return answers.get(box.clickedButton(), "cancel")

    def reload_from_disk(self) -> bool:
        """Read the project file again over the work: as one undo step when it is of the
        same image, else after asking; false when nothing was read (a message says why)."""
        path = self.doc.path
        try:
            fingerprint = file_fingerprint(path)
            project = load_project(path)
            if not self._image_allowed(path, project):
                return False
            if not self.doc.reload(project, fingerprint, replace=False):
                answer = QMessageBox.question(
                    self.w, "Reload from disk",
                    f"{path.name} is now of another image: reloading it discards this "
                    f"work, and cannot be undone. Reload?",
                    QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
                if answer != QMessageBox.Yes:
                    return False
                self.doc.reload(project, fingerprint, replace=True)
        except OPEN_ERRORS as exc:
            QMessageBox.warning(self.w, "Cannot reload", one_line(exc))
            return False
        if not self.w.mode_actions[self.doc.mode].isChecked():  # the file's other mode
            self.w.set_mode(self.doc.mode)
        self.w.show_saved_playback()
        self.w.statusBar().showMessage(f"Reloaded {path} (Edit > Undo brings the work back)",
                                     8000)
        self.update_title()
        return True

    def last_dir(self) -> Path:
        p = self.doc.path or self.doc.image_path
        return p.parent if p else Path.home()

    def remember_recent(self, path: Path | None) -> None:
        if path is None:
            return
        try:
            remember_recent(path)
        except OSError as exc:
            self.w.statusBar().showMessage(f"Recent files not updated: {exc}", 8000)
        self.rebuild_recent()

    def rebuild_recent(self) -> None:
        self.recent_menu.clear()
        recent = recent_files()
        for p in recent:
            self.recent_menu.addAction(
                p, lambda _=False, q=p: self.maybe_save() and self.open_path(q))
        self.recent_menu.setEnabled(bool(recent))

    def autosave(self) -> None:
        """Write unsaved work to this window's recovery file (only when it changed)."""
        if not self.doc.dirty or self.doc.image is None:
            return
        changes = self._changes
        if changes == self._autosaved_changes:
            return
        try:
            if self.recovery_slot is None:
                self.recovery_slot = recovery.claim(self.doc.path)
            self.recovery_slot.write(self.doc.to_project(), self.doc.path,
                                     self.doc.disk_fingerprint)
        except (UserError, OSError) as exc:
            self.w.statusBar().showMessage(f"Autosave failed: {exc}", 8000)
            return
        self._autosaved_changes = changes

    def _changed(self) -> None:
        self._changes += 1

    def replace_slot(self, slot: recovery.Slot | None) -> None:
        """Delete the previous document's recovery file (it was saved, or the user chose
        to discard it) and keep ``slot`` for the current one."""
        if self.recovery_slot is not None and self.recovery_slot is not slot:
            self.recovery_slot.discard()
        self.recovery_slot = slot
        self._autosaved_changes = -1

    def offer_recovery(self) -> bool:
        """Offer the unsaved work of every editor that did not close; true when some was
        restored."""
        slot = self._offer_recovery(self._orphans(None))
        if slot is None:
            return False
        self.replace_slot(slot)
        self.update_title()
        return True

    def _orphans(self, project: Path | None) -> list[recovery.Slot]:
        """recovery.orphans(project), or none when the recovery folder cannot be read (a
        message says so, and the file opens as it would without)."""
        try:
            return recovery.orphans(project)
        except OSError as exc:
            QMessageBox.warning(self.w, "Cannot look for unsaved work", str(exc))
            return []

    def _offer_recovery(self, slots: list[recovery.Slot]) -> recovery.Slot | None:
        """Ask about each orphaned recovery file in turn until one is restored, and return
        that one (its file stays, as this window's autosave, until saved or discarded).
        No deletes a file; one that cannot be restored is kept and a message says why.

        The image of a recovery file is not questioned: the user's editor wrote the file
        in the user's own data folder, after the image had been opened."""
        restored = None
        for slot in slots:
            if restored is not None:
                slot.release()
                continue
            try:
                project, original, base = slot.read()
                stamp = time.strftime("%Y-%m-%d %H:%M",
                                      time.localtime(slot.path.stat().st_mtime))
                changed = original is not None and file_fingerprint(original) != base
            except OPEN_ERRORS as exc:
                QMessageBox.warning(self.w, "Cannot restore", one_line(exc))
                slot.release()
                continue
            name = original or f"an unsaved document on {Path(project.image).name}"
            since = (" The project file has changed on disk since: saving will ask before "
                     "replacing it." if changed else "")
            answer = QMessageBox.question(
                self.w, "Restore unsaved work",
                f"An editor that did not close left unsaved changes to {name} (autosaved "
                f"{stamp}).{since} Restore them?", QMessageBox.Yes | QMessageBox.No,
                QMessageBox.Yes)
            if answer != QMessageBox.Yes:
                slot.discard()
                continue
            try:
                self.doc.restore(project, slot.path, original, base)
            except OPEN_ERRORS as exc:
                QMessageBox.warning(self.w, "Cannot restore", one_line(exc))
                slot.release()
                continue
            restored = slot
        return restored

    def update_title(self, *_) -> None:
        name = (self.doc.path or self.doc.image_path or Path("untitled")).name
        self.w.setWindowTitle(f"{name}[*] — EBD editor")
        self.w.setWindowModified(self.doc.dirty)


def outside_image_text(project: Path, image: Path) -> str:
    """The question asked before opening ``project``, whose ``image`` lies outside its
    folder: both named."""
    return (f"The project {project.name} uses the image {image.name}, which lies outside "
            f"the project's folder:\n{image.resolve()}\n\nOpen the project with this image?")


def ask_image_outside(parent, project: Path, image: Path) -> tuple[bool, bool]:
    """Ask whether to open ``project`` with its ``image`` from outside its folder
    (opening it is the default): (the answer, whether to keep it for this project)."""
    box = QMessageBox(QMessageBox.Question, "Image outside the project",
                      outside_image_text(project, image), QMessageBox.Yes | QMessageBox.No,
                      parent)
    box.button(QMessageBox.Yes).setText("Open with this image")
    box.button(QMessageBox.No).setText("Don't open")
    box.setDefaultButton(QMessageBox.Yes)
    remember = QCheckBox("Remember the answer for this project")
    box.setCheckBox(remember)
    box.exec()
    return box.clickedButton() is box.button(QMessageBox.Yes), remember.isChecked()
