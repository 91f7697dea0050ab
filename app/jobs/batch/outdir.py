"""A batch's output folder: its lock, which keeps a second batch out, its state file,
which records the options its outputs were made with, and the list of the outputs its
batches claimed, so that no file of the user's is replaced or taken for an output."""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import stat
from pathlib import Path
from typing import Iterator

from ebd.errors import UserError
from ebd.io.files import atomic_write, check_writable, remove_folder_leftovers, save_json
from ebd.io.paths import PATH_MAX, existing_kind, shown
from ebd.io.values import parse_json, read_json
from ebd.jobs import video
from ebd.jobs.batch.inputs import BatchSettings, Collected
from ebd.jobs.batch.places import filesystem, inode, is_url, join, local_path, with_article
from ebd.jobs.batch.results import result_row
from ebd.jobs.resizing import SizeRule
from ebd.solver.limits import MAX_BATCH_ITEMS

#: The file in an output folder that records the options its batch ran with, and the
#: file a running batch holds locked (:func:`outdir_lock`).
STATE_FILE, LOCK_FILE = ".ebd-batch.json", ".ebd-batch.lock"
#: The file in an output folder that lists the outputs its batches claimed (their names
#: in the folder, one JSON string a line): only those are skipped when complete, or redone.
OUTPUTS_FILE = ".ebd-batch-outputs.jsonl"
#: The longest line of :data:`OUTPUTS_FILE` (bytes): a name of the longest path, each
#: byte escaped as ``\uXXXX`` at most, in quotes.
MAX_CLAIM_LINE = 6 * PATH_MAX + 3


@contextlib.contextmanager
def outdir_lock(outdir: str) -> Iterator[None]:
    """Make the local folder ``outdir`` (its parent must exist) and hold its lock,
    :data:`LOCK_FILE` (an advisory ``flock``, removed at the end), until the block ends:
    a second batch on the folder is refused at once, in one line. A folder made here
    that is empty at the end (a run refused before any work) is removed again. URLs and
    systems without ``fcntl`` get no lock."""
    if is_url(outdir):
        yield
        return
    folder = Path(local_path(outdir))
    check_writable(folder, folder=True)
    kind = existing_kind(folder, "OUTDIR")
    if kind not in (None, "folder"):
        raise UserError(f"cannot write into {shown(outdir)}: it is {with_article(kind)}, "
                        "not a folder")
    if kind is None and folder.is_symlink():
        raise UserError(f"cannot write into {shown(outdir)}: it is a symlink to nothing "
                        f"({shown(os.readlink(folder))}): make the folder it names, or choose "
                        "another folder")
    try:
        folder.mkdir(exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot make {shown(outdir)}: {exc.strerror or exc}") from None
    try:
        with _locked(folder / LOCK_FILE, outdir):
            yield
    finally:
        if kind is None:
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty


@contextlib.contextmanager
def _locked(path: Path, outdir: str) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the regular file ``path`` (made if missing, never
    through a symlink, and removed at the end), or refuse in one line if another process
    holds it."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    for _ in range(3):  # a lock file removed by the batch that held it: open the new one
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError as exc:
            raise UserError(f"cannot lock {shown(outdir)}: {shown(path)}: "
                            f"{exc.strerror or exc}") from None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise UserError(f"cannot lock {shown(outdir)}: {shown(path)} is not a "
                                "regular file")
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise UserError(f"another ebd batch is writing into {shown(outdir)} (it holds "
                            f"{LOCK_FILE} there): one batch at a time per folder; wait for "
                            "it to end, or choose another folder") from None
        except BaseException:
            os.close(fd)
            raise
        if inode(str(path)) == (os.fstat(fd).st_dev, os.fstat(fd).st_ino):
            break
        os.close(fd)
    else:
        raise UserError(f"cannot lock {shown(outdir)}: its lock file keeps changing")
    try:
        yield
    finally:
        with contextlib.suppress(OSError):  # a batch waiting on it then opens a new one
            os.unlink(path)
        os.close(fd)  # which releases the lock


def prepare_outdir(outdir: str, state: dict, overwrite: bool, collected: Collected) -> None:
    """In ``outdir`` (made by :func:`outdir_lock`, or a URL), refuse an earlier batch's
    state file (:data:`STATE_FILE`) with other options, or one that cannot be read (unless
    ``overwrite``), claim the outputs of ``collected`` (:func:`claim_outputs`), record
    ``state``, and remove what killed writers left there."""
    state_path = join(outdir, STATE_FILE)
    if is_url(outdir):
        fs, state_remote = filesystem(state_path)
        had_state = fs.exists(state_remote)
        earlier = fs.cat_file(state_remote) if had_state else None
        if earlier is not None and not overwrite:
            try:
                earlier = parse_json(earlier.decode("utf-8"))
            except (UnicodeDecodeError, UserError) as exc:
                raise UserError(f"the batch state file {state_path} cannot be read ({exc}): "
                                "give --overwrite to redo the outputs, or another folder"
                                ) from None
    else:
        kind = existing_kind(Path(state_path), "the batch state file")
        if kind not in (None, "file"):
            raise UserError(f"the batch state file {shown(state_path)} is {with_article(kind)}: "
                            "move it away, or choose another folder")
        had_state, earlier = kind == "file", None
        if kind == "file" and not overwrite:
            try:
                earlier = read_json(state_path, "the batch state file")
            except UserError as exc:
                raise UserError(f"{exc}: give --overwrite to redo the outputs, or another "
                                "folder") from None
        remove_folder_leftovers(Path(local_path(outdir)))
    if earlier is not None and not overwrite:
        before = earlier.get("options") if isinstance(earlier, dict) else None
        if before != state["options"]:
            changed = sorted(k for k, v in state["options"].items()
                             if not isinstance(before, dict) or before.get(k) != v)
            raise UserError(f"{shown(outdir)} holds the outputs of a batch with other options "
                            f"({', '.join(changed) or 'unreadable'}): give --overwrite to "
                            "redo them, or another folder")
    claim_outputs(outdir, collected, overwrite, had_state)
    if is_url(outdir):
        fs.pipe_file(state_remote, (json.dumps(state, indent=1) + "\n").encode())
    else:
        save_json(state_path, state)


def claim_outputs(outdir: str, collected: Collected, overwrite: bool, had_state: bool
                  ) -> None:
    """Claim the outputs of ``collected``'s items in ``outdir`` (:data:`OUTPUTS_FILE`),
    before any work. An output that exists but no batch in the folder claimed is the
    user's: its item becomes a failed row, unless ``overwrite``. A folder whose state file
    (``had_state``) comes from a batch that kept no list claims what it holds."""
    claims_path = join(outdir, OUTPUTS_FILE)
    if is_url(outdir):
        fs, remote = filesystem(claims_path)
        listed = fs.exists(remote)

        def opened():
            return fs.open(remote, "rb")

        def exists(item) -> bool:
            return fs.exists(filesystem(item.output)[1])
    else:
        kind = existing_kind(Path(local_path(claims_path)), "the batch's list of outputs")
        if kind not in (None, "file"):
            raise UserError(f"the batch's list of outputs {shown(claims_path)} is "
                            f"{with_article(kind)}: move it away, or choose another folder")
        listed = kind == "file"

        def opened():
            return open(local_path(claims_path), "rb")

        def exists(item) -> bool:
            return os.path.lexists(local_path(item.output))
    try:
        claimed = _claimed(opened(), claims_path) if listed else {}
    except UserError:
        if not overwrite:
            raise
        claimed = {}  # --overwrite redoes the outputs: a list that is none starts again
    trusted = overwrite or (had_state and not listed)
    kept, added = [], []
    for item in collected.items:
        if item.name not in claimed:
            if not trusted and exists(item):
                collected.refused.append(result_row(
                    item.source, item.output, "failed",
                    error=f"output {item.output} exists, and no batch wrote it there: move it "
                          "away, or give --overwrite to replace it"))
                continue
            added.append(item.name)
        kept.append(item)
    collected.items = kept
    if not added and listed:
        return
    lines = "".join(json.dumps(name) + "\n" for name in [*claimed, *added])
    if is_url(outdir):
        fs.pipe_file(remote, lines.encode())
    else:
        atomic_write(local_path(claims_path),
                     lambda tmp: Path(tmp).write_text(lines, "utf-8"))


def _claimed(file, path: str) -> dict[str, None]:
    """The names the list of outputs open as ``file`` (binary; :data:`OUTPUTS_FILE`, at
    ``path``) holds, in order, read a line at a time and bounded: lines that are not a
    JSON string are left out."""
    names: dict[str, None] = {}
    with file:
        for raw in iter(lambda: file.readline(MAX_CLAIM_LINE + 1), b""):
            if len(raw) > MAX_CLAIM_LINE or len(names) >= MAX_BATCH_ITEMS:
                raise UserError(f"the batch's list of outputs {shown(path)} is not one: "
                                "move it away, or give --overwrite to redo the outputs")
            try:
                name = parse_json(raw.decode("utf-8"))
            except (UnicodeDecodeError, UserError):
                continue
            if isinstance(name, str):
                names[name] = None
    return names


def batch_state(settings: BatchSettings, rule: SizeRule | None, patterns: dict) -> dict:
    """What an output folder records of its batch: the options every output depends on."""
    video_defaults = video.VideoOptions()
    return {"version": 1, "options": {
        **dataclasses.asdict(settings.options), "jpeg_background": list(settings.jpeg_background),
        **{name: settings.video_flags.get(name, getattr(video_defaults, name))
           for name in video.VIDEO_FLAGS},
        "rule": dataclasses.asdict(rule) if rule else None, **patterns}}
