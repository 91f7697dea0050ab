"""The editor's main window: menus, tools, panels, the solver thread and files."""
from __future__ import annotations

import functools
import time
from pathlib import Path

import numpy as np
import pyqtgraph as pg
import shiboken6
from pyqtgraph.util.garbage_collector import GarbageCollector
from PySide6.QtCore import QEventLoop, QPoint, Qt, QThreadPool, QTimer
from PySide6.QtGui import QAction, QActionGroup, QColor, QKeySequence, QPainter
from PySide6.QtWidgets import (
    QColorDialog,
    QDockWidget,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMessageBox,
    QProgressBar,
    QProgressDialog,
    QPushButton,
    QStackedWidget,
    QWidget,
)
from superqt.utils import WorkerBase, create_worker, qthrottled

from ebd.editor import recovery
from ebd.editor.canvas import Canvas
from ebd.editor.compare_view import run_comparison
from ebd.editor.document import Document
from ebd.editor.exporter import (
    check_export_paths,
    export_animation,
    export_picture,
    picture_job,
)
from ebd.editor.layers import LayerDialog
from ebd.editor.panel import NBSP, DeformPanel, ResizePanel
from ebd.editor.settings import (
    recent_files,
    remember_backdrop,
    remember_recent,
    transparency_backdrop,
)
from ebd.editor.shortcuts import WindowShortcuts
from ebd.editor.timeline import TimelinePanel
from ebd.editor.tools import BrushTool, ContourTool, HandleTool, SelectTool, Tool
from ebd.editor.worker import Frame, MeshReady, SolverWorker, first_line
from ebd.errors import UserError
from ebd.exports.mesh.motion import mesh_export_kind
from ebd.exports.openraster import is_openraster
from ebd.io.files import check_writable, image_format
from ebd.jobs.deforming import default_canvas
from ebd.model.display import downscale, vacated_proxy
from ebd.model.fill import inpaint_vacated
from ebd.model.outline import alpha_channel, grabcut_outline, trace_alpha, trace_layer
from ebd.model.problems import DeformProblem, ResizeProblem, SceneProblem
from ebd.project.document import file_fingerprint, image_outside, load_project
from ebd.project.edits import EditError
from ebd.project.picking import rest_point, triangles_at
from ebd.resources import asset_path

IMAGE_FILTER = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.webp *.psd *.psb)"
PROJECT_FILTER = "Projects (*.ebd.json)"
SAMPLE = "rocket-bend.ebd.json"
PRECOMPUTING = "Precomputing…"
#: Outline colours of the keyframes before and after the current frame.
ONION_COLOURS = ((1.0, 0.4, 0.4, 0.55), (0.4, 1.0, 0.5, 0.55))
#: Parameters whose changes in a row merge into one undo step (a slider's drag).
MERGED_PARAMS = ("max_area", "lambda_s", "lambda_r", "out_size", "gamma", "cell", "fps",
                 "n_frames", "expansion")
#: What opening a file can raise for a bad file or name: a UserError, or what the system
#: and pathlib raise for names over the limit, with a NUL or a lone surrogate, and for
#: symlink loops (RuntimeError before Python 3.13).
OPEN_ERRORS = (UserError, OSError, ValueError, UnicodeError, RuntimeError)


def one_line(exc: BaseException) -> str:
    """An error's message as one line that can be shown and printed (a lone surrogate in a
    name escaped)."""
    return first_line(exc).encode("utf-8", "backslashreplace").decode("utf-8")


_collector: GarbageCollector | None = None


def collect_garbage_in_gui_thread() -> None:
    """Run Python's cycle collector only from the GUI thread's event loop.

    Left automatic, it runs in whichever thread happens to allocate: a solver thread
    could then free the last cycle holding a closed window's Qt objects, and a QObject
    destroyed there while the GUI thread deletes another deadlocks on Qt's connection
    lock and Python's GIL (seen as a rare hang in the tests).
    """
    global _collector
    if _collector is None:
        _collector = GarbageCollector(interval=1.0)


def _same_fill(a: tuple | None, b: tuple | None) -> bool:
    """Whether two (proxy, what is filled) pairs are one fill (the proxy by identity)."""
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]


class MainWindow(QMainWindow):
    """The editor."""

    def __init__(self):
        super().__init__()
        collect_garbage_in_gui_thread()
        self.setWindowTitle("EBD editor")
        self.resize(1280, 820)
        self.setAcceptDrops(True)
        self.doc = Document(self)
        self.canvas = Canvas(self)
        self.canvas.on_drop = self._dropped
        self.canvas.set_transparency(transparency_backdrop())
        self.canvas_box = QWidget.createWindowContainer(self.canvas, self)
        self.canvas_box.setMinimumSize(320, 240)
        self.canvas_box.setFocusPolicy(Qt.StrongFocus)
        self.setCentralWidget(self.canvas_box)
        self.worker = SolverWorker()
        self.worker.signals.mesh_ready.connect(self._mesh_ready)
        self.worker.signals.frame.connect(self._frame)
        self.worker.signals.failed.connect(self._solver_failed)
        self.canvas.frameSwapped.connect(lambda: self.worker.frame_shown(self.canvas.shown_seq))
        self.worker.start()
        self.generation = 0
        self.last_frame: Frame | None = None
        self.mesh: MeshReady | None = None
        self.posted_seq = 0
        # widgets outside the canvas cost a window composition each: a few updates a second
        self._throttled_status = qthrottled(self._solve_status, timeout=250, parent=self)
        self.current_frame = 0
        self._jobs: list[tuple[WorkerBase, list]] = []  # background jobs, with "ended" flags
        self._closed = False
        self.poses: dict = {}  # (frame, targets) -> deformed vertices on the current mesh
        self.worker.signals.poses.connect(self._poses_ready)
        self._posted_key = None
        self._posted_value = None
        #: the last fill of the vacated areas on the proxy: (proxy, what it filled, the fill);
        #: the (proxy, what) the shown mesh wants, and the one a job fills now
        self._vacated: tuple = (None, None, None)
        self._vacated_wanted: tuple | None = None
        self._vacated_pending: tuple | None = None
        self.tools = {"contour": ContourTool(self), "select": SelectTool(self),
                      "handles": HandleTool(self), "brush": BrushTool(self), "none": Tool(self)}
        self.outline_job: WorkerBase | None = None  # GrabCut or alpha tracing under way
        self._build_panels()
        self._build_actions()
        WindowShortcuts(self).watch(self)
        self._build_status()
        self.doc.state_changed.connect(self._state_changed)
        self.doc.image_changed.connect(self._image_changed)
        self.doc.undo_stack.cleanChanged.connect(self._update_title)
        self.doc.undo_stack.indexChanged.connect(self._update_title)
        #: where this window autosaves its document (None until the first autosave)
        self.recovery_slot: recovery.Slot | None = None
        self._autosaved_index = -1
        self.autosave_timer = QTimer(self)
        self.autosave_timer.setInterval(5000)
        self.autosave_timer.timeout.connect(self.autosave)
        self.autosave_timer.start()
        self._status_timer = QTimer(self)
        self._status_timer.setInterval(500)
        self._status_timer.timeout.connect(self._update_fps)
        self._status_timer.start()
        self.set_mode("deform")
        self._update_title()

    # --- construction -------------------------------------------------------------
    def _build_panels(self) -> None:
        self.deform_panel = DeformPanel()
        self._fill_tip = self.deform_panel.params.widget("fill").toolTip()
        self.resize_panel = ResizePanel(self.tools["brush"].radius)
        self.deform_panel.changed.connect(self._param_changed)
        self.resize_panel.changed.connect(self._param_changed)
        self.resize_panel.clear_protect.connect(self._clear_protect)
        self.resize_panel.brush_changed.connect(self._brush_radius)
        self.resize_panel.brush_setting.connect(
            lambda name, value: setattr(self.tools["brush"], name, value))
        self.resize_panel.protect_auto.connect(self.protect_automatically)
        self.panels = QStackedWidget()
        self.panels.addWidget(self.deform_panel)
        self.panels.addWidget(self.resize_panel)
        dock = QDockWidget("Parameters", self)
        dock.setObjectName("parameters")
        dock.setWidget(self.panels)
        self.addDockWidget(Qt.RightDockWidgetArea, dock)
        self.plot = pg.PlotWidget()
        self.plot.setLabel("bottom", "iteration")
        self.plot.setLabel("left", "energy")
        self.plot.setLogMode(y=True)
        self.plot.setMinimumHeight(120)
        self.curve = self.plot.plot([], [], pen=pg.mkPen((80, 180, 255), width=2), symbol="o",
                                    symbolSize=4)
        self.plot_dock = QDockWidget("Energy per iteration", self)
        self.plot_dock.setObjectName("energy")
        self.plot_dock.setWidget(self.plot)
        self.addDockWidget(Qt.RightDockWidgetArea, self.plot_dock)
        self.timeline = TimelinePanel()
        self.timeline_dock = QDockWidget("Timeline", self)
        self.timeline_dock.setObjectName("timeline")
        self.timeline_dock.setWidget(self.timeline)
        self.addDockWidget(Qt.BottomDockWidgetArea, self.timeline_dock)
        self.timeline.frame_changed.connect(self._scrub)
        self.timeline.set_key.connect(self.set_keyframe)
        self.timeline.delete_key.connect(lambda: self.delete_keyframe(self.current_frame))
        self.timeline.bar.key_deleted.connect(self.delete_keyframe)
        self.timeline.bar.key_moved.connect(self.move_keyframe)
        self.timeline.setting_changed.connect(self._param_changed)
        self.timeline.onion.toggled.connect(lambda _: self._update_onion(request=True))
        self.timeline.export.connect(self.export_animation_dialog)
        self.resizeDocks([dock], [340], Qt.Horizontal)
        self.resizeDocks([dock, self.plot_dock], [300, 380], Qt.Vertical)

    def _action(self, menu, text, slot, shortcut=None, checkable=False, tip=None) -> QAction:
        act = QAction(text, self)
        if shortcut is not None:
            keys = shortcut if isinstance(shortcut, list) else [shortcut]
            act.setShortcuts([QKeySequence(k) for k in keys])
        act.setCheckable(checkable)
        if tip:
            act.setStatusTip(tip)
        act.triggered.connect(slot)
        menu.addAction(act)
        return act

    def _build_actions(self) -> None:
        bar = self.menuBar()
        f = bar.addMenu("&File")
        self._action(f, "&Open…", self.open_dialog, QKeySequence.Open)
        self.recent_menu = f.addMenu("Open &Recent")
        f.aboutToShow.connect(self._rebuild_recent)  # other editors add to it too
        self._action(f, "Open &Sample",
                     lambda: self.maybe_save() and self.open_path(asset_path(SAMPLE)))
        f.addSeparator()
        self._action(f, "&Save Project", self.save, QKeySequence.Save)
        self._action(f, "Save Project &As…", self.save_as, QKeySequence.SaveAs)
        self._action(f, "&Export Image…", self.export_dialog, "Ctrl+E")
        self._action(f, "Export &Animation…", self.export_animation_dialog, "Ctrl+Shift+E")
        f.addSeparator()
        self._action(f, "&Quit", self.close, QKeySequence.Quit)
        e = bar.addMenu("&Edit")
        undo = self.doc.undo_stack.createUndoAction(self, "&Undo")
        undo.setShortcuts(QKeySequence.Undo)
        redo = self.doc.undo_stack.createRedoAction(self, "&Redo")
        redo.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])
        e.addAction(undo)
        e.addAction(redo)
        e.addSeparator()
        self._action(e, "&Delete Handles", lambda: self.tools["handles"].delete_selected(),
                     QKeySequence.Delete)
        self._action(e, "Clear &Contour", self.clear_contour)
        self.alpha_action = self._action(
            e, "Object from &Alpha", self.object_from_alpha,
            tip="Make the image's opaque region the object (its holes kept)")
        self.layers_action = self._action(
            e, "Objects from &Layers…", lambda: self.objects_from_layers(),
            tip="Make some of a Photoshop file's layers the objects, over the others")
        self._action(e, "Reset &Pose", self.reset_pose, "Ctrl+Shift+R",
                     tip="Put every handle back at its rest point")
        e.addSeparator()
        self._action(e, "Bring &Forward", lambda: self.move_in_depth(1.0), "Ctrl+]",
                     tip="The selected handles (or the whole object) nearer the viewer")
        self._action(e, "Send &Backward", lambda: self.move_in_depth(-1.0), "Ctrl+[",
                     tip="The selected handles (or the whole object) further back")
        e.addSeparator()
        self._action(e, "&New Object", self.new_object, "Ctrl+Shift+N",
                     tip="Draw another object's contour")
        self._action(e, "Next &Object", self.next_object, "O",
                     tip="Edit the next object (a click inside an object selects it too)")
        self._action(e, "Delete Ob&ject", self.delete_object, "Ctrl+Shift+Del")
        m = bar.addMenu("&Mode")
        group = QActionGroup(self)
        self.mode_actions = {}
        for key, name, sc in (("deform", "&Deform", "Ctrl+1"), ("resize", "&Resize", "Ctrl+2")):
            act = self._action(m, name, lambda _=False, k=key: self.set_mode(k), sc, True)
            group.addAction(act)
            self.mode_actions[key] = act
        t = bar.addMenu("&Tools")
        tool_group = QActionGroup(self)
        self.tool_actions = {}
        for key, name, sc in (("contour", "&Contour", "C"), ("select", "&Select Object", "G"),
                              ("handles", "&Handles", "V"), ("brush", "&Protect Brush", "B")):
            act = self._action(t, name, lambda _=False, k=key: self._tool_action(k), sc, True)
            tool_group.addAction(act)
            self.tool_actions[key] = act
        tool_group.setExclusionPolicy(QActionGroup.ExclusionPolicy.ExclusiveOptional)
        t.addSeparator()
        self.protect_actions = {
            "faces": self._action(t, "Protect &Faces", lambda: self.protect_automatically("faces"),
                                  tip="Paint the faces found into the protect mask"),
            "skin": self._action(t, "Protect &Skin Tones",
                                 lambda: self.protect_automatically("skin"),
                                 tip="Paint the skin-toned regions into the protect mask")}
        a = bar.addMenu("&Animation")
        self._action(a, "Set &Keyframe", self.set_keyframe, "K")
        self._action(a, "&Delete Keyframe", lambda: self.delete_keyframe(self.current_frame),
                     "Shift+K")
        self._action(a, "&Play / Pause", self.timeline.play.toggle, "P")
        self._action(a, "&Next Frame", lambda: self.timeline.set_frame(self.current_frame + 1),
                     "Right")
        self._action(a, "P&revious Frame",
                     lambda: self.timeline.set_frame(self.current_frame - 1), "Left")
        v = bar.addMenu("&View")
        self._action(v, "&Fit to Window", self.canvas.fit, "Ctrl+0")
        self._action(v, "Zoom &In", lambda: self.canvas.zoom_by(1.25), QKeySequence.ZoomIn)
        self._action(v, "Zoom &Out", lambda: self.canvas.zoom_by(0.8), QKeySequence.ZoomOut)
        v.addSeparator()
        self.wire_action = self._action(v, "Mesh &Wireframe", self._toggle_wire, "W", True)
        self.saliency_action = self._action(v, "&Saliency Heat Map", self._toggle_saliency, "H",
                                            True)
        v.addAction(self.plot_dock.toggleViewAction())
        v.addAction(self.timeline_dock.toggleViewAction())
        v.addSeparator()
        b = v.addMenu("Transparency &Backdrop")
        self._action(b, "&Checkerboard", lambda: self.set_backdrop(None),
                     tip="Draw transparent pixels over a grey checkerboard")
        self._action(b, "C&olour…", self._pick_backdrop,
                     tip="Draw transparent pixels over a colour of your choice")
        v.addSeparator()
        self._action(v, "&Compare Methods…", self.compare_methods, "Ctrl+M")
        tb = self.addToolBar("Tools")
        tb.setObjectName("tools")
        for act in list(self.mode_actions.values()) + [None] + list(self.tool_actions.values()) + [
                None, self.wire_action, self.saliency_action]:
            tb.addSeparator() if act is None else tb.addAction(act)
        self._rebuild_recent()

    def _build_status(self) -> None:
        self.status_iter, self.status_time, self.status_fps = QLabel(), QLabel(), QLabel()
        self.alpha_button = QPushButton("Use opaque region")
        self.alpha_button.setToolTip("Make the image's opaque region the object")
        self.alpha_button.clicked.connect(self.object_from_alpha)
        self.alpha_button.hide()
        self.layers_button = QPushButton("Use layers as objects")
        self.layers_button.setToolTip("Make some of the file's layers the objects")
        self.layers_button.clicked.connect(lambda: self.objects_from_layers())
        self.layers_button.hide()
        self.busy = QProgressBar()
        self.busy.setRange(0, 0)  # busy, no percentage
        self.busy.setMaximumWidth(120)
        self.busy.hide()
        for w in (self.alpha_button, self.layers_button, self.busy, self.status_iter,
                  self.status_time, self.status_fps):
            self.statusBar().addPermanentWidget(w)

    # --- modes and tools -------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        self.doc.mode = mode
        self.mode_actions[mode].setChecked(True)
        self.canvas.mode = mode
        self.panels.setCurrentIndex(0 if mode == "deform" else 1)
        self.tool_actions["contour"].setEnabled(mode == "deform")
        self.tool_actions["select"].setEnabled(mode == "deform")
        self.tool_actions["handles"].setEnabled(mode == "deform")
        self.tool_actions["brush"].setEnabled(mode == "resize")
        for act in self.protect_actions.values():
            act.setEnabled(mode == "resize")
        if mode == "deform":
            self.set_tool("handles" if self.doc.state.closed else "contour")
        else:
            self.set_tool("none")
        self.canvas.show_vacated(False)
        self._show_panels()
        self.sync()
        self.canvas.fit()

    def set_tool(self, key: str) -> None:
        if key in self.tool_actions:
            self.tool_actions[key].setChecked(True)
        else:
            for act in self.tool_actions.values():
                act.setChecked(False)
        self.canvas.tool = self.tools[key]
        brushing = key == "brush"
        if self.canvas.show_mask != brushing:
            self.canvas.show_mask = brushing  # over the live result
            s = self.doc.state
            self.canvas.set_mask(s.protect if brushing else None, s.keep if brushing else None)
        hints = {"contour": "Click points around the object (Enter or the first point closes, "
                            "Backspace removes the last), or drag a lasso",
                 "select": "Drag a rectangle around the object (Shift: a lasso) for GrabCut "
                           "to outline it",
                 "handles": "Click inside the shape to add a handle, drag handles to deform; "
                            "Shift or a rubber band selects several, Del deletes",
                 "brush": "Paint regions to protect (left button), erase (right button); "
                          "B or Escape puts the brush down"}
        self.statusBar().showMessage(hints.get(key, ""), 8000)
        self.canvas.update()

    def tool_done(self, key: str) -> None:
        """A tool finished its job (the contour closed): move on to the next tool."""
        if key in ("contour", "select"):
            self.set_tool("handles")

    def warn(self, text: str) -> None:
        QMessageBox.warning(self, "EBD editor", text)

    def note(self, text: str) -> None:
        """A passing message in the status bar."""
        self.statusBar().showMessage(text, 6000)

    # --- parameters --------------------------------------------------------------------
    def _param_changed(self, name: str, value) -> None:
        before = self.doc.snapshot()
        try:
            self.doc.state.set_param(name, value)
        except EditError as exc:
            self.statusBar().showMessage(str(exc), 5000)
            self._show_panels()
            return
        # a slider's drag is one undo step
        merge = MERGED_PARAMS.index(name) + 1 if name in MERGED_PARAMS else -1
        self.doc.commit(before, f"Change {name.replace('_', ' ')}", merge)

    def _tool_action(self, key: str) -> None:
        """A tool's action (its shortcut or menu entry): the brush's again puts it down."""
        if key == "brush" and self.canvas.tool is self.tools["brush"]:
            self.set_tool("none")
        else:
            self.set_tool(key)

    def _clear_protect(self) -> None:
        before = self.doc.snapshot()
        self.doc.state.protect = self.doc.state.keep = None
        self.doc.commit(before, "Clear protection")

    def protect_automatically(self, what: str) -> None:
        """Paint the image's faces (``faces``) or skin tones (``skin``) into the protect
        mask, one undo step; no face found is a note in the status bar."""
        if self.doc.image is None:
            return
        from ebd.model.protection import face_mask, skin_mask

        if what == "faces":
            weights, count = face_mask(self.doc.image)
            if count == 0:
                self.note("No faces found; nothing was protected")
                return
            label, message = "Protect faces", f"Protected {count} face{'s' * (count > 1)}"
        else:
            weights = skin_mask(self.doc.image)
            if not weights.any():
                self.note("No skin tones found; nothing was protected")
                return
            label, message = "Protect skin tones", "Protected the skin tones"
        before = self.doc.snapshot()
        self.doc.state.add_to_mask(weights)
        self.doc.commit(before, label)
        self.note(message)

    def _brush_radius(self, r: float) -> None:
        self.tools["brush"].radius = float(r)

    def reset_pose(self) -> None:
        """Put every handle back at its rest point (one undo step): the rest picture."""
        self._edit("Reset pose", lambda s: s.reset_pose())

    def clear_contour(self) -> None:
        self._edit("Clear contour", lambda s: s.clear_contour())
        self.set_tool("contour")

    # --- objects and pins -----------------------------------------------------------------
    def new_object(self) -> None:
        """Start another object: its contour is drawn next."""
        if self._edit("New object", lambda s: s.add_object()):
            self.set_tool("contour")
            self.note(f"Object {self.doc.state.active + 1}: draw its contour")

    def next_object(self) -> None:
        s = self.doc.state
        if len(s.objects) > 1:
            self.select_object((s.active + 1) % len(s.objects))

    def select_object(self, index: int) -> None:
        if self._edit(f"Select object {index + 1}", lambda s: s.select_object(index)):
            self.tools["handles"].selected = set()
            self.note(f"Object {index + 1} of {len(self.doc.state.objects)}")
            self._show_active_vertices()

    def delete_object(self) -> None:
        n = self.doc.state.active + 1
        self._edit(f"Delete object {n}", lambda s: s.delete_object())
        self.tools["handles"].selected = set()

    def move_in_depth(self, step: float) -> None:
        """Bring the selected handles (all the object's with none selected) forward
        (``step`` > 0) or send them backward: an overlap shows what is in front."""
        chosen = set(self.tools["handles"].selected)
        text = "Bring forward" if step > 0 else "Send backward"
        self._edit(text, lambda s: s.move_in_depth(chosen, step))

    # --- objects from pixels -------------------------------------------------------------
    def object_from_alpha(self) -> None:
        """Trace the image's opaque region (with its holes) as the object, in a worker
        thread; one undo step."""
        self.alpha_button.hide()
        if self.doc.image is None:
            return
        try:
            alpha = alpha_channel(self.doc.image, self.doc.has_alpha)
        except UserError as exc:
            self.note(str(exc))
            return
        self._propose_outline("Object from alpha", trace_alpha, alpha)

    def grabcut_object(self, rect=None, lasso=None) -> None:
        """Let GrabCut outline the object in a rough rectangle (x0, y0, x1, y1) or lasso,
        in a worker thread; the outline becomes the closed contour (one undo step)."""
        if self.doc.image is not None:
            self._propose_outline("Select object", grabcut_outline, self.doc.image, rect, lasso)

    def _propose_outline(self, text: str, make, *args) -> None:
        """Run ``make(*args)`` (an Outline) in a worker with the busy indicator, then make
        it the shape; a UserError goes to the status bar and the state stays as it was."""
        if self.outline_job is not None:
            self.note("An outline is still being made")
            return
        image = self.doc.image
        worker = create_worker(make, *args, _start_thread=False, _ignore_errors=True)
        self.outline_job = worker

        def done(outline) -> None:
            if self._closed or self.doc.image is not image:
                return  # another image was opened meanwhile
            if self._edit(text, lambda s: s.set_outline(outline.contour, outline.holes,
                                                        self.doc.size)):
                holes = len(outline.holes)
                self.note(f"{text}: {len(outline.contour)} points"
                          + (f", {holes} hole{'s' if holes > 1 else ''}" if holes else ""))
                self.tool_done("select")

        def failed(exc: Exception) -> None:
            if not self._closed:
                self.statusBar().showMessage(f"{text}: {first_line(exc)}", 8000)

        def ended() -> None:
            self.outline_job = None
            if not self._closed:
                self.busy.hide()
        worker.returned.connect(done)
        worker.errored.connect(failed)
        worker.finished.connect(ended)
        self.keep_job(worker)
        self.busy.show()
        self.statusBar().showMessage(f"{text}…")
        worker.start()

    def objects_from_layers(self, names: list[str] | None = None) -> bool:
        """Make layers of the open Photoshop file the objects (``names``: which, bottom to
        top; None: ask), each traced from its alpha, over the composite of the others;
        one undo step. True when made."""
        self.layers_button.hide()
        if not self.doc.layer_names:
            self.note("Only a Photoshop file (.psd) has layers")
            return False
        if names is None:
            dialog = LayerDialog(self.doc.layer_names, self)
            if dialog.exec() != LayerDialog.Accepted:
                return False
            names = dialog.chosen()
        try:
            pictures = self.doc.layer_pictures(tuple(names))
            outlines = [(name, trace_layer(name, pictures.alphas[name])) for name in names]
        except UserError as exc:
            QMessageBox.warning(self, "Objects from layers", str(exc))
            return False
        if not self._edit("Objects from layers",
                          lambda s: s.set_layer_objects(outlines, self.doc.size)):
            return False
        self.note(f"Objects from layers: {', '.join(names)}")
        return True

    def _offer_layers(self) -> None:
        """Offer a Photoshop file's layers as objects while it has none."""
        self.layers_action.setEnabled(bool(self.doc.layer_names))
        offer = bool(self.doc.layer_names) and not self.doc.state.layers()
        self.layers_button.setVisible(offer)
        if offer:
            self.statusBar().showMessage("This file has layers: Use layers as objects makes "
                                         "some of them the objects", 15000)

    def _offer_alpha(self) -> None:
        """Offer an image's opaque region as the object when it has a transparent part
        and an opaque one and no contour is drawn yet."""
        image, s = self.doc.image, self.doc.state
        usable = (self.doc.has_alpha and image is not None and image.shape[2] == 4)
        self.alpha_action.setEnabled(usable)
        alpha = image[..., 3] if usable else None
        offer = usable and not s.contour and bool((alpha > 0).any()) and not bool(
            (alpha > 0).all())
        self.alpha_button.setVisible(offer)
        if offer:
            self.statusBar().showMessage("This image has transparency: Use opaque region "
                                         "makes its opaque part the object", 15000)

    def _show_panels(self) -> None:
        self.deform_panel.show_state(self.doc.state)
        if self.doc.image is not None:
            self.resize_panel.show_state(self.doc.state, self.doc.size)

    def _toggle_wire(self, on: bool) -> None:
        self.canvas.show_wireframe = on
        self.canvas.update()

    def _toggle_saliency(self, on: bool) -> None:
        self.canvas.show_saliency = on
        self.canvas.update()

    # --- the timeline ---------------------------------------------------------------------
    def _scrub(self, frame: int) -> None:
        """Show a frame: the handle targets interpolated between the keyframes."""
        self.current_frame = frame
        s = self.doc.state
        self.timeline.del_button.setEnabled(s.has_keyframe(frame))
        if self.doc.mode == "deform" and s.show_frame(frame):
            self.post_targets()
        self._update_onion()
        self.canvas.update()

    def set_keyframe(self) -> None:
        """Store the current handle targets as the keyframe at the current frame."""
        frame = self.current_frame
        self._edit(f"Set keyframe {frame}", lambda s: s.set_keyframe(frame))

    def delete_keyframe(self, frame: int) -> None:
        if self.doc.state.has_keyframe(frame):
            self._edit(f"Delete keyframe {frame}", lambda s: s.delete_keyframe(frame))

    def move_keyframe(self, src: int, dst: int) -> None:
        if not self._edit(f"Move keyframe {src} to {dst}", lambda s: s.move_keyframe(src, dst)):
            self.timeline.show_state(self.doc.state)  # the diamond goes back

    def _edit(self, text: str, change) -> bool:
        """Apply ``change(state)`` as one undo step; a refusal goes to the status bar and
        leaves the state as it was. True when the edit was made."""
        before = self.doc.snapshot()
        try:
            change(self.doc.state)
        except EditError as exc:
            self.statusBar().showMessage(str(exc), 5000)
            return False
        self.doc.commit(before, text)
        return True

    def _update_onion(self, request: bool = False) -> None:
        """Outlines of the keyframes before and after the current frame."""
        s = self.doc.state
        if not (self.timeline.onion.isChecked() and s.keyframes and self.mesh is not None):
            self._show_onion([])
            return
        missing = {key: key[1] for key in s.keyframes if key not in self.poses}
        if request and missing:  # each keyframe's pose is solved once per mesh
            self.worker.post_poses(missing)
        onion = []
        for key, colour in zip(s.neighbouring_keys(self.current_frame), ONION_COLOURS):
            pose = None if key is None else self.poses.get(key)
            if pose is not None:
                onion.append((pose, colour))
        self._show_onion(onion)

    def _show_onion(self, onion: list) -> None:
        """Repaint for new outlines only (a slider step must not cost a second frame)."""
        def key(outlines):
            return [(id(pose), colour) for pose, colour in outlines]
        if key(onion) != key(self.canvas.onion):
            self.canvas.onion = onion
            self.canvas.update()

    def _poses_ready(self, generation: int, poses: dict) -> None:
        if not self._closed and generation == self.generation:
            self.poses.update(poses)
            self._update_onion()

    def keep_job(self, worker: WorkerBase) -> None:
        """Hold a background job (an export, a comparison) until one started after it has
        ended, so that it is freed here in the GUI thread and not by the pool thread that
        ran it (see collect_garbage_in_gui_thread)."""
        self._jobs = [(job, ended) for job, ended in self._jobs if not ended]
        ended: list = []
        worker.finished.connect(lambda: ended.append(True))
        self._jobs.append((worker, ended))

    def compare_methods(self):
        """Every method on the current image or object, side by side, with metrics."""
        self.compare_dialog = run_comparison(self)
        return self.compare_dialog

    def export_animation_dialog(self) -> None:
        if self.doc.image is None:
            return
        stem = self.doc.image_path.stem if self.doc.image_path else "untitled"
        path, chosen = QFileDialog.getSaveFileName(
            self, "Export animation", str(self._last_dir() / f"{stem}.gif"),
            "Animated GIF (*.gif);;MP4 video (*.mp4);;PNG frames, a folder (*);;"
            "glTF binary (*.glb);;glTF with its .bin (*.gltf);;"
            "Spine JSON with its atlas (*.spine.json);;Mesh animation JSON (*.json)")
        if not path:
            return
        if chosen.startswith("PNG frames"):
            path = path.rstrip("/") + "/"
        self.export_animation(path)

    def export_animation(self, path: str | Path) -> bool:
        """Export the timeline (every frame solved from its own targets) with a progress dialog."""
        s = self.doc.state
        if self.doc.mode != "deform" or self.mesh is None:
            QMessageBox.warning(self, "Cannot export", "Draw a contour and add handles first.")
            return False
        anim = s.animation(s.ready_objects())
        error, still = export_animation(self, path, anim, self._deform_problem(), parent=self)
        done = (f"Exported the still pose to {path}: the animation does not move" if still
                else f"Exported {anim.frames} frames to {path}")
        return self._exported(error, done)

    def _exported(self, error: str | None, done: str) -> bool:
        """Say how an export ended (``error``: what went wrong, "cancelled" or None, then
        ``done`` is said); true when it succeeded."""
        if error == "cancelled":
            self.statusBar().showMessage("Export cancelled; nothing was written", 5000)
            return False
        if error is not None:
            QMessageBox.warning(self, "Cannot export", error)
            return False
        self.statusBar().showMessage(done, 5000)
        return True

    # --- the solver thread -------------------------------------------------------------
    def _state_changed(self) -> None:
        s, tools = self.doc.state, self.tools
        tools["handles"].selected &= set(range(len(s.targets)))
        if self.canvas.show_mask:
            self.canvas.set_mask(s.protect, s.keep)
        if s.contour:
            self.alpha_button.hide()
        if self.doc.mode == "deform" and not s.closed and self.canvas.tool is tools["handles"]:
            self.set_tool("contour")
        self._show_panels()
        self.timeline.show_state(s)
        frame_follows = self.sync()
        self._update_onion(request=True)
        if not frame_follows:  # otherwise the solver's frame repaints, with everything new
            self.canvas.update()

    def _image_changed(self) -> None:
        self._posted_key = None
        self._vacated, self._vacated_wanted, self._vacated_pending = (None, None, None), None, None
        for panel in (self.deform_panel, self.resize_panel):  # the old image's figures
            panel.info.clear()
        self.canvas.set_image(self.doc.image)
        self.set_mode(self.doc.mode)
        self._remember_recent(self.doc.path or self.doc.image_path)
        self._offer_alpha()
        self._offer_layers()
        self._show_fill()

    def _show_fill(self) -> None:
        """The fill combo is off while the objects are layers: the other layers, not a
        fill, are under them."""
        combo = self.deform_panel.params.widget("fill")
        layered = self.doc.backdrop is not None
        combo.setEnabled(not layered)
        combo.setToolTip("The file's other layers are under the objects: nothing is filled"
                         if layered else self._fill_tip)

    def sync(self) -> bool:
        """Post what changed to the solver thread: a precompute, or only new targets.
        True when new targets went to a solver that has its mesh: a frame follows."""
        doc, s = self.doc, self.doc.state
        if doc.image is None:
            return False
        if doc.mode == "deform":
            key = ("deform", id(doc.image), s.mesh_key(),
                   tuple((tuple(o.rest), *map(tuple, o.pins())) for o in s.objects), s.fill)
        else:
            # the grid depends on the cell alone: a brush stroke keeps the picture shown
            key = ("resize", id(doc.image), s.cell, s.grid_key())
        value = self._request_value()
        if key != self._posted_key:
            # new handles on the same mesh: it stays on screen, and the solver attaches them
            # without a new mesh or factorisation (model.prepare)
            same_mesh = self._posted_key is not None and key[:3] == self._posted_key[:3]
            self._posted_key, self._posted_value = key, value
            if not same_mesh:
                self.last_frame = None
                self.mesh = None
                self.canvas.set_mesh(None)
            if doc.mode == "deform":
                problem = self._deform_problem()
                request = s.scene_targets()
            else:
                problem = ResizeProblem(doc.image, s.protect, s.cell, s.gamma,
                                        method=s.resize_method, keep=s.keep, amount=s.amount)
                request = tuple(s.out_size)
            self.generation = self.worker.post_setup(problem, request)
            self.posted_seq = 0
            if not same_mesh:  # the old mesh's figures go (no figures without a shape)
                self._show_precomputing(problem.ready)
        elif value != self._posted_value:
            self.post_targets()
            return self.mesh is not None
        return False

    def _show_precomputing(self, ready: bool) -> None:
        """Say in the panel and the status bar that a precompute runs (``ready``), or
        show no figures (nothing to mesh yet)."""
        panel = self.deform_panel if self.doc.mode == "deform" else self.resize_panel
        panel.info.setText(PRECOMPUTING if ready else "")
        if ready:
            self.statusBar().showMessage(PRECOMPUTING)
        elif self.statusBar().currentMessage() == PRECOMPUTING:
            self.statusBar().clearMessage()

    def _request_value(self) -> tuple:
        """What a solve is asked for beyond the precompute: handle targets or output size."""
        s = self.doc.state
        if self.doc.mode == "deform":
            return tuple(map(tuple, s.scene_targets()))
        return tuple(s.out_size)

    def _deform_problem(self) -> SceneProblem:
        """The deformation problem of the current state: its objects with a closed
        contour (none to mesh while the first contour is open)."""
        s = self.doc.state
        problems = tuple(DeformProblem.from_object(s.objects[i].to_object(), s, self.doc.image,
                                                   s.deform_method)
                         for i in s.ready_objects())
        return SceneProblem(problems or (DeformProblem(self.doc.image, [], []),),
                            self.doc.backdrop)

    def post_targets(self) -> None:
        """Send the current handle targets (or output size) to the solver thread."""
        s = self.doc.state
        if self.mesh is None:  # sent once the precompute is done (_mesh_ready)
            return
        self._posted_value = self._request_value()
        value = s.scene_targets() if self.doc.mode == "deform" else self._posted_value
        self.posted_seq = self.worker.post_target(value)

    def _mesh_ready(self, ready: MeshReady) -> None:
        if self._closed or ready.generation != self.generation:
            return
        self.mesh = ready
        self.canvas.set_mesh(ready, keep_shown=ready.kind == "quad")
        self.canvas.set_vacated(None)
        deform = ready.kind == "triangle"
        if deform:
            self._inpaint_proxy(ready)
            self._show_active_vertices()
        # a scene's mesh holds every object's; the density control counts the edited one's
        scene, kind = ("scene: ", "triangles") if deform else ("", "grid triangles")
        info = (f"{scene}{len(ready.rest)}{NBSP}vertices, {len(ready.triangles)}{NBSP}{kind}; "
                f"precompute {ready.precompute_ms:.0f}{NBSP}ms")
        (self.deform_panel if deform else self.resize_panel).info.setText(info)
        self.statusBar().showMessage(info, 4000)
        # targets that changed while the precompute ran
        if self._posted_value != self._request_value():
            self.post_targets()
        self.poses = {}
        self._update_onion(request=True)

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
            return not self._closed and _same_fill(self._vacated_wanted, (proxy, key))

        def run() -> np.ndarray | None:
            if not wanted():
                return None  # superseded while it waited for a thread
            return vacated_proxy(proxy, regions, functools.partial(inpaint_vacated, fill=fill))
        worker = create_worker(run, _start_thread=False, _ignore_errors=True)

        def done(vacated: np.ndarray | None) -> None:
            if _same_fill(self._vacated_pending, (proxy, key)):
                self._vacated_pending = None
            if vacated is None or self._closed:
                return
            self._vacated = (proxy, key, vacated)
            if wanted() and self.mesh is not None:
                self.canvas.set_vacated(vacated)
        worker.returned.connect(done)
        self.keep_job(worker)
        worker.start()

    def _frame(self, frame: Frame) -> None:
        stale = self._closed or frame.generation != self.generation or self.mesh is None
        if stale or not self.canvas.isExposed():
            self.worker.frame_shown(frame.seq)  # nothing to draw: the solver need not wait
        if stale:
            return
        self.last_frame = frame
        shown_size = self.canvas.output_size
        self.canvas.set_vertices(frame.vertices, frame.seq, frame.flipped, frame.output_size,
                                 settled=frame.converged)
        if self.doc.mode == "deform":
            moved = np.abs(frame.vertices - self.mesh.rest).max(initial=0.0) > 0.5
            self.canvas.show_vacated(moved or self.doc.backdrop is not None)
        elif frame.output_size != shown_size:
            self.canvas.fit()  # a new output size: the view fits it
        if frame.converged:  # the settled figures at once
            self._throttled_status.cancel()
            self._solve_status(frame)
        else:
            self._throttled_status(frame)

    def _solve_status(self, frame: Frame) -> None:
        """Iterations, solve time and the energy plot of a frame."""
        state = "converged" if frame.converged else "refining…"
        self.status_iter.setText(f"{frame.iterations} iterations, {state}")
        flips = len(frame.flipped) if frame.flipped is not None else 0
        folds = (f"; no fold-free map reaches these handles; {flips} triangles fold"
                 if frame.fold_free is False else f", {flips} flipped" if flips else "")
        self.status_time.setText(f"solve {frame.solve_ms:.1f} ms" + folds)
        if frame.energies:
            e = np.maximum(np.asarray(frame.energies), 1e-12)
            self.curve.setData(np.arange(1, len(e) + 1), e)

    def _solver_failed(self, message: str) -> None:
        self.statusBar().showMessage(f"Solver error: {message}", 15000)

    def _update_fps(self) -> None:
        self.status_fps.setText(f"{self.canvas.fps():.0f} fps, draw "
                                f"{self.canvas.last_paint_ms:.1f} ms")

    def active_part(self):
        """The active object's prepared part of the mesh on screen (None when it is not
        meshed)."""
        if self.mesh is None or self.mesh.kind != "triangle":
            return None
        ready = self.doc.state.ready_objects()
        if self.doc.state.active not in ready:
            return None
        return self.mesh.prepared.objects[ready.index(self.doc.state.active)]

    def _show_active_vertices(self) -> None:
        part = self.active_part()
        if part is not None:
            self.deform_panel.show_vertices(len(part.mesh.points), part.problem.contour,
                                            part.problem.max_area)

    def vertex_taken(self, rest: np.ndarray, ignore: int | None = None) -> bool:
        """Whether the active object's mesh vertex a handle at ``rest`` would attach to
        already has one (other than handle ``ignore``)."""
        part = self.active_part()
        if part is None or not len(part.mesh.handles):
            return False
        nearest = int(np.argmin(np.sum((part.mesh.points - rest) ** 2, axis=1)))
        taken = part.mesh.handles.tolist()
        if ignore is not None and ignore < len(taken):
            taken.pop(ignore)
        return nearest in taken

    def shown_part(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The active object's vertices as shown, and its handles' ids among them (None
        when it is not on screen)."""
        part, shown = self.active_part(), self.canvas.vertices
        if part is None or shown is None or len(shown) != len(self.mesh.rest):
            return None
        first = self._vertex_offset(part)
        return shown[first:first + len(part.mesh.points)], part.mesh.handles

    def _vertex_offset(self, part) -> int:
        offset = 0
        for other in self.mesh.prepared.objects:
            if other is part:
                return offset
            offset += len(other.mesh.points)
        raise ValueError("not a part of the mesh on screen")

    def rest_point(self, p: np.ndarray) -> np.ndarray | None:
        """The active object's rest-shape point under the scene point ``p``, or None
        outside it."""
        part, shown = self.active_part(), self.shown_part()
        if part is not None and shown is not None:
            return rest_point(p, shown[0], part.mesh.triangles, part.mesh.points)
        return np.asarray(p, float) if self.doc.state.inside(p) else None

    def object_under(self, p: np.ndarray) -> int | None:
        """The object shown in front at the scene point ``p`` (None: none is)."""
        if self.mesh is None or self.mesh.kind != "triangle" or self.canvas.vertices is None:
            return self.doc.state.object_at(p)
        hits = np.flatnonzero(triangles_at(p, self.canvas.vertices, self.mesh.triangles))
        if not len(hits):
            return None
        vertex = self.mesh.triangles[hits[-1], 0]  # the last drawn is in front
        ready = self.doc.state.ready_objects()
        ends = np.cumsum([len(o.mesh.points) for o in self.mesh.prepared.objects])
        return ready[int(np.searchsorted(ends, vertex, side="right"))]

    def wait_converged(self, timeout_s: float = 30.0, background: bool = False) -> bool:
        """Let the solver finish (events keep flowing); true once a final frame is shown
        (with ``background``, over the display's fill of the vacated areas, made after it)."""
        loop_until = time.perf_counter() + timeout_s
        while time.perf_counter() < loop_until:
            if self._settled() and not (background and self._vacated_pending is not None):
                return True
            QEventLoop().processEvents(QEventLoop.AllEvents, 20)
            time.sleep(0.002)
        return False

    # --- files -----------------------------------------------------------------------------
    def maybe_save(self) -> bool:
        """Ask about unsaved changes; false means the user cancelled."""
        if not self.doc.dirty:
            return True
        answer = QMessageBox.question(
            self, "Unsaved changes", "Save the changes to this project first?",
            QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, QMessageBox.Save)
        if answer == QMessageBox.Save:
            return self.save()
        return answer == QMessageBox.Discard

    def open_dialog(self) -> None:
        if not self.maybe_save():
            return
        path, _ = QFileDialog.getOpenFileName(
            self, "Open image or project", str(self._last_dir()),
            f"Images and projects (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.webp *.psd *.psb "
            f"*.ebd.json);;"
            f"{PROJECT_FILTER};;{IMAGE_FILTER};;All files (*)")
        if path:
            self.open_path(path)

    def open_path(self, path: str | Path) -> bool:
        """Open an image or a project, offering first the unsaved work of an editor that
        did not close on it; a message names any problem and the work is kept. False
        when nothing was opened."""
        try:
            return self.load_path(path)
        except OPEN_ERRORS as exc:
            QMessageBox.warning(self, "Cannot open", one_line(exc))
            return False

    def load_path(self, path: str | Path) -> bool:
        """:meth:`open_path` raising what it would show, as a UserError."""
        path = Path(path)
        try:
            return self._load(path)
        except OPEN_ERRORS as exc:
            if isinstance(exc, UserError):
                raise
            raise UserError(f"cannot open {path}: {one_line(exc)}") from exc

    def _load(self, path: Path) -> bool:
        if path.name.endswith(".json"):
            slot = self._offer_recovery(self._orphans(path))
            if slot is None and not self._open_project(path):
                return False
        else:
            self.doc.open_image(path, self.canvas.display_scale)
            slot = None
        self._replace_slot(slot)
        self._update_title()
        return True

    def _open_project(self, path: Path) -> bool:
        """Open a project, asking first when its image lies outside its folder; false
        when the user declined."""
        fingerprint = file_fingerprint(path)  # before the read: a change since is seen
        project = load_project(path)
        if not self._image_allowed(path, project):
            return False
        self.doc.open_project(path, project, fingerprint)
        return True

    def _image_allowed(self, path: Path, project) -> bool:
        """Whether to load the image of the project file ``path``: asked when it lies
        outside the project's folder."""
        if not image_outside(path, project.image):
            return True
        answer = QMessageBox.question(
            self, "Image outside the project",
            f"The project {path.name} uses an image outside its folder:\n"
            f"{Path(project.image).resolve()}\n\nLoad this image?",
            QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
        return answer == QMessageBox.Yes

    def save(self) -> bool:
        if self.doc.path is None or not self.doc.path.name.endswith(".ebd.json"):
            return self.save_as()
        return self._save_to(self.doc.path)

    def save_as(self) -> bool:
        if self.doc.image is None:
            return False
        stem = self.doc.image_path.stem if self.doc.image_path else "untitled"
        start = self.doc.path or (self._last_dir() / f"{stem}.ebd.json")
        path, _ = QFileDialog.getSaveFileName(self, "Save project", str(start), PROJECT_FILTER)
        if not path:
            return False
        if not path.endswith(".ebd.json"):
            path = path.removesuffix(".json") + ".ebd.json"
        return self._save_to(Path(path))

    def _save_to(self, path: Path) -> bool:
        """Save the project to ``path``; over its own file, once that file changed on disk
        since it was read or written here, only after asking. False when not saved."""
        try:
            check_writable(path)
            if self._own_file(path) and self.doc.disk_changed():
                answer = self.ask_changed_on_disk(path)
                if answer == "save as":
                    return self.save_as()
                if answer == "reload":
                    self.reload_from_disk()
                    return False
                if answer != "overwrite":
                    return False
            self.doc.save(path)
        except OPEN_ERRORS as exc:
            QMessageBox.warning(self, "Cannot save", one_line(exc))
            return False
        self._replace_slot(None)
        self._remember_recent(path)
        self.statusBar().showMessage(f"Saved {path}", 4000)
        self._update_title()
        return True

    def set_backdrop(self, colour: tuple[int, int, int] | None) -> None:
        """Draw transparent pixels over ``colour`` (RGB), or a checkerboard (None), in this
        editor and the next ones."""
        self.canvas.set_transparency(colour)
        remember_backdrop(colour)

    def _pick_backdrop(self) -> None:
        current = self.canvas.transparency or (255, 255, 255)
        colour = QColorDialog.getColor(QColor(*current), self, "Transparency backdrop")
        if colour.isValid():
            self.set_backdrop((colour.red(), colour.green(), colour.blue()))

    def _own_file(self, path: Path) -> bool:
        """Whether ``path`` is the document's own project file."""
        return self.doc.path is not None and path.resolve() == self.doc.path.resolve()

    def ask_changed_on_disk(self, path: Path) -> str:
        """Ask what to do with work whose project file ``path`` another writer changed or
        deleted: "overwrite", "save as", "reload" (when it still exists) or "cancel"."""
        gone = not path.exists()
        text = (f"{path.name} was deleted or moved since this editor opened or saved it. "
                f"Save it there again?" if gone else
                f"{path.name} has changed on disk since this editor opened or saved it: "
                f"another editor or program wrote it. Overwrite it with this work, save "
                f"this work under another name, or reload the file from disk (Edit > Undo "
                f"brings this work back)?")
        box = QMessageBox(QMessageBox.Warning, "Changed on disk", text, QMessageBox.NoButton,
                          self)
        answers = {box.addButton("Save" if gone else "Overwrite",
                                 QMessageBox.DestructiveRole): "overwrite",
                   box.addButton("Save As…", QMessageBox.AcceptRole): "save as"}
        if not gone:
            answers[box.addButton("Reload", QMessageBox.ResetRole)] = "reload"
        box.setDefaultButton(box.addButton(QMessageBox.Cancel))
        box.exec()
        return answers.get(box.clickedButton(), "cancel")

    def reload_from_disk(self) -> bool:
        """Read the project file again over the work: as one undo step when it is of the
        same image, else after asking; false when nothing was read (a message says why)."""
        path = self.doc.path
        try:
            fingerprint = file_fingerprint(path)
            project = load_project(path)
            if not self._image_allowed(path, project):
                return False
            if not self.doc.reload(project, fingerprint, replace=False):
                answer = QMessageBox.question(
                    self, "Reload from disk",
                    f"{path.name} is now of another image: reloading it discards this "
                    f"work, and cannot be undone. Reload?",
                    QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
                if answer != QMessageBox.Yes:
                    return False
                self.doc.reload(project, fingerprint, replace=True)
        except OPEN_ERRORS as exc:
            QMessageBox.warning(self, "Cannot reload", one_line(exc))
            return False
        if self.doc.mode != self.canvas.mode:
            self.set_mode(self.doc.mode)
        self.statusBar().showMessage(f"Reloaded {path} (Edit > Undo brings the work back)",
                                     8000)
        self._update_title()
        return True

    def export_dialog(self) -> None:
        if self.doc.image is None:
            return
        stem = self.doc.image_path.stem if self.doc.image_path else "untitled"
        path, _ = QFileDialog.getSaveFileName(
            self, "Export image", str(self._last_dir() / f"{stem}-{self.doc.mode}.png"),
            "PNG (*.png);;JPEG (*.jpg *.jpeg);;OpenRaster, a layer per object (*.ora);;"
            "glTF binary (*.glb);;glTF with its .bin (*.gltf);;"
            "Spine JSON with its atlas (*.spine.json);;Mesh JSON (*.json)")
        if path:
            self.export(path)

    def export(self, path: str | Path) -> bool:
        """Export the settled picture at full resolution (PNG keeps alpha) or its mesh
        (``.json``, MESH.json; a deformation's also as glTF or Spine), drawn in a worker
        thread as ``ebd deform`` or ``ebd resize`` draws it, with a progress dialog that
        can cancel."""
        path = Path(path)
        mesh_kind = mesh_export_kind(path)
        layered = is_openraster(path)
        try:
            if mesh_kind is not None and self.doc.mode != "deform":
                raise UserError("glTF and Spine exports hold a deformed object's mesh: "
                                "switch to Deform mode")
            if layered and self.doc.mode != "deform":
                raise UserError("an OpenRaster file holds a deformation's objects: export it "
                                "in Deform mode")
            if mesh_kind is None and path.suffix.lower() != ".json" and not layered:
                fmt = image_format(path)
            plan = check_export_paths(self.doc, path, self)
        except UserError as exc:
            return self._exported(str(exc), "")
        if self.mesh is None:
            QMessageBox.warning(self, "Cannot export", "There is nothing to export yet: "
                                "draw a contour (Deform) or choose a size (Resize).")
            return False
        if not self._await_settled():
            return False
        transparent = ((layered or mesh_kind is None and path.suffix.lower() != ".json"
                        and fmt == "PNG")
                       and self.deform_panel.params["background"] == "transparent")
        background = "transparent" if transparent else "original"
        job = picture_job(self.mesh.prepared, self.doc.to_project(), self.last_frame,
                          self.doc.has_alpha, background)
        if self.mesh.prepared.kind == "triangle" and mesh_kind is None:
            canvas = self.deform_panel.params["canvas"]
            try:
                job.fit(default_canvas(background) if canvas == "auto" else canvas)
            except UserError as exc:
                return self._exported(str(exc), "")
        error = export_picture(self, path, job, background, parent=self)
        if error is None:
            plan.remember()
        return self._exported(error, f"Exported {path}")

    def _settled(self) -> bool:
        """Whether the picture shown is the settled one of the last request (of this
        setup: a new setup on the same mesh keeps the old frame on screen)."""
        f = self.last_frame
        return (f is not None and f.converged and f.generation == self.generation
                and f.seq == self.posted_seq)

    def _await_settled(self) -> bool:
        """Wait for the settled picture, in a progress dialog that can cancel; false when
        cancelled."""
        if self._settled():
            return True
        progress = QProgressDialog("Waiting for the solver to converge…", "Cancel", 0, 0, self)
        progress.setWindowModality(Qt.WindowModal)

        def shown(_) -> None:  # after _frame, which keeps the frame as last_frame
            if self._settled():
                progress.done(0)
        self.worker.signals.frame.connect(shown)
        progress.exec()
        self.worker.signals.frame.disconnect(shown)
        return self._settled()

    # --- recent files, autosave, recovery ---------------------------------------------------
    def _last_dir(self) -> Path:
        p = self.doc.path or self.doc.image_path
        return p.parent if p else Path.home()

    def _remember_recent(self, path: Path | None) -> None:
        if path is None:
            return
        try:
            remember_recent(path)
        except OSError as exc:
            self.statusBar().showMessage(f"Recent files not updated: {exc}", 8000)
        self._rebuild_recent()

    def _rebuild_recent(self) -> None:
        self.recent_menu.clear()
        recent = recent_files()
        for p in recent:
            self.recent_menu.addAction(p, lambda _=False, q=p: self.maybe_save() and self.open_path(q))
        self.recent_menu.setEnabled(bool(recent))

    def autosave(self) -> None:
        """Write unsaved work to this window's recovery file (only when it changed)."""
        if not self.doc.dirty or self.doc.image is None:
            return
        index = self.doc.undo_stack.index()
        if index == self._autosaved_index:
            return
        try:
            if self.recovery_slot is None:
                self.recovery_slot = recovery.claim(self.doc.path)
            self.recovery_slot.write(self.doc.to_project(), self.doc.path,
                                     self.doc.disk_fingerprint)
        except (UserError, OSError) as exc:
            self.statusBar().showMessage(f"Autosave failed: {exc}", 8000)
            return
        self._autosaved_index = index

    def _replace_slot(self, slot: recovery.Slot | None) -> None:
        """Delete the previous document's recovery file (it was saved, or the user chose
        to discard it) and keep ``slot`` for the current one."""
        if self.recovery_slot is not None and self.recovery_slot is not slot:
            self.recovery_slot.discard()
        self.recovery_slot = slot
        self._autosaved_index = -1

    def offer_recovery(self) -> bool:
        """Offer the unsaved work of every editor that did not close; true when some was
        restored."""
        slot = self._offer_recovery(self._orphans(None))
        if slot is None:
            return False
        self._replace_slot(slot)
        self._update_title()
        return True

    def _orphans(self, project: Path | None) -> list[recovery.Slot]:
        """recovery.orphans(project), or none when the recovery folder cannot be read (a
        message says so, and the file opens as it would without)."""
        try:
            return recovery.orphans(project)
        except OSError as exc:
            QMessageBox.warning(self, "Cannot look for unsaved work", str(exc))
            return []

    def _offer_recovery(self, slots: list[recovery.Slot]) -> recovery.Slot | None:
        """Ask about each orphaned recovery file in turn until one is restored, and return
        that one (its file stays, as this window's autosave, until saved or discarded).
        No deletes a file; one that cannot be restored is kept and a message says why.

        The image of a recovery file is not questioned: the user's editor wrote the file
        in the user's own data folder, after the image had been opened."""
        restored = None
        for slot in slots:
            if restored is not None:
                slot.release()
                continue
            try:
                project, original, base = slot.read()
                stamp = time.strftime("%Y-%m-%d %H:%M",
                                      time.localtime(slot.path.stat().st_mtime))
                changed = original is not None and file_fingerprint(original) != base
            except OPEN_ERRORS as exc:
                QMessageBox.warning(self, "Cannot restore", one_line(exc))
                slot.release()
                continue
            name = original or f"an unsaved document on {Path(project.image).name}"
            since = (" The project file has changed on disk since: saving will ask before "
                     "replacing it." if changed else "")
            answer = QMessageBox.question(
                self, "Restore unsaved work",
                f"An editor that did not close left unsaved changes to {name} (autosaved "
                f"{stamp}).{since} Restore them?", QMessageBox.Yes | QMessageBox.No,
                QMessageBox.Yes)
            if answer != QMessageBox.Yes:
                slot.discard()
                continue
            try:
                self.doc.restore(project, slot.path, original, base)
            except OPEN_ERRORS as exc:
                QMessageBox.warning(self, "Cannot restore", one_line(exc))
                slot.release()
                continue
            restored = slot
        return restored

    def _update_title(self, *_) -> None:
        name = (self.doc.path or self.doc.image_path or Path("untitled")).name
        self.setWindowTitle(f"{name}[*] — EBD editor")
        self.setWindowModified(self.doc.dirty)

    def screenshot(self):
        """The whole window as a QImage, the OpenGL canvas included."""
        image = self.grab().toImage()
        painter = QPainter(image)
        painter.drawImage(self.canvas_box.mapTo(self, QPoint(0, 0)), self.canvas.grabFramebuffer())
        painter.end()
        return image

    # --- window events ------------------------------------------------------------------------
    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        if not self.maybe_save():
            event.ignore()
            return
        self.worker.stop()
        self.mesh = None  # and with it the factorisations
        self.canvas.set_mesh(None)
        self._closed = True  # jobs still waiting for a thread return at once
        if any(not ended for _, ended in self._jobs):
            QThreadPool.globalInstance().waitForDone()  # a cancelled job finishes first
        self._replace_slot(None)
        self._release_canvas()
        event.accept()

    def _release_canvas(self) -> None:
        """Delete the canvas's container now, and with it the canvas.

        The container owns the canvas in C++ while PySide also counts the
        Python-made window as its own, so it would be deleted twice at exit;
        and deleting only the canvas leaves the container to crash Qt when the
        window is destroyed later. Deleting the container, then telling PySide
        the canvas is gone, does each once."""
        canvas = self.canvas
        if shiboken6.isValid(self.canvas_box):
            shiboken6.delete(self.canvas_box)
        if shiboken6.isValid(canvas):
            shiboken6.invalidate(canvas)

    def dragEnterEvent(self, event) -> None:  # noqa: N802 - Qt API
        if any(u.isLocalFile() for u in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:  # noqa: N802 - Qt API
        files = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
        if files:
            self._dropped(files[0])

    def _dropped(self, path: str) -> None:
        if self.maybe_save():
            self.open_path(path)
