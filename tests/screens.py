"""``python -m tests.screens OUTDIR``: the editor on the bundled sample at each screen
size of :data:`SIZES` (device pixels, at this process's ``QT_SCALE_FACTOR``), in both
modes: a screenshot of each, and ``OUTDIR/report.json`` with the overlaps found by
widget geometry. tests/test_editor_screens.py runs it once per scale factor (Qt reads
the factor only at start)."""
from __future__ import annotations

import json
import os
import sys
import time
from itertools import combinations
from pathlib import Path

from PySide6.QtCore import QPoint, QRect
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QLayout,
    QMainWindow,
    QSizePolicy,
    QToolBar,
    QWidget,
)

#: Screen sizes (device pixels): a small laptop, the most common laptop, full HD.
SIZES = ((1024, 640), (1366, 768), (1920, 1080))


def in_window(window: QMainWindow, widget: QWidget) -> QRect:
    """``widget``'s rectangle in ``window``'s coordinates."""
    return QRect(widget.mapTo(window, QPoint(0, 0)), widget.size())


def parts(window: QMainWindow) -> dict[str, QRect]:
    """The window's visible panels: the menu bar, the toolbars, the canvas, the docks
    (docked) and the status bar, by name."""
    found = {"menu bar": window.menuBar(), "canvas": window.centralWidget(),
             "status bar": window.statusBar()}
    for bar in window.findChildren(QToolBar):
        found[f"toolbar {bar.objectName()}"] = bar
    for dock in window.findChildren(QDockWidget):
        if not dock.isFloating():
            found[f"dock {dock.objectName()}"] = dock
    return {name: in_window(window, w) for name, w in found.items() if w.isVisible()}


def _laid_out(layout: QLayout) -> list[QWidget]:
    """The visible widgets a layout places, through its nested layouts."""
    out = []
    for i in range(layout.count()):
        item = layout.itemAt(i)
        if item.widget() is not None and item.widget().isVisible():
            out.append(item.widget())
        elif item.layout() is not None:
            out += _laid_out(item.layout())
    return out


def squeezed(widget: QWidget) -> bool:
    """Whether a layout gave ``widget`` less than its minimum size (rows of a form too
    short for them shrink to nothing)."""
    hint, policy = widget.minimumSizeHint(), widget.sizePolicy()
    width = widget.minimumWidth() or hint.width()
    height = widget.minimumHeight() or hint.height()
    return ((policy.horizontalPolicy() != QSizePolicy.Ignored and widget.width() < width)
            or (policy.verticalPolicy() != QSizePolicy.Ignored and widget.height() < height))


def overlaps(window: QMainWindow) -> list[str]:
    """Every pair of the window's panels that intersect, every panel reaching outside the
    window, and inside the docks every pair of widgets one layout placed over each
    other, and every widget a layout placed beyond its widget's edge or gave less than
    its minimum size (a squeezed form)."""
    found = []
    rects = parts(window)
    for (a, ra), (b, rb) in combinations(rects.items(), 2):
        if ra.intersects(rb):
            found.append(f"{a} {ra.getRect()} and {b} {rb.getRect()}")
    for name, r in rects.items():
        if not window.rect().contains(r):
            found.append(f"{name} {r.getRect()} outside the window {window.rect().getRect()}")
    for dock in window.findChildren(QDockWidget):
        for holder in [dock, *dock.findChildren(QWidget)]:
            if not holder.isVisible() or holder.layout() is None:
                continue
            placed = _laid_out(holder.layout())
            for a, b in combinations(placed, 2):
                if a.geometry().intersects(b.geometry()):
                    found.append(f"in {dock.objectName()}: {type(a).__name__} "
                                 f"{a.geometry().getRect()} over {type(b).__name__} "
                                 f"{b.geometry().getRect()}")
            for a in placed:
                if not holder.rect().contains(a.geometry()) or squeezed(a):
                    found.append(f"in {dock.objectName()}: {type(a).__name__} "
                                 f"{a.geometry().getRect()} squeezed or cut off in "
                                 f"{type(holder).__name__} {holder.rect().getRect()}")
    return found


def settle(app: QApplication, condition, timeout_s: float = 20.0) -> bool:
    """Process events until ``condition()`` holds (false after ``timeout_s``)."""
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            return False
        app.processEvents()
    return True


def main(out: Path) -> int:
    from ebd.editor.files import SAMPLE
    from ebd.editor.main import start_application
    from ebd.editor.window import MainWindow
    from ebd.resources import asset_path

    app = start_application("ebd-editor-screens")
    window = MainWindow()
    report = {"scale": os.environ.get("QT_SCALE_FACTOR", "1"),
              "available": window.screen().availableGeometry().getRect(),
              "first": window.geometry().getRect(), "shots": []}
    window.show()
    window.open_path(asset_path(SAMPLE))
    converged = True
    scale = window.devicePixelRatio()
    swapped: list = []
    window.canvas.frameSwapped.connect(lambda: swapped.append(True))
    for mode in ("deform", "resize"):
        window.set_mode(mode)
        converged = window.wait_converged(60, background=mode == "deform") and converged
        for w, h in SIZES:
            wanted = (round(w / scale), round(h / scale))
            window.resize(*wanted)
            reached = settle(app, lambda: window.size().toTuple() == wanted)
            c = window.canvas
            # the canvas learns its new size from the window system, a moment later
            refit = settle(app, lambda: c.fitted() and c.zoom == c._fit_zoom(c.scene_size()),
                           5)
            swapped.clear()
            window.canvas.update()
            settle(app, lambda: swapped, 5)  # a frame drawn at the new size
            path = out / f"{mode}-{w}x{h}.png"
            window.screenshot().save(str(path))
            report["shots"].append({"mode": mode, "screen": [w, h], "wanted": wanted,
                                    "size": window.size().toTuple(), "reached": reached,
                                    "overlaps": overlaps(window), "png": path.name,
                                    "dpr": scale, "converged": converged,
                                    "refit": refit})
    (out / "report.json").write_text(json.dumps(report, indent=1))
    window.doc.undo_stack.setClean()
    window.close()
    window.worker.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
