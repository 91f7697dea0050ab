"""``ebd batch``: a set of images and videos resized by one rule, in parallel on Dask.

The inputs are folders (walked, hidden entries left out), globs, CSV manifests (a
``path`` and optionally a ``size`` and an ``output`` per row) or files, local paths or
fsspec URLs. Each image is one Dask task, :func:`run_item`, which resizes it exactly as
``ebd resize`` does (:func:`ebd.resizing.resize_file`), on a local cluster of processes
or on the cluster of ``--scheduler``. Each worker keeps its renderer, and its grids'
operators (:func:`ebd.solver.resize.grid_operators`), for its next images. A task
never raises: it returns a row (:data:`RESULT_FIELDS`), and a failed image is a row
with its error. An input kind is resized by its function in :data:`RESIZERS`.

A video is split by shots: its first task (:func:`run_item`) finds them on a worker and
returns a :class:`VideoPlan` in its row; :func:`run_batch` then submits one task per shot
(:func:`ebd.video.solve_shot`) and one that joins their grids and writes the video
(:func:`_write_video`), with the shots' futures as its arguments, so that the scheduler
starts it once they are done. Its row is the video's.
"""
from __future__ import annotations

import contextlib
import csv
import dataclasses
import errno
import glob
import io
import itertools
import json
import logging
import os
import re
import stat
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Callable, Iterator, Sequence

from ebd.errors import UserError, WriteError, one_line
from ebd.io.files import (
    check_writable,
    encode_image,
    image_format,
    image_size,
    load_image,
    remove_folder_leftovers,
    save_image,
    save_json,
)
from ebd.io.paths import check_inside, check_name, existing_kind, shown
from ebd.io.values import parse_json, read_json
from ebd.jobs import video
from ebd.jobs.resizing import ResizeOptions, SizeRule, resize_file
from ebd.render.platform import headless_renderer
from ebd.render.renderer import MeshRenderer
from ebd.solver.grid import make_grid
from ebd.solver.limits import MAX_BATCH_ITEMS, MAX_BATCH_VIDEO_GRID_BYTES

#: What ``--format`` makes of an image's name: ``keep`` keeps a PNG's or JPEG's suffix
#: (anything else becomes a PNG). A video's output is always an MP4.
OUTPUT_FORMATS = ("keep", "png", "jpg")
#: The columns of a results row, in order.
RESULT_FIELDS = ("input", "output", "status", "width", "height", "iterations", "foldovers",
                 "time_s", "error", "note")
#: A row's status: resized, already complete (a rerun), failed, or where the batch stopped.
STATUSES = ("ok", "skipped", "failed", "stopped")
#: The file in an output folder that records the options its batch ran with, and the
#: file a running batch holds locked (:func:`outdir_lock`).
STATE_FILE, LOCK_FILE = ".ebd-batch.json", ".ebd-batch.lock"
#: Errors of a write that no other image can escape: the batch stops.
FATAL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)
#: How long a ``--scheduler`` has to answer.
CONNECT_TIMEOUT = "3s"
#: The prefixes of the keys of a video's shot tasks and of its writing task, as the
#: scheduler's task stream and dashboard show them (a shot's key is followed by its
#: first frame, the frame after its last and a token: ``resize_shot-0-18-…``).
SHOT_TASK, WRITE_TASK = "resize_shot", "write_video"
_URL = re.compile(r"[a-zA-Z][a-zA-Z0-9+.-]*://")
_GLOB = re.compile(r"[*?[]")


@dataclass(frozen=True, slots=True)
class BatchItem:
    """One input of a batch: where it is read, where its output goes, its size rule and
    mask files, its kind (a key of :data:`RESIZERS`: image or video), and the output
    folder its output must stay inside ("": unchecked)."""

    source: str
    output: str
    rule: SizeRule | None
    protect: str | None = None
    keep: str | None = None
    kind: str = "image"
    outdir: str = ""


@dataclass(frozen=True)
class BatchSettings:
    """What every item of a batch shares: ``ebd resize``'s options, and the video options
    given (``video.VIDEO_FLAGS``: the others keep their defaults)."""

    options: ResizeOptions
    jpeg_background: tuple[int, int, int] = (255, 255, 255)
    overwrite: bool = False  # redo outputs that are already complete
    video_flags: dict[str, float] = field(default_factory=dict)


@dataclass
class Collected:
    """A batch's items, the rows of inputs refused before any work, how many files were
    left out for lying inside the output folder, and how many inputs were named again
    (each is resized once: by its first row)."""

    items: list[BatchItem]
    refused: list[dict]
    inside_output: int = 0
    repeated: int = 0


# --- where files are --------------------------------------------------------------

def is_url(text: str) -> bool:
    """Whether ``text`` is an fsspec URL other than a local file's."""
    return bool(_URL.match(text)) and not text.startswith("file://")


def _local(text: str) -> str:
    return text.removeprefix("file://")


def _filesystem(url: str):
    """The fsspec file system of ``url`` and the path in it."""
    try:
        import fsspec
    except ImportError:
        raise UserError('URLs need fsspec: pip install "ebd-editor[batch]"') from None
    try:
        return fsspec.core.url_to_fs(url)
    except (ImportError, ValueError) as exc:
        raise UserError(f"cannot open {url}: {exc}") from None


def _join(folder: str, relative: str) -> str:
    """``relative`` (a POSIX path) inside ``folder``, a path or a URL."""
    if is_url(folder):
        return folder.rstrip("/") + "/" + relative
    return str(Path(_local(folder), *PurePosixPath(relative).parts))


def _parent(path: str) -> str:
    return path.rsplit("/", 1)[0] if is_url(path) else str(Path(path).parent)


def _key(path: str) -> str:
    """A name that two spellings of one file share (symlinks resolved)."""
    return path.rstrip("/") if is_url(path) else os.path.realpath(_local(path))


def _inside(key: str, folder_key: str) -> bool:
    return key == folder_key or key.startswith(folder_key.rstrip("/") + "/")


# --- collecting the inputs ----------------------------------------------------------

def collect_items(inputs: Sequence[str], outdir: str, rule: SizeRule | None,
                  protect: str | None = None, keep: str | None = None,
                  output_format: str = "keep", others: Sequence[tuple[str, str | None]] = ()
                  ) -> Collected:
    """The items of ``inputs`` (folders, globs, CSV manifests, files): each input once
    (the repeats counted), those inside ``outdir`` and the mask files the ``protect`` and
    ``keep`` patterns name left out. ``others`` are the run's other outputs, as (option,
    path): never inputs, and never an item's output. A bad manifest row, two inputs with
    one output, and an output onto a file the batch reads or writes otherwise are failed
    rows."""
    out_key = _key(outdir)
    reserved = {_key(p): what for what, p in others if p}
    reserved_inodes = {_inode(p) for _, p in others if p and not is_url(p)} - {None}
    manifests = {_key(p): f"manifest {p}" for p in inputs if is_manifest(p)}
    found: dict[str, tuple[str, str, SizeRule | None]] = {}
    refused: list[dict] = []
    inside = repeated = 0
    for text in inputs:
        for source, relative, row_rule, error in _sources(text):
            if error is not None:
                refused.append(_row(one_line(source), "", "failed", error=one_line(error)))
                continue
            key = _key(source)
            if _inside(key, out_key):
                inside += 1
            elif key in found:
                repeated += 1
            elif (key not in reserved and key not in manifests
                  and not (reserved_inodes and _inode(source) in reserved_inodes)):
                found[key] = (source, relative, row_rule)
                if len(found) > MAX_BATCH_ITEMS:
                    raise UserError(f"more than {MAX_BATCH_ITEMS} images: split the set into "
                                    "several batches")
    masks = {_key(m): f"mask {m}" for source, _, _ in found.values()
             for m in (_mask_path(source, protect), _mask_path(source, keep)) if m}
    read = {**manifests, **masks, **reserved}
    items, outputs = [], {}
    for key, (source, relative, row_rule) in found.items():
        if key in masks:
            continue
        kind = "video" if video.is_video(source) else "image"
        item = BatchItem(source, _join(outdir, _output_name(relative, output_format, kind)),
                         row_rule or rule, _mask_path(source, protect), _mask_path(source, keep),
                         kind, outdir)
        error = outputs.get(item.output)
        if error is not None:
            error = f"{error} is written to {item.output} too: give the inputs other names"
        elif _output_key(item.output) in read:
            error = (f"output {item.output} would replace "
                     f"{read[_output_key(item.output)]}: give it another name")
        else:
            try:
                check_output(item)
            except UserError as exc:
                error = str(exc)
        if error is not None:
            refused.append(_row(source, item.output, "failed", error=one_line(error)))
            continue
        outputs[item.output] = source
        items.append(item)
    return Collected(items, refused, inside, repeated)


def _inode(path: str) -> tuple[int, int] | None:
    """A local file's device and inode (hard links share them), or None."""
    try:
        st = os.stat(_local(path))
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def _output_key(output: str) -> str:
    """The entry an output replaces: its folder resolved, its own name kept (a write
    replaces a symlink there, not the file it points to)."""
    if is_url(output):
        return output
    path = Path(_local(output))
    return os.path.join(os.path.realpath(path.parent), path.name)


def check_output(item: BatchItem) -> None:
    """Refuse an item whose local output's folder leads out of its output folder through
    a symlink (:func:`ebd.outputs.check_inside`)."""
    if item.outdir and not is_url(item.output):
        check_inside(_local(item.outdir), _local(item.output), "output")


def is_manifest(text: str) -> bool:
    """Whether the INPUT ``text`` names a CSV manifest."""
    return text.lower().endswith(".csv") and not _GLOB.search(text)


#: What :func:`_sources` yields: a source, its output's name relative to the output
#: folder, a manifest row's size rule, and the error of a bad manifest row (or None).
Source = tuple[str, str, "SizeRule | None", "str | None"]


def _sources(text: str) -> Iterator[Source]:
    """The sources of one INPUT argument (see :data:`Source`)."""
    if is_manifest(text):
        yield from _manifest(text)
    elif _GLOB.search(text):
        base = _glob_base(text)
        for source in _glob(text):
            yield source, _relative(source, base), None, None
    elif _is_dir(text):
        for source in _walk(text):
            yield source, _relative(source, text), None, None
    elif _exists(text):
        yield text, PurePosixPath(text.replace(os.sep, "/")).name, None, None
    else:
        raise UserError(f"no such file or folder: {shown(text)}")


def _glob_base(pattern: str) -> str:
    """The folder of a glob's leading components without wildcards (its outputs' names
    are their paths from there)."""
    parts = list(itertools.takewhile(lambda part: not _GLOB.search(part),
                                     pattern.split("/")[:-1]))
    return "/".join(parts) or ("/" if pattern.startswith("/") else ".")


def _is_dir(text: str) -> bool:
    if is_url(text):
        fs, path = _filesystem(text)
        return fs.isdir(path)
    return os.path.isdir(_local(text))


def _exists(text: str) -> bool:
    if is_url(text):
        fs, path = _filesystem(text)
        return fs.exists(path)
    return os.path.lexists(_local(text))


def _hidden(relative: str) -> bool:
    return any(part.startswith(".") for part in PurePosixPath(relative).parts)


def _walk(folder: str) -> Iterator[str]:
    """The files under ``folder`` (sorted; hidden files and folders left out)."""
    if is_url(folder):
        fs, root = _filesystem(folder)
        for path in sorted(fs.find(root)):
            if not _hidden(path[len(root):].lstrip("/")):
                yield fs.unstrip_protocol(path)
        return
    for parent, folders, files in os.walk(_local(folder)):
        folders[:] = sorted(f for f in folders if not f.startswith("."))
        for name in sorted(files):
            if not name.startswith("."):
                yield os.path.join(parent, name)


def _glob(pattern: str) -> Iterator[str]:
    if is_url(pattern):
        fs, path = _filesystem(pattern)
        yield from (fs.unstrip_protocol(p) for p in sorted(fs.glob(path)) if not fs.isdir(p))
        return
    yield from (p for p in sorted(glob.glob(_local(pattern), recursive=True))
                if not os.path.isdir(p))


def _relative(source: str, base: str) -> str:
    """``source``'s path from ``base``, POSIX style."""
    if is_url(source):
        _, root = _filesystem(base)
        _, path = _filesystem(source)
        return path[len(root.rstrip("/")):].lstrip("/")
    return Path(os.path.relpath(_local(source), _local(base))).as_posix()


def _manifest(path: str) -> Iterator[Source]:
    """The rows of a CSV manifest, a regular file: ``path`` (relative to the manifest's
    folder), optionally ``size`` (WxH) and ``output`` (a name inside the output folder).
    A name that is not UTF-8 is read as its bytes (``surrogateescape``)."""
    folder = _parent(path)
    try:
        if is_url(path):
            fs, remote = _filesystem(path)
            opened = fs.open(remote, "r", encoding="utf-8", errors="surrogateescape",
                             newline="")
        else:
            kind = existing_kind(check_name(_local(path), "manifest"), "manifest")
            if kind is None:
                raise UserError(f"no such manifest: {shown(path)}")
            if kind != "file":
                raise UserError(f"manifest {shown(path)} is {_a(kind)}: a manifest must be a "
                                "regular file")
            opened = open(_local(path), encoding="utf-8", errors="surrogateescape",
                          newline="")
    except OSError as exc:
        raise UserError(f"cannot read manifest {shown(path)}: {exc.strerror or exc}") from None
    with opened as f:
        try:
            for number, row in enumerate(csv.DictReader(f), start=2):
                if number == 2 and "path" not in row:
                    raise UserError(f"manifest {shown(path)} has no 'path' column (its first "
                                    "row names the columns: path, and optionally size and "
                                    "output)")
                yield _manifest_row(path, folder, number, row)
        except csv.Error as exc:
            raise UserError(f"cannot read manifest {shown(path)}: {exc}") from None


def _a(kind: str) -> str:
    """:func:`ebd.outputs.existing_kind`'s word with its article."""
    return f"a {kind}" if kind in ("file", "folder") else kind


def _manifest_row(manifest: str, folder: str, number: int, row: dict) -> Source:
    """One row's source; a bad row (no path, a name the system cannot hold, an output
    outside the output folder or hidden in it) is its error."""
    name = (row.get("path") or "").strip()
    output = (row.get("output") or "").strip()
    where = f"manifest {shown(manifest)}, row {number}"
    if not name:
        return "", output, None, f"{where}: no path"
    absolute = is_url(name) or os.path.isabs(name)
    source = name if absolute else _join(folder, name)
    output = output or (PurePosixPath(name).name if absolute else name)
    parts = PurePosixPath(output).parts
    try:
        if not is_url(source):
            check_name(_local(source), "path")
        check_name(output, "output")
    except UserError as exc:
        return one_line(source), one_line(output), None, f"{where}: {exc}"
    if PurePosixPath(output).is_absolute() or ".." in parts or not parts:
        return source, output, None, (f"{where}: output {shown(output)} must be a name "
                                      "inside the output folder")
    if any(part.startswith(".") for part in parts):
        return source, output, None, (f"{where}: output {shown(output)} is hidden (the "
                                      "output folder's own files are)")
    size = (row.get("size") or "").strip()
    return source, output, SizeRule(size=size) if size else None, None


def _mask_path(source: str, pattern: str | None) -> str | None:
    """The mask file of ``pattern`` for ``source``: ``{stem}`` is the image's name without
    its suffix, and a relative pattern lies in the image's folder."""
    if pattern is None:
        return None
    name = pattern.replace("{stem}", PurePosixPath(source.replace(os.sep, "/")).stem)
    if is_url(name) or os.path.isabs(name):
        return name
    return _join(_parent(source), name)


def _output_name(relative: str, output_format: str, kind: str) -> str:
    """An output's name from its input's: a video's is an MP4, whatever the format."""
    path = PurePosixPath(relative)
    if kind == "video":
        return str(path.with_suffix(".mp4"))
    if output_format == "png" or (output_format == "keep"
                                  and path.suffix.lower() not in (".png", ".jpg", ".jpeg")):
        return str(path.with_suffix(".png"))
    if output_format == "jpg" and path.suffix.lower() not in (".jpg", ".jpeg"):
        return str(path.with_suffix(".jpg"))
    return relative


# --- the output folder -------------------------------------------------------------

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
    folder = Path(_local(outdir))
    check_writable(folder, folder=True)
    kind = existing_kind(folder, "OUTDIR")
    if kind not in (None, "folder"):
        raise UserError(f"cannot write into {shown(outdir)}: it is {_a(kind)}, not a folder")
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
        if _inode(str(path)) == (os.fstat(fd).st_dev, os.fstat(fd).st_ino):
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


def prepare_outdir(outdir: str, state: dict, overwrite: bool) -> None:
    """In ``outdir`` (made by :func:`outdir_lock`, or a URL), refuse an earlier batch's
    state file (:data:`STATE_FILE`) with other options, or one that cannot be read (unless
    ``overwrite``), record ``state``, and remove what killed writers left there."""
    state_path = _join(outdir, STATE_FILE)
    if is_url(outdir):
        fs, state_remote = _filesystem(state_path)
        earlier = fs.cat_file(state_remote) if fs.exists(state_remote) else None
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
            raise UserError(f"the batch state file {shown(state_path)} is {_a(kind)}: move it "
                            "away, or choose another folder")
        earlier = None
        if kind == "file" and not overwrite:
            try:
                earlier = read_json(state_path, "the batch state file")
            except UserError as exc:
                raise UserError(f"{exc}: give --overwrite to redo the outputs, or another "
                                "folder") from None
        remove_folder_leftovers(Path(_local(outdir)))
    if earlier is not None and not overwrite:
        before = earlier.get("options") if isinstance(earlier, dict) else None
        if before != state["options"]:
            changed = sorted(k for k, v in state["options"].items()
                             if not isinstance(before, dict) or before.get(k) != v)
            raise UserError(f"{shown(outdir)} holds the outputs of a batch with other options "
                            f"({', '.join(changed) or 'unreadable'}): give --overwrite to "
                            "redo them, or another folder")
    if is_url(outdir):
        fs.pipe_file(state_remote, (json.dumps(state, indent=1) + "\n").encode())
    else:
        save_json(state_path, state)


def batch_state(settings: BatchSettings, rule: SizeRule | None, patterns: dict) -> dict:
    """What an output folder records of its batch: the options every output depends on."""
    video_defaults = video.VideoOptions()
    return {"version": 1, "options": {
        **dataclasses.asdict(settings.options), "jpeg_background": list(settings.jpeg_background),
        **{name: settings.video_flags.get(name, getattr(video_defaults, name))
           for name in video.VIDEO_FLAGS},
        "rule": dataclasses.asdict(rule) if rule else None, **patterns}}


# --- one image, on a worker ----------------------------------------------------------

_thread = threading.local()


def _renderer() -> MeshRenderer:
    """This thread's headless renderer, made on its first image (an OpenGL context is
    current in one thread)."""
    renderer = getattr(_thread, "renderer", None)
    if renderer is None:
        renderer = _thread.renderer = headless_renderer()
    return renderer


def _row(source: str, output: str, status: str, **values) -> dict:
    row = dict.fromkeys(RESULT_FIELDS, None)
    row.update(input=source, output=output, status=status, **values)
    return row


def _failure(exc: Exception, internal: str = "internal error: ") -> tuple[str, bool]:
    """The one-line error of an item that raised ``exc``, and whether the batch must stop
    (a full disk); ``internal`` starts the line of an exception that is not the user's."""
    if isinstance(exc, WriteError):
        return one_line(str(exc)), exc.errno in FATAL_ERRNOS
    if isinstance(exc, UserError):
        return one_line(str(exc)), False
    if isinstance(exc, MemoryError):
        return "out of memory (try a smaller size or a coarser grid)", False
    return one_line(f"{internal}{type(exc).__name__}: {exc}"), False


def _guarded(item: BatchItem, work: Callable[[dict], None]) -> dict:
    """The row that ``work`` fills in for ``item``, or a failed row with its error; with
    its seconds and ``fatal`` (true where the batch must stop). Never raises."""
    t0 = time.perf_counter()
    row = _row(item.source, item.output, "failed")
    fatal = False
    try:
        work(row)
    except Exception as exc:  # a bug shown by one image is that image's row, not the batch's end
        row["error"], fatal = _failure(exc)
    row["time_s"] = round(time.perf_counter() - t0, 4)
    row["fatal"] = fatal
    return row


def run_item(item: BatchItem, settings: BatchSettings) -> dict:
    """Resize one item and write its output (a video: find its shots, see
    :func:`_plan_video`); its row (:data:`RESULT_FIELDS`), with ``fatal`` true where the
    batch must stop (a full disk). Never raises."""
    def resize(row: dict) -> None:
        if item.rule is None:
            raise UserError("no size: give a size rule (--size, --width, --height, --aspect or "
                            "--scale) or a size column in the manifest")
        _check_source(item.source)
        check_output(item)  # again here: the folders may have changed since the batch began
        RESIZERS[item.kind](item, settings, row)

    return _guarded(item, resize)


def _check_source(source: str) -> None:
    """Refuse a local input that is not a regular file (a FIFO would block its reader)."""
    if not is_url(source):
        kind = existing_kind(Path(_local(source)), "input")
        if kind not in (None, "file"):
            raise UserError(f"input {shown(source)} is {_a(kind)}: only regular files are read")


def _resize_image(item: BatchItem, settings: BatchSettings, row: dict) -> None:
    """Resize an image item as ``ebd resize`` does, unless its output is complete."""
    with _local_copies(item) as (source, protect, keep, existing):
        w, h = image_size(source)
        out_size = item.rule.output_size(w, h)
        if not settings.overwrite and existing is not None and _complete(existing, out_size):
            row.update(status="skipped", width=out_size[0], height=out_size[1],
                       note="already complete")
            return
        notes = [f"no {name} mask {path}" for name, path, local in
                 (("protect", item.protect, protect), ("keep-size", item.keep, keep))
                 if path and local is None]
        job, picture = resize_file(source, item.rule, settings.options, protect, keep,
                                   renderer=_renderer())
        if _write(item, picture, job.has_alpha, settings.jpeg_background):
            notes.append("JPEG has no transparency: laid over --jpeg-background")
        if job.protection.get("faces") == 0:
            notes.append("no faces found")
    res = job.result
    row.update(status="ok", width=int(res.output_size[0]), height=int(res.output_size[1]),
               iterations=res.iterations if job.solver is not None else None,
               foldovers=res.flipped if job.solver is not None else None,
               note="; ".join(notes) or None)


# --- one video, split by shots over the workers ---------------------------------------

@dataclass(frozen=True)
class VideoPlan:
    """What a video's first task found: its options, its shots (in order), its output's
    size, and the notes of its row."""

    options: video.VideoOptions
    shots: list[video.Shot]
    out_size: tuple[int, int]
    notes: list[str]


def _plan_video(item: BatchItem, settings: BatchSettings, row: dict) -> None:
    """A video item's first task: its options (a method other than ebd or uniform fails),
    its output's size (a complete output is skipped), the bound on its grids and its
    shots (:func:`ebd.video.find_shots`, run here, on a worker), as ``row["plan"]``."""
    if is_url(item.source) or is_url(item.output):
        raise UserError("videos are batched from and into paths (a folder the workers "
                        "share), not URLs")
    options = video.VideoOptions.of(item.rule, settings.options, **settings.video_flags)
    info, out_size = video.check_video(item.source, options)
    if not settings.overwrite and _complete_video(item.output, out_size, info.frames):
        row.update(status="skipped", width=out_size[0], height=out_size[1],
                   note="already complete")
        return
    video.check_grid_bytes(info.frames, len(make_grid(*info.size, options.cell).rest),
                           MAX_BATCH_VIDEO_GRID_BYTES, "the video",
                           "choose a larger cell, or resize it by ebd resize, which streams")
    shots = video.find_shots(item.source, options.cut_threshold)
    row["plan"] = VideoPlan(options, shots, out_size, _video_notes(item, settings))


def _video_notes(item: BatchItem, settings: BatchSettings) -> list[str]:
    """A video's row's note on the image-only options the batch was given."""
    ignored = [flag for flag, pattern in (("--protect", item.protect), ("--keep-size", item.keep))
               if pattern]
    ignored += ["--" + name.replace("_", "-")
                for name in video.image_only_options(settings.options)]
    return [f"not applied to a video: {', '.join(ignored)}"] if ignored else []


def _complete_video(path: str, size: tuple[int, int], frames: int) -> bool:
    """Whether a video at ``path`` reads (its packets, by :func:`ebd.video.probe`), with
    ``frames`` frames of ``size``."""
    try:
        info = video.probe(path)
    except UserError:
        return False
    return info.size == tuple(size) and info.frames == frames


def _submit_video(client, item: BatchItem, plan: VideoPlan, seconds: float):
    """Submit a task per shot of ``plan`` and the one that joins their grids and writes
    the video (the scheduler starts it once the shots are done); its future."""
    token = uuid.uuid4().hex
    shots = [client.submit(video.solve_shot, item.source, shot, plan.options,
                           key=f"{SHOT_TASK}-{shot.start}-{shot.stop}-{token}")
             for shot in plan.shots]
    return client.submit(_write_video, item, plan, shots, seconds, key=f"{WRITE_TASK}-{token}")


def _write_video(item: BatchItem, plan: VideoPlan, shots: list[video.ShotGrids],
                 seconds: float) -> dict:
    """A video's last task: draw and encode its frames on its shots' grids, joined, with
    its audio (:func:`ebd.video.write_video`, atomically); its row, whose time is that of
    all its tasks (``seconds``: its first one's). Never raises."""
    def write(row: dict) -> None:
        _make_parent(item)
        audio = video.write_video(item.source, item.output, plan.options,
                                  (grid for shot in shots for grid in shot.grids))
        iterations = [n for shot in shots for n in shot.iterations]
        summary = (f"{len(iterations)} frames in {len(shots)} shot{'s' * (len(shots) != 1)}, "
                   f"{sum(iterations) / len(iterations):.1f} iterations a frame, audio {audio}")
        row.update(status="ok", width=plan.out_size[0], height=plan.out_size[1],
                   iterations=sum(iterations),
                   foldovers=sum(f for shot in shots for f in shot.foldovers),
                   note="; ".join([summary, *plan.notes]))

    row = _guarded(item, write)
    row["time_s"] = round(row["time_s"] + seconds + sum(shot.seconds for shot in shots), 4)
    return row


#: The function that resizes each kind of input, called with the item, the batch's
#: settings and the row to fill in (a video's finds its shots and leaves its plan in
#: the row, for :func:`run_batch` to submit).
RESIZERS: dict[str, Callable[[BatchItem, BatchSettings, dict], None]] = {
    "image": _resize_image, "video": _plan_video}


@contextlib.contextmanager
def _local_copies(item: BatchItem) -> Iterator[tuple[str, str | None, str | None, str | None]]:
    """Local paths of the item's input, masks (None where there is none) and existing
    output (None where there is none); URLs are downloaded to a private folder first."""
    with tempfile.TemporaryDirectory(prefix="ebd-batch-") as scratch:
        def local(path: str | None, name: str) -> str | None:
            if path is None:
                return None
            if not is_url(path):
                return _local(path) if os.path.isfile(_local(path)) else None
            fs, remote = _filesystem(path)
            if not fs.exists(remote):
                return None
            copy = os.path.join(scratch, name + PurePosixPath(remote).suffix)
            try:
                fs.get_file(remote, copy)
            except OSError as exc:
                raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
            return copy

        source = local(item.source, "input") or item.source
        yield (source, local(item.protect, "protect"), local(item.keep, "keep"),
               local(item.output, "output"))


def _complete(path: str, size: tuple[int, int]) -> bool:
    """Whether the output at ``path`` decodes whole, at ``size``."""
    try:
        rgba, _ = load_image(path)
    except UserError:
        return False
    return (rgba.shape[1], rgba.shape[0]) == tuple(size)


def _write(item: BatchItem, picture, keep_alpha: bool, jpeg_background) -> bool:
    """Write the picture to the item's output (a path: atomically, by ``ebd resize``'s
    writer; a URL: one upload); whether JPEG flattened its transparency."""
    output = item.output
    if not is_url(output):
        _make_parent(item)
        return save_image(_local(output), picture, keep_alpha, jpeg_background, clean=False)
    fs, remote = _filesystem(output)
    data = io.BytesIO()
    flattened = encode_image(data, image_format(remote), picture, keep_alpha, jpeg_background)
    try:
        fs.pipe_file(remote, data.getvalue())
    except OSError as exc:
        raise WriteError(f"cannot write {output}: {exc.strerror or exc}", exc.errno) from None
    return flattened


def _make_parent(item: BatchItem) -> None:
    """Make the folder of the item's local output (and those above it), inside its output
    folder (:func:`check_output`, before and after)."""
    check_output(item)
    try:
        os.makedirs(Path(_local(item.output)).parent, exist_ok=True)
    except OSError as exc:
        raise WriteError(f"cannot write {item.output}: {exc.strerror or exc}",
                         exc.errno) from None
    check_output(item)


# --- results -------------------------------------------------------------------------

class ResultsFile:
    """A results file, CSV or JSON Lines (``.jsonl``, ``.ndjson``) by its suffix. Rows are
    appended and flushed one at a time, so a killed batch leaves the rows it finished;
    a rerun appends its own (an input's last row is its state). Rows are only appended
    to a results file: an existing file whose first row is not this one's is refused.
    A name that is not UTF-8 is written as its bytes (``surrogateescape``; JSON Lines
    escape it as ``\\udcXX``)."""

    SUFFIXES = (".csv", ".jsonl", ".ndjson")

    @classmethod
    def check(cls, path: str) -> None:
        """Refuse a results path of another type, one that cannot be written, one that is
        not a regular file, or an existing file that is not a batch's results."""
        if Path(path).suffix.lower() not in cls.SUFFIXES:
            raise UserError(f"cannot write results {shown(path)}: use a .csv or .jsonl file")
        kind = existing_kind(check_name(path, "--results"), "--results")
        if kind not in (None, "file"):
            raise UserError(f"cannot write results {shown(path)}: it is {_a(kind)}; only "
                            "regular files are appended to")
        check_writable(path)
        if kind == "file" and not cls._results(path):
            raise UserError(f"cannot write results {shown(path)}: it exists and is not the "
                            f"results of a batch (its first row is not "
                            f"{','.join(RESULT_FIELDS)}); give another --results file")

    @staticmethod
    def _results(path: str) -> bool:
        """Whether the file at ``path`` is empty or starts with a results row."""
        try:
            with open(path, "rb") as f:
                first = f.readline(64 * 1024)
        except OSError as exc:
            raise UserError(f"cannot read results {shown(path)}: {exc.strerror or exc}") from None
        line = first.rstrip(b"\r\n")  # a whole first row, or one torn by a kill
        if Path(path).suffix.lower() == ".csv":
            header = ",".join(RESULT_FIELDS).encode()
            return line == header or header.startswith(line)
        start = b'{"input": '  # how json.dumps writes a row's first field
        return line.startswith(start) or start.startswith(line)

    def __init__(self, path: str):
        self.check(path)
        self.path, self.csv = path, Path(path).suffix.lower() == ".csv"
        try:
            self._file = open(path, "a+", encoding="utf-8", errors="surrogateescape",
                              newline="")
            self._file.seek(0, os.SEEK_END)
            if self._file.tell() > 0:
                self._file.seek(self._file.tell() - 1)
                torn = self._file.read(1) != "\n"  # the last row of a killed write
            else:
                torn = False
        except OSError as exc:
            raise UserError(f"cannot write results {shown(path)}: {exc.strerror or exc}"
                            ) from None
        if torn:
            self._append("\n")
        if self._file.tell() == 0 and self.csv:
            self._append(",".join(RESULT_FIELDS) + "\r\n")

    def write(self, row: dict) -> None:
        """Append one row."""
        values = {k: row.get(k) for k in RESULT_FIELDS}
        if self.csv:
            line = io.StringIO()
            csv.writer(line).writerow("" if v is None else v for v in values.values())
            self._append(line.getvalue())
        else:
            self._append(json.dumps(values, allow_nan=False) + "\n")

    def _append(self, text: str) -> None:
        try:
            self._file.write(text)
            self._file.flush()
        except OSError as exc:
            raise WriteError(f"cannot write results {self.path}: {exc.strerror or exc}",
                             exc.errno) from None

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc) -> None:
        with contextlib.suppress(OSError):
            self._file.close()


# --- the cluster -------------------------------------------------------------------

@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask client of the cluster at ``scheduler``, or of a local cluster of ``workers``
    processes (default: one per core), closed on exit."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise UserError('ebd batch needs Dask: pip install "ebd-editor[batch]"') from None
    logging.getLogger("distributed").setLevel(logging.ERROR)
    cluster = None
    if scheduler is not None:
        if not _URL.match(scheduler):
            raise UserError(f"bad --scheduler {scheduler!r}: expected an address such as "
                            "tcp://HOST:PORT")
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    else:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@dataclass
class Summary:
    """How a batch ended: its rows by status, and why it stopped early, if it did."""

    counts: dict[str, int]
    seconds: float
    stopped: str | None = None


def run_batch(client, collected: Collected, settings: BatchSettings,
              results: ResultsFile | None = None, progress: bool = False,
              report: Callable[[dict], None] | None = None) -> Summary:
    """Run every item on ``client``'s cluster, twice as many in flight as it has threads,
    and record each row (in ``results``, and through ``report``) as it comes. A video's
    first row holds its plan: its shots' tasks are submitted then, and its row is that of
    its last task. A fatal row (a full disk) stops the batch once the running items are
    done (a video not yet past its first task is not started)."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    t0 = time.perf_counter()
    counts = dict.fromkeys(STATUSES, 0)
    items, total = iter(collected.items), len(collected.items)
    stop: str | None = None

    def record(row: dict) -> None:
        counts[row["status"]] += 1
        if results is not None:
            results.write(row)
        if report is not None:
            report(row)

    for row in collected.refused:
        record(row)
    in_flight = max(2, 2 * sum(client.nthreads().values()))
    running = as_completed()
    bar = tqdm(total=total, unit="image", file=sys.stderr, disable=not progress,
               dynamic_ncols=True, smoothing=0.1)

    pending: dict[str, BatchItem] = {}  # by future key: the items submitted, not done

    def submit() -> bool:
        item = next(items, None)
        if item is not None:
            future = client.submit(run_item, item, settings, pure=False)
            pending[future.key] = item
            running.add(future)
        return item is not None

    done = 0
    try:
        for _ in range(in_flight):
            if not submit():
                break
        for future in running:
            item = pending.pop(future.key)
            try:
                row = future.result()
            except Exception as exc:  # a shot's error, a dead worker (KilledWorker), no cluster
                error, fatal = _failure(exc, internal="")
                row = _row(item.source, item.output, "failed", error=error, fatal=fatal)
            plan = row.pop("plan", None)
            if plan is not None:
                if stop is None:
                    follow = _submit_video(client, item, plan, row["time_s"])
                    pending[follow.key] = item
                    running.add(follow)
                continue
            fatal = row.pop("fatal", False)
            done += 1
            record(row)
            bar.update(1)
            if fatal and stop is None:
                stop = (f"stopped after {done} of {total} images: {row['error']}; the outputs "
                        "written are kept (rerun to resume)")
            if stop is None:
                submit()
    except KeyboardInterrupt:
        client.cancel(list(running.futures))
        raise
    finally:
        bar.close()
    if stop is not None:
        record(_row("", "", "stopped", error=stop))
    return Summary(counts, time.perf_counter() - t0, stop)
