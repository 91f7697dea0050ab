"""A batch's inputs: folders, globs, CSV manifests and files, collected into items, each
with its output's name, its size rule and its mask files."""
from __future__ import annotations

import csv
import glob
import itertools
import os
import re
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Iterator, Sequence

from ebd.errors import UserError, one_line
from ebd.io.paths import check_inside, check_name, existing_kind, shown
from ebd.jobs import video_files
from ebd.jobs.batch.places import (
    filesystem,
    inode,
    is_inside,
    is_url,
    join,
    local_path,
    parent_of,
    path_key,
    with_article,
)
from ebd.jobs.batch.results import result_row
from ebd.jobs.resizing import ResizeOptions, SizeRule
from ebd.solver.limits import MAX_BATCH_ITEMS

#: What ``--format`` makes of an image's name: ``keep`` keeps a PNG's or JPEG's suffix
#: (anything else becomes a PNG). A video's output is always an MP4.
OUTPUT_FORMATS = ("keep", "png", "jpg")
_GLOB = re.compile(r"[*?[]")


@dataclass(frozen=True, slots=True)
class BatchItem:
    """One input of a batch: where it is read, where its output goes, its size rule and
    mask files, its kind (a key of :data:`~ebd.jobs.batch.worker.RESIZERS`: image or
    video), the output folder its output must stay inside ("": unchecked), the
    output's name in that folder (a POSIX path), whether a batch wrote that output
    there (an existing one that is not whole is then redone, not kept), whether it
    wrote it from another input (then it is redone, even whole), and the stamp its input
    and masks had then (:func:`~ebd.jobs.batch.worker.input_stamp`; None: not known;
    another stamp now: redone, even whole)."""

    source: str
    output: str
    rule: SizeRule | None
    protect: str | None = None
    keep: str | None = None
    kind: str = "image"
    outdir: str = ""
    name: str = ""
    written: bool = False
    replaces: bool = False
    stamp: str | None = None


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
    out_key = path_key(outdir)
    reserved = {path_key(p): what for what, p in others if p}
    reserved_inodes = {inode(p) for _, p in others if p and not is_url(p)} - {None}
    manifests = {path_key(p): f"manifest {p}" for p in inputs if is_manifest(p)}
    found: dict[str, tuple[str, str, SizeRule | None]] = {}
    refused: list[dict] = []
    inside = repeated = 0
    for text in inputs:
        for source, relative, row_rule, error in _sources(text):
            if error is not None:
                refused.append(result_row(one_line(source), "", "failed", error=one_line(error)))
                continue
            key = path_key(source)
            if is_inside(key, out_key):
                inside += 1
            elif key in found:
                repeated += 1
            elif (key not in reserved and key not in manifests
                  and not (reserved_inodes and inode(source) in reserved_inodes)):
                found[key] = (source, relative, row_rule)
                if len(found) > MAX_BATCH_ITEMS:
                    raise UserError(f"more than {MAX_BATCH_ITEMS} images: split the set into "
                                    "several batches")
    masks = {path_key(m): f"mask {m}" for source, _, _ in found.values()
             for m in (_mask_path(source, protect), _mask_path(source, keep)) if m}
    inputs_read = {key: f"input {source}" for key, (source, _, _) in found.items()}
    read = {**inputs_read, **manifests, **masks, **reserved}
    items, outputs = [], {}
    for key, (source, relative, row_rule) in found.items():
        if key in masks:
            continue
        kind = "video" if video_files.is_video(source) else "image"
        name = _output_name(relative, output_format, kind)
        item = BatchItem(source, join(outdir, name), row_rule or rule,
                         _mask_path(source, protect), _mask_path(source, keep), kind, outdir,
                         name)
        error = outputs.get(_output_key(item.output))  # two spellings of one entry meet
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
            refused.append(result_row(source, item.output, "failed", error=one_line(error)))
            continue
        outputs[_output_key(item.output)] = source
        items.append(item)
    return Collected(items, refused, inside, repeated)


def _output_key(output: str) -> str:
    """The entry an output replaces: its folder resolved, its own name kept (a write
    replaces a symlink there, not the file it points to)."""
    if is_url(output):
        return output
    path = Path(local_path(output))
    return os.path.join(os.path.realpath(path.parent), path.name)


def check_output(item: BatchItem) -> None:
    """Refuse an item whose local output's folder leads out of its output folder through
    a symlink (:func:`ebd.outputs.check_inside`)."""
    if item.outdir and not is_url(item.output):
        check_inside(local_path(item.outdir), local_path(item.output), "output")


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
        fs, path = filesystem(text)
        return fs.isdir(path)
    return os.path.isdir(local_path(text))


def _exists(text: str) -> bool:
    if is_url(text):
        fs, path = filesystem(text)
        return fs.exists(path)
    return os.path.lexists(local_path(text))


def _hidden(relative: str) -> bool:
    return any(part.startswith(".") for part in PurePosixPath(relative).parts)


def _walk(folder: str) -> Iterator[str]:
    """The files under ``folder`` (sorted; hidden files and folders left out)."""
    if is_url(folder):
        fs, root = filesystem(folder)
        for path in sorted(fs.find(root)):
            if not _hidden(path[len(root):].lstrip("/")):
                yield fs.unstrip_protocol(path)
        return
    for parent, folders, files in os.walk(local_path(folder)):
        folders[:] = sorted(f for f in folders if not f.startswith("."))
        for name in sorted(files):
            if not name.startswith("."):
                yield os.path.join(parent, name)


def _glob(pattern: str) -> Iterator[str]:
    if is_url(pattern):
        fs, path = filesystem(pattern)
        yield from (fs.unstrip_protocol(p) for p in sorted(fs.glob(path)) if not fs.isdir(p))
        return
    yield from (p for p in sorted(glob.glob(local_path(pattern), recursive=True))
                if not os.path.isdir(p))


def _relative(source: str, base: str) -> str:
    """``source``'s path from ``base`` (the folder or glob base it was found under), POSIX
    style; either may be a URL (a ``local://`` folder's files are ``file://`` ones)."""
    if is_url(source) or is_url(base):
        root = filesystem(base)[1] if is_url(base) else local_path(base)
        path = filesystem(source)[1] if is_url(source) else local_path(source)
        relative = PurePosixPath(os.path.relpath(path, root))
    else:
        relative = Path(os.path.relpath(local_path(source), local_path(base)))
    if relative.parts[:1] in ((), ("..",)):  # never: it was found under base
        raise UserError(f"{shown(source)} is not inside {shown(base)}")
    return relative.as_posix()


def _manifest(path: str) -> Iterator[Source]:
    """The rows of a CSV manifest, a regular file: ``path`` (relative to the manifest's
    folder), optionally ``size`` (WxH) and ``output`` (a name inside the output folder).
    A name that is not UTF-8 is read as its bytes (``surrogateescape``)."""
    folder = parent_of(path)
    try:
        if is_url(path):
            fs, remote = filesystem(path)
            opened = fs.open(remote, "r", encoding="utf-8", errors="surrogateescape",
                             newline="")
        else:
            kind = existing_kind(check_name(local_path(path), "manifest"), "manifest")
            if kind is None:
                raise UserError(f"no such manifest: {shown(path)}")
            if kind != "file":
                raise UserError(f"manifest {shown(path)} is {with_article(kind)}: a manifest "
                                "must be a regular file")
            opened = open(local_path(path), encoding="utf-8", errors="surrogateescape",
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


def _manifest_row(manifest: str, folder: str, number: int, row: dict) -> Source:
    """One row's source; a bad row (no path, a name the system cannot hold, an output
    outside the output folder or hidden in it) is its error."""
    name = (row.get("path") or "").strip()
    output = (row.get("output") or "").strip()
    where = f"manifest {shown(manifest)}, row {number}"
    if not name:
        return "", output, None, f"{where}: no path"
    absolute = is_url(name) or os.path.isabs(name)
    source = name if absolute else join(folder, name)
    output = output or (PurePosixPath(name).name if absolute else name)
    parts = PurePosixPath(output).parts
    try:
        if not is_url(source):
            check_name(local_path(source), "path")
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
    return join(parent_of(source), name)


def _output_name(relative: str, output_format: str, kind: str) -> str:
    """An output's name from its input's, in one spelling (``./a.png`` and ``sub//b.png``
    are ``a.png`` and ``sub/b.png``): a video's is an MP4, whatever the format."""
    path = PurePosixPath(relative)
    if kind == "video":
        return str(path.with_suffix(".mp4"))
    if output_format == "png" or (output_format == "keep"
                                  and path.suffix.lower() not in (".png", ".jpg", ".jpeg")):
        return str(path.with_suffix(".png"))
    if output_format == "jpg" and path.suffix.lower() not in (".jpg", ".jpeg"):
        return str(path.with_suffix(".jpg"))
    return str(path)
