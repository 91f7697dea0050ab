"""The compare view: every method on the current image or project, side by side."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QMessageBox,
    QProgressDialog,
    QPushButton,
    QScrollArea,
    QSlider,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import create_worker

from ebd.editor.exporter import check_export_paths
from ebd.editor.worker import first_line
from ebd.io.files import save_image
from ebd.jobs import compare
from ebd.solver.deform import METHODS as DEFORM_METHODS
from ebd.solver.resize import METHODS as RESIZE_METHODS

#: The thumbnails' height (px) when the dialog opens, and the zoom slider's range (% of
#: the pictures' own size).
THUMB_HEIGHT = 260
ZOOM_RANGE = (10, 400)


def _pixmap(rgb: np.ndarray) -> QPixmap:
    rgb = np.ascontiguousarray(rgb[..., :3])
    h, w = rgb.shape[:2]
    return QPixmap.fromImage(QImage(rgb.data, w, h, 3 * w, QImage.Format_RGB888).copy())


class CompareDialog(QDialog):
    """Each method's picture with its caption and a "Use this method" button, a zoom for
    them all, and the metrics table; Save writes the labelled figure."""

    #: a method the user chose to use (the comparison's kind: "deform" or "resize")
    method_chosen = Signal(str, str)

    def __init__(self, parent, comp: compare.Comparison, pictures: list[np.ndarray]):
        super().__init__(parent)
        self.setWindowTitle(f"Compare methods — {comp.name}")
        self.resize(1200, 640)
        self.kind = comp.kind
        rows = [(comp.name, [(e.method, pic, compare.caption(e))
                             for e, pic in zip(comp.entries, pictures)])]
        self.figure = np.asarray(compare.figure(rows, cell_height=THUMB_HEIGHT))
        usable = DEFORM_METHODS if comp.kind == "deform" else RESIZE_METHODS
        grid = QGridLayout()
        self.pictures: dict[str, tuple[QLabel, QPixmap]] = {}
        self.use_buttons: dict[str, QPushButton] = {}
        for j, (entry, pic) in enumerate(zip(comp.entries, pictures)):
            label = QLabel()
            label.setAlignment(Qt.AlignCenter)
            self.pictures[entry.method] = (label, _pixmap(pic))
            button = QPushButton("Use this method")
            button.setEnabled(entry.method in usable)
            if entry.method not in usable:
                button.setToolTip("The editor has no such method (the command line has)")
            button.clicked.connect(lambda _=False, m=entry.method: self.use(m))
            self.use_buttons[entry.method] = button
            grid.addWidget(QLabel(f"<b>{entry.method}</b>"), 0, j, Qt.AlignCenter)
            grid.addWidget(label, 1, j, Qt.AlignCenter)
            grid.addWidget(QLabel(compare.caption(entry)), 2, j, Qt.AlignCenter)
            grid.addWidget(button, 3, j, Qt.AlignCenter)
        cells = QWidget()
        cells.setLayout(grid)
        scroll = QScrollArea()
        scroll.setWidget(cells)
        scroll.setWidgetResizable(True)
        picture_h = max(1, max(p.shape[0] for p in pictures))
        self.zoom_label = QLabel()
        self.zoom = QSlider(Qt.Horizontal)
        self.zoom.setRange(*ZOOM_RANGE)
        self.zoom.setValue(int(np.clip(round(100 * THUMB_HEIGHT / picture_h), *ZOOM_RANGE)))
        self.zoom.valueChanged.connect(self._zoomed)
        actual = QPushButton("1:1")
        actual.setToolTip("The pictures at their own size")
        actual.clicked.connect(lambda: self.zoom.setValue(100))
        zoom_row = QHBoxLayout()
        zoom_row.addWidget(QLabel("Zoom"))
        zoom_row.addWidget(self.zoom, 1)
        zoom_row.addWidget(self.zoom_label)
        zoom_row.addWidget(actual)
        self._zoomed(self.zoom.value())
        table_rows = compare.table_rows([comp])
        self.table = QTableWidget(len(table_rows), len(compare.COLUMNS))
        self.table.setHorizontalHeaderLabels(list(compare.COLUMNS))
        for i, r in enumerate(table_rows):
            for j, c in enumerate(compare.COLUMNS):
                self.table.setItem(i, j, QTableWidgetItem("n/a" if r[c] is None else str(r[c])))
        self.table.resizeColumnsToContents()
        buttons = QDialogButtonBox(QDialogButtonBox.Save | QDialogButtonBox.Close)
        buttons.accepted.connect(self.save_figure)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addLayout(zoom_row)
        layout.addWidget(scroll, 3)
        layout.addWidget(self.table, 1)
        layout.addWidget(buttons)

    def _zoomed(self, percent: int) -> None:
        """Show every picture at ``percent`` of its own size."""
        self.zoom_label.setText(f"{percent}%")
        for label, pixmap in self.pictures.values():
            size = pixmap.size() * (percent / 100)
            label.setPixmap(pixmap.scaled(size, Qt.KeepAspectRatio, Qt.SmoothTransformation))

    def use(self, method: str) -> None:
        """Use ``method`` in the editor (one undo step there)."""
        self.method_chosen.emit(self.kind, method)

    def save_figure(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save figure", str(Path.home() / "compare.png"),
                                              "PNG (*.png);;JPEG (*.jpg *.jpeg)")
        if not path:
            return
        rgba = np.dstack([self.figure, np.full(self.figure.shape[:2], 255, np.uint8)])
        try:
            plan = check_export_paths(self.parent().doc, path)
            save_image(path, rgba)
            plan.remember()
        except Exception as exc:  # UserError or OSError: say it, keep the dialog
            QMessageBox.warning(self, "Cannot save", str(exc))


def run_comparison(window) -> CompareDialog | None:
    """Compare the methods on the window's image (resize mode) or object (deform mode)."""
    doc, s = window.doc, window.doc.state
    if doc.image is None:
        return None
    name = (doc.path or doc.image_path or Path("untitled")).name.removesuffix(".ebd.json")
    if doc.mode == "deform":
        if not (s.closed and s.rest):
            QMessageBox.warning(window, "Compare methods",
                                "Draw a contour and add handles first.")
            return None
        worker = create_worker(compare.compare_deform, name, doc.to_project(), doc.image,
                               compare.DEFORM_COMPARE, doc.backdrop, _start_thread=False,
                               _ignore_errors=True)
    else:
        worker = create_worker(compare.compare_resize, name, doc.image, tuple(s.out_size),
                               compare.RESIZE_METHODS, s.cell, s.gamma, s.protect,
                               _start_thread=False, _ignore_errors=True)
    progress = QProgressDialog("Solving every method…", "Cancel", 0, 0, window)
    progress.setWindowTitle("Compare methods")
    result: dict = {}

    def end(key: str, value) -> None:
        """The first call says how it ended (a cancelled job finishes unseen)."""
        if not result:
            result[key] = value
        progress.done(0)

    worker.returned.connect(lambda comp: end("comp", comp))
    worker.errored.connect(lambda exc: end("error", first_line(exc)))
    worker.finished.connect(lambda: end("error", "the comparison ended without a result"))
    progress.canceled.connect(lambda: end("cancelled", None))
    window.keep_job(worker)
    worker.start()
    progress.exec()
    if "cancelled" in result:
        return None
    if "error" in result:
        QMessageBox.warning(window, "Compare methods", result["error"])
        return None
    comp = result["comp"]

    def render(c: compare.Comparison, entry: compare.Entry) -> np.ndarray:
        out = window.canvas.render_mesh(c.image, c.rest, c.triangles, entry.vertices,
                                        entry.output_size, c.background,
                                        samples=4 if c.kind == "deform" else 0)
        out[..., 3] = 255
        return out
    dialog = CompareDialog(window, comp, compare.render_comparison(comp, render))
    dialog.method_chosen.connect(lambda kind, method: _use_method(window, kind, method))
    dialog.show()
    return dialog


def _use_method(window, kind: str, method: str) -> None:
    """Choose ``method`` in the window's panel, as the user would: one undo step."""
    if kind == "deform":
        window.deform_panel.params["deform_method"] = method
    else:
        window.resize_panel.params["resize_method"] = method
    window.note(f"Method: {method}")
