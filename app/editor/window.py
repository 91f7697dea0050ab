"""The editor's main window: its assembly of canvas, panels, actions and controllers.

The controllers do the work: :class:`SolverSession` (the solver thread),
:class:`FilesController`, :class:`ObjectsController` and :class:`ExportsController`;
:mod:`ebd.editor.actions` declares the menus and the toolbar. The tools reach the
window through :class:`ebd.editor.tools.ToolHost`.
"""
from __future__ import annotations

import numpy as np
import shiboken6
from pyqtgraph.util.garbage_collector import GarbageCollector
from PySide6.QtCore import QEvent, QPoint, Qt, QThreadPool, QTimer
from PySide6.QtGui import QKeyEvent, QPainter
from PySide6.QtWidgets import (
    QMainWindow,
    QMessageBox,
    QWidget,
)
from superqt.utils import WorkerBase, qthrottled

from ebd.editor import docks, placement, shown
from ebd.editor.actions import apply_typed_value, build_actions
from ebd.editor.bone_limits import BoneLimitsController
from ebd.editor.brush import BrushTool
from ebd.editor.canvas import Canvas
from ebd.editor.compare_view import run_comparison
from ebd.editor.docks import build_panels, build_status
from ebd.editor.document import Document
from ebd.editor.exports import ExportsController
from ebd.editor.files import FilesController
from ebd.editor.help import HelpController
from ebd.editor.hints import HintLine
from ebd.editor.keyframes import KeyframesController
from ebd.editor.objects import ObjectsController
from ebd.editor.panel import NBSP
from ebd.editor.params import ParamsController
from ebd.editor.pins import PinAngleController
from ebd.editor.playback import PlaybackController
from ebd.editor.rig import RigController
from ebd.editor.session import SolverSession
from ebd.editor.settings import autosave_seconds, transparency_backdrop
from ebd.editor.shortcuts import WindowShortcuts
from ebd.editor.tools import ContourTool, HandleTool, SelectTool, Tool
from ebd.editor.view import ViewController
from ebd.editor.worker import Frame, MeshReady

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


def _delegate(part: str, name: str) -> property:
    """The window's name for the method ``name`` of its controller ``part``."""
    return property(lambda self: getattr(getattr(self, part), name))


class MainWindow(QMainWindow):
    """The editor."""

    def __init__(self):
        super().__init__()
        collect_garbage_in_gui_thread()
        self.setWindowTitle("EBD editor")
        self.setAcceptDrops(True)
        self.doc = Document(self)
        self.canvas = Canvas(self, self.doc)
        self.canvas.on_drop = self._dropped
        self.canvas.set_transparency(transparency_backdrop())
        self.canvas_box = QWidget.createWindowContainer(self.canvas, self)
        self.canvas_box.setMinimumSize(160, 120)  # the window fits a small screen
        self.canvas_box.setFocusPolicy(Qt.StrongFocus)
        self.setCentralWidget(self.canvas_box)
        self._jobs: list[tuple[WorkerBase, list]] = []  # background jobs, with "ended" flags
        self.session = SolverSession(self.doc, self.canvas, self.keep_job, self)
        self.session.precomputing.connect(self.show_precomputing)
        self.session.mesh_shown.connect(self._mesh_shown)
        self.session.frame_shown.connect(self._frame_shown)
        self.worker = self.session.worker
        self.worker.signals.failed.connect(self.show_solver_failure)
        self.worker.signals.settling.connect(self.show_settling)
        # widgets outside the canvas cost a window composition each: a few updates a second
        self.throttled_status = qthrottled(self.show_solve_status, timeout=250, parent=self)
        self.tools = {"contour": ContourTool(self), "select": SelectTool(self),
                      "handles": HandleTool(self), "brush": BrushTool(self), "none": Tool(self)}
        self.files = FilesController(self)
        self.objects = ObjectsController(self)
        self.exports = ExportsController(self)
        self.params = ParamsController(self)
        self.help = HelpController(self)
        self.view = ViewController(self)
        build_panels(self)
        self.keyframes = KeyframesController(self)
        self.pins = PinAngleController(self)
        self.playback = PlaybackController(self)
        self.rig = RigController(self)
        self.bone_limits = BoneLimitsController(self)  # on the rig's bone tool
        self.doc.move_playhead = self.show_playhead
        self._build_actions()
        WindowShortcuts(self).watch(self)
        build_status(self)
        self.hint_line = HintLine(self)
        placement.place(self)
        self.doc.state_changed.connect(self._state_changed)
        self.doc.opened.connect(self._opened)
        self.doc.image_changed.connect(self._image_changed)
        # the window's own slot: Qt drops it with the window (the undo stack outlives it)
        self.doc.undo_stack.cleanChanged.connect(self._update_title)
        self.doc.undo_stack.indexChanged.connect(self._update_title)
        self.autosave_timer = QTimer(self)
        self.autosave_timer.setInterval(round(autosave_seconds() * 1000))
        self.autosave_timer.timeout.connect(self.files.autosave)
        self.autosave_timer.start()
        self._status_timer = QTimer(self)
        self._status_timer.setInterval(500)
        self._status_timer.timeout.connect(self.show_fps)
        self._status_timer.start()
        self.set_mode("deform")
        self.files.update_title()

    # --- construction -------------------------------------------------------------
    def _build_actions(self) -> None:
        undo = self.doc.undo_stack.createUndoAction(self, "&Undo")
        redo = self.doc.undo_stack.createRedoAction(self, "&Redo")
        acts, menus = build_actions(self, {
            "undo": undo, "redo": redo, "recent": self.files.recent_menu,
            "parameters_dock": self.params_dock.toggleViewAction(),
            "energy_dock": self.plot_dock.toggleViewAction(),
            "timeline_dock": self.timeline_dock.toggleViewAction(),
            "dope_dock": self.rig.dope_dock.toggleViewAction(),
            "curve_dock": self.rig.curve_dock.toggleViewAction(),
            "auto_key": self.rig.auto_key_action})
        menus["&File"].aboutToShow.connect(self.files.rebuild_recent)  # other editors add to it
        self.mode_actions = {key: acts[key] for key in ("deform", "resize")}
        self.tool_actions = {key: acts[key]
                             for key in ("contour", "select", "handles", "bones", "brush")}
        acts["bones"].toggled.connect(self.rig.show_docks)
        self.protect_actions = {"faces": acts["protect_faces"], "skin": acts["protect_skin"]}
        self.alpha_action, self.layers_action = acts["alpha"], acts["layers"]
        self.wire_action, self.saliency_action = acts["wireframe"], acts["saliency"]
        self.mask_action = acts["protect_mask"]
        self.files.rebuild_recent()

    # --- modes and tools -------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        self.doc.mode = mode
        self.mode_actions[mode].setChecked(True)
        self.panels.setCurrentIndex(0 if mode == "deform" else 1)
        self.tool_actions["contour"].setEnabled(mode == "deform")
        self.tool_actions["select"].setEnabled(mode == "deform")
        self.tool_actions["handles"].setEnabled(mode == "deform")
        self.tool_actions["bones"].setEnabled(mode == "deform")
        self.tool_actions["brush"].setEnabled(mode == "resize")
        for act in self.protect_actions.values():
            act.setEnabled(mode == "resize")
        if mode == "deform":
            self.set_tool("handles" if self.doc.state.closed else "contour")
        else:
            self.set_tool("none")
        placement.show_mode_docks(self, mode)
        self.canvas.show_vacated(False)
        self.show_panels()
        self.session.sync()
        self.canvas.fit()

    def set_tool(self, key: str) -> None:
        if key in self.tool_actions:
            self.tool_actions[key].setChecked(True)
        else:
            for act in self.tool_actions.values():
                act.setChecked(False)
        self.canvas.tool = self.tools[key]
        self.view.follow_tool(key == "brush")
        self.show_hint()
        self.canvas.update()

    def escape(self) -> None:
        """Escape, wherever the focus is in the window: the canvas's tool takes it (a drag
        or lasso cancelled, the brush put down)."""
        self.canvas.tool.key(QKeyEvent(QEvent.KeyPress, Qt.Key_Escape, Qt.NoModifier))

    def show_hint(self) -> None:
        """Say in the status bar what to do next (ebd.editor.hints)."""
        self.hint_line.refresh()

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
    def tool_action(self, key: str) -> None:
        """A tool's action (its shortcut or menu entry): the brush's again puts it down."""
        if key == "brush" and self.canvas.tool is self.tools["brush"]:
            self.set_tool("none")
        else:
            self.set_tool(key)

    def set_brush_radius(self, r: float) -> None:
        self.tools["brush"].radius = float(r)

    def show_panels(self) -> None:
        self.deform_panel.show_state(self.doc.state)
        if self.doc.image is not None:
            self.resize_panel.show_state(self.doc.state, self.doc.size)

    # --- what the solver session shows ---------------------------------------------
    def _mesh_shown(self, ready: MeshReady) -> None:
        deform = ready.kind == "triangle"
        if deform:
            self.show_active_vertices()
        # a scene's mesh holds every object's; the density control counts the edited one's
        scene, kind = ("scene: ", "triangles") if deform else ("", "grid triangles")
        info = (f"{scene}{len(ready.rest)}{NBSP}vertices, {len(ready.triangles)}{NBSP}{kind}; "
                f"precompute {ready.precompute_ms:.0f}{NBSP}ms")
        (self.deform_panel if deform else self.resize_panel).info.setText(info)
        self.status_mesh.set_whole(info)
        self.keyframes.update_onion(request=True)

    def _frame_shown(self, frame: Frame) -> None:
        if frame.converged:  # the settled figures at once
            self.throttled_status.cancel()
            self.show_solve_status(frame)
        else:
            self.throttled_status(frame)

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
        return run_comparison(self)

    def _state_changed(self) -> None:
        s, tools = self.doc.state, self.tools
        tools["handles"].selected &= set(range(len(s.targets)))
        if self.canvas.show_mask:
            self.canvas.set_mask(s.protect, s.keep)
        if s.contour:
            self.alpha_button.hide()
        if self.doc.mode == "deform" and not s.closed and self.canvas.tool is tools["handles"]:
            self.set_tool("contour")
        self.show_panels()
        self.timeline.show_state(s)
        self.show_hint()
        frame_follows = self.session.sync()
        self.keyframes.update_onion(request=True)
        if not frame_follows:  # otherwise the solver's frame repaints, with everything new
            self.canvas.update()

    def _opened(self) -> None:
        """A new document: nothing of the last one's session carried over (its playback,
        frame or Auto-Key)."""
        self.playback.stop()
        self.show_saved_playback()
        self.rig.start_over()

    def show_saved_playback(self) -> None:
        """The timeline as the document was saved: its range and mode, the playhead at the
        frame it was saved at (the document's pose is the pose shown there); nothing
        emitted."""
        self.timeline.start_over(self.doc.play_range, self.doc.state.n_frames)
        self.show_playhead(self.keyframes.current_frame)

    def show_playhead(self, frame: int) -> None:
        """Move the playhead to ``frame`` without posing the document there: the timeline,
        the dope sheet and the onion skin (an undone or redone reload's)."""
        self.timeline.show_playhead(frame)
        self.rig.show_frame(frame)
        self.keyframes.update_onion(request=True)

    def _image_changed(self) -> None:
        self.session.image_changed()
        for panel in (self.deform_panel, self.resize_panel):  # the old image's figures
            panel.info.clear()
        self.canvas.set_image(self.doc.image)
        self.set_mode(self.doc.mode)
        self.files.remember_recent(self.doc.path or self.doc.image_path)
        self.objects.offer_alpha()
        self.objects.offer_layers()
        self._show_fill()

    def _show_fill(self) -> None:
        """The fill combo is off while the objects are layers: the other layers, not a
        fill, are under them."""
        combo = self.deform_panel.params.widget("fill")
        layered = self.doc.backdrop is not None
        combo.setEnabled(not layered)
        combo.setToolTip("The file's other layers are under the objects: nothing is filled"
                         if layered else self.fill_tip)

    def show_active_vertices(self) -> None:
        """The active object's vertex count and density in its panel."""
        part = shown.active_part(self.session.mesh, self.doc.state)
        if part is not None:
            self.deform_panel.show_vertices(len(part.mesh.points), part.problem.contour,
                                            part.problem.max_area)

    def _update_title(self, *_) -> None:
        self.files.update_title()

    def screenshot(self):
        """The whole window as a QImage, the OpenGL canvas included."""
        image = self.grab().toImage()
        painter = QPainter(image)
        painter.drawImage(self.canvas_box.mapTo(self, QPoint(0, 0)), self.canvas.grabFramebuffer())
        painter.end()
        return image

    # --- the tools' interface (ToolHost) and the controllers' public names ------------
    mesh = property(lambda self: self.session.mesh, doc="The mesh on screen (the canvas's).")
    last_frame = property(lambda self: self.session.last_frame)
    generation = property(lambda self: self.session.generation)
    posted_seq = property(lambda self: self.session.posted_seq)
    outline_job = property(lambda self: self.objects.outline_job)
    recent_menu = property(lambda self: self.files.recent_menu)
    current_frame = property(lambda self: self.keyframes.current_frame)

    @property
    def recovery_slot(self):
        """Where this window autosaves its document (the files controller's)."""
        return self.files.recovery_slot

    @recovery_slot.setter
    def recovery_slot(self, slot) -> None:
        self.files.recovery_slot = slot

    def sync(self) -> bool:
        return self.session.sync()

    def post_targets(self) -> None:
        self.session.post_targets()

    def wait_converged(self, timeout_s: float = 30.0, background: bool = False) -> bool:
        return self.session.wait_converged(timeout_s, background)

    def rest_point(self, p: np.ndarray) -> np.ndarray | None:
        return shown.rest_point_under(self.mesh, self.doc.state, self.canvas.vertices, p)

    def object_under(self, p: np.ndarray) -> int | None:
        return shown.object_under(self.mesh, self.doc.state, self.canvas.vertices, p)

    def vertex_taken(self, rest: np.ndarray, ignore: int | None = None) -> bool:
        return shown.vertex_taken(shown.active_part(self.mesh, self.doc.state), rest, ignore)

    def shown_part(self) -> tuple[np.ndarray, np.ndarray] | None:
        return shown.shown_part(self.mesh, self.doc.state, self.canvas.vertices)

    def active_part(self):
        """The active object's prepared part of the mesh on screen (None: not meshed)."""
        return shown.active_part(self.mesh, self.doc.state)

    def delete_handles(self) -> None:
        self.tools["handles"].delete_selected()

    # the controllers' methods, by the names they had on the window
    maybe_save = _delegate("files", "maybe_save")
    open_dialog = _delegate("files", "open_dialog")
    open_path = _delegate("files", "open_path")
    load_path = _delegate("files", "load_path")
    save = _delegate("files", "save")
    save_as = _delegate("files", "save_as")
    autosave = _delegate("files", "autosave")
    offer_recovery = _delegate("files", "offer_recovery")
    new_object = _delegate("objects", "new_object")
    next_object = _delegate("objects", "next_object")
    select_object = _delegate("objects", "select_object")
    delete_object = _delegate("objects", "delete_object")
    move_in_depth = _delegate("objects", "move_in_depth")
    reset_pose = _delegate("objects", "reset_pose")
    clear_contour = _delegate("objects", "clear_contour")
    object_from_alpha = _delegate("objects", "object_from_alpha")
    objects_from_layers = _delegate("objects", "objects_from_layers")
    grabcut_object = _delegate("objects", "grabcut_object")
    export_dialog = _delegate("exports", "export_dialog")
    export = _delegate("exports", "export")
    export_animation_dialog = _delegate("exports", "export_animation_dialog")
    export_animation = _delegate("exports", "export_animation")
    protect_automatically = _delegate("params", "protect_automatically")
    set_keyframe = _delegate("keyframes", "set_keyframe")
    move_keyframe = _delegate("keyframes", "move_keyframe")

    # the status bar's figures (ebd.editor.docks)
    show_precomputing = docks.show_precomputing
    show_solve_status = docks.show_solve_status
    show_solver_failure = docks.show_solver_failure
    show_settling = docks.show_settling
    show_fps = docks.show_fps

    # --- window events ------------------------------------------------------------------------
    def closeEvent(self, event) -> None:  # noqa: N802 - Qt API
        apply_typed_value()  # a number typed and not yet entered is part of the work
        if not self.files.maybe_save():
            event.ignore()
            return
        placement.remember(self)
        self.session.close()
        if any(not ended for _, ended in self._jobs):
            QThreadPool.globalInstance().waitForDone()  # a cancelled job finishes first
        self.files.replace_slot(None)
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
        if self.files.maybe_save():
            self.files.open_path(path)
