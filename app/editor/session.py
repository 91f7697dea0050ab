"""The solver session: what the editor posts to its solver thread, and which of the
thread's results are current.

It is the one keeper of the setup's generation and the request's sequence number that
the worker hands back, and the one place that drops stale results (of an older setup,
or arriving after the window closed). Current results go onto the canvas, which owns
the mesh on screen.
"""
from __future__ import annotations

import functools
import time
from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QEventLoop, QObject, Signal
from superqt.utils import WorkerBase, create_worker

from ebd.editor.canvas import Canvas
from ebd.editor.document import Document
from ebd.editor.worker import Frame, MeshReady, SolverWorker
from ebd.model.display import downscale, vacated_proxy
from ebd.model.fill import inpaint_vacated
from ebd.model.problems import DeformProblem, ResizeProblem, SceneProblem


def _same_fill(a: tuple | None, b: tuple | None) -> bool:
    """Whether two (proxy, what is filled) pairs are one fill (the proxy by identity)."""
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]


class SolverSession(QObject):
    """Posts the document's problem and requests to a :class:`SolverWorker` and shows its
    current results on the canvas."""

    #: a new mesh is being made (True: there is a shape to mesh; False: none to show)
    precomputing = Signal(bool)
    #: the current setup's mesh is on the canvas
    mesh_shown = Signal(object)
    #: a current frame is on the canvas
    frame_shown = Signal(object)
    #: keyframe poses of the current mesh arrived (in :attr:`poses`)
    poses_ready = Signal()

    def __init__(self, doc: Document, canvas: Canvas, keep_job: Callable[[WorkerBase], None],
                 parent: QObject | None = None):
        super().__init__(parent)
        self.doc, self.canvas, self._keep_job = doc, canvas, keep_job
        self.worker = SolverWorker()
        self.worker.signals.mesh_ready.connect(self._mesh_ready)
        self.worker.signals.frame.connect(self._frame)
        self.worker.signals.poses.connect(self._poses_ready)
        canvas.frameSwapped.connect(lambda: self.worker.frame_shown(self.canvas.shown_seq))
        self.worker.start()
        self.generation = 0  # of the last setup posted
        #: the first setup since which poses (targets and angles, as playback and the onion
        #: skin ask for them) are the same: a pin only turned to another angle keeps it
        self.poses_generation = 0
        self._poses_key = None
        self.posted_seq = 0  # of the last request posted in it
        self.last_frame: Frame | None = None
        self.poses: dict = {}  # pose key (keyframes.py, playback.py) -> vertices, this mesh
        self.closed = False
        self._posted_key = None
        self._posted_value = None
        #: the last fill of the vacated areas on the proxy: (proxy, what it filled, the fill);
        #: the (proxy, what) the shown mesh wants, and the one a job fills now
        self._vacated: tuple = (None, None, None)
        self._vacated_wanted: tuple | None = None
        self._vacated_pending: tuple | None = None

    @property
    def mesh(self) -> MeshReady | None:
        """The current mesh (the canvas's, which owns it)."""
        return None if self.closed else self.canvas.mesh

    def image_changed(self) -> None:
        """Forget what was posted for the previous image."""
        self._posted_key = None
        self._vacated, self._vacated_wanted, self._vacated_pending = (None, None, None), None, None

    def close(self) -> None:
        """Stop the thread and drop the mesh (and with it the factorisations)."""
        self.worker.stop()
        self.canvas.set_mesh(None)
        self.closed = True  # jobs still waiting for a thread return at once

    # --- posting --------------------------------------------------------------------
    def sync(self) -> bool:
        """Post what changed to the solver thread: a precompute, or only new targets.
        True when new targets went to a solver that has its mesh: a frame follows."""
        doc, s = self.doc, self.doc.state
        if doc.image is None:
            return False
        if doc.mode == "deform":
            pins = [o.pins() for o in s.objects]  # (depths, angles) of each object
            # which handles are pinned, not at what angle: poses carry their angles
            poses_key = ("deform", id(doc.image), s.mesh_key(),
                         tuple((tuple(o.rest), tuple(depths), tuple(a is None for a in angles))
                               for o, (depths, angles) in zip(s.objects, pins)), s.fill)
            key = poses_key + (tuple(tuple(angles) for _, angles in pins),)
        else:
            # the grid depends on the cell alone: a brush stroke keeps the picture shown
            key = poses_key = ("resize", id(doc.image), s.cell, s.grid_key())
        value = self.request_value()
        if key != self._posted_key:
            # new handles on the same mesh: it stays on screen, and the solver attaches them
            # without a new mesh or factorisation (model.prepare)
            same_mesh = self._posted_key is not None and key[:3] == self._posted_key[:3]
            self._posted_key, self._posted_value = key, value
            if not same_mesh:
                self.last_frame = None
                self.canvas.set_mesh(None)
            if doc.mode == "deform":
                problem = self.deform_problem()
                request = value
            else:
                problem = ResizeProblem(doc.image, s.protect, s.cell, s.gamma,
                                        method=s.resize_method, keep=s.keep, amount=s.amount)
                request = tuple(s.out_size)
            self.generation = self.worker.post_setup(problem, request)
            if poses_key != self._poses_key:
                self._poses_key, self.poses_generation = poses_key, self.generation
            self.posted_seq = 0
            if not same_mesh:  # the old mesh's figures go (no figures without a shape)
                self.precomputing.emit(problem.ready)
        elif not np.array_equal(value, self._posted_value):
            self.post_targets(value)
            return self.mesh is not None
        return False

    def request_value(self) -> np.ndarray | tuple[int, int]:
        """What a solve is asked for beyond the precompute: the scene's handle targets
        (H, 2), or the output size (W, H)."""
        s = self.doc.state
        if self.doc.mode == "deform":
            return s.scene_targets()
        return tuple(s.out_size)

    def deform_problem(self) -> SceneProblem:
        """The deformation problem of the current state: its objects with a closed
        contour (none to mesh while the first contour is open)."""
        s = self.doc.state
        ready = s.ready_objects()
        problems = tuple(DeformProblem.from_object(s.objects[i].to_object(), s, self.doc.image,
                                                   s.deform_method)
                         for i in ready)
        return SceneProblem(problems or (DeformProblem(self.doc.image, [], []),),
                            self.doc.backdrop, tuple(ready))

    def post_targets(self, value: np.ndarray | tuple[int, int] | None = None) -> None:
        """Send the current handle targets (or output size; ``value``, when the caller has
        it already) to the solver thread."""
        if self.mesh is None:  # sent once the precompute is done (_mesh_ready)
            return
        self._posted_value = self.request_value() if value is None else value
        self.posted_seq = self.worker.post_target(self._posted_value)

    def post_poses(self, missing: dict) -> None:
        """Ask for the poses of keyframes (key -> targets) on the current mesh."""
        self.worker.post_poses(missing)

    # --- results --------------------------------------------------------------------
    def settled(self) -> bool:
        """Whether the picture shown is the settled one of the last request (of this
        setup: a new setup on the same mesh keeps the old frame on screen)."""
        f = self.last_frame
        return (f is not None and f.converged and f.generation == self.generation
                and f.seq == self.posted_seq)

    def wait_converged(self, timeout_s: float = 30.0, background: bool = False) -> bool:
        """Let the solver finish (events keep flowing); true once a final frame is shown
        (with ``background``, over the display's fill of the vacated areas, made after it)."""
        loop_until = time.perf_counter() + timeout_s
        while time.perf_counter() < loop_until:
            if self.settled() and not (background and self._vacated_pending is not None):
                return True
            QEventLoop().processEvents(QEventLoop.AllEvents, 20)
            time.sleep(0.002)
        return False

    def _mesh_ready(self, ready: MeshReady) -> None:
        if self.closed or ready.generation != self.generation:
            return
        self.canvas.set_mesh(ready, keep_shown=ready.kind == "quad")
        self.canvas.set_vacated(None)
        if ready.kind == "triangle":
            self._inpaint_proxy(ready)
        # targets that changed while the precompute ran
        value = self.request_value()
        if not np.array_equal(self._posted_value, value):
            self.post_targets(value)
        self.poses = {}
        self.mesh_shown.emit(ready)

    def _frame(self, frame: Frame) -> None:
        stale = self.closed or frame.generation != self.generation or self.mesh is None
        if stale or not self.canvas.isExposed():
            self.worker.frame_shown(frame.seq)  # nothing to draw: the solver need not wait
        if stale:
            return
        self.last_frame = frame
        shown_size = self.canvas.output_size
        self.canvas.set_vertices(frame.vertices, frame.seq, frame.flipped, frame.output_size,
                                 settled=frame.converged)
        if self.doc.mode == "deform":
            self._show_vacated(frame.vertices)
        elif frame.output_size != shown_size:
            self.canvas.fit()  # a new output size: the view fits it
        self.frame_shown.emit(frame)

    def show_pose(self, vertices: np.ndarray) -> None:
        """Show a deformation's vertices solved apart from the current request (a settled
        frame that playback kept) on the current mesh."""
        if self.closed or self.mesh is None:
            return
        self.canvas.set_vertices(vertices, self.canvas.shown_seq)
        self._show_vacated(vertices)

    def _show_vacated(self, vertices: np.ndarray) -> None:
        """The fill of the vacated areas under the mesh once the object moves (or the
        backdrop of layered input)."""
        moved = np.abs(vertices - self.mesh.rest).max(initial=0.0) > 0.5
        self.canvas.show_vacated(moved or self.doc.backdrop is not None)

    def _poses_ready(self, generation: int, poses: dict) -> None:
        if not self.closed and generation == self.generation:
            self.poses.update(poses)
            self.poses_ready.emit()

    def _inpaint_proxy(self, ready: MeshReady) -> None:
        """Fill the object's area on the canvas's proxy in a worker thread: the display's
        background once the object moves (the export inpaints the full image); for
        layered input the backdrop instead, shown at once."""
        if self.doc.backdrop is not None:
            self.canvas.set_vacated(downscale(self.doc.backdrop, self.canvas.proxy_scale))
            self.canvas.show_vacated(True)
            return
        regions = [r.scaled(self.canvas.proxy_factors()) for r in ready.prepared.regions]
        fill, proxy = ready.prepared.problem.fill, self.canvas.proxy
        key = (fill, tuple((np.asarray(r.contour).tobytes(),
                            tuple(np.asarray(h).tobytes() for h in r.holes)) for r in regions))
        self._vacated_wanted = (proxy, key)
        last_proxy, last_key, last_fill = self._vacated
        if last_proxy is proxy and last_key == key:  # the same areas (new handles, say)
            self.canvas.set_vacated(last_fill)
            return
        if _same_fill(self._vacated_pending, self._vacated_wanted):
            return  # that fill runs already (a new density of the same contour, say)
        self._vacated_pending = self._vacated_wanted

        def wanted() -> bool:
            return not self.closed and _same_fill(self._vacated_wanted, (proxy, key))

        def run() -> np.ndarray | None:
            if not wanted():
                return None  # superseded while it waited for a thread
            return vacated_proxy(proxy, regions, functools.partial(inpaint_vacated, fill=fill))
        worker = create_worker(run, _start_thread=False, _ignore_errors=True)

        def done(vacated: np.ndarray | None) -> None:
            if _same_fill(self._vacated_pending, (proxy, key)):
                self._vacated_pending = None
            if vacated is None or self.closed:
                return
            self._vacated = (proxy, key, vacated)
            if wanted() and self.mesh is not None:
                self.canvas.set_vacated(vacated)
        worker.returned.connect(done)
        self._keep_job(worker)
        worker.start()
