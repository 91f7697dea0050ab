"""The editor on an artist's desk: the shortcut sheet, tooltips in words, the hint line,
the compare view in words, the window's size and docks, and the small things that read
as bugs (the aspect ratio, the mask toggle, Escape, the timeline in Resize mode, the
outside-image question)."""
from __future__ import annotations

import json
import re
import shutil

import pytest
from PySide6.QtCore import QPoint, QRect, Qt, QTimer
from PySide6.QtGui import QAction
from PySide6.QtWidgets import (
    QAbstractButton,
    QAbstractSpinBox,
    QApplication,
    QComboBox,
    QDockWidget,
    QMessageBox,
    QToolBar,
    QToolButton,
    QToolTip,
)

from ebd.editor import hints
from ebd.editor.actions import ACTIONS, plain
from ebd.editor.panel import ratio_text
from ebd.editor.placement import PREFERRED_MIN, first_geometry
from ebd.editor.window import MainWindow
from ebd.editor.words import counted

from .test_editor import (  # noqa: F401
    COFFEE,
    CUP,
    click,
    dialogs,
    editor,
    make_window,
    mouse,
    name_application,
    open_small_coffee_to_resize,
)


def test_the_shortcut_sheet_lists_every_action_with_a_shortcut(editor, qtbot):
    w = editor
    w.activateWindow()
    qtbot.waitActive(w)
    combo = w.deform_panel.params.widget("deform_method")
    combo.setFocus()
    qtbot.waitUntil(combo.hasFocus)
    qtbot.keyClick(combo, Qt.Key_F1)  # F1 opens it
    sheet = w.help.sheet
    assert sheet is not None and sheet.isVisible()
    rows = {(sheet.table.item(i, 1).text(), sheet.table.item(i, 2).text())
            for i in range(sheet.table.rowCount())}
    declared = [a for a in ACTIONS if a.shortcut]
    assert len(declared) > 30
    # every action of the menus that has a key, as the window made it
    made = [a for a in w.findChildren(QAction) if a.shortcuts() and a.text()]
    keys_of = dict(rows)
    for act in made:  # its first key at least (a standard key has platform extras: F14)
        first = act.shortcuts()[0].toString(act.shortcuts()[0].SequenceFormat.NativeText)
        assert first in keys_of[plain(act.text())].split(" or "), act.text()
    assert {plain(a.text) for a in declared} <= {r[0] for r in rows}
    assert ("Keyboard Shortcuts", "F1") in rows
    sheet.close()


def test_toolbar_tooltips_give_the_action_and_its_key_in_words(editor):
    bar = editor.findChild(QToolBar, "tools")
    tips = {b.defaultAction().text(): b.toolTip() for b in bar.findChildren(QToolButton)
            if b.defaultAction() is not None and b.defaultAction().text()}
    assert tips["&Contour"].startswith("Contour (C)\nOutline the object")
    assert tips["&Protect Brush"].startswith("Protect Brush (B)\nPaint")
    for text, tip in tips.items():
        head, _, words = tip.partition("\n")
        assert re.fullmatch(r"[\w &]+ \(.+\)", head) and len(words.split()) >= 4, tip


def shown_tooltip(qtbot, widget) -> QRect:
    """Show ``widget``'s tooltip as hovering does; the tip's geometry on screen."""
    QToolTip.showText(widget.mapToGlobal(QPoint(5, 5)), widget.toolTip(), widget)
    qtbot.waitUntil(QToolTip.isVisible)
    [tip] = [t for t in QApplication.topLevelWidgets()
             if t.inherits("QTipLabel") and t.isVisible()]
    rect = tip.geometry()
    QToolTip.hideText()
    return rect


def test_every_parameter_has_plain_words_and_a_narrow_tooltip(editor, qtbot):
    w = editor
    for panel in (w.deform_panel, w.resize_panel):
        form = panel.layout().itemAt(0).layout()
        for row in range(form.rowCount()):
            label = form.itemAt(row, form.ItemRole.LabelRole)
            field = form.itemAt(row, form.ItemRole.FieldRole) or form.itemAt(
                row, form.ItemRole.SpanningRole)
            if label is not None:
                assert "_" not in label.widget().text()
            inputs = [c for kind in (QAbstractButton, QAbstractSpinBox, QComboBox)
                      for c in field.widget().findChildren(kind)]
            tipped = field.widget().toolTip() or inputs and all(c.toolTip() for c in inputs)
            assert tipped, (label and label.widget().text())
    labels = {w.deform_panel.layout().itemAt(0).layout().labelForField(
        w.deform_panel.params.widget(n)).text(): n for n in ("lambda_s", "lambda_r")}
    assert labels == {"Free to stretch": "lambda_s", "Rigid from": "lambda_r"}
    assert "lambda_s" in w.deform_panel.params.widget("lambda_s").toolTip()
    w.activateWindow()
    qtbot.waitActive(w)
    method = shown_tooltip(qtbot, w.deform_panel.params.widget("deform_method"))
    assert method.width() < 560 and method.height() > 3 * w.fontMetrics().height()


def test_the_hint_line_stays_until_its_step_is_done(qtbot, dialogs):
    w = make_window(qtbot)
    assert w.hint_line.hint == hints.OPEN and "Ctrl+O" in w.hint_line.text()
    w.open_path(COFFEE)
    assert w.hint_line.hint.startswith(hints.DRAW)
    c = w.canvas
    for p in CUP:
        click(c, p)
    click(c, CUP[0])  # closes it
    assert w.doc.state.closed and w.hint_line.hint == hints.ADD
    qtbot.waitUntil(lambda: w.mesh is not None and "vertices" in w.status_mesh.whole,
                    timeout=20000)
    assert w.hint_line.hint == hints.ADD and w.hint_line.isVisible()  # the figures beside it
    click(c, (300, 200))
    assert len(w.doc.state.rest) == 1 and w.hint_line.hint == hints.DRAG
    mouse(c, "press", (300, 200))
    mouse(c, "move", (330, 190))
    mouse(c, "release", (330, 190))
    assert w.hint_line.hint.startswith("Handles: drag handles")
    w.doc.undo_stack.setClean()
    w.close()


def test_a_passing_message_has_the_room_its_text_needs(editor, qtbot):
    """A note (Saved ..., a refusal) shows in the status bar over the hint and the mesh's
    figures, which come back after it: the mesh's figures had stretched into all the room a
    message has (left of the bar's permanent labels), and no note was ever seen."""
    w = editor
    w.open_path(COFFEE)
    for p in CUP:
        click(w.canvas, p)
    click(w.canvas, CUP[0])
    qtbot.waitUntil(lambda: "vertices" in w.status_mesh.whole, timeout=20000)
    bar = w.statusBar()
    text = "Saved /a/project/of/a/long/enough/name.ebd.json"
    w.note(text)
    qtbot.waitUntil(lambda: not w.status_mesh.isVisible())
    assert bar.currentMessage() == text and not w.hint_line.isVisible()
    permanent = [x for x in (w.alpha_button, w.layers_button, w.busy, w.status_iter,
                             w.status_time, w.status_fps) if x.isVisible()]
    room = min(x.geometry().left() for x in permanent) - 6  # QStatusBar's message rect
    assert room >= bar.fontMetrics().horizontalAdvance(text)
    bar.clearMessage()
    qtbot.waitUntil(lambda: w.status_mesh.isVisible() and w.hint_line.isVisible())
    assert w.hint_line.geometry().right() < w.status_mesh.geometry().left()  # hint first


def wheel(widget, steps: int = -3) -> None:
    """A mouse wheel turned ``steps`` notches (negative: towards the user) over ``widget``."""
    from PySide6.QtCore import QPointF
    from PySide6.QtGui import QWheelEvent

    centre = QPointF(widget.rect().center())
    event = QWheelEvent(centre, QPointF(widget.mapToGlobal(centre.toPoint())), QPoint(),
                        QPoint(0, 120 * steps), Qt.NoButton, Qt.NoModifier,
                        Qt.NoScrollPhase, False)
    QApplication.sendEvent(widget, event)


def test_a_wheel_over_the_panel_scrolls_it_and_a_clicked_slider_takes_it(editor, qtbot):
    """A wheel over a slider the pointer passes scrolls the parameters panel and changes
    no value (three notches had moved "Rigid from" from 0.75 to 0.66, as one undo step
    named "lambda r"); once the slider is clicked (focused), the wheel sets it, and the
    undo step says the panel's words."""
    from PySide6.QtWidgets import QAbstractSlider, QScrollArea

    w = editor
    w.open_path(COFFEE)
    for p in CUP:
        click(w.canvas, p)
    click(w.canvas, CUP[0])
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=20000)
    w.resize(1000, 420)  # a panel taller than its dock: it scrolls
    area = w.deform_panel.parentWidget().parentWidget()
    assert isinstance(area, QScrollArea)
    qtbot.waitUntil(lambda: area.verticalScrollBar().maximum() > 0)
    slider = w.deform_panel.params.widget("lambda_r").findChild(QAbstractSlider)
    assert slider.focusPolicy() == Qt.StrongFocus  # no focus from the wheel itself
    before, steps = w.deform_panel.params["lambda_r"], w.doc.undo_stack.index()
    wheel(slider)
    assert w.deform_panel.params["lambda_r"] == before and w.doc.undo_stack.index() == steps
    assert area.verticalScrollBar().value() > 0
    slider.setFocus()
    qtbot.waitUntil(slider.hasFocus)
    wheel(slider)
    assert w.deform_panel.params["lambda_r"] != before
    assert w.doc.undo_stack.undoText() == "Change rigid from"


def test_every_control_of_the_panels_scrolls_them_even_one_added_later(editor, qtbot):
    """Every slider, spin box and list of the scrolled panels takes focus only from a
    click or a tab, including the fields the pin and bone controllers add to the Deform
    panel after it is wrapped (they had been left out, and a wheel over the pin angle
    turned it instead of scrolling); a wheel over the unfocused pin angle scrolls."""
    from PySide6.QtWidgets import (
        QAbstractSlider,
        QAbstractSpinBox,
        QComboBox,
        QScrollArea,
        QScrollBar,
        QWidget,
    )
    from superqt import QLabeledDoubleSlider

    w = editor
    controls = [c for panel in (w.deform_panel, w.resize_panel, w.timeline)
                for c in panel.findChildren(QWidget)
                if isinstance(c, (QAbstractSlider, QAbstractSpinBox, QComboBox))
                and not isinstance(c, QScrollBar)]
    assert w.pins.field.angle in controls and len(controls) > 20
    # (a labelled slider's frame takes no focus: its slider and its number do)
    assert [c for c in controls if c.focusPolicy() != Qt.StrongFocus
            and not (isinstance(c, QLabeledDoubleSlider) and c.focusPolicy() == Qt.NoFocus)
            ] == []
    w.open_path(COFFEE)
    for p in CUP:
        click(w.canvas, p)
    click(w.canvas, CUP[0])
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=20000)
    w.resize(1000, 420)
    area = w.deform_panel.parentWidget().parentWidget()
    assert isinstance(area, QScrollArea)
    qtbot.waitUntil(lambda: area.verticalScrollBar().maximum() > 0)
    box = w.pins.field.angle
    box.setEnabled(True)  # as with a handle selected: a disabled box passes the wheel on
    before = box.value()
    wheel(box, -1)
    assert area.verticalScrollBar().value() > 0 and box.value() == before


def test_the_parameters_never_scroll_sideways(editor, qtbot):
    """At the first layout the parameters' values show whole: a row too wide beside its
    label goes under it (the panel's rows had needed 342 px in a 340 px dock, cutting the
    sliders' values to "0.3")."""
    w = editor
    w.open_path(COFFEE)
    for panel in (w.deform_panel, w.resize_panel):
        area = panel.parentWidget().parentWidget()
        w.set_mode("deform" if panel is w.deform_panel else "resize")
        qtbot.waitUntil(area.isVisible)
        assert area.horizontalScrollBar().maximum() == 0, panel
        assert panel.width() <= area.viewport().width()


def test_compare_methods_speaks_in_words_and_fits_the_dialog(editor, qtbot, tmp_path):
    w = editor
    open_small_coffee_to_resize(w, tmp_path)
    w.resize_panel.params["width"] = 300  # twice as wide: five pictures side by side
    dialog = w.compare_methods()
    qtbot.waitExposed(dialog)
    headers = [dialog.table.horizontalHeaderItem(j).text()
               for j in range(dialog.table.columnCount())]
    assert "Folded triangles" in headers and "Distortion of detail" in headers
    assert all("_" not in h for h in headers)
    texts = [label.text() for label in dialog.scroll.widget().findChildren(type(dialog.zoom_label))]
    assert any("Seam carving" in t for t in texts) and any("iterations" in t for t in texts)
    for width in (dialog.width(), 700):
        dialog.resize(width, dialog.height())
        qtbot.waitUntil(lambda: dialog.scroll.widget().width()
                        <= dialog.scroll.viewport().width())
        assert not dialog.scroll.horizontalScrollBar().isVisible()
        assert dialog.table.horizontalHeader().length() <= dialog.table.viewport().width()
    dialog.close()


def test_the_first_size_comes_from_the_screen():
    for width, height in ((1024, 640), (1366, 768), (1920, 1080)):
        for scale in (1, 1.5, 2):
            available = QRect(0, 0, round(width / scale), round(height / scale) - 30)
            frame = first_geometry(available)
            assert available.contains(frame)
            assert frame.width() >= min(available.width(), PREFERRED_MIN.width())
            assert frame.height() >= min(available.height(), PREFERRED_MIN.height())
    assert first_geometry(QRect(0, 0, 1600, 1000)).size().toTuple() == (1360, 850)


def test_geometry_and_docks_are_restored_and_every_dock_is_in_the_view_menu(qtbot):
    name_application("ebd-editor-layout-tests")
    first = MainWindow()
    qtbot.addWidget(first)
    first.show()
    qtbot.waitExposed(first)
    screen = first.screen().availableGeometry()
    assert screen.contains(first.frameGeometry()) or screen.contains(first.geometry())
    view = next(a.menu() for a in first.menuBar().actions() if a.text() == "&View")
    toggles = set(view.actions())
    for dock in first.findChildren(QDockWidget):
        assert dock.toggleViewAction() in toggles, dock.windowTitle()
    first.params_dock.toggleViewAction().trigger()  # closed, and shown again from the menu
    assert first.params_dock.isHidden()
    first.params_dock.toggleViewAction().trigger()
    assert not first.params_dock.isHidden()
    first.plot_dock.close()
    first.resize(900, 610)
    qtbot.waitUntil(lambda: first.size().toTuple() == (900, 610))
    first.close()
    second = MainWindow()
    qtbot.addWidget(second)
    second.show()
    qtbot.waitExposed(second)
    assert second.size().toTuple() == (900, 610)
    assert second.plot_dock.isHidden() and not second.timeline_dock.isHidden()
    second.close()
    name_application("ebd-editor-tests")


def test_a_fitted_view_refits_when_the_window_is_resized(editor, qtbot):
    w, c = editor, editor.canvas
    w.open_path(COFFEE)
    assert c.fitted()
    zoom = c.zoom
    w.resize(900, 600)
    qtbot.waitUntil(lambda: c.zoom != zoom)
    assert c.fitted() and c.zoom == c._fit_zoom((600, 400))
    c.zoom_by(1.25)  # zoomed by hand: a resize keeps it
    zoom = c.zoom
    w.resize(1100, 700)
    qtbot.waitUntil(lambda: c.width() > 700)
    assert c.zoom == zoom and not c.fitted()


def test_the_small_things(editor, qtbot, tmp_path):
    """The aspect ratio, the mask toggle, Escape from a number field, the timeline in
    Resize mode, numbers and nouns."""
    w = editor
    assert ratio_text(1920, 1080) == "16:9 \u00b7 1.78" and ratio_text(711, 400).startswith(
        "\u224816:9")
    assert ratio_text(1000, 613) == "1.63" and ratio_text(1080, 1920) == "9:16 \u00b7 0.56"
    assert ratio_text(700, 400) == "7:4 \u00b7 1.75"
    assert ratio_text(1600, 1000) == "16:10 \u00b7 1.60"
    assert counted(1, "iteration") == "1 iteration" and counted(2, "iteration") == "2 iterations"
    open_small_coffee_to_resize(w, tmp_path)
    aspect = w.resize_panel.params.widget("aspect")
    assert aspect.label.text() == "3:2 \u00b7 1.50"
    w.resize_panel.params["width"] = 200
    assert aspect.label.text() == "2:1 \u00b7 2.00"
    assert w.timeline_dock.isHidden() and not w.timeline_dock.toggleViewAction().isEnabled()
    assert not w.canvas.show_mask
    w.mask_action.trigger()  # View > Protect Mask, without the brush
    assert w.canvas.show_mask and w.mask_action.isChecked()
    w.mask_action.trigger()
    w.set_tool("brush")  # the brush shows it, and putting it down hides it again
    assert w.canvas.show_mask
    w.activateWindow()
    qtbot.waitActive(w)
    box = w.resize_panel.params.widget("width")
    box.setFocus()
    qtbot.waitUntil(box.hasFocus)
    qtbot.keyClick(box, Qt.Key_Escape)  # Escape from a number field puts the brush down
    assert w.canvas.tool is w.tools["none"] and not w.canvas.show_mask
    assert w.wait_converged()
    assert re.fullmatch(r"(1 iteration|\d+ iterations), converged", w.status_iter.text())
    w.set_mode("deform")
    assert not w.timeline_dock.isHidden()


def test_resize_mode_hides_every_animation_dock_and_deform_brings_them_back(editor, tmp_path):
    """The dope sheet and the curve editor go with the timeline in Resize mode (they had
    stayed, with Auto-Key and the pose buttons), their View entries off; back in Deform
    mode each is as the user left it, a closed one closed."""
    w = editor
    open_small_coffee_to_resize(w, tmp_path)
    w.set_mode("deform")
    w.rig.show_docks()
    w.rig.curve_dock.close()  # the user closed the curve editor
    docks = (w.timeline_dock, w.rig.dope_dock, w.rig.curve_dock)
    assert [d.isHidden() for d in docks] == [False, False, True]
    w.set_mode("resize")
    assert all(d.isHidden() and not d.toggleViewAction().isEnabled() for d in docks)
    w.set_mode("deform")
    assert [d.isHidden() for d in docks] == [False, False, True]
    assert all(d.toggleViewAction().isEnabled() for d in docks)


class Answer:
    """Answers the next modal message box: ticks its check box (``remember``) and clicks
    the button of ``standard``; records the texts asked."""

    def __init__(self, standard, remember: bool):
        self.standard, self.remember, self.texts = standard, remember, []
        self.timer = QTimer()
        self.timer.setInterval(5)
        self.timer.timeout.connect(self._poll)
        self.timer.start()

    def _poll(self) -> None:
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox) and box.isVisible():
            self.texts.append((box.text(), box.defaultButton() is box.button(QMessageBox.Yes)))
            box.checkBox().setChecked(self.remember)
            box.button(self.standard).click()


def test_the_outside_image_question_names_the_file_and_can_remember(qtbot, tmp_path):
    w = make_window(qtbot)
    (tmp_path / "project").mkdir()
    shutil.copy(COFFEE, tmp_path / "cup.jpg")
    path = tmp_path / "project" / "shared.ebd.json"
    path.write_text(json.dumps({"image": "../cup.jpg", "contour": CUP}))
    answer = Answer(QMessageBox.No, remember=False)
    assert not w.open_path(path)
    answer.standard, answer.remember = QMessageBox.Yes, True
    assert w.open_path(path)
    assert len(answer.texts) == 2
    text, open_is_default = answer.texts[0]
    assert "cup.jpg" in text and "shared.ebd.json" in text and open_is_default
    assert w.open_path(path) and len(answer.texts) == 2  # remembered: not asked again
    answer.timer.stop()
    w.doc.undo_stack.setClean()
    w.close()


@pytest.fixture(autouse=True)
def _tests_application_name():
    yield
    name_application("ebd-editor-tests")
