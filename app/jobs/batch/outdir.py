"""A batch's output folder: its lock, which keeps a second batch out, its state file,
which records the options its outputs were made with, and the list of the outputs its
batches claimed, so that no file of the user's is replaced or taken for an output."""
from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import stat
from pathlib import Path, PurePosixPath
from typing import Iterator

from ebd.errors import UserError
from ebd.io.files import atomic_write, check_writable, remove_folder_leftovers, save_json
from ebd.io.paths import PATH_MAX, existing_kind, shown
from ebd.io.values import parse_json, read_json
from ebd.jobs import video
from ebd.jobs.batch.inputs import BatchSettings, Collected
from ebd.jobs.batch.places import (
    filesystem,
    inode,
    is_local_store,
    is_url,
    join,
    local_path,
    with_article,
)
from ebd.jobs.batch.results import result_row
from ebd.jobs.resizing import SizeRule
from ebd.solver.limits import MAX_BATCH_ITEMS

#: The file in an output folder that records the options its batch ran with, and the
#: file a running batch holds locked (:func:`outdir_lock`).
STATE_FILE, LOCK_FILE = ".ebd-batch.json", ".ebd-batch.lock"
#: The file in an output folder that lists the outputs its batches claimed (their names
#: in the folder, one JSON string a line) and wrote (``{"written": name, "input": path}``):
#: only those are skipped when complete, and only those written are redone when they are
#: not (or when written from another input).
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


class Claims:
    """The output folder's list of outputs (:data:`OUTPUTS_FILE`) while the batch runs:
    :meth:`wrote` records each output written and its input (a path's list at once, a
    line appended; a URL's rewritten whole after :data:`URL_RECORDS` writes or an eighth
    of its names, whichever is more, and at :meth:`close`)."""

    #: The fewest writes a URL's list is rewritten for.
    URL_RECORDS = 16

    def __init__(self, outdir: str, names: dict[str, Written | None], collected: Collected):
        self.path, self.names = join(outdir, OUTPUTS_FILE), names
        self._by_output = {item.output: item for item in collected.items}
        self._url, self._changed = is_url(outdir), 0

    def wrote(self, row: dict) -> None:
        """Record the output of a row that wrote it, or the stamp of one skipped as
        complete with none recorded (an older version's, or one written just before a
        kill, whose record was lost)."""
        item = self._by_output.get(row["output"])
        if item is None or row["status"] not in ("ok", "skipped"):
            return
        record, known = Written(input_key(item.source), row.get("stamp")), self.names.get(item.name)
        if known == record:
            return
        if row["status"] == "skipped":  # only a record without a stamp gains one
            unstamped = known is None or (known.stamp is None
                                          and known.input in ("", record.input))
            if record.stamp is None or not unstamped:
                return
        self.names[item.name] = record
        if self._url:
            self._changed += 1
            if self._changed >= max(self.URL_RECORDS, len(self.names) // 8):
                self._rewrite()
            return
        try:  # never through a link put there since: the output then stays unwritten
            fd = os.open(local_path(self.path), os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW)
        except OSError:
            return
        with open(fd, "a", encoding="utf-8") as f:
            f.write(_claim_line(item.name, record))

    def close(self) -> None:
        """Write a URL's list with the outputs written."""
        self._rewrite()

    def _rewrite(self) -> None:
        if self._changed:
            fs, remote = filesystem(self.path)
            _replace_remote(fs, remote, _list_text(self.names))
            self._changed = 0


def _replace_remote(fs, remote: str, text: str) -> None:
    """Write ``text`` over the file ``remote`` on ``fs`` whole: beside it first, then moved
    over it (a write straight to it empties it first, for as long as it takes)."""
    beside = remote + ".part"
    fs.pipe_file(beside, text.encode())
    fs.mv(beside, remote)


def input_key(source: str) -> str:
    """An input as the list of outputs records it: a path in one spelling (absolute, its
    links resolved), as is a ``local://`` URL's, another URL as given."""
    if source.startswith("local://"):
        source = source.removeprefix("local://")
    return source if is_url(source) else os.path.realpath(local_path(source))


@dataclasses.dataclass(frozen=True)
class Written:
    """What the list of outputs records of an output a batch wrote: the input it was
    written from (:func:`input_key`; "": not known) and that input's stamp then
    (:func:`~ebd.jobs.batch.worker.input_stamp`; None: not known)."""

    input: str
    stamp: str | None = None


def _claim_line(name: str, written: Written | None) -> str:
    """A line of :data:`OUTPUTS_FILE`: the name claimed, as a JSON string, or the name
    written, as ``{"written": name, "input": input, "stamp": stamp}`` (:class:`Written`;
    no stamp where none is known)."""
    if written is None:
        return json.dumps(name) + "\n"
    stamp = {} if written.stamp is None else {"stamp": written.stamp}
    return json.dumps({"written": name, "input": written.input, **stamp}) + "\n"


def _list_text(names: dict[str, Written | None]) -> str:
    """The list of outputs holding ``names`` (:func:`_claim_line`), a line each."""
    return "".join(_claim_line(n, w) for n, w in names.items())


def prepare_outdir(outdir: str, state: dict, overwrite: bool, collected: Collected) -> Claims:
    """In ``outdir`` (made by :func:`outdir_lock`, or a URL), refuse an earlier batch's
    state file (:data:`STATE_FILE`) with other options, or one that cannot be read (unless
    ``overwrite``), claim the outputs of ``collected`` (:func:`claim_outputs`), record
    ``state``, and remove what killed writers left there; the list of outputs, to record
    those written."""
    state_path = join(outdir, STATE_FILE)
    if is_url(outdir):
        fs, state_remote = filesystem(state_path)
        root = filesystem(outdir)[1]
        try:  # on this machine, as a path's: the folder it is in must be there
            if is_local_store(fs):
                if not fs.isdir(root):
                    fs.mkdir(root, create_parents=False)
            else:
                fs.makedirs(root, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot make the output folder {outdir}: "
                            f"{exc.strerror or exc}") from None
        had_state = _remote_file(fs, state_remote, state_path, "the batch state file")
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
    claims = claim_outputs(outdir, collected, overwrite, had_state)
    if is_url(outdir):
        _replace_remote(fs, state_remote, json.dumps(state, indent=1) + "\n")
    else:
        save_json(state_path, state)
    return claims


def claim_outputs(outdir: str, collected: Collected, overwrite: bool, had_state: bool
                  ) -> Claims:
    """Claim the outputs of ``collected``'s items in ``outdir`` (:data:`OUTPUTS_FILE`),
    before any work, and mark the items whose output a batch wrote (and those it wrote
    from another input, which are redone). An output that exists but no batch in the
    folder claimed is the user's: its item becomes a failed row, unless ``overwrite`` (one
    claimed and not written is kept by the worker where it is not the input's output).
    A folder whose state file (``had_state``) comes from a batch that kept no list claims
    every file it holds, as written (unless ``overwrite``, which redoes the outputs). A
    URL folder's claims count as written: its uploads are not whole until they end. The
    list keeps the names whose files are there, and this batch's."""
    claims_path = join(outdir, OUTPUTS_FILE)
    url = is_url(outdir)
    if url:
        fs, remote = filesystem(claims_path)
        listed = _remote_file(fs, remote, claims_path, "the batch's list of outputs")

        def opened():
            return fs.open(remote, "rb")

        def there(name: str) -> bool:
            return fs.exists(filesystem(join(outdir, name))[1])
    else:
        kind = existing_kind(Path(local_path(claims_path)), "the batch's list of outputs")
        if kind not in (None, "file"):
            raise UserError(f"the batch's list of outputs {shown(claims_path)} is "
                            f"{with_article(kind)}: move it away, or choose another folder")
        listed = kind == "file"

        def opened():
            return open(local_path(claims_path), "rb")

        def there(name: str) -> bool:
            return os.path.lexists(local_path(join(outdir, name)))
    try:
        claimed = listed_outputs(opened(), claims_path) if listed else {}
    except UserError:
        if not overwrite:
            raise
        claimed = {}  # --overwrite redoes the outputs: a list that is none starts again
    if had_state and not listed and not overwrite:  # every file is an earlier batch's
        claimed.update(dict.fromkeys((n for n in _held(outdir) if n not in claimed),
                                     Written("")))
    ours = {item.name for item in collected.items}
    names = {n: w for n, w in claimed.items() if n in ours or there(n)}
    kept = []
    for item in collected.items:
        if item.name not in names:
            if not overwrite and there(item.name):
                collected.refused.append(result_row(
                    item.source, item.output, "failed",
                    error=f"output {item.output} exists, and no batch wrote it there: move it "
                          "away, or give --overwrite to replace it"))
                continue
            names[item.name] = None
        record = names[item.name]
        kept.append(dataclasses.replace(
            item, written=record is not None or url,
            replaces=record is not None and record.input not in ("", input_key(item.source)),
            stamp=None if record is None else record.stamp))
    collected.items = kept
    linked = not url and os.path.islink(local_path(claims_path))
    lines = _list_text(names)
    # a list grown past twice its lines (writes from inputs that took turns) is rewritten
    grown = listed and (fs.size(remote) if url else os.path.getsize(
        local_path(claims_path))) > 2 * len(lines.encode())
    if names != claimed or not listed or linked or grown:  # a link: a list of its own
        if url:
            _replace_remote(fs, remote, lines)
        else:
            atomic_write(local_path(claims_path),
                         lambda tmp: Path(tmp).write_text(lines, "utf-8"))
    return Claims(outdir, names, collected)


def _remote_file(fs, remote: str, url: str, what: str) -> bool:
    """Whether the batch's file ``what`` at ``url`` (``remote`` on ``fs``) exists; a
    UserError where it is not a file (a folder, a FIFO that would block its reader) or
    cannot be looked at."""
    try:
        if not fs.exists(remote):
            return False
        kind = fs.info(remote).get("type")
    except OSError as exc:
        raise UserError(f"cannot read {what} {url}: {exc.strerror or exc}") from None
    if kind != "file":
        raise UserError(f"{what} {url} is not a regular file ({kind}): move it away, or "
                        "choose another folder")
    return True


def _held(outdir: str) -> list[str]:
    """The names (POSIX paths) of the files in ``outdir`` and its folders, but for the
    batch's own files; at most :data:`MAX_BATCH_ITEMS`, else a UserError."""
    if is_url(outdir):
        fs, root = filesystem(outdir)
        found = (PurePosixPath(p).relative_to(PurePosixPath(root).as_posix().rstrip("/"))
                 for p in fs.find(root))
        names = (str(p) for p in found)
    else:
        root = local_path(outdir)
        names = (Path(os.path.relpath(os.path.join(folder, f), root)).as_posix()
                 for folder, _, files in os.walk(root) for f in files)
    held = []
    for name in names:
        if name in (STATE_FILE, LOCK_FILE, OUTPUTS_FILE):
            continue
        if len(held) >= MAX_BATCH_ITEMS:
            raise UserError(f"{shown(outdir)} holds more than {MAX_BATCH_ITEMS} files: "
                            "give --overwrite to redo the outputs, or another folder")
        held.append(name)
    return held


def listed_outputs(file, path: str) -> dict[str, Written | None]:
    """The names the list of outputs open as ``file`` (binary; :data:`OUTPUTS_FILE`, at
    ``path``) holds, in order, each with what it records of its output's writing (None:
    not written; :func:`_claim_line`), in one spelling, read a line at a time
    and bounded (a name's claim and its write are two lines): other lines are left
    out."""
    names: dict[str, Written | None] = {}
    not_one = UserError(f"the batch's list of outputs {shown(path)} is not one: move it "
                        "away, or give --overwrite to redo the outputs")
    with file:
        for count, raw in enumerate(iter(lambda: file.readline(MAX_CLAIM_LINE + 1), b"")):
            if len(raw) > MAX_CLAIM_LINE or count >= 2 * MAX_BATCH_ITEMS:
                raise not_one
            if raw.lstrip()[:1] not in (b'"', b"{"):  # no claim: passed over unparsed
                continue
            try:
                line = parse_json(raw.decode("utf-8"))
            except (UnicodeDecodeError, UserError):
                continue
            written = isinstance(line, dict) and set(line) <= {"written", "input", "stamp"}
            name = line.get("written") if written else line
            source = line.get("input", "") if written else ""
            stamp = line.get("stamp") if written else None
            if not (isinstance(name, str) and isinstance(source, str)):
                continue
            if not isinstance(stamp, str):  # none, or not one: the input is not known to change
                stamp = None
            name = str(PurePosixPath(name))
            if name not in names and len(names) >= MAX_BATCH_ITEMS:
                raise not_one
            names[name] = Written(source, stamp) if written else names.get(name)
    return names


def batch_state(settings: BatchSettings, rule: SizeRule | None, patterns: dict) -> dict:
    """What an output folder records of its batch: the options every output depends on."""
    video_defaults = video.VideoOptions()
    return {"version": 1, "options": {
        **dataclasses.asdict(settings.options), "jpeg_background": list(settings.jpeg_background),
        **{name: settings.video_flags.get(name, getattr(video_defaults, name))
           for name in video.VIDEO_FLAGS},
        "rule": dataclasses.asdict(rule) if rule else None, **patterns}}
