"""``ebd animate``: a project's keyframe animation, as pictures or meshes."""
from __future__ import annotations

import argparse
import contextlib
import sys
from typing import TYPE_CHECKING

from ebd.errors import UserError

if TYPE_CHECKING:
    from ebd.project.document import Project
from ebd.cli.options import (
    add_allow_outside,
    add_canvas,
    add_fill,
    add_replace_side_files,
    cancel_note,
    load_checked_project,
    note_angles,
    note_folds,
    output_plan,
    positive_float,
    progress_bar,
    read_project_inputs,
)


def add_animate(sub) -> None:
    from ebd import defaults
    from ebd.solver.deform import METHOD_NAMES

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
    p.add_argument("--fps", type=positive_float, help="frames per second, 0.1 to 240 (a GIF: "
                   "to 50; default: the project's, else 24)")
    p.add_argument("--size", metavar="WxH", help="frame size, the image's aspect ratio "
                   "(default: the image's size)")
    p.add_argument("--method", default=defaults.DEFORM_METHOD, choices=METHOD_NAMES,
                   help="ebd-fold-free is another name of ebd")
    p.add_argument("--background", default="auto", choices=("auto", "transparent", "original"),
                   help="auto: transparent for PNG frames, the inpainted original for GIF/MP4")
    add_canvas(p)
    add_fill(p)
    p.add_argument("--mesh-out", metavar="MESH.json", help="write the rest mesh, texture "
                   "coordinates and the vertices of every frame")
    add_allow_outside(p)
    add_replace_side_files(p)
    p.set_defaults(run=_run_animate)


def _frame_size(text: str | None, image_size: tuple[int, int]) -> tuple[int, int] | None:
    from ebd.jobs.resizing import target_size

    if text is None:
        return None
    w, h = target_size(*image_size, text, None, None)
    iw, ih = image_size
    if abs((w / h) / (iw / ih) - 1.0) > 0.01:
        raise UserError(f"--size {text} does not keep the image's aspect ratio "
                        f"({iw}x{ih}); try {w}x{round(w * ih / iw)}")
    return w, h


def _run_animate(args: argparse.Namespace) -> None:
    from ebd.exports import frames, kinds
    from ebd.exports.mesh import motion
    from ebd.jobs import animating, deforming
    from ebd.project import timeline
    from ebd.render.platform import check_output_size, own_renderer

    takes = (kinds.MESH, kinds.GIF, kinds.MP4, kinds.FRAMES)
    # a frames folder replaces only its own earlier frames (FrameWriter checks them)
    plan, kind = output_plan(args, takes)
    mesh_kind = motion.mesh_export_kind(args.output) if kind == kinds.MESH else None
    if mesh_kind is not None:
        if args.size is not None or args.background != "auto":
            raise UserError(f"--size and --background are for pictures: {args.output} "
                            "holds the mesh")
    else:
        writer_kind = kind
    plan.check()  # the outputs alone first, before the project is read
    project = load_checked_project(args.project, args.allow_outside)
    read_project_inputs(plan, args.project, project)
    plan.check()
    anim = timeline.project_animation(project)
    if args.fps is not None:
        anim.fps = args.fps
    if mesh_kind is not None:
        frames.check_fps(anim.fps, mesh_kind)
        _animate_mesh(args, project, anim)
        plan.remember()
        return
    background = args.background
    if background == "auto":
        background = "transparent" if writer_kind == "png" else "original"
    if background == "transparent" and writer_kind != "png":
        raise UserError(f"{writer_kind.upper()} has no transparency: use --background original "
                        "or PNG frames")
    image_size = frames.picture_size(project)
    frame_size = _frame_size(args.size, image_size)
    check_output_size(frame_size or image_size, "the frame")
    frames.check_export_memory(writer_kind, frame_size or image_size, anim.frames,
                                  project=project)
    writer = frames.FrameWriter(args.output, anim.fps)
    mesh = None
    try:
        job = deforming.prepare_project(project, args.method, fill=args.fill)
        starting = animating.start_workers(job, anim)  # they load while the renderer does
    except BaseException:
        writer.abort()
        raise
    with starting as workers, contextlib.ExitStack() as owned:
        try:
            canvas = args.canvas or deforming.default_canvas(background,
                                                             job.prepared.problem)
            note_angles(project, job)
            solved = None
            if canvas == "fit":  # the canvas holds every frame: all are solved first
                with cancel_note(args.output):
                    solved = list(animating.frames_solved(job, anim, progress_bar, workers))
                job.canvas = deforming.fit_canvas(image_size, [r.vertices for r in solved])
            renderer = owned.enter_context(own_renderer())  # released when done
            render = animating.frame_renderer(job, frame_size, background, renderer)
            if args.mesh_out:
                mesh = animating.MeshAnimationWriter(args.mesh_out, job, anim)
        except BaseException:
            writer.abort()
            raise
        with cancel_note(args.output):
            done = animating.write_frames(job, anim, writer, render, progress_bar, mesh, solved,
                                          workers)
    _animate_done(args, job, anim, done)
    if writer.padded:
        print(f"ebd: note: {writer.padded}", file=sys.stderr)
    if writer.flattened:
        print(f"ebd: note: {writer_kind.upper()} has no transparency: {args.output}'s "
              "transparent parts are laid over white (PNG frames keep them)", file=sys.stderr)
    plan.remember()


def _animate_mesh(args: argparse.Namespace, project: Project, anim) -> None:
    """``ebd animate`` to glTF or Spine: every frame solved, the mesh written (a project
    without motion as a still, with a note)."""
    from ebd.exports import frames
    from ebd.exports.mesh import motion, save
    from ebd.jobs import animating, deforming

    kind = motion.mesh_export_kind(args.output)
    job = deforming.prepare_project(project, args.method)
    motion.check_export_size(kind, anim.frames, len(job.mesh.points))
    frames.check_export_memory(kind, job.image.shape[1::-1], anim.frames,
                                  motion.held_bytes(kind, anim.frames,
                                                          len(job.mesh.points)))
    note_angles(project, job)
    done = animating.FramesDone()
    with cancel_note(args.output), animating.start_workers(job, anim) as workers:
        solved = list(animating.frames_solved(job, anim, progress_bar, workers))
    for res in solved:
        done.add(res)
    h, w = job.image.shape[:2]
    # the mesh is in the image's coordinates unless told: a canvas is a picture's frame
    job.canvas = deforming.fit_canvas((w, h), [r.vertices for r in solved],
                                      args.canvas or "image")
    mesh = animating.MeshAnimationWriter(args.mesh_out, job, anim) if args.mesh_out else None
    try:
        for res in solved if mesh is not None else ():
            mesh.add(res)
        if save.save_mesh_export(args.output, job.prepared, job.image,
                                 [r.vertices for r in solved], anim, job.frame):
            print(f"ebd: note: {args.project} does not move: {args.output} holds its still "
                  "pose, without an animation", file=sys.stderr)
        if mesh is not None:
            mesh.commit()
    except BaseException:
        if mesh is not None:
            mesh.abort()
        raise
    _animate_done(args, job, anim, done)


def _animate_done(args: argparse.Namespace, job, anim, done) -> None:
    """Say what was written (``done``: an :class:`ebd.animation.FramesDone`)."""
    print(f"{args.output}: {done.count} frames at {anim.fps:g} fps, {len(job.mesh.points)} "
          f"vertices, {done.iterations / done.count:.1f} iterations per frame on average "
          f"(at most {done.most}), each frame solved from its own targets")
    note_folds(done.folding, done.most_folded, done.count)
