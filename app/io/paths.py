"""File names and paths as the system holds them: names it cannot hold refused in one line,
what is at a path once symlinks are followed, one file under two names, writes kept inside a
folder, inputs that must be regular files, and paths ffmpeg cannot read as a protocol."""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from ebd.errors import UserError, one_line

#: The longest file name (one path component) most file systems hold, in bytes.
NAME_MAX = 255


#: The longest path Linux takes, in bytes.
PATH_MAX = 4096


#: Words for the kinds of file that are never replaced.
_SPECIAL = {stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
            stat.S_IFIFO: "a FIFO", stat.S_IFSOCK: "a socket"}


def shown(path: str | os.PathLike) -> str:
    """A path as one printable line: control characters escaped, lone surrogates (bytes
    that are not UTF-8) as ``\\udcXX``, a very long path cut in the middle."""
    text = os.fspath(path)
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    if len(text) > 160:
        text = f"{text[:70]}...{text[-70:]}"
    return one_line(text)


def check_name(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path, or a UserError naming ``what`` when the system cannot hold
    the name: a NUL byte, a character its file names cannot encode, a component over
    :data:`NAME_MAX` bytes or a path over :data:`PATH_MAX`."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if "\x00" in text:
        raise UserError(f"{what} {shown(text)}: a file name cannot hold a NUL byte")
    try:
        raw = os.fsencode(text)
    except UnicodeEncodeError:
        raise UserError(f"{what} {shown(text)}: not a file name this system can hold (it has "
                        "a character its file names cannot encode)") from None
    longest = max((len(part) for part in raw.split(b"/")), default=0)
    if longest > NAME_MAX:
        raise UserError(f"{what} {shown(text)}: a file name of {longest} bytes, over the "
                        f"{NAME_MAX} a name can have")
    if len(raw) > PATH_MAX:
        raise UserError(f"{what} {shown(text)}: a path of {len(raw)} bytes, over the "
                        f"{PATH_MAX} a path can have")
    return Path(text)


def existing_kind(path: Path, what: str) -> str | None:
    """What is at ``path`` once symlinks are followed: ``file``, ``folder``, one of the
    special kinds' words, or None (nothing, or a dangling symlink); a symlink loop or an
    unreadable path is a UserError naming ``what``."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise UserError(f"{what} {shown(path)}: a symlink loop") from None
        if exc.errno == errno.ENOTDIR:
            raise UserError(f"{what} {shown(path)}: a part of the path is not a "
                            "folder") from None
        raise UserError(f"{what} {shown(path)}: {exc.strerror}") from None
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    return _SPECIAL.get(stat.S_IFMT(mode), "not a regular file")


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` are one file: the same path once symlinks are resolved,
    or the same inode (hard links)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def inside(inner: str, outer: str) -> bool:
    """Whether the resolved path ``inner`` is ``outer`` or lies inside it."""
    try:
        return os.path.commonpath([inner, outer]) == outer
    except ValueError:  # different drives
        return False


def check_inside(folder: str | os.PathLike, path: str | os.PathLike, what: str) -> None:
    """Refuse a write at ``path`` that would leave ``folder``: every folder on the way
    must resolve inside ``folder`` (a symlink among them may not lead out)."""
    root = os.path.realpath(folder)
    parent = os.path.realpath(Path(path).parent)
    if not inside(parent, root):
        raise UserError(f"{what} {shown(path)}: its folder leads out of {shown(folder)} "
                        f"(to {shown(parent)}, through a symlink); refusing to write there")


def input_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path when it names a file to read (through symlinks); one line
    naming ``what`` otherwise: a name the system cannot hold (:func:`check_name`), a
    symlink loop, nothing there, or a folder or special file."""
    checked = check_name(path, what)
    kind = existing_kind(checked, what)
    if kind is None:
        raise UserError(f"cannot read {what} {shown(checked)}: no such file")
    if kind != "file":
        article = "a " if kind == "folder" else ""
        raise UserError(f"cannot read {what} {shown(checked)}: it is {article}{kind}, not a "
                        "regular file")
    return checked


def ffmpeg_file(path: str | os.PathLike) -> str:
    """``path`` as ffmpeg must get it: absolute, after ``file:``, so that no name is read
    as one of its protocols (``concat:a|b``, ``pipe:0``, ``http://...``)."""
    return "file:" + os.path.abspath(path)
