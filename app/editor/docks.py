"""The editor window's docks and status bar: the parameter panels, the energy plot, the
timeline, and the status bar's labels and buttons, built onto the main window."""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDockWidget, QLabel, QProgressBar, QPushButton, QStackedWidget

from ebd.editor.hints import ElidedLabel
from ebd.editor.host import EditorWindow
from ebd.editor.panel import DeformPanel, ResizePanel
from ebd.editor.placement import scrolled
from ebd.editor.timeline import TimelinePanel
from ebd.editor.words import counted
from ebd.editor.worker import Frame
from ebd.model.prepare import overlap_words

#: What the panel and the status bar say while a precompute runs.
PRECOMPUTING = "Precomputing…"


def build_panels(window: EditorWindow) -> None:
    """The parameter panels (one per mode), the energy plot and the timeline, docked."""
    window.deform_panel = DeformPanel()
    window.fill_tip = window.deform_panel.params.widget("fill").toolTip()
    window.resize_panel = ResizePanel(window.tools["brush"].radius)
    window.deform_panel.changed.connect(window.params.param_changed)
    window.resize_panel.changed.connect(window.params.param_changed)
    window.resize_panel.clear_protect.connect(window.params.clear_protect)
    window.resize_panel.brush_changed.connect(window.set_brush_radius)
    window.resize_panel.brush_setting.connect(
        lambda name, value: setattr(window.tools["brush"], name, value))
    window.resize_panel.protect_auto.connect(window.params.protect_automatically)
    window.panels = QStackedWidget()
    window.panels.addWidget(scrolled(window.deform_panel))
    window.panels.addWidget(scrolled(window.resize_panel))
    window.params_dock = dock = QDockWidget("Parameters", window)
    dock.setObjectName("parameters")
    dock.setWidget(window.panels)
    window.addDockWidget(Qt.RightDockWidgetArea, dock)
    window.plot = pg.PlotWidget()
    window.plot.setLabel("bottom", "iteration")
    window.plot.setLabel("left", "energy")
    window.plot.setLogMode(y=True)
    window.plot.setMinimumSize(60, 40)
    window.curve = window.plot.plot([], [], pen=pg.mkPen((80, 180, 255), width=2), symbol="o",
                                symbolSize=4)
    window.plot_dock = QDockWidget("Energy per iteration", window)
    window.plot_dock.setObjectName("energy")
    window.plot_dock.setWidget(window.plot)
    window.addDockWidget(Qt.RightDockWidgetArea, window.plot_dock)
    window.timeline = TimelinePanel()
    window.timeline_dock = QDockWidget("Timeline", window)
    window.timeline_dock.setObjectName("timeline")
    window.timeline_dock.setWidget(scrolled(window.timeline, sideways=True))
    window.addDockWidget(Qt.BottomDockWidgetArea, window.timeline_dock)
    window.timeline.setting_changed.connect(window.params.param_changed)
    window.timeline.play_range_changed.connect(
        lambda play_range: setattr(window.doc, "play_range", play_range))
    window.timeline.export.connect(window.exports.export_animation_dialog)
    window.resizeDocks([dock, window.plot_dock], [600, 150], Qt.Vertical)


def build_status(window: EditorWindow) -> None:
    """The status bar's labels, the alpha and layer buttons and the busy bar."""
    window.status_iter, window.status_time, window.status_fps = QLabel(), QLabel(), QLabel()
    window.status_mesh = ElidedLabel()  # the mesh's figures, or that it is precomputed
    window.alpha_button = QPushButton("Use opaque region")
    window.alpha_button.setToolTip("Make the image's opaque region the object")
    window.alpha_button.clicked.connect(window.objects.object_from_alpha)
    window.alpha_button.hide()
    window.layers_button = QPushButton("Use layers as objects")
    window.layers_button.setToolTip("Make some of the file's layers the objects")
    window.layers_button.clicked.connect(lambda: window.objects.objects_from_layers())
    window.layers_button.hide()
    window.busy = QProgressBar()
    window.busy.setRange(0, 0)  # busy, no percentage
    window.busy.setMaximumWidth(120)
    window.busy.hide()
    # the mesh's figures give way to a passing message (which has the room of the bar's
    # normal widgets only: a permanent one that stretched left it none)
    window.statusBar().addWidget(window.status_mesh, 1)
    for w in (window.alpha_button, window.layers_button, window.busy, window.status_iter,
              window.status_time, window.status_fps):
        window.statusBar().addPermanentWidget(w)


def show_precomputing(window: EditorWindow, ready: bool) -> None:
    """Say in the panel and the status bar that a precompute runs (``ready``), or
    show no figures (nothing to mesh yet)."""
    panel = window.deform_panel if window.doc.mode == "deform" else window.resize_panel
    panel.info.setText(PRECOMPUTING if ready else "")
    window.status_mesh.set_whole(PRECOMPUTING if ready else "")


def show_solve_status(window: EditorWindow, frame: Frame) -> None:
    """Iterations, solve time and the energy plot of a frame."""
    state = "converged" if frame.converged else "refining…"
    window.status_iter.setText(f"{counted(frame.iterations, 'iteration')}, {state}")
    window.status_iter.setToolTip("")
    flips = len(frame.flipped) if frame.flipped is not None else 0
    folds = (f"; no fold-free map reaches these handles; {counted(flips, 'triangle')} "
             f"fold{'s' * (flips == 1)}"
             if frame.fold_free is False else f", {flips} flipped" if flips else "")
    if frame.overlapping:
        folds += "; " + overlap_words(list(frame.overlapping), len(window.doc.state.objects) > 1)
    window.status_time.setText(f"solve {frame.solve_ms:.1f} ms" + folds)
    if frame.energies:
        e = np.maximum(np.asarray(frame.energies), 1e-12)
        window.curve.setData(np.arange(1, len(e) + 1), e)


def show_settling(window: EditorWindow, generation: int) -> None:
    """Say that the settled solve of the current mesh runs (its frame's figures replace
    this): where the map folds, making it fold-free can take seconds."""
    if generation == window.session.generation:
        window.throttled_status.cancel()  # a preview's figures must not follow
        window.status_iter.setText("settling…")
        window.status_time.setText("")  # the last preview's time is not the settle's


def show_solver_failure(window: EditorWindow, message: str) -> None:
    """Say why the solve failed, and until a solve succeeds, that the picture is not the
    state's (the figures of the solve before would say converged)."""
    window.throttled_status.cancel()
    window.statusBar().showMessage(f"Solver error: {message}", 15000)
    window.status_iter.setText("not solved (hover for why)")
    window.status_iter.setToolTip(message)
    window.status_time.setText("")


def show_fps(window: EditorWindow) -> None:
    window.status_fps.setText(f"{window.canvas.fps():.0f} fps, draw "
                            f"{window.canvas.last_paint_ms:.1f} ms")
