"""What the ``ebd`` commands share: option types and groups, the output plan, writing the
picture and the documents, progress.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

from ebd.cli.signals import raise_if_signalled
from ebd.errors import UserError

if TYPE_CHECKING:
    import numpy as np

    from ebd.io.outputs import OutputPlan
    from ebd.project.document import Project


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def _unit_float(text: str) -> float:
    value = positive_float(text)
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


def add_fill(p: argparse.ArgumentParser) -> None:
    from ebd import defaults
    from ebd.model.fill import FILLS

    p.add_argument("--fill", choices=FILLS, help="how the area the object leaves is filled "
                   "over the original: shiftmap (the image's own texture), telea (smooth), "
                   f"fsr (default: the project's, else {defaults.FILL})")


def add_jpeg_background(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jpeg-background", type=_colour, default=(255, 255, 255), metavar="COLOUR",
                   help="JPEG has no transparency: the colour transparent parts are laid over "
                        "(default white)")


def add_allow_outside(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-outside", action="store_true",
                   help="load a project's image even when it lies outside the project's folder")


def add_replace_side_files(p: argparse.ArgumentParser) -> None:
    p.add_argument("--replace-side-files", action="store_true",
                   help="let a glTF's .bin or a Spine skeleton's .atlas and .spine.png replace "
                        "files of those names that ebd did not write (by default refused)")


def load_checked_project(path: str, allow_outside: bool) -> Project:
    """A project, refusing an image outside its folder unless ``allow_outside``."""
    from ebd.project.document import image_outside, load_project

    project = load_project(path)
    if not allow_outside and image_outside(path, project.image):
        raise UserError(f"refusing {project.image}: project {path} names an image outside its "
                        "folder (use --allow-outside to load it)")
    return project


def output_plan(args: argparse.Namespace, takes: tuple[str, ...]) -> tuple[OutputPlan, str]:
    """The outputs of ``args`` in a plan (:class:`ebd.io.outputs.OutputPlan`), and the
    kind of ``-o`` (:func:`ebd.exports.kinds.output_kind`; a kind the command does not
    take is refused); a mesh export's files beside it are side files. The caller adds the
    inputs and checks the plan before any work."""
    from ebd.exports.kinds import MESH, output_kind
    from ebd.exports.mesh.motion import export_outputs
    from ebd.io.outputs import OutputPlan

    plan = OutputPlan(replace_side_files=getattr(args, "replace_side_files", False))
    kind = output_kind(args.output, takes)
    if kind == MESH:
        for what, path, side in export_outputs(args.output):
            plan.write(what, path, side=side)
    else:
        plan.write("-o", args.output, folder=kind == "png")
    plan.write("--mesh-out", args.mesh_out)
    plan.write("--report", getattr(args, "report", None))
    return plan, kind


def read_project_inputs(plan: OutputPlan, path: str, project: Project) -> None:
    """Add a project file and the file it names (its image, or PSD) to ``plan``'s
    inputs."""
    plan.read("the project", path)
    plan.read("the project's image", project.image)


def save_output_picture(args: argparse.Namespace, rgba: np.ndarray, keep_alpha: bool,
                times: dict[str, float]) -> None:
    """Write the output picture (its time into ``times``), with a note when JPEG
    flattened its transparency."""
    from ebd.io.files import save_image

    t0 = time.perf_counter()
    flattened = save_image(args.output, rgba, keep_alpha, args.jpeg_background)
    times["save"] = time.perf_counter() - t0
    if flattened:
        colour = "#{:02x}{:02x}{:02x}".format(*args.jpeg_background)
        print(f"ebd: note: JPEG has no transparency: {args.output}'s transparent parts are laid "
              f"over {colour} (--jpeg-background)", file=sys.stderr)


def add_canvas(p: argparse.ArgumentParser) -> None:
    from ebd.jobs.deforming import CANVASES

    p.add_argument("--canvas", choices=CANVASES, help="the output's canvas: the image's, or "
                   "fit: grown to hold all of the deformed objects (default: image over "
                   "an opaque original, else fit; a glTF or Spine mesh: image, "
                   "and fit places it on the grown canvas)")


def write_documents(args: argparse.Namespace, mesh_document, report_document, job) -> None:
    """Write the ``--mesh-out`` and ``--report`` JSON files that were asked for."""
    from ebd.io.files import save_json

    if args.mesh_out:
        save_json(args.mesh_out, mesh_document(job))
    if args.report:
        save_json(args.report, report_document(job))


def add_size_rule(p: argparse.ArgumentParser, required: bool) -> None:
    """The size rule of ``ebd resize`` and ``ebd batch``: one of --size, --width,
    --height, --aspect (with --fit) and --scale."""
    from ebd.jobs.resizing import FITS

    size = p.add_mutually_exclusive_group(required=required)
    size.add_argument("--size", metavar="WxH", help="new width and height")
    size.add_argument("--width", type=int, metavar="W", help="new width (height kept)")
    size.add_argument("--height", type=int, metavar="H", help="new height (width kept)")
    size.add_argument("--aspect", metavar="A:B", help="new aspect ratio, for example 16:9, "
                      "reached by changing one side (--fit)")
    size.add_argument("--scale", type=positive_float, metavar="S", help="both sides times S")
    p.add_argument("--fit", choices=FITS, default="grow",
                   help="--aspect: grow the side that is short for the ratio (default) or "
                        "shrink the one that is long")


def add_resize_options(p: argparse.ArgumentParser, masks: str) -> None:
    """The options ``ebd resize`` and ``ebd batch`` share but the size rule: the method,
    its parameters, the protection (``masks`` says what --protect and --keep-size
    name) and the solver."""
    from ebd import defaults
    from ebd.jobs.resizing import METHODS

    p.add_argument("--method", default=defaults.RESIZE_METHOD, choices=METHODS)
    p.add_argument("--cell", type=positive_float, default=defaults.CELL, metavar="PX",
                   help=f"grid cell size in pixels (default {defaults.CELL:g})")
    p.add_argument("--gamma", type=positive_float, default=defaults.GAMMA, metavar="G",
                   help=f"allowed extra stretch of flat regions (default {defaults.GAMMA:g})")
    p.add_argument("--beta", type=positive_float, default=defaults.BETA, metavar="B",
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
    add_jpeg_background(p)


def size_rule(args: argparse.Namespace):
    """The size rule the arguments give (:class:`ebd.resizing.SizeRule`)."""
    from ebd.jobs.resizing import SizeRule

    return SizeRule(args.size, args.width, args.height, args.aspect, args.scale, args.fit)


def resize_options(args: argparse.Namespace):
    """The resize options the arguments give (:class:`ebd.resizing.ResizeOptions`)."""
    from ebd.jobs.resizing import ResizeOptions

    return ResizeOptions(args.method, args.cell, args.gamma, args.beta, args.amount,
                         args.protect_faces, args.protect_skin, args.solver,
                         args.max_iterations)


def add_video_options(p: argparse.ArgumentParser) -> None:
    """The options of videos alone (``video.VIDEO_FLAGS``), for ``ebd resize`` and ``ebd
    batch``; each defaults to None, which is ``VideoOptions``' default."""
    from ebd import defaults

    video = p.add_argument_group("video")
    video.add_argument("--temporal-weight", type=positive_float, metavar="W",
                       help="weight of each grid's distance from the previous frame's "
                            f"(default {defaults.TEMPORAL_WEIGHT:g}; 0: frames on their own)")
    video.add_argument("--saliency-smoothing", type=positive_float, metavar="S",
                       help="weight of the running average of the saliency within a shot, "
                            f"0 to below 1 (default {defaults.SALIENCY_SMOOTHING:g}; 0: none)")
    video.add_argument("--cut-threshold", type=positive_float, metavar="T",
                       help="histogram distance of consecutive frames that starts a new shot, "
                            f"above 0 to 1 (default {defaults.CUT_THRESHOLD:g})")


def given_video_flags(args: argparse.Namespace) -> dict[str, float]:
    """The video options given (``video.VIDEO_FLAGS``), for ``VideoOptions.of``."""
    from ebd.jobs.video import VIDEO_FLAGS

    return {name: getattr(args, name) for name in VIDEO_FLAGS
            if getattr(args, name) is not None}


def flag_name(name: str) -> str:
    return "--" + name.replace("_", "-")


def note_folds(folding: int, most: int, frames: int = 1) -> None:
    """Say on stderr when a fold-free method found no fold-free map through the handles
    (in ``folding`` of ``frames`` frames; ``most`` triangles fold at the most)."""
    if folding:
        where = f" in {folding} frames" if frames > 1 else ""
        sys.stderr.write(f"ebd: note: no fold-free map reaches these handles{where}; "
                         f"{most} triangles fold\n")


def note_overlaps(objects: list[int], count: int) -> None:
    """Say on stderr when a map that folds nowhere still draws ``objects`` (indices, of
    ``count``) partly over themselves: their outlines cross."""
    from ebd.model.prepare import overlap_words  # loaded by then: the job was prepared

    if objects:
        sys.stderr.write(f"ebd: note: {overlap_words(objects, count > 1)}: its outline "
                         "crosses itself, so part of it is drawn over the rest\n")


def note_angles(project: Project, job) -> None:
    """Say on stderr when a job's method cannot turn pins (lscm and mls have no local
    step) though the project's handles have angles."""
    if not job.solver.honours_angles and any(
            h.angle is not None for o in project.objects for h in o.handles):
        sys.stderr.write(f"ebd: note: {job.prepared.problem.method} has no rotation at a "
                         "handle; the handles' angles are not used\n")


def progress_bar(done: int, total: int, res) -> bool:
    """A progress bar on a terminal's stderr (none where stderr is a file or a pipe, whose
    reader gets the one-line result or error alone). A signal whose interrupt was dropped
    is raised here, after the frame."""
    raise_if_signalled()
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


@contextlib.contextmanager
def cancel_note(output: str) -> Iterator[None]:
    """Say on stderr that a cancelled export wrote nothing."""
    try:
        yield
    except KeyboardInterrupt:
        sys.stderr.write(f"\nebd: cancelled; nothing was written to {output}\n")
        raise
