"""The one output policy: every path a run writes, known and checked before any work.

A run lists what it reads and what it writes, side files included, in an
:class:`OutputPlan` and calls :meth:`OutputPlan.check` before it starts. A write is
refused, in one line, when it would

* replace an input of the run or another output, through symlinks and hard links too;
* replace a file that is not a regular file (a device, a FIFO, a socket, a folder);
* replace a side file the user did not name that this program did not write earlier
  (:func:`remember_written` keeps a record of what it wrote), unless the run allows it;
* go through a file name the system cannot hold (a NUL byte, a lone surrogate, a name
  over the system's length limit) or a symlink loop.

Writes inside an output folder stay inside it (:func:`check_inside`).
"""
from __future__ import annotations

import contextlib
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

from ebd.errors import UserError
from ebd.io.files import check_writable, held_lock, save_json
from ebd.io.paths import check_name, existing_kind, inside, same_file, shown
from ebd.io.values import parse_json

#: How many written files the record of :func:`remember_written` keeps (the newest).
MAX_REMEMBERED = 4096


class SideFileExists(UserError):
    """A side file the user did not name would replace a file this program did not
    write; ``path`` is that file."""

    def __init__(self, message: str, path: Path):
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class Planned:
    """One path a run writes: ``what`` names it in messages (an option, or "the glTF's
    buffer beside -o"); ``side``: a file the user did not name; ``folder``: a folder the
    run writes its own files into."""

    what: str
    path: Path
    side: bool = False
    folder: bool = False


@dataclass
class OutputPlan:
    """What a run reads and writes, checked as a whole by :meth:`check` before any work.

    ``replace_side_files``: side files the user did not name may replace existing files
    that this program did not write (an option such as ``--replace-side-files``)."""

    inputs: list[tuple[str, Path]] = field(default_factory=list)
    outputs: list[Planned] = field(default_factory=list)
    replace_side_files: bool = False

    def read(self, what: str, path: str | os.PathLike | None) -> None:
        """Add an input of the run (None: none given)."""
        if path is not None and os.fspath(path) != "":
            self.inputs.append((what, check_name(path, what)))

    def write(self, what: str, path: str | os.PathLike | None, side: bool = False,
              folder: bool = False) -> None:
        """Add a path the run writes (None: none asked for)."""
        if path is not None and os.fspath(path) != "":
            self.outputs.append(Planned(what, check_name(path, what), side, folder))

    def paths(self) -> list[Path]:
        """The paths the run writes, in the order they were added."""
        return [out.path for out in self.outputs]

    def check(self) -> None:
        """Refuse the run, in one line, if any of its writes breaks the policy (see the
        module's docstring)."""
        for _, path in self.inputs:
            existing_kind(path, "input")
        seen: list[Planned] = []
        for out in self.outputs:
            kind = existing_kind(out.path, out.what)
            if kind == "folder" and not out.folder:
                raise UserError(f"cannot write {out.what} {shown(out.path)}: it is a folder")
            if kind == "file" and out.folder:
                raise UserError(f"cannot write {out.what} {shown(out.path)}: it is a file, "
                                "and a folder is written there")
            if kind not in (None, "file", "folder"):
                raise UserError(f"cannot write {out.what} {shown(out.path)}: it is {kind}; "
                                "only regular files are replaced")
            for what, path in self.inputs:
                if out.folder and inside(os.path.realpath(path), os.path.realpath(out.path)):
                    raise UserError(f"{out.what} {shown(out.path)} holds {what} "
                                    f"{shown(path)}: write the output into another folder")
                if same_file(out.path, path):
                    raise UserError(f"{out.what} {shown(out.path)} and {what} {shown(path)} "
                                    "are the same file: give the output another path")
            for other in seen:
                _check_apart(other, out)
            if out.side and not self.replace_side_files:
                if kind == "file" and not was_written(out.path):
                    raise SideFileExists(f"{out.what} {shown(out.path)} exists, and this "
                                         "program did not write it: move it away, choose "
                                         "another output name, or allow it with "
                                         "--replace-side-files", out.path)
                if kind is None and os.path.islink(out.path):  # a write replaces the link
                    raise SideFileExists(f"{out.what} {shown(out.path)} is a symlink to "
                                         f"nothing ({shown(os.readlink(out.path))}), which "
                                         "this program did not make: move it away, choose "
                                         "another output name, or allow it with "
                                         "--replace-side-files", out.path)
            check_writable(out.path, folder=out.folder)
            seen.append(out)

    def remember(self) -> None:
        """Record the run's written files (:func:`remember_written`), so that a later run
        may replace them as side files."""
        remember_written([out.path for out in self.outputs if not out.folder])


def _check_apart(a: Planned, b: Planned) -> None:
    """Refuse two outputs on one file, or one inside the other."""
    ra, rb = os.path.realpath(a.path), os.path.realpath(b.path)
    same = same_file(a.path, b.path)
    if same or inside(ra, rb) or inside(rb, ra):
        relation = "are the same file" if same else "overlap (one is inside the other)"
        raise UserError(f"{a.what} {shown(a.path)} and {b.what} {shown(b.path)} {relation}: "
                        "give each output its own path")


def _record_path() -> Path:
    """Where :func:`remember_written` keeps its record: the user's state folder."""
    base = os.environ.get("XDG_STATE_HOME") or (
        os.environ.get("LOCALAPPDATA") if os.name == "nt" else None)
    root = Path(base) if base else Path.home() / ".local" / "state"
    return root / "ebd" / "written.json"


def _fingerprint(path: Path) -> list[int] | None:
    """A regular file's device, inode, size and modification time, or None."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    return [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns]


def _read_record() -> dict[str, list[int]]:
    path = _record_path()
    try:
        if not path.is_file() or path.stat().st_size > 4 * 1024 * 1024:
            return {}
        doc = parse_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, UserError):
        return {}
    if not isinstance(doc, dict):
        return {}
    return {k: v for k, v in doc.items() if isinstance(v, list) and len(v) == 4
            and all(isinstance(n, int) for n in v)}


def was_written(path: Path) -> bool:
    """Whether the regular file at ``path`` is, unchanged, one this program wrote."""
    now = _fingerprint(path)
    return now is not None and _read_record().get(os.path.realpath(path)) == now


def remember_written(paths: list[Path]) -> None:
    """Add ``paths`` (those that are regular files now) to the record of written files,
    keeping the newest :data:`MAX_REMEMBERED`. A record that cannot be written (a
    read-only home) is skipped: later runs then refuse to replace those side files and
    say how to allow it."""
    with contextlib.suppress(OSError, UserError):
        with held_lock(_record_path().with_suffix(".lock")):
            record = _read_record()
            for path in paths:
                now = _fingerprint(path)
                if now is not None:
                    key = os.path.realpath(path)
                    record.pop(key, None)
                    record[key] = now
            kept = dict(list(record.items())[-MAX_REMEMBERED:])
            save_json(_record_path(), kept)


