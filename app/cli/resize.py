"""``ebd resize``: an image or a video to a new size."""
from __future__ import annotations

import argparse
import sys

from ebd.cli.options import (
    add_resize_options,
    add_size_rule,
    add_video_options,
    flag_name,
    given_video_flags,
    output_plan,
    progress_bar,
    resize_options,
    save_output_picture,
    size_rule,
    write_documents,
)
from ebd.errors import UserError


def add_resize(sub) -> None:
    p = sub.add_parser("resize", help="content-aware resize of an image or a video",
                       description="Resize IMAGE (or VIDEO: .mp4, .mov, .mkv, ...) to a new "
                                   "size, keeping detailed regions close to uniformly scaled "
                                   "(Section 3 of the paper).")
    p.add_argument("image", metavar="IMAGE|VIDEO")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output PNG or JPEG (MP4 for a video)")
    add_size_rule(p, required=True)
    add_resize_options(p, "a file")
    p.add_argument("--mesh-out", metavar="MESH.json", help="write the grid before and after")
    p.add_argument("--report", metavar="REPORT.json", help="write iterations, energies, times")
    add_video_options(p)
    p.set_defaults(run=_run_resize)


#: ``ebd resize``'s file options of images alone, with their defaults (the other image-only
#: ones are ``video.IMAGE_ONLY_FIELDS``, and those of videos alone ``video.VIDEO_FLAGS``).
_IMAGE_FILES = {"protect": None, "keep_size": None, "mesh_out": None}


def _run_resize_video(args: argparse.Namespace) -> None:
    from ebd.io.files import save_json
    from ebd.io.outputs import OutputPlan
    from ebd.jobs import video

    resize = resize_options(args)
    refused = [name for name, default in _IMAGE_FILES.items() if getattr(args, name) != default]
    refused += video.image_only_options(resize)
    if refused:
        raise UserError(f"{flag_name(refused[0])} is not available for a video")
    plan = OutputPlan()
    plan.read("the video", args.image)
    plan.write("-o", args.output)
    plan.write("--report", args.report)
    plan.check()
    options = video.VideoOptions.of(size_rule(args), resize, **given_video_flags(args))
    try:
        report = video.resize_video(args.image, args.output, options, progress_bar)
    except KeyboardInterrupt:
        sys.stderr.write(f"\nebd: cancelled; nothing was written to {args.output}\n")
        raise
    if args.report:
        save_json(args.report, report.document())
    plan.remember()
    w, h = report.output_size
    iterations = report.iterations
    shots = f"{len(report.shots)} shot{'s' if len(report.shots) != 1 else ''}"
    print(f"{args.output}: {w}x{h}, {len(iterations)} frames in {shots} by "
          f"{options.method} (temporal weight {options.temporal_weight:g}, saliency smoothing "
          f"{options.saliency_smoothing:g}), {sum(iterations) / len(iterations):.1f} "
          f"iterations per frame, jitter {report.jitter:.3g} px, audio {report.audio}")


def _run_resize(args: argparse.Namespace) -> None:
    from ebd.exports import kinds
    from ebd.jobs import resizing
    from ebd.jobs.video_files import is_video

    if is_video(args.image):
        _run_resize_video(args)
        return
    video_flags = list(given_video_flags(args))
    if video_flags:
        raise UserError(f"{flag_name(video_flags[0])} is for videos ({args.image} is an image)")
    plan, _ = output_plan(args, (kinds.PICTURE,))
    plan.read("the image", args.image)
    plan.read("--protect", args.protect)
    plan.read("--keep-size", args.keep_size)
    plan.check()
    options = resize_options(args)
    if args.method == "seam" and args.mesh_out:
        raise UserError("seam carving has no mesh: --mesh-out needs a grid-based method")
    job, out = resizing.resize_file(args.image, size_rule(args), options, args.protect,
                                    args.keep_size)
    if job.protection.get("faces") == 0:
        print(f"note: no faces found in {args.image}; --protect-faces protects nothing",
              file=sys.stderr)
    save_output_picture(args, out, job.has_alpha, job.times)
    write_documents(args, resizing.mesh_document, resizing.report_document, job)
    plan.remember()
    res, out_size = job.result, job.result.output_size
    if job.solver is None:
        print(f"{args.output}: {out_size[0]}x{out_size[1]} by seam carving")
        return
    print(f"{args.output}: {out_size[0]}x{out_size[1]} by {res.method}, "
          f"{res.iterations} iterations ({'converged' if res.converged else 'not converged'}), "
          f"{res.flipped} foldovers")
