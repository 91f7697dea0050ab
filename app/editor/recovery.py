"""Autosave files: one per running editor and document, each held by a lock.

A recovery file lives in the application's data folder, named by a hash of its
project's absolute path (``untitled-<uuid>`` for a document never saved), with
``-2``, ``-3``... when several editors have the same project open. Beside the work it
records the project file it is the unsaved state of and that file's fingerprint as
the editor had read or written it, so that saving recovered work over a file changed
since is asked about first. Its lock is a
:class:`QLockFile`, which records the editor's PID, process name, host and boot id:
a lock whose process is gone, or that was taken before the last reboot, is stale.
A file whose lock can be taken is therefore an orphan, the work of an editor that
did not close, and only orphans are offered back.
"""
from __future__ import annotations

import hashlib
import itertools
import os
import uuid
from pathlib import Path

from PySide6.QtCore import QLockFile, QStandardPaths

from ebd.project.document import UNKNOWN_FINGERPRINT, Project, load_project

SUFFIX = ".ebd.json"


def recovery_folder() -> Path:
    """Where the autosave files are kept."""
    return Path(QStandardPaths.writableLocation(QStandardPaths.AppDataLocation)) / "recovery"


def project_key(project: Path) -> str:
    """The name a project's recovery files start with: a hash of its absolute path."""
    return hashlib.sha256(os.fsencode(Path(project).resolve())).hexdigest()[:32]


class Slot:
    """A recovery file and its lock."""

    def __init__(self, path: Path):
        self.path = path
        self._lock = QLockFile(str(path) + ".lock")
        self._lock.setStaleLockTime(0)  # held for as long as the editor runs

    def take(self) -> bool:
        """Lock the file for this editor; false while another running editor holds it."""
        if self._lock.tryLock(0):
            return True
        if self._lock.error() != QLockFile.LockFailedError:
            raise OSError(f"cannot lock {self._lock.fileName()}")
        return False

    def release(self) -> None:
        """Unlock the file and leave it in place."""
        self._lock.unlock()

    def discard(self) -> None:
        """Delete the file and unlock it."""
        self.path.unlink(missing_ok=True)
        self._lock.unlock()

    def write(self, project: Project, original: Path | None, base: str | None) -> None:
        """Autosave ``project``, the unsaved state of the project file ``original`` as it
        was when its fingerprint was ``base`` (None: there was no file)."""
        project.extra["recovery_of"] = str(original.resolve()) if original else None
        project.extra["recovery_base"] = base
        project.save(self.path)

    def read(self) -> tuple[Project, Path | None, str | None]:
        """The autosaved project, the project file it is the unsaved state of, and the
        fingerprint that file had (:data:`UNKNOWN_FINGERPRINT` when the autosave does not say)."""
        project = load_project(self.path)
        original = project.extra.pop("recovery_of", None)
        base = project.extra.pop("recovery_base", UNKNOWN_FINGERPRINT)
        return (project, Path(original) if isinstance(original, str) else None,
                base if base is None or isinstance(base, str) else UNKNOWN_FINGERPRINT)


def claim(project: Path | None) -> Slot:
    """A locked slot for a document's autosaves: the first name for its project that no
    running editor holds and that holds no other editor's work."""
    folder = recovery_folder()
    folder.mkdir(parents=True, exist_ok=True)
    key = project_key(project) if project else f"untitled-{uuid.uuid4().hex}"
    for n in itertools.count(1):
        slot = Slot(folder / f"{key}{'' if n == 1 else f'-{n}'}{SUFFIX}")
        if slot.take():
            if not slot.path.exists():
                return slot
            slot.release()


def orphans(project: Path | None = None) -> list[Slot]:
    """The recovery files that no running editor holds, newest first, each now locked
    by this one: those of ``project``, or all of them when it is None."""
    pattern = f"{project_key(project)}*{SUFFIX}" if project else f"*{SUFFIX}"
    found = []
    for path in recovery_folder().glob(pattern):
        slot = Slot(path)
        if slot.take():
            if path.is_file():
                found.append(slot)
            else:
                slot.release()
    return sorted(found, key=lambda s: s.path.stat().st_mtime, reverse=True)
