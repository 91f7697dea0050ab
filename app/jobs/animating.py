"""Animating a project: every frame solved from its own targets, drawn, and handed to a
frame writer; the mesh animation document.
"""
from __future__ import annotations

import contextlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ebd.errors import UserError
from ebd.exports.frames import FrameWriter
from ebd.io.files import AtomicFile, write_error
from ebd.jobs.frame_workers import FrameWorkers, worker_count
from ebd.project.timeline import Animation
from ebd.solver.animation import FrameResult, solve_frames
from ebd.solver.deform import HandleConflict


def frame_renderer(job, size: tuple[int, int] | None, background: str, renderer=None):
    """A function drawing a job's mesh at given vertices: over transparency or over the
    inpainted original, on the job's canvas (:attr:`ebd.deforming.DeformJob.frame`) scaled
    by ``size`` (default: the image's; the canvas at the image's scale), with ``renderer``
    (default: a headless one)."""
    from ebd.render.platform import headless_renderer

    h, w = job.image.shape[:2]
    frame = job.frame
    zoom = 1.0 if size is None else size[0] / w
    out_size = size if frame.size == (w, h) and size else tuple(
        math.ceil(v * zoom) for v in frame.size)
    offset = tuple(round(v * zoom) for v in frame.offset)
    renderer = renderer or headless_renderer()
    renderer.set_image(job.image)
    renderer.set_mesh(job.mesh.points, job.prepared.drawn_triangles)
    bg = job.prepared.background if background == "original" else None

    def render(vertices: np.ndarray) -> np.ndarray:
        renderer.update_positions(vertices)
        return renderer.render(out_size, background=bg, samples=4, zoom=zoom, offset=offset)
    return render


def start_workers(job, anim: Animation) -> FrameWorkers | contextlib.nullcontext:
    """Worker processes started now to solve ``anim``'s frames of ``job`` (their
    :func:`worker_count`), or, where solving here is faster, a context holding None; for a
    ``with`` block around :func:`frames_solved` and whatever is made meanwhile."""
    count = worker_count(anim.frames, len(job.mesh.points))
    if count:
        try:
            workers = FrameWorkers(job.prepared.solver, count)
        except (OSError, MemoryError):  # no Python to start, or no memory: solved here
            return contextlib.nullcontext()
        # solved while the renderer is made
        workers.begin(anim.request, range(anim.frames))
        return workers
    return contextlib.nullcontext()


def frames_solved(job, anim: Animation,
                  progress: Callable[[int, int, object], bool] | None = None,
                  workers: FrameWorkers | None = None) -> Iterator[FrameResult]:
    """Solve every frame, each from its own targets, in order: here, or ahead on
    ``workers`` (:func:`start_workers`), which give the same frames to the bit.

    ``progress(done, total, frame_result)`` is called after each frame has been
    used; when it returns False, KeyboardInterrupt is raised.
    """
    frames = range(anim.frames)
    results = (solve_frames(job.prepared.solve, anim.request, frames) if workers is None
               else workers.solve_frames(anim.request, frames))
    done = 0
    while True:
        try:
            res = next(results)  # to the end: the workers' run ends there, not on a close
        except StopIteration:
            return
        except HandleConflict as exc:  # from a worker: worded as a solve here words it
            raise UserError(f"frame {done}: {job.prepared.refusal(exc)}") from None
        except UserError as exc:  # a frame's handles that cannot be solved: name the frame
            raise UserError(f"frame {done}: {exc}") from None
        done += 1
        yield res
        if progress is not None and progress(done, anim.frames, res) is False:
            raise KeyboardInterrupt


@dataclass
class FramesDone:
    """What an export keeps of its solved frames: their count and iterations."""

    count: int = 0
    iterations: int = 0
    most: int = 0
    #: Frames where no fold-free map reaches the handles, and the most triangles folded.
    folding: int = 0
    most_folded: int = 0

    def add(self, res: FrameResult) -> None:
        self.count += 1
        self.iterations += res.iterations
        self.most = max(self.most, res.iterations)
        if res.fold_free is False:
            self.folding += 1
            self.most_folded = max(self.most_folded, res.flipped)


class MeshAnimationWriter:
    """The mesh animation document (the rest mesh, texture coordinates and every frame's
    vertices, for game pipelines) written to ``path`` a frame at a time, as
    :func:`ebd.files.save_json` writes the whole: nothing but the frame coming in is held.
    Replaces ``path`` atomically on :meth:`commit`; :meth:`abort` leaves nothing."""

    def __init__(self, path: str | Path, job, anim: Animation):
        h, w = job.image.shape[:2]
        rest = job.mesh.points
        frame = getattr(job, "frame", None)  # the output's canvas (none: the image's)
        from ebd.jobs.deforming import MESH_VERSION, object_documents

        head = json.dumps({
            "version": MESH_VERSION,
            "kind": "triangle-animation",
            "image_size": [w, h],
            "output_size": list(frame.size) if frame is not None else [w, h],
            "canvas_offset": list(frame.offset) if frame is not None else [0, 0],
            "fps": anim.fps,
            "rest": rest.tolist(),
            "uv": (rest / np.array([w, h])).tolist(),
            "faces": job.mesh.triangles.tolist(),
            "handles": job.mesh.handles.tolist(),
            "draw_order": job.prepared.draw_order.tolist(),
            "objects": object_documents(job.prepared),
            **anim.rig_document(),  # the bones and their angles at every frame, if any
            "frames": [],
        }, indent=1, allow_nan=False)
        self._file = AtomicFile(path)
        self._out = None
        self.count = 0
        try:
            self._out = open(self._file.tmp, "w", encoding="utf-8")  # noqa: SIM115
            self._out.write(head[:-len("]\n}")])  # the frames follow
        except OSError as exc:
            self.abort()
            raise write_error(self._file.path, exc) from None

    def add(self, res: FrameResult) -> None:
        """Append one frame's vertices."""
        text = json.dumps({"frame": res.frame, "vertices": np.round(res.vertices, 4).tolist(),
                           "iterations": res.iterations}, indent=1, allow_nan=False)
        try:
            self._out.write(("\n" if self.count == 0 else ",\n")
                            + "\n".join("  " + line for line in text.splitlines()))
        except OSError as exc:
            self.abort()
            raise write_error(self._file.path, exc) from None
        self.count += 1

    def commit(self) -> None:
        """End the document and move it to its path."""
        try:
            self._out.write("\n ]\n}\n" if self.count else "]\n}\n")
            self._out.close()
        except OSError as exc:
            self.abort()
            raise write_error(self._file.path, exc) from None
        self._file.commit()

    def abort(self) -> None:
        """Drop the document."""
        if self._out is not None:
            with contextlib.suppress(OSError):
                self._out.close()
        self._file.discard()


def write_frames(job, anim: Animation, writer: FrameWriter,
                 render: Callable[[np.ndarray], np.ndarray],
                 progress: Callable[[int, int, object], bool] | None = None,
                 mesh: MeshAnimationWriter | None = None, solved=None,
                 workers: FrameWorkers | None = None) -> FramesDone:
    """Solve (:func:`frames_solved`, on ``workers`` if given; or take the results
    ``solved`` already, which a fit canvas needs first), render and write every frame
    (and its vertices to ``mesh``), each handed on as it comes; a cancel through
    ``progress`` aborts the export, which leaves nothing. Returns what was done."""
    done = FramesDone()
    try:
        for res in frames_solved(job, anim, progress, workers) if solved is None else solved:
            writer.add(render(res.vertices))
            if mesh is not None:
                mesh.add(res)
            done.add(res)
        writer.commit()
        if mesh is not None:
            mesh.commit()
    except BaseException:
        writer.abort()
        if mesh is not None:
            mesh.abort()
        raise
    return done
