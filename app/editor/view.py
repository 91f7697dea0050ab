"""The View menu's switches: the protect mask (which the brush also shows while it is
down), the wireframe, the saliency heat map and the transparency backdrop."""
from __future__ import annotations

from PySide6.QtGui import QColor
from PySide6.QtWidgets import QColorDialog

from ebd.editor.host import EditorWindow
from ebd.editor.settings import remember_backdrop


class ViewController:
    """What the canvas shows over the picture, as the View menu sets it."""

    def __init__(self, window: EditorWindow):
        self.w, self.canvas = window, window.canvas
        self.mask_for_brush = False  # the brush turned the mask on (and puts it off)

    def follow_tool(self, brushing: bool) -> None:
        """Show the mask while the brush is down, unless the user showed it already."""
        if brushing and not self.w.mask_action.isChecked():
            self.mask_for_brush = True
            self.show_mask(True)
        elif not brushing and self.mask_for_brush:
            self.mask_for_brush = False
            self.show_mask(False)

    def show_mask(self, on: bool) -> None:
        """Show the protect and keep-size masks over the resized picture, or not."""
        self.w.mask_action.setChecked(on)
        self.canvas.show_mask = on
        s = self.w.doc.state
        self.canvas.set_mask(s.protect if on else None, s.keep if on else None)
        self.canvas.update()

    def toggle_mask(self, on: bool) -> None:
        """View > Protect Mask: the user's choice, which putting the brush down keeps."""
        self.mask_for_brush = False
        self.show_mask(on)

    def toggle_wireframe(self, on: bool) -> None:
        self.canvas.show_wireframe = on
        self.canvas.update()

    def toggle_saliency(self, on: bool) -> None:
        self.canvas.show_saliency = on
        self.canvas.update()

    def set_backdrop(self, colour: tuple[int, int, int] | None) -> None:
        """Draw transparent pixels over ``colour`` (RGB), or a checkerboard (None), in this
        editor and the next ones."""
        self.canvas.set_transparency(colour)
        remember_backdrop(colour)

    def pick_backdrop(self) -> None:
        current = self.canvas.transparency or (255, 255, 255)
        colour = QColorDialog.getColor(QColor(*current), self.w, "Transparency backdrop")
        if colour.isValid():
            self.set_backdrop((colour.red(), colour.green(), colour.blue()))
