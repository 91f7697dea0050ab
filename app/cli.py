"""The ``ebd`` command line."""
from __future__ import annotations

import argparse
import contextlib
import math
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from .errors import UserError, one_line

if TYPE_CHECKING:
    import numpy as np

    from .outputs import OutputPlan
    from .project import Project


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _unit_float(text: str) -> float:
    value = _positive_float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be from 0 to 1: {text!r}")
    return value


def _colour(text: str) -> tuple[int, int, int]:
    from PIL import ImageColor

    try:
        return ImageColor.getrgb(text)[:3]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a colour: {text!r} (try white, black or "
                                         "#rrggbb)") from None


def _add_fill(p: argparse.ArgumentParser) -> None:
    from . import defaults
    from .model import FILLS

    p.add_argument("--fill", choices=FILLS, help="how the area the object leaves is filled "
                   "over the original: shiftmap (the image's own texture), telea (smooth), "
                   f"fsr (default: the project's, else {defaults.FILL})")


def _add_jpeg_background(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jpeg-background", type=_colour, default=(255, 255, 255), metavar="COLOUR",
                   help="JPEG has no transparency: the colour transparent parts are laid over "
                        "(default white)")


def _add_allow_outside(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-outside", action="store_true",
                   help="load a project's image even when it lies outside the project's folder")


def _add_replace_side_files(p: argparse.ArgumentParser) -> None:
    p.add_argument("--replace-side-files", action="store_true",
                   help="let a glTF's .bin or a Spine skeleton's .atlas and .spine.png replace "
                        "files of those names that ebd did not write (by default refused)")


def _load_project(path: str, allow_outside: bool) -> Project:
    """A project, refusing an image outside its folder unless ``allow_outside``."""
    from .project import image_outside, load_project

    project = load_project(path)
    if not allow_outside and image_outside(path, project.image):
        raise UserError(f"refusing {project.image}: project {path} names an image outside its "
                        "folder (use --allow-outside to load it)")
    return project


def _output_plan(args: argparse.Namespace, meshes: bool = False, layered: bool = False
                 ) -> OutputPlan:
    """The outputs of ``args`` in a plan (:class:`ebd.outputs.OutputPlan`), an unknown
    output type refused (a picture; with ``meshes``, glTF or Spine too, with the files
    beside them; with ``layered``, OpenRaster too). The caller adds the inputs and
    checks the plan before any work."""
    from .files import image_format
    from .mesh_exports import export_outputs, mesh_export_kind
    from .openraster import is_openraster
    from .outputs import OutputPlan

    plan = OutputPlan(replace_side_files=getattr(args, "replace_side_files", False))
    if meshes and mesh_export_kind(args.output) is not None:
        for what, path, side in export_outputs(args.output):
            plan.write(what, path, side=side)
    else:
        if not (layered and is_openraster(args.output)):
            image_format(args.output)
        plan.write("-o", args.output)
    plan.write("--mesh-out", args.mesh_out)
    plan.write("--report", getattr(args, "report", None))
    return plan


def _read_project(plan: OutputPlan, path: str, project: Project) -> None:
    """Add a project file and the file it names (its image, or PSD) to ``plan``'s
    inputs."""
    plan.read("the project", path)
    plan.read("the project's image", project.image)


def _save_image(args: argparse.Namespace, rgba: np.ndarray, keep_alpha: bool,
                times: dict[str, float]) -> None:
    """Write the output picture (its time into ``times``), with a note when JPEG
    flattened its transparency."""
    from .files import save_image

    t0 = time.perf_counter()
    flattened = save_image(args.output, rgba, keep_alpha, args.jpeg_background)
    times["save"] = time.perf_counter() - t0
    if flattened:
        colour = "#{:02x}{:02x}{:02x}".format(*args.jpeg_background)
        print(f"ebd: note: JPEG has no transparency: {args.output}'s transparent parts are laid "
              f"over {colour} (--jpeg-background)", file=sys.stderr)


def _add_canvas(p: argparse.ArgumentParser) -> None:
    from .deforming import CANVASES

    p.add_argument("--canvas", choices=CANVASES, help="the output's canvas: the image's, or "
                   "fit: grown to hold all of the deformed objects (default: image over "
                   "the original, fit over transparency)")


def _write_documents(args: argparse.Namespace, mesh_document, report_document, job) -> None:
    """Write the ``--mesh-out`` and ``--report`` JSON files that were asked for."""
    from .files import save_json

    if args.mesh_out:
        save_json(args.mesh_out, mesh_document(job))
    if args.report:
        save_json(args.report, report_document(job))


def _add_size_rule(p: argparse.ArgumentParser, required: bool) -> None:
    """The size rule of ``ebd resize`` and ``ebd batch``: one of --size, --width,
    --height, --aspect (with --fit) and --scale."""
    from .resizing import FITS

    size = p.add_mutually_exclusive_group(required=required)
    size.add_argument("--size", metavar="WxH", help="new width and height")
    size.add_argument("--width", type=int, metavar="W", help="new width (height kept)")
    size.add_argument("--height", type=int, metavar="H", help="new height (width kept)")
    size.add_argument("--aspect", metavar="A:B", help="new aspect ratio, for example 16:9, "
                      "reached by changing one side (--fit)")
    size.add_argument("--scale", type=_positive_float, metavar="S", help="both sides times S")
    p.add_argument("--fit", choices=FITS, default="grow",
                   help="--aspect: grow the side that is short for the ratio (default) or "
                        "shrink the one that is long")


def _add_resize_options(p: argparse.ArgumentParser, masks: str) -> None:
    """The options ``ebd resize`` and ``ebd batch`` share but the size rule: the method,
    its parameters, the protection (``masks`` says what --protect and --keep-size
    name) and the solver."""
    from . import defaults
    from .resizing import METHODS

    p.add_argument("--method", default=defaults.RESIZE_METHOD, choices=METHODS)
    p.add_argument("--cell", type=_positive_float, default=defaults.CELL, metavar="PX",
                   help=f"grid cell size in pixels (default {defaults.CELL:g})")
    p.add_argument("--gamma", type=_positive_float, default=defaults.GAMMA, metavar="G",
                   help=f"allowed extra stretch of flat regions (default {defaults.GAMMA:g})")
    p.add_argument("--beta", type=_positive_float, default=defaults.BETA, metavar="B",
                   help=f"how fast detail makes cells isotropic (default {defaults.BETA:g})")
    p.add_argument("--protect", metavar="MASK.png",
                   help=f"{masks}: a mask of the image's size; white regions keep their shape "
                        "(they may scale uniformly), grey ones in part")
    p.add_argument("--keep-size", metavar="MASK.png",
                   help=f"{masks}: a mask of the image's size; white regions keep their size "
                        "(ebd only)")
    p.add_argument("--protect-faces", action="store_true",
                   help="protect the frontal faces OpenCV's Haar cascade finds")
    p.add_argument("--protect-skin", action="store_true", help="protect skin-toned regions")
    p.add_argument("--amount", type=_unit_float, default=1.0, metavar="A",
                   help="0 is the uniform scaling, 1 (default) the method's own; between, "
                        "each grid point moves that far from the one to the other")
    p.add_argument("--solver", choices=("accelerated", "paper"), default="accelerated",
                   help="accelerated (default: coarse-to-fine and Anderson, scale-free stop) "
                        "or the paper's plain iteration with its 0.5 px rule")
    p.add_argument("--max-iterations", type=int, default=100, metavar="N")
    _add_jpeg_background(p)


def _size_rule(args: argparse.Namespace):
    """The size rule the arguments give (:class:`ebd.resizing.SizeRule`)."""
    from .resizing import SizeRule

    return SizeRule(args.size, args.width, args.height, args.aspect, args.scale, args.fit)


def _resize_options(args: argparse.Namespace):
    """The resize options the arguments give (:class:`ebd.resizing.ResizeOptions`)."""
    from .resizing import ResizeOptions

    return ResizeOptions(args.method, args.cell, args.gamma, args.beta, args.amount,
                         args.protect_faces, args.protect_skin, args.solver,
                         args.max_iterations)


def _add_resize(sub) -> None:
    p = sub.add_parser("resize", help="content-aware resize of an image or a video",
                       description="Resize IMAGE (or VIDEO: .mp4, .mov, .mkv, ...) to a new "
                                   "size, keeping detailed regions close to uniformly scaled "
                                   "(Section 3 of the paper).")
    p.add_argument("image", metavar="IMAGE|VIDEO")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output PNG or JPEG (MP4 for a video)")
    _add_size_rule(p, required=True)
    _add_resize_options(p, "a file")
    p.add_argument("--mesh-out", metavar="MESH.json", help="write the grid before and after")
    p.add_argument("--report", metavar="REPORT.json", help="write iterations, energies, times")
    _add_video_options(p)
    p.set_defaults(run=_run_resize)


#: ``ebd resize``'s file options of images alone, with their defaults (the other image-only
#: ones are ``video.IMAGE_ONLY_FIELDS``, and those of videos alone ``video.VIDEO_FLAGS``).
_IMAGE_FILES = {"protect": None, "keep_size": None, "mesh_out": None}


def _add_video_options(p: argparse.ArgumentParser) -> None:
    """The options of videos alone (``video.VIDEO_FLAGS``), for ``ebd resize`` and ``ebd
    batch``; each defaults to None, which is ``VideoOptions``' default."""
    from . import defaults

    video = p.add_argument_group("video")
    video.add_argument("--temporal-weight", type=_positive_float, metavar="W",
                       help="weight of each grid's distance from the previous frame's "
                            f"(default {defaults.TEMPORAL_WEIGHT:g}; 0: frames on their own)")
    video.add_argument("--saliency-smoothing", type=_positive_float, metavar="S",
                       help="weight of the running average of the saliency within a shot, "
                            f"0 to below 1 (default {defaults.SALIENCY_SMOOTHING:g}; 0: none)")
    video.add_argument("--cut-threshold", type=_positive_float, metavar="T",
                       help="histogram distance of consecutive frames that starts a new shot, "
                            f"above 0 to 1 (default {defaults.CUT_THRESHOLD:g})")


def _video_flags(args: argparse.Namespace) -> dict[str, float]:
    """The video options given (``video.VIDEO_FLAGS``), for ``VideoOptions.of``."""
    from .video import VIDEO_FLAGS

    return {name: getattr(args, name) for name in VIDEO_FLAGS
            if getattr(args, name) is not None}


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _run_resize_video(args: argparse.Namespace) -> None:
    from . import video
    from .files import save_json
    from .outputs import OutputPlan

    resize = _resize_options(args)
    refused = [name for name, default in _IMAGE_FILES.items() if getattr(args, name) != default]
    refused += video.image_only_options(resize)
    if refused:
        raise UserError(f"{_option(refused[0])} is not available for a video")
    plan = OutputPlan()
    plan.read("the video", args.image)
    plan.write("-o", args.output)
    plan.write("--report", args.report)
    plan.check()
    options = video.VideoOptions.of(_size_rule(args), resize, **_video_flags(args))
    try:
        report = video.resize_video(args.image, args.output, options, _progress_bar)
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
    from . import resizing
    from .video import is_video

    if is_video(args.image):
        _run_resize_video(args)
        return
    video_flags = list(_video_flags(args))
    if video_flags:
        raise UserError(f"{_option(video_flags[0])} is for videos ({args.image} is an image)")
    plan = _output_plan(args)
    plan.read("the image", args.image)
    plan.read("--protect", args.protect)
    plan.read("--keep-size", args.keep_size)
    plan.check()
    options = _resize_options(args)
    if args.method == "seam" and args.mesh_out:
        raise UserError("seam carving has no mesh: --mesh-out needs a grid-based method")
    job, out = resizing.resize_file(args.image, _size_rule(args), options, args.protect,
                                    args.keep_size)
    if job.protection.get("faces") == 0:
        print(f"note: no faces found in {args.image}; --protect-faces protects nothing",
              file=sys.stderr)
    _save_image(args, out, job.has_alpha, job.times)
    _write_documents(args, resizing.mesh_document, resizing.report_document, job)
    plan.remember()
    res, out_size = job.result, job.result.output_size
    if job.solver is None:
        print(f"{args.output}: {out_size[0]}x{out_size[1]} by seam carving")
        return
    print(f"{args.output}: {out_size[0]}x{out_size[1]} by {res.method}, "
          f"{res.iterations} iterations ({'converged' if res.converged else 'not converged'}), "
          f"{res.flipped} foldovers")


def _add_batch(sub) -> None:
    from .batch import OUTPUT_FORMATS

    p = sub.add_parser("batch", help="resize a set of images and videos, in parallel",
                       description="Resize every image and video of INPUT (folders, globs, CSV "
                                   "manifests with a path and optionally a size per row, or "
                                   "files; paths or fsspec URLs) as ebd resize does, into "
                                   "OUTDIR, on a local Dask cluster or the one of --scheduler; "
                                   "a video's shots are resized in parallel, and its output is "
                                   "an MP4. A rerun skips the outputs that are complete. Exit "
                                   "code 0: every input done, 1: some failed (each is a row of "
                                   "--results), 2: refused or stopped.")
    p.add_argument("inputs", nargs="+", metavar="INPUT")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                   help="output folder (or URL); made if missing, its parent must exist")
    _add_size_rule(p, required=False)
    _add_resize_options(p, "a file per image, a path relative to the image's folder in which "
                           "{stem} stands for its name without suffix (an image without one "
                           "gets none; videos are resized without masks, faces, skin and "
                           "--solver paper)")
    _add_video_options(p)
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
                   help="redo outputs that are already complete")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="a progress bar with the count, the rate and the time left on stderr "
                        "(default: when stderr is a terminal)")
    p.set_defaults(run=_run_batch)


def _run_batch(args: argparse.Namespace) -> int:
    from . import batch
    from .outputs import shown

    if args.workers is not None and (args.scheduler or args.workers < 1):
        raise UserError("--workers is the local cluster's size, at least 1 (not with "
                        "--scheduler)")
    rule = (_size_rule(args) if any(v is not None for v in (args.size, args.width, args.height,
                                                            args.aspect, args.scale))
            else None)
    settings = batch.BatchSettings(_resize_options(args), args.jpeg_background, args.overwrite,
                                   _video_flags(args))
    _check_batch_outputs(args)
    collected = batch.collect_items(args.inputs, args.output, rule, args.protect,
                                    args.keep_size, args.format,
                                    others=[("--results", args.results)])
    if collected.inside_output:
        print(f"ebd: note: {collected.inside_output} files inside the output folder "
              f"{shown(args.output)} are not read", file=sys.stderr)
    if collected.repeated:
        print(f"ebd: note: {collected.repeated} inputs named again (the same file twice, "
              "through one spelling or another) are resized once, as first named",
              file=sys.stderr)
    if not collected.items and not collected.refused:
        raise UserError(f"no images in {', '.join(map(shown, args.inputs))}")
    state = batch.batch_state(settings, rule, {"protect": args.protect,
                                               "keep_size": args.keep_size,
                                               "format": args.format})
    progress = sys.stderr.isatty() if args.progress is None else args.progress

    def report(row: dict) -> None:
        if row["status"] == "failed" and not args.results:
            print(f"ebd: failed: {shown(row['input'])}: {row['error']}", file=sys.stderr)

    with batch.outdir_lock(args.output), batch.dask_client(args.scheduler,
                                                            args.workers) as client:
        batch.prepare_outdir(args.output, state, args.overwrite)
        with (batch.ResultsFile(args.results) if args.results
              else contextlib.nullcontext()) as results:
            summary = batch.run_batch(client, collected, settings, results, progress, report)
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
    batch's results (the batch's items are checked by :func:`ebd.batch.collect_items`)."""
    from . import batch
    from .outputs import OutputPlan

    if not args.results:
        return
    plan = OutputPlan()
    for text in args.inputs:
        if not batch.is_url(text):
            plan.read("manifest" if batch.is_manifest(text) else "input", text)
    plan.write("--results", args.results)
    plan.check()
    batch.ResultsFile.check(args.results)


def _add_deform(sub) -> None:
    from ebd.solver.deform import METHODS

    from . import defaults
    from .deforming import BACKGROUNDS

    p = sub.add_parser("deform", help="deform the object of a project by its handles",
                       description="Deform the object drawn in PROJECT.json so that its "
                                   "handles reach their targets (Section 4 of the paper).")
    p.add_argument("project", metavar="PROJECT.json")
    p.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="output PNG or JPEG; OpenRaster (.ora: a layer per object and the "
                        "background); or the deformed mesh as glTF (.glb, or .gltf with its "
                        ".bin) or Spine JSON (.spine.json with its .atlas and .spine.png)")
    p.add_argument("--method", default=defaults.DEFORM_METHOD, choices=METHODS)
    p.add_argument("--background", default="transparent", choices=BACKGROUNDS,
                   help="transparent (RGBA) or the original image with the vacated area filled "
                        "(in an .ora file the background layer is there either way, hidden "
                        "with transparent)")
    _add_canvas(p)
    _add_fill(p)
    p.add_argument("--mesh-out", metavar="MESH.json", help="write the mesh before and after")
    p.add_argument("--report", metavar="REPORT.json", help="write iterations, energies, times")
    _add_jpeg_background(p)
    _add_allow_outside(p)
    _add_replace_side_files(p)
    p.set_defaults(run=_run_deform)


def _run_deform(args: argparse.Namespace) -> None:
    from . import deforming, mesh_exports
    from .openraster import is_openraster, write_openraster

    plan = _output_plan(args, meshes=True, layered=True)
    plan.check()  # the outputs alone first, before the project is read
    project = _load_project(args.project, args.allow_outside)
    _read_project(plan, args.project, project)
    plan.check()
    as_mesh = mesh_exports.mesh_export_kind(args.output) is not None
    if as_mesh and args.canvas is not None:
        raise UserError(f"--canvas is for pictures: {args.output} holds the mesh, in the "
                        "image's coordinates")
    job = deforming.solve_project(project, args.method, fill=args.fill)
    if not as_mesh:
        job.fit(args.canvas or deforming.default_canvas(args.background))
    _note_angles(project, job)
    if as_mesh:
        mesh_exports.save_mesh_export(args.output, job.prepared, job.image,
                                      [job.result.vertices])
    elif is_openraster(args.output):
        layers, merged = deforming.render_layers(job, args.background)
        t0 = time.perf_counter()
        write_openraster(args.output, layers, merged)
        job.times["save"] = time.perf_counter() - t0
    else:
        out = deforming.render_deformation(job, args.background)
        _save_image(args, out, deforming.output_has_alpha(job, args.background), job.times)
    _write_documents(args, deforming.mesh_document, deforming.report_document, job)
    plan.remember()
    res = job.result
    print(f"{args.output}: {res.method}, {len(job.mesh.points)} vertices, {res.iterations} "
          f"iterations ({'converged' if res.converged else 'not converged'}), "
          f"{res.flipped} flipped triangles")
    _note_folds(int(res.fold_free is False), res.flipped)


def _note_folds(folding: int, most: int, frames: int = 1) -> None:
    """Say on stderr when a fold-free method found no fold-free map through the handles
    (in ``folding`` of ``frames`` frames; ``most`` triangles fold at the most)."""
    if folding:
        where = f" in {folding} frames" if frames > 1 else ""
        sys.stderr.write(f"ebd: note: no fold-free map reaches these handles{where}; "
                         f"{most} triangles fold\n")


def _note_angles(project: Project, job) -> None:
    """Say on stderr when a job's method cannot turn pins (lscm and mls have no local
    step) though the project's handles have angles."""
    if not job.solver.honours_angles and any(
            h.angle is not None for o in project.objects for h in o.handles):
        sys.stderr.write(f"ebd: note: {job.prepared.problem.method} has no rotation at a "
                         "handle; the handles' angles are not used\n")


def _add_animate(sub) -> None:
    from ebd.solver.deform import METHODS

    from . import defaults

    p = sub.add_parser("animate", help="render a project's keyframe animation",
                       description="Solve every frame of the keyframe animation in "
                                   "PROJECT.json (each solved from its own targets) "
                                   "and write an animated GIF, an MP4, a folder of PNG "
                                   "frames (a path ending in /), or the mesh: glTF (.glb, "
                                   "or .gltf with its .bin; one morph target per frame) or "
                                   "Spine JSON (.spine.json with its .atlas and .spine.png).")
    p.add_argument("project", metavar="PROJECT.json")
    p.add_argument("-o", "--output", required=True,
                   metavar="OUT.gif|OUT.mp4|DIR/|OUT.glb|OUT.gltf|OUT.spine.json")
    p.add_argument("--fps", type=_positive_float, help="frames per second, 0.1 to 240 (a GIF: "
                   "to 50; default: the project's, else 24)")
    p.add_argument("--size", metavar="WxH", help="frame size, the image's aspect ratio "
                   "(default: the image's size)")
    p.add_argument("--method", default=defaults.DEFORM_METHOD, choices=METHODS)
    p.add_argument("--background", default="auto", choices=("auto", "transparent", "original"),
                   help="auto: transparent for PNG frames, the inpainted original for GIF/MP4")
    _add_canvas(p)
    _add_fill(p)
    p.add_argument("--mesh-out", metavar="MESH.json", help="write the rest mesh, texture "
                   "coordinates and the vertices of every frame")
    _add_allow_outside(p)
    _add_replace_side_files(p)
    p.set_defaults(run=_run_animate)


def _frame_size(text: str | None, image_size: tuple[int, int]) -> tuple[int, int] | None:
    from .resizing import target_size

    if text is None:
        return None
    w, h = target_size(*image_size, text, None, None)
    iw, ih = image_size
    if abs((w / h) / (iw / ih) - 1.0) > 0.01:
        raise UserError(f"--size {text} does not keep the image's aspect ratio "
                        f"({iw}x{ih}); try {w}x{round(w * ih / iw)}")
    return w, h


def _progress_bar(done: int, total: int, res) -> bool:
    """A progress bar on a terminal's stderr (none where stderr is a file or a pipe, whose
    reader gets the one-line result or error alone)."""
    if not sys.stderr.isatty():
        return True
    width = 30
    filled = int(width * done / total)
    sys.stderr.write(f"\r  frame {done:>4}/{total} [{'#' * filled}{' ' * (width - filled)}] "
                     f"{res.iterations:>3} iterations")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()
    return True


def _run_animate(args: argparse.Namespace) -> None:
    from . import animation, deforming, mesh_exports
    from .outputs import OutputPlan
    from .platform import check_output_size

    mesh_kind = mesh_exports.mesh_export_kind(args.output)
    if mesh_kind is not None:
        plan = _output_plan(args, meshes=True)
        if args.size is not None or args.background != "auto" or args.canvas is not None:
            raise UserError(f"--size, --background and --canvas are for pictures: {args.output} "
                            "holds the mesh")
    else:
        writer_kind = animation.export_kind(args.output)
        plan = OutputPlan()
        # a frames folder replaces only its own earlier frames (FrameWriter checks them)
        plan.write("-o", args.output, folder=writer_kind == "png")
        plan.write("--mesh-out", args.mesh_out)
    plan.check()  # the outputs alone first, before the project is read
    project = _load_project(args.project, args.allow_outside)
    _read_project(plan, args.project, project)
    plan.check()
    anim = animation.project_animation(project)
    if args.fps is not None:
        anim.fps = args.fps
    if mesh_kind is not None:
        animation.check_fps(anim.fps, mesh_kind)
        _animate_mesh(args, project, anim)
        plan.remember()
        return
    background = args.background
    if background == "auto":
        background = "transparent" if writer_kind == "png" else "original"
    if background == "transparent" and writer_kind != "png":
        raise UserError(f"{writer_kind.upper()} has no transparency: use --background original "
                        "or PNG frames")
    image_size = animation.picture_size(project)
    frame_size = _frame_size(args.size, image_size)
    check_output_size(frame_size or image_size, "the frame")
    animation.check_export_memory(writer_kind, frame_size or image_size, anim.frames,
                                  project=project)
    writer = animation.FrameWriter(args.output, anim.fps)
    mesh = None
    try:
        job = deforming.prepare_project(project, args.method, fill=args.fill)
        canvas = args.canvas or deforming.default_canvas(background)
        _note_angles(project, job)
        solved = None
        if canvas == "fit":  # the canvas holds every frame: all are solved first
            with _cancel_note(args.output):
                solved = list(animation.frames_solved(job, anim, _progress_bar))
            job.canvas = deforming.fit_canvas(image_size, [r.vertices for r in solved])
        render = animation.frame_renderer(job, frame_size, background)
        if args.mesh_out:
            mesh = animation.MeshAnimationWriter(args.mesh_out, job, anim)
    except BaseException:
        writer.abort()
        raise
    with _cancel_note(args.output):
        done = animation.write_frames(job, anim, writer, render, _progress_bar, mesh, solved)
    _animate_done(args, job, anim, done)
    plan.remember()


def _animate_mesh(args: argparse.Namespace, project: Project, anim) -> None:
    """``ebd animate`` to glTF or Spine: every frame solved, the mesh written (a project
    without motion as a still, with a note)."""
    from . import animation, deforming, mesh_exports

    kind = mesh_exports.mesh_export_kind(args.output)
    job = deforming.prepare_project(project, args.method)
    mesh_exports.check_export_size(kind, anim.frames, len(job.mesh.points))
    animation.check_export_memory(kind, job.image.shape[1::-1], anim.frames,
                                  mesh_exports.held_bytes(kind, anim.frames,
                                                          len(job.mesh.points)))
    _note_angles(project, job)
    mesh = animation.MeshAnimationWriter(args.mesh_out, job, anim) if args.mesh_out else None
    vertices, done = [], animation.FramesDone()
    try:
        with _cancel_note(args.output):
            for res in animation.frames_solved(job, anim, _progress_bar):
                vertices.append(res.vertices)
                done.add(res)
                if mesh is not None:
                    mesh.add(res)
        if mesh_exports.save_mesh_export(args.output, job.prepared, job.image, vertices, anim):
            print(f"ebd: note: {args.project} does not move: {args.output} holds its still "
                  "pose, without an animation", file=sys.stderr)
        if mesh is not None:
            mesh.commit()
    except BaseException:
        if mesh is not None:
            mesh.abort()
        raise
    _animate_done(args, job, anim, done)


@contextlib.contextmanager
def _cancel_note(output: str) -> Iterator[None]:
    """Say on stderr that a cancelled export wrote nothing."""
    try:
        yield
    except KeyboardInterrupt:
        sys.stderr.write(f"\nebd: cancelled; nothing was written to {output}\n")
        raise


def _animate_done(args: argparse.Namespace, job, anim, done) -> None:
    """Say what was written (``done``: an :class:`ebd.animation.FramesDone`)."""
    print(f"{args.output}: {done.count} frames at {anim.fps:g} fps, {len(job.mesh.points)} "
          f"vertices, {done.iterations / done.count:.1f} iterations per frame on average "
          f"(at most {done.most}), each frame solved from its own targets")
    _note_folds(done.folding, done.most_folded, done.count)


def _add_compare(sub) -> None:
    from . import defaults

    p = sub.add_parser("compare", help="compare the methods side by side",
                       description="Run every method on the same inputs: images (resizing: "
                                   "uniform, seam, oss, ebd-global, ebd) or projects "
                                   "(deformation: lscm, arap-imh05, arap, mls, ebd-paper, ebd). "
                                   "Writes a figure (one row per input, one column per method) "
                                   "and a table of foldovers, iterations, time and the "
                                   "saliency-weighted distortion of the salient parts.")
    p.add_argument("inputs", nargs="+", metavar="IMAGE|PROJECT")
    p.add_argument("-o", "--output", required=True, metavar="FIGURE.png",
                   help="the figure (PNG or JPEG)")
    p.add_argument("--scale", default="2.4x1", metavar="SXxSY",
                   help="resizing: width and height factors (default 2.4x1, Figure 3's)")
    p.add_argument("--methods", metavar="A,B,...", help="a subset of the methods, in order")
    p.add_argument("--cell", type=_positive_float, default=defaults.CELL, metavar="PX")
    p.add_argument("--thumb-height", type=int, default=200, metavar="PX",
                   help="height of each picture in the figure (default 200)")
    p.add_argument("--table", metavar="TABLE.md", help="write the metrics as Markdown")
    p.add_argument("--csv", metavar="TABLE.csv", help="write the metrics as CSV")
    _add_allow_outside(p)
    p.set_defaults(run=_run_compare)


def _scale(text: str) -> tuple[float, float]:
    try:
        sx, sy = (float(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"bad --scale {text!r}: expected SXxSY, for example 2.4x1") from None
    if not (0.05 <= sx <= 20 and 0.05 <= sy <= 20):
        raise UserError(f"--scale {text}: factors must be between 0.05 and 20")
    return sx, sy


def _run_compare(args: argparse.Namespace) -> None:
    import numpy as np

    from . import compare, deforming
    from .files import atomic_write, image_format, load_image, save_image
    from .model import ResizeProblem, check_grid_parameters
    from .outputs import OutputPlan

    image_format(args.output)
    plan = OutputPlan()
    plan.write("-o", args.output)
    plan.write("--table", args.table)
    plan.write("--csv", args.csv)
    plan.check()  # the outputs alone first, before the inputs are read
    kind = compare.input_kind(args.inputs)
    for path in args.inputs:
        if kind == "deform":
            _read_project(plan, path, _load_project(path, args.allow_outside))
        else:
            plan.read("the input", path)
    plan.check()
    known = compare.DEFORM_COMPARE if kind == "deform" else compare.RESIZE_METHODS
    methods = tuple(args.methods.split(",")) if args.methods else known
    unknown = [m for m in methods if m not in known]
    if unknown:
        raise UserError(f"unknown {kind} method {unknown[0]!r} (choose from {', '.join(known)})")
    sx, sy = _scale(args.scale)
    render = compare.headless_renderer()
    comps, rows = [], []
    for path in args.inputs:
        name = Path(path).name.removesuffix(".ebd.json") if kind == "deform" else Path(path).stem
        if kind == "deform":
            project = _load_project(path, args.allow_outside)
            pictures = deforming.load_traced(project)
            comp = compare.compare_deform(name, project, pictures.image, methods,
                                          pictures.backdrop)
        else:
            image, _ = load_image(path)
            h, w = image.shape[:2]
            out = (max(1, round(w * sx)), max(1, round(h * sy)))
            check_grid_parameters(w, h, ResizeProblem(image, cell=args.cell))
            comp = compare.compare_resize(name, image, out, methods, args.cell)
        comps.append(comp)
        pictures = compare.render_comparison(comp, render)
        rows.append((name, [(e.method, pic, compare.caption(e))
                            for e, pic in zip(comp.entries, pictures)]))
        print(f"{name}: {', '.join(e.method for e in comp.entries)}", file=sys.stderr)
    if not 16 <= args.thumb_height <= 2000:
        raise UserError("--thumb-height must be between 16 and 2000")
    fig = compare.figure(rows, cell_height=args.thumb_height)
    save_image(args.output, np.dstack([np.asarray(fig), np.full(fig.size[::-1], 255, np.uint8)]))
    table = compare.table_rows(comps)
    markdown = compare.markdown_table(table)
    if args.table:
        atomic_write(args.table, lambda tmp: tmp.write_text(markdown, encoding="utf-8"))
    if args.csv:
        text = compare.csv_table(table)
        atomic_write(args.csv, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    plan.remember()
    print(markdown, end="")


def build_parser() -> argparse.ArgumentParser:
    """The ``ebd`` argument parser with its subcommands."""
    parser = _Parser(prog="ebd", description="Energy-based image deformation "
                     "(Karni, Freedman, Gotsman 2009): content-aware resizing and "
                     "image-sensitive shape deformation.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    _add_resize(sub)
    _add_deform(sub)
    _add_animate(sub)
    _add_compare(sub)
    _add_batch(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as an interrupt so that the same cleanup runs as for Ctrl+C."""


def _terminate(signum: int, frame) -> NoReturn:
    raise Terminated


def _reconfigure_streams() -> None:
    """Let standard output and error print any file name: the bytes of a name that is not
    UTF-8 (held as lone surrogates) are written as they are (``surrogateescape``), and any
    other character the stream cannot encode as a backslash escape."""
    for stream, errors in ((sys.stdout, "surrogateescape"), (sys.stderr, "backslashreplace")):
        with contextlib.suppress(AttributeError, ValueError):  # not a text file of its own
            stream.reconfigure(errors=errors)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; user errors print one line and return 2."""
    _reconfigure_streams()
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        code = args.run(args)
    except UserError as exc:
        print(f"ebd: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except MemoryError:
        print("ebd: error: out of memory (try a smaller size or a coarser mesh)", file=sys.stderr)
        return 2
    except (OSError, ValueError, UnicodeError) as exc:  # the last guard: readers say more
        print(f"ebd: error: {one_line(str(exc) or type(exc).__name__)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        print(f"ebd: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        return 128 + signal.SIGTERM if terminated else 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
