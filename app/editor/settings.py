"""The editor's settings, safe to change from several editors running at once."""
from __future__ import annotations

import hashlib
from pathlib import Path

from PySide6.QtCore import QByteArray, QLockFile, QSettings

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


#: The word the backdrop setting takes for the checkerboard under transparent pixels.
CHECKERBOARD = "checkerboard"


def parse_backdrop(text: str) -> tuple[int, int, int] | None:
    """The canvas's backdrop named by ``text``: ``checkerboard`` (None) or a colour (RGB):
    a name or ``#rrggbb``; a ValueError says when it is neither."""
    from PIL import ImageColor

    if text.strip().lower() == CHECKERBOARD:
        return None
    try:
        return ImageColor.getrgb(text.strip())[:3]
    except ValueError:
        raise ValueError(f"not a colour: {text!r} (try checkerboard, white, black or "
                         "#rrggbb)") from None


def backdrop_text(colour: tuple[int, int, int] | None) -> str:
    """The setting's text of a backdrop (:func:`parse_backdrop` reads it back)."""
    return CHECKERBOARD if colour is None else "#{:02x}{:02x}{:02x}".format(*colour)


def transparency_backdrop() -> tuple[int, int, int] | None:
    """What the canvas draws transparent pixels over, as last chosen: a colour, or the
    checkerboard (None, also where the setting holds no colour)."""
    try:
        return parse_backdrop(str(QSettings().value("canvas/backdrop", CHECKERBOARD)))
    except ValueError:
        return None


def remember_backdrop(colour: tuple[int, int, int] | None) -> None:
    """Keep the canvas's backdrop for the next editor."""
    settings = QSettings()
    settings.setValue("canvas/backdrop", backdrop_text(colour))
    settings.sync()


def window_layout() -> tuple[bytes, bytes] | None:
    """The main window's geometry and dock state as the last editor closed it (None:
    none kept)."""
    settings = QSettings()
    geometry, state = settings.value("window/geometry"), settings.value("window/state")
    if not all(isinstance(v, (bytes, QByteArray)) for v in (geometry, state)):
        return None
    return bytes(geometry), bytes(state)


def remember_window_layout(geometry: bytes, state: bytes) -> None:
    """Keep the main window's geometry and dock state for the next editor."""
    settings = QSettings()
    settings.setValue("window/geometry", QByteArray(geometry))
    settings.setValue("window/state", QByteArray(state))
    settings.sync()


def outside_image_answer(project: Path, image: Path) -> bool | None:
    """The answer kept for opening ``project`` with ``image`` outside its folder (None:
    ask)."""
    value = QSettings().value(_outside_key(project, image))
    return None if value is None else str(value).lower() == "true"


def remember_outside_image_answer(project: Path, image: Path, answer: bool) -> None:
    """Keep the answer for opening ``project`` with ``image``, asked no more."""
    settings = QSettings()
    settings.setValue(_outside_key(project, image), answer)
    settings.sync()


def _outside_key(project: Path, image: Path) -> str:
    """The setting of one project and its image: a digest of both resolved paths (a
    path's slashes would make setting groups)."""
    both = f"{Path(project).resolve()}\0{Path(image).resolve()}"
    return "outside-images/" + hashlib.sha256(both.encode()).hexdigest()[:32]


#: How often the editor autosaves its unsaved work, in seconds, and the bounds a setting
#: ``recovery/autosave_seconds`` is held to.
AUTOSAVE_SECONDS, AUTOSAVE_BOUNDS = 5.0, (0.5, 600.0)


def autosave_seconds() -> float:
    """The autosave interval: the setting ``recovery/autosave_seconds`` within
    :data:`AUTOSAVE_BOUNDS`, or :data:`AUTOSAVE_SECONDS` where it holds no number."""
    try:
        seconds = float(QSettings().value("recovery/autosave_seconds", AUTOSAVE_SECONDS))
    except (TypeError, ValueError):
        return AUTOSAVE_SECONDS
    if seconds != seconds:  # NaN
        return AUTOSAVE_SECONDS
    return min(max(seconds, AUTOSAVE_BOUNDS[0]), AUTOSAVE_BOUNDS[1])
