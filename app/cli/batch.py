"""``ebd batch``: a set of images and videos, on a Dask cluster."""
from __future__ import annotations

import argparse
import contextlib
import sys

from ebd.cli.options import (
    add_resize_options,
    add_size_rule,
    add_video_options,
    given_video_flags,
    resize_options,
    size_rule,
)
from ebd.errors import UserError


def add_batch(sub) -> None:
    from ebd.jobs.batch.inputs import OUTPUT_FORMATS

    p = sub.add_parser("batch", help="resize a set of images and videos, in parallel",
                       description="Resize every image and video of INPUT (folders, globs, CSV "
                                   "manifests with a path and optionally a size per row, or "
                                   "files; paths or fsspec URLs) as ebd resize does, into "
                                   "OUTDIR, on a local Dask cluster or the one of --scheduler; "
                                   "a video's shots are resized in parallel, and its output is "
                                   "an MP4. A rerun skips the outputs that are complete and whose "
                                   "inputs have not changed; a "
                                   "file in OUTDIR that no batch wrote is kept. Exit "
                                   "code 0: every input done, 1: some failed (each is a row of "
                                   "--results), 2: refused or stopped.")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                   help="output folder (or URL); made if missing, its parent must exist")
    add_size_rule(p, required=False)
    add_resize_options(p, "a file per image, a path relative to the image's folder in which "
                           "{stem} stands for its name without suffix (an image without one "
                           "gets none; videos are resized without masks, faces, skin and "
                           "--solver paper)")
    add_video_options(p)
    p.add_argument("--format", choices=OUTPUT_FORMATS, default="keep",
                   help="images: keep (default: PNG and JPEG keep their type, others become "
                        "PNG), png or jpg; a video's output is always an MP4")
    p.add_argument("--results", metavar="FILE.csv|FILE.jsonl",
                   help="append one row per image or video: input, output, size, iterations, "
                        "foldovers, time and the error, if any")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask cluster (its workers must see the input and "
                        "output paths) instead of a local one")
    p.add_argument("--workers", type=int, metavar="N",
                   help="processes of the local cluster (default: one per core)")
    p.add_argument("--overwrite", action="store_true",
                   help="redo outputs that are already complete, and replace files "
                        "where outputs go that no batch wrote")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="a progress bar with the count, the rate and the time left on stderr "
                        "(default: when stderr is a terminal)")
    p.set_defaults(run=_run_batch, writes_many=True)  # stopped between its outputs


def _run_batch(args: argparse.Namespace) -> int:
    from ebd.io.paths import shown
    from ebd.jobs.batch.cluster import dask_client, run_batch
    from ebd.jobs.batch.inputs import BatchSettings, collect_items
    from ebd.jobs.batch.outdir import batch_state, outdir_lock, prepare_outdir
    from ebd.jobs.batch.results import ResultsFile

    if args.workers is not None and (args.scheduler or args.workers < 1):
        raise UserError("--workers is the local cluster's size, at least 1 (not with "
                        "--scheduler)")
    rule = (size_rule(args) if any(v is not None for v in (args.size, args.width, args.height,
                                                            args.aspect, args.scale))
            else None)
    settings = BatchSettings(resize_options(args), args.jpeg_background, args.overwrite,
                             given_video_flags(args))
    _check_batch_outputs(args)
    collected = collect_items(args.inputs, args.output, rule, args.protect, args.keep_size,
                              args.format, others=[("--results", args.results)])
    if collected.inside_output:
        print(f"ebd: note: {collected.inside_output} files inside the output folder "
              f"{shown(args.output)} are not read", file=sys.stderr)
    if collected.repeated:
        print(f"ebd: note: {collected.repeated} inputs named again (the same file twice, "
              "through one spelling or another) are resized once, as first named",
              file=sys.stderr)
    if not collected.items and not collected.refused:
        raise UserError(f"no images in {', '.join(map(shown, args.inputs))}")
    state = batch_state(settings, rule, {"protect": args.protect, "keep_size": args.keep_size,
                                         "format": args.format})
    progress = sys.stderr.isatty() if args.progress is None else args.progress

    with outdir_lock(args.output), dask_client(args.scheduler, args.workers) as client:
        claims = prepare_outdir(args.output, state, args.overwrite, collected)

        def report(row: dict) -> None:
            claims.wrote(row)
            if row["status"] == "failed" and not args.results:
                print(f"ebd: failed: {shown(row['input'])}: {row['error']}", file=sys.stderr)

        try:
            with (ResultsFile(args.results) if args.results
                  else contextlib.nullcontext()) as results:
                summary = run_batch(client, collected, settings, results, progress, report)
        finally:
            claims.close()
    c = summary.counts
    print(f"{shown(args.output)}: {c['ok']} resized, {c['skipped']} already complete, "
          f"{c['failed']} failed in {summary.seconds:.1f} s "
          f"({c['ok'] / max(summary.seconds, 1e-9):.2f} images/s)"
          + (f"; results in {shown(args.results)}" if args.results else ""))
    if summary.stopped:
        raise UserError(summary.stopped)
    return 1 if c["failed"] else 0


def _check_batch_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, a ``--results`` file that is an input argument (a
    manifest, say, through symlinks and hard links too), not a regular file, or not a
    batch's results (the batch's items are checked by
    :func:`ebd.jobs.batch.inputs.collect_items`)."""
    from ebd.io.outputs import OutputPlan
    from ebd.jobs.batch.inputs import is_manifest
    from ebd.jobs.batch.places import is_url
    from ebd.jobs.batch.results import ResultsFile

    if not args.results:
        return
    plan = OutputPlan()
    for text in args.inputs:
        if not is_url(text):
            plan.read("manifest" if is_manifest(text) else "input", text)
    plan.write("--results", args.results)
    plan.check()
    ResultsFile.check(args.results)
