"""The dialog that picks which of a Photoshop file's layers become objects."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QVBoxLayout,
)


class LayerDialog(QDialog):
    """A checkable list of layer names, top layer first; every layer but the bottom one
    (usually the background) is checked to begin with."""

    def __init__(self, names: list[str], parent=None):
        super().__init__(parent)
        self.setWindowTitle("Objects from layers")
        layout = QVBoxLayout(self)
        layout.addWidget(QLabel("Each checked layer becomes an object, traced from its "
                                "alpha;\nthe other layers are the background."))
        self.list = QListWidget()
        for i, name in reversed(list(enumerate(names))):
            item = QListWidgetItem(name)
            item.setFlags(item.flags() | Qt.ItemIsUserCheckable)
            item.setCheckState(Qt.Checked if i > 0 or len(names) == 1 else Qt.Unchecked)
            self.list.addItem(item)
        layout.addWidget(self.list)
        buttons = QDialogButtonBox(QDialogButtonBox.Ok | QDialogButtonBox.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout.addWidget(buttons)

    def chosen(self) -> list[str]:
        """The checked layers' names, bottom to top."""
        items = [self.list.item(i) for i in range(self.list.count())]
        return [item.text() for item in reversed(items) if item.checkState() == Qt.Checked]
