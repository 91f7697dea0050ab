"""The editor's settings, safe to change from several editors running at once."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QLockFile, QSettings

RECENT_MAX = 8


def recent_files() -> list[str]:
    """The recently opened or saved files, newest first, as other editors left them."""
    settings = QSettings()
    settings.sync()
    return _recent(settings)


def remember_recent(path: Path) -> None:
    """Put ``path`` first in the recent files.

    The list is re-read, changed and written back under a lock, so that editors
    running side by side keep each other's entries; an OSError says when the
    settings could not be locked or written."""
    settings = QSettings()
    # not QSettings' own "<file>.lock", which its sync() takes and which is not recursive
    lock_path = Path(settings.fileName() + ".edit-lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    lock = QLockFile(str(lock_path))
    if not lock.tryLock(5000):
        raise OSError(f"cannot lock the settings ({lock_path})")
    try:
        settings.sync()  # what other editors wrote meanwhile
        entry = str(Path(path).resolve())
        recent = [entry] + [p for p in _recent(settings) if p != entry]
        settings.setValue("recent", recent[:RECENT_MAX])
        settings.sync()
    finally:
        lock.unlock()
    if settings.status() != QSettings.NoError:
        raise OSError(f"cannot write the settings ({settings.fileName()})")


def _recent(settings: QSettings) -> list[str]:
    value = settings.value("recent", []) or []
    return [value] if isinstance(value, str) else [str(p) for p in value]
