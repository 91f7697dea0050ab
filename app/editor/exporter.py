"""Exports in superqt worker threads, each with a progress dialog that cancels: the
picture at full resolution (drawn as ``ebd deform`` and ``ebd resize`` draw it) or its
mesh (MESH.json, glTF, Spine), and the timeline (frames solved in the thread, drawn by
the canvas, or their meshes). Written atomically."""
from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMessageBox, QProgressDialog
from superqt.utils import create_worker

from ebd.editor.worker import Frame, first_line
from ebd.errors import UserError
from ebd.exports.frames import FrameWriter, check_export_memory
from ebd.exports.kinds import FRAMES, GIF, LAYERED, MESH, MESH_JSON, MP4, PICTURE, output_kind
from ebd.exports.mesh.motion import (
    check_export_size,
    export_outputs,
    held_bytes,
    mesh_export_kind,
)
from ebd.exports.mesh.save import save_mesh_export
from ebd.exports.openraster import write_openraster_to
from ebd.io.files import AtomicFile, encode_image, image_format, save_json, write_error
from ebd.io.outputs import OutputPlan, SideFileExists
from ebd.jobs import deforming, resizing
from ebd.jobs.animating import FramesDone, MeshAnimationWriter, frame_renderer, frames_solved
from ebd.model.prepare import Prepared, prepare
from ebd.model.problems import SceneProblem
from ebd.project.document import Project
from ebd.project.timeline import Animation
from ebd.render.platform import own_renderer
from ebd.solver.animation import solve_frames
from ebd.solver.protocol import SolveResult


def check_export_paths(doc, path: str | Path, parent=None, folder: bool = False
                       ) -> OutputPlan:
    """The checked plan of an export to ``path`` (its side files too, or a ``folder`` of
    frames): nothing may replace ``doc``'s image or project file or a special file. A
    side file that exists and that ebd did not write is replaced only once the user
    agrees, asked in a dialog over ``parent`` (none: refused); declining is a
    UserError("cancelled")."""
    plan = OutputPlan()
    plan.read("the image", doc.image_path)
    plan.read("the project", doc.path)
    for what, file, side in export_outputs(path, "the export"):
        plan.write(what, file, side=side, folder=folder)
    try:
        plan.check()
    except SideFileExists as exc:
        if parent is None:
            raise
        answer = QMessageBox.question(
            parent, "Replace a file beside the export?",
            f"{exc.path.name} exists beside the export, and ebd did not write it.\n\n"
            f"Replace {exc.path.name}?",
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.Cancel,
            QMessageBox.StandardButton.Cancel)
        if answer != QMessageBox.StandardButton.Yes:
            raise UserError("cancelled") from None
        plan.replace_side_files = True
        plan.check()
    return plan


def picture_job(prepared: Prepared, project: Project, frame: Frame, has_alpha: bool,
                background: str):
    """The command line's job for a settled frame: a DeformJob or a ResizeJob whose
    result holds the frame's vertices (full-resolution image pixels)."""
    result = SolveResult(frame.vertices, prepared.solver.method, frame.iterations,
                         frame.converged, list(frame.energies), float("nan"),
                         0 if frame.flipped is None else len(frame.flipped),
                         frame.output_size)
    if prepared.kind == "triangle":
        return deforming.DeformJob(project, prepared, result)
    return resizing.ResizeJob(prepared.problem, has_alpha, prepared.solver, result,
                              "accelerated", dict(prepared.times))


def write_picture(path: str, job, background: str, cancel: threading.Event) -> Iterator[str]:
    """Draw ``job`` at full resolution with the command line's renderer and write it to
    ``path`` (PNG or JPEG; OpenRaster, a layer per object, for ``.ora``; a deformation's
    mesh for glTF and Spine; the MESH.json document for ``.json``), saying each step
    before it starts; once ``cancel`` is set it stops at the next step, and the file is
    not replaced."""
    deform = isinstance(job, deforming.DeformJob)
    takes = (PICTURE, MESH_JSON) + ((LAYERED, MESH) if deform else ())
    kind = output_kind(path, takes)
    if kind == MESH:
        yield "Writing the mesh…"
        save_mesh_export(path, job.prepared, job.image, [job.result.vertices],
                         canvas=job.frame)
        return
    if kind == MESH_JSON:
        yield "Writing the mesh…"
        save_json(path, (deforming if deform else resizing).mesh_document(job))
        return
    layered = kind == LAYERED
    fmt = None if layered else image_format(path)
    out = AtomicFile(path)
    try:
        if deform and (background == "original" or layered):
            yield "Filling the area the object left…"
            job.prepared.background  # noqa: B018 - computed here, in the thread
        if cancel.is_set():
            return
        w, h = job.frame.size if deform else job.result.output_size
        yield f"Drawing {w}x{h} pixels…"
        with own_renderer(private=True) as renderer:
            if layered:
                layers, rgba = deforming.render_layers(job, background, renderer)
            elif deform:
                rgba = deforming.render_deformation(job, background, renderer)
            else:
                rgba = resizing.render_resize(job, renderer)
        if cancel.is_set():
            return
        yield "Writing…"
        keep_alpha = deforming.output_has_alpha(job, background) if deform else job.has_alpha
        try:
            if layered:
                write_openraster_to(out.tmp, layers, rgba)
            else:
                encode_image(out.tmp, fmt, rgba, keep_alpha)
        except OSError as exc:
            raise write_error(path, exc) from None
        if not cancel.is_set():
            out.commit()
    finally:
        out.discard()


def export_picture(window, path: str | Path, job, background: str, parent=None) -> str | None:
    """Export a picture (:func:`write_picture`) in a worker thread with a progress dialog
    that can cancel. Returns None on success, else what went wrong (or "cancelled");
    nothing is left under ``path`` unless it succeeded."""
    path_text = str(path)
    cancel = threading.Event()
    progress = QProgressDialog("Exporting…", "Cancel", 0, 0, parent)
    progress.setWindowTitle("Export image")
    progress.setWindowModality(Qt.WindowModal)
    progress.setAutoReset(False)
    worker = create_worker(write_picture, path_text, job, background, cancel,
                           _start_thread=False, _ignore_errors=True)
    outcome: dict = {}

    def end(error: str | None) -> None:
        """The first call says how the export ended."""
        if not outcome:
            outcome["error"] = error
        if error is not None:
            cancel.set()  # the thread stops at its next step and keeps nothing
        progress.done(0)

    def step(text: str) -> None:
        progress.setLabelText(text)
        if progress.wasCanceled():  # cancel() says so here, not by the canceled signal
            end("cancelled")
    worker.yielded.connect(step)
    _run(window, worker, progress, end)
    return outcome.get("error")


def _run(window, worker, progress, end) -> None:
    """Start ``worker`` under the modal ``progress`` dialog until ``end`` closes it: an
    error, the worker's end or Cancel each call ``end`` with what happened."""
    worker.errored.connect(lambda exc: end(first_line(exc)))
    worker.finished.connect(lambda: end(None))
    progress.canceled.connect(lambda: end("cancelled"))
    window.keep_job(worker)
    worker.start()
    progress.exec()


def solve_animation(problem: SceneProblem, anim: Animation
                    ) -> Iterator[tuple[Prepared, object]]:
    """Solve every frame of ``anim`` in order, each from its own targets; yields the
    prepared scene and each frame's result (run as a superqt generator worker)."""
    prepared = prepare(problem)
    for res in solve_frames(prepared.solve, anim.request, range(anim.frames)):
        yield prepared, res


class AnimationStop:
    """How a picture animation's thread and the dialog over it part: ``cancel`` (set by
    the dialog), ``committed`` and ``ended`` (set by the thread)."""

    def __init__(self) -> None:
        self.cancel, self.ended, self.committed = threading.Event(), threading.Event(), False


def draw_animation(problem: SceneProblem, project: Project, anim: Animation,
                   writer: FrameWriter, background: str, canvas: str, stop: AnimationStop
                   ) -> Iterator[int]:
    """Prepare ``problem``, then solve, draw and write every frame of ``anim`` as ``ebd
    animate`` does, on the ``canvas`` "image" or "fit" (every frame solved first, then the
    canvas grown to hold them all), headless in this worker thread; yields the count of
    steps done (a frame solved for a fit canvas, a frame drawn). ``writer`` is committed
    at the end unless ``stop`` is cancelled, else aborted; ``stop.ended`` is set once the
    thread lets it go."""
    try:
        if stop.cancel.is_set():  # cancelled before the pool started the thread
            return
        job = deforming.DeformJob(project, prepare(problem))
        solved = None
        count = 0
        if canvas == "fit":
            solved = []
            for res in frames_solved(job, anim):
                if stop.cancel.is_set():
                    return
                solved.append(res)
                count += 1
                yield count
            h, w = job.image.shape[:2]
            job.canvas = deforming.fit_canvas((w, h), [r.vertices for r in solved])
            check_export_memory(writer.kind, job.frame.size, anim.frames)
        with own_renderer(private=True) as renderer:
            render = frame_renderer(job, None, background, renderer)
            for res in frames_solved(job, anim) if solved is None else solved:
                if stop.cancel.is_set():
                    return
                writer.add(render(res.vertices))
                count += 1
                yield count
        if not stop.cancel.is_set():
            writer.commit()
            stop.committed = True
    finally:
        if not stop.committed:
            writer.abort()
        stop.ended.set()


#: An animation export's notes: a glTF or Spine export that holds a still; a GIF or MP4
#: whose frames' transparent parts were laid over white.
STILL = "the animation does not move"
FLATTENED = "it has no transparency: its transparent parts are white (PNG frames keep them)"


def export_animation(window, path: str | Path, anim: Animation, problem: SceneProblem,
                     canvas: str = "auto", parent=None) -> tuple[str | None, str | None]:
    """Export ``anim``: a GIF, an MP4, PNG frames (a folder), glTF or Spine (a morph
    target or deform key per frame, :mod:`ebd.exports.mesh`; a still as its one pose) or
    the mesh animation (.json). Pictures are drawn as ``ebd animate`` draws them (PNG
    frames over transparency, the others over the inpainted original), on the ``canvas``
    "image", "fit" or "auto" (as the command line: :func:`ebd.jobs.deforming.default_canvas`),
    and go to their file as they are drawn; a mesh export keeps every frame's vertices,
    which it needs.

    Shows a progress dialog that can cancel. Returns None on success, else what went
    wrong (or "cancelled"), and a note on what was written (:data:`STILL`, a size
    made even, :data:`FLATTENED`, or None); nothing is left under ``path`` unless it succeeded.
    """
    path_text = str(path)
    writer = None
    try:
        kind = output_kind(path_text, (MESH, MESH_JSON, GIF, MP4, FRAMES))
        mesh_kind = mesh_export_kind(path_text) if kind == MESH else None
        if kind in (MESH, MESH_JSON):
            plan = check_export_paths(window.doc, path_text, parent)
        else:
            writer = FrameWriter(path_text, anim.fps)
            plan = check_export_paths(window.doc, path_text, parent, writer.kind == "png")
            check_export_memory(writer.kind, window.doc.size, anim.frames)
    except UserError as exc:
        if writer is not None:
            writer.abort()
        return str(exc), False
    if writer is not None:
        error = _export_frames(window, writer, anim, problem, canvas, parent)
        if error is None:
            plan.remember()
        notes = [n for n in (writer.padded, FLATTENED if writer.flattened else None) if n]
        return error, "; ".join(notes) or None
    error, still = _export_mesh_animation(window, path_text, mesh_kind, anim, problem, plan,
                                          canvas == "fit", parent)
    return error, STILL if still else None


def _export_frames(window, writer: FrameWriter, anim: Animation, problem: SceneProblem,
                   canvas: str, parent) -> str | None:
    """Draw and write a picture animation (:func:`draw_animation`) under a progress
    dialog; None on success, else what went wrong (or "cancelled")."""
    background = "transparent" if writer.kind == "png" else "original"
    if canvas == "auto":
        canvas = deforming.default_canvas(background, problem)
    steps = anim.frames * (2 if canvas == "fit" else 1)
    stop = AnimationStop()
    progress = QProgressDialog("Exporting the animation…", "Cancel", 0, steps, parent)
    progress.setWindowTitle("Export animation")
    progress.setAutoReset(False)  # the export ends when the worker does
    worker = create_worker(draw_animation, problem, window.doc.to_project(), anim, writer,
                           background, canvas, stop, _start_thread=False, _ignore_errors=True)
    outcome: dict = {}

    def on_step(count: int) -> None:
        progress.setValue(count)
        if progress.wasCanceled():  # cancel() says so here, not by the canceled signal
            end("cancelled")

    def end(error: str | None) -> None:
        if not outcome:  # closing the finished dialog also says "canceled"
            outcome["error"] = "cancelled" if error is None and progress.wasCanceled() else error
        if outcome["error"] is not None:
            stop.cancel.set()
        progress.done(0)

    worker.yielded.connect(on_step)
    _run(window, worker, progress, end)
    stop.ended.wait()  # the thread stops at its next frame and leaves nothing
    if stop.committed:
        return None
    return outcome.get("error") or "the animation was not written"


def _export_mesh_animation(window, path_text: str, mesh_kind: str | None, anim: Animation,
                           problem: SceneProblem, plan: OutputPlan, fit: bool, parent
                           ) -> tuple[str | None, bool]:
    """Solve every frame in a worker thread and write the mesh: glTF or Spine
    (``mesh_kind``; with ``fit``, placed on the canvas grown to hold every frame), else the
    mesh animation document; as :func:`export_animation`."""
    size = window.doc.size
    progress = QProgressDialog("Exporting the animation…", "Cancel", 0, anim.frames, parent)
    progress.setWindowTitle("Export animation")
    progress.setAutoReset(False)  # the export ends when the worker does
    worker = create_worker(solve_animation, problem, anim, _start_thread=False,
                           _ignore_errors=True)
    vertices, scenes, outcome, done = [], [], {}, FramesDone()
    documents: list[MeshAnimationWriter] = []

    def on_frame(item) -> None:
        if outcome:
            return
        prepared, res = item
        try:
            if not scenes:
                start(prepared)
            if mesh_kind is not None:
                vertices.append(res.vertices)
            else:
                documents[0].add(res)
        except Exception as exc:  # a write error ends the export
            end(str(exc))
            return
        scenes[:] = [prepared]
        done.add(res)
        progress.setValue(done.count)
        if progress.wasCanceled():  # cancel() says so here, not by the canceled signal
            end("cancelled")

    def start(prepared: Prepared) -> None:
        """Check a mesh export's size and memory, or start the mesh animation's file."""
        points = len(prepared.mesh.points)
        if mesh_kind is not None:
            check_export_size(mesh_kind, anim.frames, points)
            check_export_memory(mesh_kind, size, anim.frames,
                                held_bytes(mesh_kind, anim.frames, points))
        else:
            job = SimpleNamespace(image=window.doc.image, mesh=prepared.mesh, prepared=prepared)
            documents.append(MeshAnimationWriter(path_text, job, anim))

    def end(error: str | None) -> None:
        """The first call says how the export ended (a Cancel pressed before the worker's
        end is a cancel); it stops the worker and the dialog."""
        if not outcome:  # closing the finished dialog also says "canceled"
            outcome["error"] = "cancelled" if error is None and progress.wasCanceled() else error
        worker.quit()
        progress.done(0)

    worker.yielded.connect(on_frame)
    _run(window, worker, progress, end)
    error = outcome.get("error")
    if error is None and done.count != anim.frames:
        error = f"only {done.count} of {anim.frames} frames were solved"
    if error is not None:
        for out in documents:
            out.abort()
        return error, False
    still = False
    try:
        if mesh_kind is not None:
            h, w = window.doc.image.shape[:2]
            frame = deforming.fit_canvas((w, h), vertices, "fit" if fit else "image")
            still = save_mesh_export(path_text, scenes[0], window.doc.image, vertices, anim,
                                     frame)
        else:
            documents[0].commit()
    except (UserError, OSError) as exc:
        return str(exc), False
    plan.remember()
    return None, still
