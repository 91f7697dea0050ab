"""What the editor's controllers and dock builders use of the main window.

:class:`ebd.editor.window.MainWindow` provides it; naming this protocol instead of the
window keeps the controllers below the window in the import graph.
"""
from __future__ import annotations

from typing import Any, Protocol

from PySide6.QtWidgets import QDockWidget, QLabel, QStatusBar, QWidget

from ebd.editor.canvas import Canvas
from ebd.editor.document import Document
from ebd.editor.session import SolverSession


class EditorWindow(Protocol):
    """The main window, as its controllers and docks see it."""

    doc: Document
    canvas: Canvas
    session: SolverSession
    tools: dict[str, Any]  # the tools by key
    mode_actions: dict[str, Any]  # the Deform and Resize actions
    files: Any  # the FilesController
    objects: Any  # the ObjectsController
    rig: Any  # the RigController
    exports: Any  # the ExportsController
    params: Any  # the ParamsController
    keyframes: Any  # the KeyframesController
    timeline: Any  # the Timeline widget
    timeline_dock: QDockWidget
    deform_panel: Any  # the DeformPanel
    resize_panel: Any  # the ResizePanel
    panels: Any  # the dock holding the parameter panels
    params_dock: QDockWidget
    plot: Any  # the energy plot
    plot_dock: QDockWidget
    curve: Any  # the energy plot's curve
    fill_tip: str
    alpha_action: Any
    alpha_button: QWidget
    layers_action: Any
    mask_action: Any  # View > Protect Mask
    layers_button: QWidget
    status_fps: QLabel
    status_iter: QLabel
    status_time: QLabel
    throttled_status: Any  # show_solve_status, at most a few times a second
    status_mesh: Any  # the mesh's figures (an ElidedLabel)
    animation_wanted: list[bool]  # the animation docks' visibility in Deform mode, as left
    busy: QWidget  # the status bar's busy bar

    def statusBar(self) -> QStatusBar: ...  # noqa: N802 (Qt's name)
    def addDockWidget(self, *args: Any) -> None: ...  # noqa: N802 (Qt's name)
    def resizeDocks(self, *args: Any) -> None: ...  # noqa: N802 (Qt's name)
    def tabifyDockWidget(self, *args: Any) -> None: ...  # noqa: N802 (Qt's name)
    def screen(self) -> Any: ...
    def resize(self, *args: Any) -> None: ...
    def move(self, *args: Any) -> None: ...
    def saveGeometry(self) -> Any: ...  # noqa: N802 (Qt's name)
    def restoreGeometry(self, geometry: Any) -> bool: ...  # noqa: N802 (Qt's name)
    def saveState(self) -> Any: ...  # noqa: N802 (Qt's name)
    def restoreState(self, state: Any) -> bool: ...  # noqa: N802 (Qt's name)
    def setWindowTitle(self, title: str) -> None: ...  # noqa: N802 (Qt's name)
    def setWindowModified(self, modified: bool) -> None: ...  # noqa: N802 (Qt's name)
    def note(self, text: str) -> None: ...
    def set_mode(self, mode: str) -> None: ...
    def show_saved_playback(self) -> None: ...
    def show_playhead(self, frame: int) -> None: ...
    def set_tool(self, key: str) -> None: ...
    def tool_done(self, key: str) -> None: ...
    def show_panels(self) -> None: ...
    def show_active_vertices(self) -> None: ...
    def set_brush_radius(self, radius: float) -> None: ...
    def keep_job(self, job: Any) -> None: ...
