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
    QHeaderView,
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
from ebd.editor.words import FIGURE_WORDS, counted, method_words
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
        screen = parent.screen().availableGeometry()
        self.resize(min(1200, screen.width() * 9 // 10), min(720, screen.height() * 9 // 10))
        self.kind = comp.kind
        self.fitted = False  # the zoom fits the pictures to the width, until the user zooms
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
            button = QPushButton("Use")
            button.setEnabled(entry.method in usable)
            button.setToolTip(f"Use {entry.method} in the editor")
            if entry.method not in usable:
                button.setToolTip("The editor has no such method (the command line has)")
            button.clicked.connect(lambda _=False, m=entry.method: self.use(m))
            self.use_buttons[entry.method] = button
            name = _wrapped_label(f"<b>{entry.method}</b><br>"
                                  f"{method_words(comp.kind, entry.method)}")
            grid.addWidget(name, 0, j)
            grid.addWidget(label, 1, j, Qt.AlignCenter)
            grid.addWidget(_wrapped_label(caption_words(entry)), 2, j)
            grid.addWidget(button, 3, j, Qt.AlignCenter)
        self.columns = len(comp.entries)
        cells = QWidget()
        cells.setLayout(grid)
        self.scroll = scroll = QScrollArea()
        scroll.setWidget(cells)
        scroll.setWidgetResizable(True)
        self.zoom_label = QLabel()
        self.zoom = QSlider(Qt.Horizontal)
        self.zoom.setRange(*ZOOM_RANGE)
        self.zoom.setValue(self.fit_percent())
        self.zoom.valueChanged.connect(self._zoomed)
        self.zoom.sliderMoved.connect(self._zoomed_by_user)
        actual = QPushButton("1:1")
        actual.setToolTip("The pictures at their own size")
        actual.clicked.connect(lambda: self._zoomed_by_user(100))
        zoom_row = QHBoxLayout()
        zoom_row.addWidget(QLabel("Zoom"))
        zoom_row.addWidget(self.zoom, 1)
        zoom_row.addWidget(self.zoom_label)
        zoom_row.addWidget(actual)
        self._zoomed(self.zoom.value())
        table_rows = compare.table_rows([comp])
        self.table = QTableWidget(len(table_rows), len(compare.COLUMNS))
        for j, c in enumerate(compare.COLUMNS):
            header = QTableWidgetItem(FIGURE_WORDS[c][0])
            header.setToolTip(FIGURE_WORDS[c][1])
            self.table.setHorizontalHeaderItem(j, header)
        for i, r in enumerate(table_rows):
            for j, c in enumerate(compare.COLUMNS):
                item = QTableWidgetItem("n/a" if r[c] is None else str(r[c]))
                if c == "method":
                    item.setToolTip(method_words(comp.kind, r[c]))
                self.table.setItem(i, j, item)
        self.table.verticalHeader().hide()
        # the columns share the width: no sideways scrolling
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.Stretch)
        self.table.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        buttons = QDialogButtonBox(QDialogButtonBox.Save | QDialogButtonBox.Close)
        buttons.accepted.connect(self.save_figure)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addLayout(zoom_row)
        layout.addWidget(scroll, 3)
        layout.addWidget(self.table, 1)
        layout.addWidget(buttons)
        self.fitted = True

    def fit_percent(self) -> int:
        """The zoom (%) at which every picture shows side by side in the dialog's width,
        at most :data:`THUMB_HEIGHT` high."""
        sizes = [p.size() for _, p in self.pictures.values()]
        height = max(1, max(s.height() for s in sizes))
        width = max(1, sum(s.width() for s in sizes))
        spacing = self.scroll.widget().layout().horizontalSpacing() * (self.columns + 1)
        room = self.width() - spacing - 2 * self.layout_margin() - 24  # a vertical scrollbar
        percent = min(100 * THUMB_HEIGHT / height, 100 * room / width)
        return int(np.clip(np.floor(percent), *ZOOM_RANGE))

    def layout_margin(self) -> int:
        layout = self.layout()
        return 11 if layout is None else layout.contentsMargins().left()

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        if self.fitted:
            self.zoom.setValue(self.fit_percent())

    def _zoomed_by_user(self, percent: int) -> None:
        self.fitted = False
        self.zoom.setValue(percent)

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


def _wrapped_label(text: str) -> QLabel:
    """A centred label that wraps rather than widen its column."""
    label = QLabel(text)
    label.setWordWrap(True)
    label.setAlignment(Qt.AlignHCenter | Qt.AlignTop)
    label.setMinimumWidth(60)
    return label


def caption_words(entry: compare.Entry) -> str:
    """A method's figures under its picture, in words."""
    m = entry.metrics
    if m.get("distortion") is None:
        return f"{m['time_s'] * 1e3:.0f} ms"
    parts = [f"{m['foldovers']} folded", counted(m["iterations"], "iteration"),
             f"distortion {m['distortion']:.3f}"]
    if m.get("rigidity") is not None:
        parts.append(f"stretch {m['rigidity']:.3f}")
    return " \u00b7 ".join(parts)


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
    dialog.setAttribute(Qt.WA_DeleteOnClose)  # its pictures go with it, not with the window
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
