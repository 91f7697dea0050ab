"""Exporting the timeline: frames solved in a thread, drawn by the canvas, written atomically."""
from __future__ import annotations

import threading
from pathlib import Path
from types import SimpleNamespace

from PySide6.QtCore import QEventLoop, QObject, QThread, Signal
from PySide6.QtWidgets import QProgressDialog

from solver.animation import solve_frames

from ..animation import Animation, FrameWriter, mesh_animation_document
from ..errors import UserError
from ..files import check_writable, save_json
from ..model import DeformProblem, prepare
from .worker import first_line


class _Signals(QObject):
    frame = Signal(object)
    failed = Signal(str)
    done = Signal()


class FrameSolver(QThread):
    """Solves every frame of an animation in order, each from its own targets."""

    def __init__(self, problem: DeformProblem, anim: Animation):
        super().__init__()
        self.problem, self.anim = problem, anim
        self.signals = _Signals()
        self._cancel = threading.Event()
        self.mesh = None

    def cancel(self) -> None:
        self._cancel.set()

    def run(self) -> None:  # noqa: D401 - QThread API
        try:
            prepared = prepare(self.problem)
            self.mesh = prepared.mesh
            for res in solve_frames(prepared.solver.solve, self.anim.keyframes,
                                    range(self.anim.frames),
                                    self.anim.interpolation):
                if self._cancel.is_set():
                    return
                self.signals.frame.emit(res)
            self.signals.done.emit()
        except Exception as exc:  # reported to the user, the editor keeps running
            self.signals.failed.emit(first_line(exc))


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
    solver = FrameSolver(problem, anim)
    progress = QProgressDialog("Exporting the animation…", "Cancel", 0, anim.frames, parent)
    progress.setMinimumDuration(0)
    progress.setWindowTitle("Export animation")
    results, outcome = [], {}
    loop = QEventLoop()

    def on_frame(res) -> None:
        if outcome:
            return
        try:
            if writer is not None:
                writer.add(canvas.render_offscreen(size, background, vertices=res.vertices))
        except Exception as exc:  # a render or write error ends the export
            outcome["error"] = str(exc)
            loop.quit()
            return
        results.append(res)
        progress.setValue(len(results))
        if progress.wasCanceled():
            on_cancel()

    def on_done() -> None:
        if not outcome:
            outcome["done"] = True
        loop.quit()

    def on_failed(message: str) -> None:
        if not outcome:
            outcome["error"] = message
        loop.quit()

    def on_cancel() -> None:
        if not outcome:  # closing the finished dialog also says "canceled"
            outcome["error"] = "cancelled"
        loop.quit()

    solver.signals.frame.connect(on_frame)
    solver.signals.done.connect(on_done)
    solver.signals.failed.connect(on_failed)
    progress.canceled.connect(on_cancel)
    solver.start()
    loop.exec()
    solver.cancel()
    solver.wait()
    progress.canceled.disconnect(on_cancel)
    progress.close()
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
            job = SimpleNamespace(image=window.doc.image, mesh=solver.mesh)
            save_json(path_text, mesh_animation_document(job, anim, results))
    except (UserError, OSError) as exc:
        return str(exc)
    return None
