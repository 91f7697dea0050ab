"""The Help menu: the keyboard-shortcut sheet (made from the same action list as the
menus, :data:`ebd.editor.actions.ACTIONS`) and the About box."""
from __future__ import annotations

from PySide6.QtWidgets import (
    QAbstractItemView,
    QDialog,
    QDialogButtonBox,
    QHeaderView,
    QMainWindow,
    QMessageBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
)

from ebd import __version__
from ebd.editor.actions import CANVAS_GESTURES, shortcut_sheet


def sheet_rows() -> list[tuple[str, str, str]]:
    """The sheet's rows, (where, what, keys): every action with a shortcut, in menu
    order, then the canvas's gestures."""
    return shortcut_sheet() + [("Canvas", what, how) for what, how in CANVAS_GESTURES]


class ShortcutSheet(QDialog):
    """A table of every shortcut and gesture, sized to show its rows without scrolling
    sideways."""

    def __init__(self, parent: QMainWindow):
        super().__init__(parent)
        self.setWindowTitle("Keyboard shortcuts")
        rows = sheet_rows()
        self.table = QTableWidget(len(rows), 3)
        self.table.setHorizontalHeaderLabels(["Menu", "Action", "Keys"])
        for i, row in enumerate(rows):
            for j, text in enumerate(row):
                self.table.setItem(i, j, QTableWidgetItem(text))
        self.table.verticalHeader().hide()
        self.table.setEditTriggers(QAbstractItemView.NoEditTriggers)
        self.table.setWordWrap(True)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(0, QHeaderView.ResizeToContents)
        header.setSectionResizeMode(1, QHeaderView.Stretch)
        header.setSectionResizeMode(2, QHeaderView.ResizeToContents)
        buttons = QDialogButtonBox(QDialogButtonBox.Close)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(self.table)
        layout.addWidget(buttons)
        screen = parent.screen().availableGeometry()
        self.resize(min(640, screen.width() * 9 // 10), min(720, screen.height() * 9 // 10))


class HelpController:
    """The Help menu's actions."""

    def __init__(self, window: QMainWindow):
        self.w = window
        self.sheet: ShortcutSheet | None = None

    def show_shortcuts(self) -> ShortcutSheet:
        """Show the shortcut sheet (one, raised again when it is open)."""
        if self.sheet is None:
            self.sheet = ShortcutSheet(self.w)
        self.sheet.show()
        self.sheet.raise_()
        return self.sheet

    def show_about(self) -> None:
        QMessageBox.about(self.w, "About EBD editor",
                          f"<p><b>EBD editor</b> {__version__}</p>"
                          "<p>Deforms and resizes images by energy minimisation, after "
                          "Karni, Freedman and Gotsman, <i>Energy-Based Image "
                          "Deformation</i> (2009).</p><p>Press F1 for the keys.</p>")
