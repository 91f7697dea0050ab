"""One item of a batch, on a worker: an image resized and written, or a video's shots
found and, once they are solved, its frames written."""
from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import json
import os
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Callable, Iterator

from ebd.errors import UserError, WriteError, one_line
from ebd.io.files import encode_image, image_format, image_size, load_image, save_image
from ebd.io.paths import existing_kind, shown
from ebd.jobs import video, video_files
from ebd.jobs.batch.inputs import BatchItem, BatchSettings, check_output
from ebd.jobs.batch.places import filesystem, is_local_store, is_url, local_path, with_article
from ebd.jobs.batch.results import result_row
from ebd.jobs.resizing import resize_file
from ebd.render.platform import headless_renderer
from ebd.render.renderer import MeshRenderer
from ebd.solver.grid import make_grid
from ebd.solver.limits import MAX_BATCH_VIDEO_GRID_BYTES

#: Errors of a write that no other image can escape: the batch stops.
FATAL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)


# --- one image, on a worker ----------------------------------------------------------

_thread = threading.local()


def _renderer() -> MeshRenderer:
    """This thread's headless renderer, made on its first image (an OpenGL context is
    current in one thread)."""
    renderer = getattr(_thread, "renderer", None)
    if renderer is None:
        renderer = _thread.renderer = headless_renderer()
    return renderer


def failure(exc: Exception, internal: str = "internal error: ") -> tuple[str, bool]:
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
    row = result_row(item.source, item.output, "failed")
    fatal = False
    try:
        work(row)
    except Exception as exc:  # a bug shown by one image is that image's row, not the batch's end
        row["error"], fatal = failure(exc)
    row["time_s"] = round(time.perf_counter() - t0, 4)
    row["fatal"] = fatal
    return row


def run_item(item: BatchItem, settings: BatchSettings) -> dict:
    """Resize one item and write its output (a video: find its shots, see
    :func:`_plan_video`); its row (:data:`~ebd.jobs.batch.results.RESULT_FIELDS`), with
    ``fatal`` true where the batch must stop (a full disk). Never raises."""
    def resize(row: dict) -> None:
        if item.rule is None:
            raise UserError("no size: give a size rule (--size, --width, --height, --aspect or "
                            "--scale) or a size column in the manifest")
        _check_source(item.source)
        check_output(item)  # again here: the folders may have changed since the batch began
        RESIZERS[item.kind](item, settings, row)

    return _guarded(item, resize)


def not_this_output(item: BatchItem, what: str = "picture") -> str:
    """Why an existing file where the item's output goes, which no batch wrote there
    (claimed by a batch whose row failed or that was stopped), is kept: a batch writes
    each output whole, so one that is not this input's resized picture (of its size,
    decoding whole) is the user's, or another input's of that name."""
    return (f"output {item.output} exists and is not this input's resized {what} (a file "
            "put there, or the output of another input of that name): move it away, or "
            "give --overwrite to replace it")


def input_stamp(item: BatchItem) -> str:
    """What changes when the item's input or masks change (a video's masks are not used):
    each path's size, times of change and inode, following links; a URL's size and all
    else its store says of it (a version, a time, a checksum), hashed. Recorded as each
    output is written: a rerun redoes an output whose inputs' stamp is another."""
    parts = []
    for path in (item.source,) if item.kind == "video" else (item.source, item.protect,
                                                              item.keep):
        if path is None:
            continue
        try:
            fs, remote = filesystem(path) if is_url(path) else (None, local_path(path))
            if fs is None or is_local_store(fs):
                st = os.stat(remote)  # a path's, and a local URL's alike
                parts.append(f"{st.st_size}:{st.st_mtime_ns}:{st.st_ctime_ns}:{st.st_ino}")
            else:
                info = {k: v for k, v in fs.info(remote).items() if k != "name"}
                said = json.dumps(info, sort_keys=True, default=str).encode()
                parts.append(f"{info.get('size')}:{hashlib.sha256(said).hexdigest()[:16]}")
        except (OSError, ValueError, TypeError):  # not there (a mask is optional), or unread
            parts.append("-")
    return "|".join(parts)


def _output_complete(item: BatchItem, settings: BatchSettings, exists: bool,
                    complete: Callable[[], bool], what: str, stamp: str) -> bool:
    """Whether the item's existing output is skipped as complete (``complete()``, asked
    only where that decides anything); a UserError (:func:`not_this_output`) where it is
    there, not whole, and no batch wrote it. Redone with ``--overwrite``, where a batch
    wrote it from another input, or from this input or its masks as they were before a
    change (another ``stamp``: :func:`input_stamp`)."""
    if settings.overwrite or item.replaces or not exists:
        return False
    if item.written and item.stamp is not None and item.stamp != stamp:
        return False
    if complete():
        return True
    if not item.written:
        raise UserError(not_this_output(item, what))
    return False


def _check_source(source: str) -> None:
    """Refuse a local input that is not a regular file (a FIFO would block its reader)."""
    if not is_url(source):
        kind = existing_kind(Path(local_path(source)), "input")
        if kind not in (None, "file"):
            raise UserError(f"input {shown(source)} is {with_article(kind)}: only regular "
                            "files are read")


def _resize_image(item: BatchItem, settings: BatchSettings, row: dict) -> None:
    """Resize an image item as ``ebd resize`` does, unless its output is complete (or is
    there and is not its output: :func:`not_this_output`)."""
    stamp = input_stamp(item)  # before the input is read: a change meanwhile is redone
    with _local_copies(item) as (source, protect, keep, existing):
        w, h = image_size(source)
        out_size = item.rule.output_size(w, h)
        if _output_complete(item, settings, existing is not None,
                           lambda: _complete(existing, out_size), "picture", stamp):
            row.update(status="skipped", stamp=stamp, width=out_size[0], height=out_size[1],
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
    row.update(status="ok", stamp=stamp, width=int(res.output_size[0]),
               height=int(res.output_size[1]),
               iterations=res.iterations if job.solver is not None else None,
               foldovers=res.flipped if job.solver is not None else None,
               note="; ".join(notes) or None)


# --- one video, split by shots over the workers ---------------------------------------

@dataclass(frozen=True)
class VideoPlan:
    """What a video's first task found: its options, its shots (in order), its output's
    size, the notes of its row, and its input's stamp (:func:`input_stamp`)."""

    options: video.VideoOptions
    shots: list[video_files.Shot]
    out_size: tuple[int, int]
    notes: list[str]
    stamp: str


def _plan_video(item: BatchItem, settings: BatchSettings, row: dict) -> None:
    """A video item's first task: its options (a method other than ebd or uniform fails),
    its output's size (a complete output is skipped), the bound on its grids and its
    shots (:func:`ebd.video.find_shots`, run here, on a worker), as ``row["plan"]``."""
    if is_url(item.source) or is_url(item.output):
        raise UserError("videos are batched from and into paths (a folder the workers "
                        "share), not URLs")
    options = video.VideoOptions.of(item.rule, settings.options, **settings.video_flags)
    stamp = input_stamp(item)
    info, out_size = video.check_video(item.source, options)
    if _output_complete(item, settings, os.path.lexists(local_path(item.output)),
                       lambda: _complete_video(item.output, out_size, info.frames), "video",
                       stamp):
        row.update(status="skipped", stamp=stamp, width=out_size[0], height=out_size[1],
                   note="already complete")
        return
    video.check_grid_bytes(info.frames, len(make_grid(*info.size, options.cell).rest),
                           MAX_BATCH_VIDEO_GRID_BYTES, "the video",
                           "choose a larger cell, or resize it by ebd resize, which streams")
    shots = video.find_shots(item.source, options.cut_threshold)
    row["plan"] = VideoPlan(options, shots, out_size, _video_notes(item, settings), stamp)


def _video_notes(item: BatchItem, settings: BatchSettings) -> list[str]:
    """A video's row's note on the image-only options the batch was given."""
    ignored = [flag for flag, pattern in (("--protect", item.protect), ("--keep-size", item.keep))
               if pattern]
    ignored += ["--" + name.replace("_", "-")
                for name in video.image_only_options(settings.options)]
    return [f"not applied to a video: {', '.join(ignored)}"] if ignored else []


def _complete_video(path: str, size: tuple[int, int], frames: int) -> bool:
    """Whether a video at ``path`` reads (its packets, by :func:`ebd.jobs.video_files.probe`), with
    ``frames`` frames of ``size``."""
    try:
        info = video_files.probe(path)
    except UserError:
        return False
    return info.size == tuple(size) and info.frames == frames


def write_video_item(item: BatchItem, plan: VideoPlan, shots: list[video.ShotGrids],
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
        row.update(status="ok", stamp=plan.stamp, width=plan.out_size[0],
                   height=plan.out_size[1], iterations=sum(iterations),
                   foldovers=sum(f for shot in shots for f in shot.foldovers),
                   note="; ".join([summary, *plan.notes]))

    row = _guarded(item, write)
    row["time_s"] = round(row["time_s"] + seconds + sum(shot.seconds for shot in shots), 4)
    return row


#: The function that resizes each kind of input, called with the item, the batch's
#: settings and the row to fill in (a video's finds its shots and leaves its plan in
#: the row, for :func:`~ebd.jobs.batch.cluster.run_batch` to submit).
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
                return local_path(path) if os.path.isfile(local_path(path)) else None
            fs, remote = filesystem(path)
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
        return save_image(local_path(output), picture, keep_alpha, jpeg_background, clean=False)
    fs, remote = filesystem(output)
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
        os.makedirs(Path(local_path(item.output)).parent, exist_ok=True)
    except OSError as exc:
        raise WriteError(f"cannot write {item.output}: {exc.strerror or exc}",
                         exc.errno) from None
    check_output(item)
