"""Exporting the timeline: frames solved in a superqt worker thread, drawn by the canvas,
written atomically."""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

from PySide6.QtWidgets import QProgressDialog
from superqt.utils import create_worker

from ebd.solver.animation import solve_frames
from ebd.solver.trimesh import TriMesh

from ..animation import Animation, FrameWriter, mesh_animation_document
from ..errors import UserError
from ..files import check_writable, save_json
from ..model import DeformProblem, prepare
from .worker import first_line


def solve_animation(problem: DeformProblem, anim: Animation
                    ) -> Iterator[tuple[TriMesh, object]]:
    """Solve every frame of ``anim`` in order, each from its own targets; yields the
    mesh with each frame's result (run as a superqt generator worker)."""
    prepared = prepare(problem)
    for res in solve_frames(prepared.solver.solve, anim.keyframes, range(anim.frames),
                            anim.interpolation):
        yield prepared.mesh, res


def export_animation(window, path: str | Path, anim: Animation, problem: DeformProblem,
                     parent=None) -> str | None:
    """Export ``anim``: a GIF, an MP4, PNG frames (a folder) or the mesh animation (.json).

    Shows a progress dialog that can cancel. Returns None on success, else what
    went wrong (or "cancelled"); nothing is left under ``path`` unless it succeeded.
    """
    path_text = str(path)
    as_mesh = path_text.lower().endswith(".json")
    try:
        if as_mesh:
            check_writable(path_text)
            writer = None
        else:
            writer = FrameWriter(path_text, anim.fps)
    except UserError as exc:
        return str(exc)
    canvas = window.canvas
    size = window.doc.size
    # frames move the object, so they go over the inpainted original (PNG frames keep alpha)
    background = None if (writer is None or writer.kind == "png") else window.mesh.background
    progress = QProgressDialog("Exporting the animation…", "Cancel", 0, anim.frames, parent)
    progress.setWindowTitle("Export animation")
    progress.setAutoReset(False)  # the export ends when the worker does
    worker = create_worker(solve_animation, problem, anim, _start_thread=False,
                           _ignore_errors=True)
    results, meshes, outcome = [], [], {}

    def on_frame(item) -> None:
        if outcome:
            return
        mesh, res = item
        try:
            if writer is not None:
                writer.add(canvas.render_offscreen(size, background, vertices=res.vertices))
        except Exception as exc:  # a render or write error ends the export
            end(str(exc))
            return
        meshes[:] = [mesh]
        results.append(res)
        progress.setValue(len(results))
        if progress.wasCanceled():  # cancel() says so here, not by the canceled signal
            end("cancelled")

    def end(error: str | None) -> None:
        """The first call says how the export ended; it stops the worker and the dialog."""
        if not outcome:  # closing the finished dialog also says "canceled"
            outcome["error"] = error
        worker.quit()
        progress.done(0)

    worker.yielded.connect(on_frame)
    worker.errored.connect(lambda exc: end(first_line(exc)))
    worker.finished.connect(lambda: end(None))
    progress.canceled.connect(lambda: end("cancelled"))
    window.keep_job(worker)
    worker.start()
    progress.exec()
    error = outcome.get("error")
    if error is None and len(results) != anim.frames:
        error = f"only {len(results)} of {anim.frames} frames were solved"
    if error is not None:
        if writer is not None:
            writer.abort()
        return error
    try:
        if writer is not None:
            writer.commit()
        else:
            job = SimpleNamespace(image=window.doc.image, mesh=meshes[0])
            save_json(path_text, mesh_animation_document(job, anim, results))
    except (UserError, OSError) as exc:
        return str(exc)
    return None
