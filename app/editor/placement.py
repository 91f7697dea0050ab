"""Where the main window lies and what it shows: its first size from the screen, its
geometry and docks as the last editor left them, and the docks each mode shows."""
from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, QRect, QSize, Qt
from PySide6.QtWidgets import (
    QAbstractSlider,
    QAbstractSpinBox,
    QApplication,
    QComboBox,
    QFrame,
    QScrollArea,
    QScrollBar,
    QWidget,
)

from ebd.editor.host import EditorWindow
from ebd.editor.settings import remember_window_layout, window_layout

#: The share of the available screen a first window takes, and the size it takes at
#: least (where the screen has it).
SCREEN_SHARE = 0.85
PREFERRED_MIN = QSize(960, 600)
#: The parameters dock's first width (px), where the window has room.
PARAMETERS_WIDTH = 340


def first_geometry(available: QRect) -> QRect:
    """A first window's frame: :data:`SCREEN_SHARE` of the ``available`` screen (no
    smaller than :data:`PREFERRED_MIN`, no larger than the screen), centred on it."""
    width = min(available.width(), max(round(available.width() * SCREEN_SHARE),
                                       PREFERRED_MIN.width()))
    height = min(available.height(), max(round(available.height() * SCREEN_SHARE),
                                         PREFERRED_MIN.height()))
    rect = QRect(0, 0, width, height)
    rect.moveCenter(available.center())
    return rect


#: The controls whose value a wheel turns: in a scrolled panel, only once clicked
#: (:class:`WheelScrollsPanels`).
WHEELED = (QAbstractSlider, QAbstractSpinBox, QComboBox)


class WheelScrollsPanels(QObject):
    """The event filter of a scrolled panel's widgets (:func:`scrolled`): a wheel over
    one of its sliders, spin boxes and lists scrolls the panel, as a pass of the pointer
    over it should, unless a click gave the control focus or the panel has nothing to
    scroll that way (then the wheel sets the control, as elsewhere). Widgets added to
    the panel later (a controller's field) are watched as they arrive."""

    def __init__(self, area: QScrollArea):
        super().__init__(area)
        self.area = area

    def watch(self, widget: QWidget) -> None:
        """Filter ``widget`` and everything in it: the arrival of children, and the wheel
        of its controls, each given focus only by a click or a tab, not by the wheel."""
        for each in (widget, *widget.findChildren(QWidget)):
            each.installEventFilter(self)  # once: Qt keeps one entry per filter
            if _wheeled(each) and each.focusPolicy() == Qt.WheelFocus:
                each.setFocusPolicy(Qt.StrongFocus)  # a control with no focus keeps none

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:  # noqa: N802 - Qt API
        kind = event.type()
        if kind in (QEvent.ChildAdded, QEvent.ChildPolished):  # polished: made whole
            if isinstance(event.child(), QWidget):
                self.watch(event.child())
            return False
        if kind != QEvent.Wheel or not _wheeled(watched):
            return False
        delta = event.angleDelta()
        bar = (self.area.verticalScrollBar() if abs(delta.y()) >= abs(delta.x())
               else self.area.horizontalScrollBar())
        if watched.hasFocus() or bar.maximum() == bar.minimum():
            return False  # the control takes it: focused, or nothing to scroll that way
        QApplication.sendEvent(self.area.viewport(), event.clone())
        return True


def _wheeled(widget: QObject) -> bool:
    """Whether a wheel over ``widget`` turns its value (the area's own bars scroll it)."""
    return isinstance(widget, WHEELED) and not isinstance(widget, QScrollBar)


def scrolled(panel: QWidget, sideways: bool = False) -> QScrollArea:
    """``panel`` in a frameless scroll area: a short dock scrolls it rather than squeeze
    its rows over each other. ``sideways``: a row of controls, scrolled only across in a
    narrow window (its height kept)."""
    area = QScrollArea()
    area.setFrameShape(QFrame.NoFrame)
    area.setWidgetResizable(True)
    area.setWidget(panel)
    WheelScrollsPanels(area).watch(panel)
    area.setMinimumSize(60, 40)  # a few rows, and a scroll bar, on the smallest screens
    if sideways:
        area.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        bar = area.horizontalScrollBar().sizeHint().height()
        area.setMinimumHeight(panel.minimumSizeHint().height() + bar)
    return area


def place(window: EditorWindow) -> None:
    """Give ``window`` the geometry and dock state the last editor closed with, or else
    a first size from its screen."""
    kept = window_layout()
    if kept is not None and window.restoreGeometry(kept[0]):
        window.restoreState(kept[1])
    else:
        frame = first_geometry(window.screen().availableGeometry())
        window.resize(frame.size())
        window.move(frame.topLeft())
        # the parameters a third of a narrow window at most: the canvas keeps the rest
        window.resizeDocks([window.params_dock], [min(PARAMETERS_WIDTH, frame.width() // 3)],
                           Qt.Horizontal)
    window.animation_wanted = [not dock.isHidden() for dock in animation_docks(window)]


def animation_docks(window: EditorWindow) -> tuple:
    """The docks that animate handles and bones: the timeline, the dope sheet and the
    curve editor."""
    return window.timeline_dock, window.rig.dope_dock, window.rig.curve_dock


def remember(window: EditorWindow) -> None:
    """Keep ``window``'s geometry and docks for the next editor, with the animation docks
    as the user left them (Resize mode hides them only while it lasts)."""
    if window.doc.mode == "resize":
        for dock, wanted in zip(animation_docks(window), window.animation_wanted):
            dock.setVisible(wanted)
    remember_window_layout(bytes(window.saveGeometry()), bytes(window.saveState()))


def show_mode_docks(window: EditorWindow, mode: str) -> None:
    """The animation docks (:func:`animation_docks`) only in Deform mode (they animate
    handles and bones), as the user left them there; their View entries are off in Resize
    mode."""
    docks = animation_docks(window)
    toggles = [dock.toggleViewAction() for dock in docks]
    if mode == "resize":
        if toggles[0].isEnabled():
            window.animation_wanted = [not dock.isHidden() for dock in docks]
        for dock, toggle in zip(docks, toggles):
            dock.hide()
            toggle.setEnabled(False)
    else:
        for dock, toggle, wanted in zip(docks, toggles, window.animation_wanted):
            toggle.setEnabled(True)
            dock.setVisible(wanted)
