"""The compare view: every method on the current image or project, side by side."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtGui import QImage, QPixmap
from PySide6.QtWidgets import (QDialog, QDialogButtonBox, QFileDialog, QLabel, QMessageBox,
                               QProgressDialog, QScrollArea, QTableWidget, QTableWidgetItem,
                               QVBoxLayout)
from superqt.utils import create_worker

from .. import compare
from ..files import save_image
from .worker import first_line


class CompareDialog(QDialog):
    """The figure and the metrics table of one comparison."""

    def __init__(self, parent, comp: compare.Comparison, pictures: list[np.ndarray]):
        super().__init__(parent)
        self.setWindowTitle(f"Compare methods — {comp.name}")
        self.resize(1200, 560)
        rows = [(comp.name, [(e.method, pic, compare.caption(e))
                             for e, pic in zip(comp.entries, pictures)])]
        self.figure = np.asarray(compare.figure(rows, cell_height=260))
        h, w = self.figure.shape[:2]
        qimage = QImage(self.figure.data, w, h, 3 * w, QImage.Format_RGB888).copy()
        label = QLabel()
        label.setPixmap(QPixmap.fromImage(qimage))
        scroll = QScrollArea()
        scroll.setWidget(label)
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
        layout.addWidget(scroll, 3)
        layout.addWidget(self.table, 1)
        layout.addWidget(buttons)

    def save_figure(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save figure", str(Path.home() / "compare.png"),
                                              "PNG (*.png);;JPEG (*.jpg *.jpeg)")
        if not path:
            return
        rgba = np.dstack([self.figure, np.full(self.figure.shape[:2], 255, np.uint8)])
        try:
            save_image(path, rgba)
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
                               _start_thread=False, _ignore_errors=True)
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
    dialog.show()
    return dialog
