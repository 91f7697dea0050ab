"""Where a batch's files are: local paths and fsspec URLs, joined, compared and opened."""
from __future__ import annotations

import os
import re
from pathlib import Path, PurePosixPath

from ebd.errors import UserError

#: The start of a URL: its scheme and ``://``.
URL = re.compile(r"[a-zA-Z][a-zA-Z0-9+.-]*://")


def is_url(text: str) -> bool:
    """Whether ``text`` is an fsspec URL other than a local file's."""
    return bool(URL.match(text)) and not text.startswith("file://")


def local_path(text: str) -> str:
    return text.removeprefix("file://")


def filesystem(url: str):
    """The fsspec file system of ``url`` and the path in it."""
    try:
        import fsspec
    except ImportError:
        raise UserError('URLs need fsspec: pip install "ebd-editor[batch]"') from None
    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:
        raise UserError(f"cannot open {url}: {exc}") from None


def is_local_store(fs) -> bool:
    """Whether the fsspec file system ``fs`` is this machine's files."""
    return "file" in fs.protocol or "local" in fs.protocol


def join(folder: str, relative: str) -> str:
    """``relative`` (a POSIX path) inside ``folder``, a path or a URL."""
    if is_url(folder):
        return folder.rstrip("/") + "/" + relative
    return str(Path(local_path(folder), *PurePosixPath(relative).parts))


def parent_of(path: str) -> str:
    return path.rsplit("/", 1)[0] if is_url(path) else str(Path(path).parent)


def path_key(path: str) -> str:
    """A name that two spellings of one file share (symlinks resolved)."""
    return path.rstrip("/") if is_url(path) else os.path.realpath(local_path(path))


def is_inside(key: str, folder_key: str) -> bool:
    return key == folder_key or key.startswith(folder_key.rstrip("/") + "/")


def inode(path: str) -> tuple[int, int] | None:
    """A local file's device and inode (hard links share them), or None."""
    try:
        st = os.stat(local_path(path))
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def with_article(kind: str) -> str:
    """:func:`ebd.outputs.existing_kind`'s word with its article."""
    return f"a {kind}" if kind in ("file", "folder") else kind
