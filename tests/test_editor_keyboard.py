"""The editor from the keyboard, as a real window takes keys: Tab goes on from the canvas,
the panels' sliders answer the arrows, a number typed into a box is one change, and the
dope sheet leaves Ctrl+Shift+C and V to Copy and Paste Pose."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QLineEdit

from ebd.project.channels import BONE, HANDLE

from .test_editor import COFFEE, CUP, click, dialogs, editor  # noqa: F401 - fixtures
from .test_editor_rig import frames_of, limb_project, typed


def open_cup(w, qtbot) -> None:
    """The coffee cup outlined and meshed in Deform mode."""
    w.open_path(COFFEE)
    for p in CUP:
        click(w.canvas, p)
    click(w.canvas, CUP[0])
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=20000)


def focused():
    return QApplication.focusWidget()


def test_tab_and_shift_tab_go_on_from_the_canvas(editor, qtbot):
    """From the canvas, Tab reaches the panel's first control and Shift+Tab the control
    before the canvas; a Tab round from the panel comes back to the canvas and on."""
    w = editor
    open_cup(w, qtbot)
    w.activateWindow()
    w.canvas_box.setFocus()
    qtbot.waitUntil(lambda: focused() is w.canvas_box)
    QTest.keyClick(w.canvas, Qt.Key_Tab)
    after = focused()
    assert after is not None and after is not w.canvas_box
    assert after is w.canvas_box.nextInFocusChain() or w.isAncestorOf(after)
    w.canvas_box.setFocus()
    qtbot.waitUntil(lambda: focused() is w.canvas_box)
    QTest.keyClick(w.canvas, Qt.Key_Tab, Qt.ShiftModifier)
    before = focused()
    assert before is not None and before is not w.canvas_box and before is not after
    # Tab from there comes back to the canvas, and Tab on the canvas goes on again
    QTest.keyClick(w.windowHandle(), Qt.Key_Tab)
    qtbot.waitUntil(lambda: focused() is w.canvas_box)
    QTest.keyClick(w.canvas, Qt.Key_Tab)
    assert focused() is after


def test_a_focused_slider_answers_the_arrows_and_keeps_them_from_the_timeline(editor, qtbot):
    """Right, Left, Page Up, Home and End move a focused panel slider (undone as a drag
    is) and no longer step the timeline's frame; its number is a Tab stop of its own."""
    from superqt import QDoubleSlider

    w = editor
    open_cup(w, qtbot)
    params = w.deform_panel.params
    widget = params.widget("lambda_r")
    slider = widget.findChild(QDoubleSlider)
    low, high = slider.minimum(), slider.maximum()
    assert widget.focusPolicy() == Qt.NoFocus
    assert widget.findChild(QLineEdit).focusPolicy() == Qt.StrongFocus  # its number
    start, frame, steps = params["lambda_r"], w.timeline.bar.frame, w.doc.undo_stack.index()
    near = 0.5 * 10 ** -widget.decimals()  # the value as its number shows it
    typed(w, qtbot, slider, Qt.Key_Right)
    assert abs(params["lambda_r"] - min(start + 0.01 * (high - low), high)) <= near
    assert w.timeline.bar.frame == frame  # the window's Right (next frame) did not fire
    assert w.doc.undo_stack.index() == steps + 1
    assert w.doc.undo_stack.undoText() == "Change rigid from"
    typed(w, qtbot, slider, Qt.Key_Left)
    assert abs(params["lambda_r"] - start) <= near
    expansion = params.widget("expansion")  # Home, End and Page Up on another slider
    slider = expansion.findChild(QDoubleSlider)
    low, high = slider.minimum(), slider.maximum()
    near = 0.5 * 10 ** -expansion.decimals()
    first = params["expansion"]
    typed(w, qtbot, slider, Qt.Key_End)
    assert params["expansion"] == high
    typed(w, qtbot, slider, Qt.Key_Home)
    assert params["expansion"] == low
    typed(w, qtbot, slider, Qt.Key_PageUp)
    assert abs(params["expansion"] - (low + 0.1 * (high - low))) <= near
    w.doc.undo_stack.undo()  # the keys on one slider in a row are one step, as a drag is
    assert params["expansion"] == first
    density = params.widget("max_area").findChild(QDoubleSlider)
    area = params["max_area"]
    typed(w, qtbot, density, Qt.Key_Left)  # fewer vertices: a larger triangle area
    assert params["max_area"] > area


def test_a_typed_timeline_length_is_one_change_and_keeps_the_keys(editor, qtbot, tmp_path):
    """Typing 36 into the 24-frame timeline's length sets 36 once: it had set 3 first,
    dropping every key past frame 2 on the way."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    qtbot.waitUntil(lambda: w.mesh is not None)
    arm, handle = (0, (BONE, "arm")), (0, (HANDLE, 0))
    box = w.timeline.length
    steps = w.doc.undo_stack.index()
    typed(w, qtbot, box, Qt.Key_A, Qt.ControlModifier)
    for key in (Qt.Key_3, Qt.Key_6):
        QTest.keyClick(w.windowHandle(), key)
    assert w.doc.state.n_frames == 24  # nothing applied while typing
    QTest.keyClick(w.windowHandle(), Qt.Key_Return)
    assert w.doc.state.n_frames == 36 and w.doc.undo_stack.index() == steps + 1
    assert frames_of(w, arm) == [0, 10, 20] and frames_of(w, handle) == [0, 10]
    # a shorter one that drops keys is an undo step of its own, never merged with another
    typed(w, qtbot, box, Qt.Key_A, Qt.ControlModifier)
    QTest.keyClick(w.windowHandle(), Qt.Key_8)
    QTest.keyClick(w.windowHandle(), Qt.Key_Return)
    assert w.doc.undo_stack.index() == steps + 2 and frames_of(w, handle) == [0]
    w.doc.undo_stack.undo()
    assert w.doc.state.n_frames == 36 and frames_of(w, arm) == [0, 10, 20]
    width = w.resize_panel.params.widget("width")
    assert not width.keyboardTracking()


def test_copy_and_paste_pose_keys_work_while_the_dope_sheet_has_focus(editor, qtbot, tmp_path):
    """Ctrl+Shift+C and V in the focused dope sheet are the window's Copy and Paste Pose
    (the sheet had taken them as its Ctrl+C and V); Ctrl+C there still copies keys."""
    w = editor
    assert w.open_path(limb_project(tmp_path, keyed=True))
    qtbot.waitUntil(lambda: w.mesh is not None)
    sheet = w.rig.sheet
    w.rig.show_docks()
    qtbot.waitUntil(lambda: sheet.isVisible() and len(sheet.rows) == 2)
    w.timeline.set_frame(10)
    w.keyframes.scrub(10)
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier | Qt.ShiftModifier)
    assert w.rig.pose_clip is not None
    w.timeline.set_frame(16)
    w.keyframes.scrub(16)
    steps = w.doc.undo_stack.index()
    typed(w, qtbot, sheet, Qt.Key_V, Qt.ControlModifier | Qt.ShiftModifier)
    assert w.doc.undo_stack.index() == steps + 1
    assert w.doc.undo_stack.undoText() == "Paste pose"
    sheet.select({((0, (BONE, "arm")), 20)})
    typed(w, qtbot, sheet, Qt.Key_C, Qt.ControlModifier)
    assert "Copied 1 key" in w.statusBar().currentMessage()


def test_a_number_typed_and_not_entered_is_saved_and_asked_about_on_close(editor, qtbot,
                                                                          tmp_path, dialogs):
    """Ctrl+S while a typed length waits for Enter saves that length (the box shows it);
    closing the window with one waiting asks to save the change first."""
    import json

    from PySide6.QtWidgets import QMessageBox

    w = editor
    project = limb_project(tmp_path, keyed=True)
    assert w.open_path(project)
    qtbot.waitUntil(lambda: w.mesh is not None)
    typed(w, qtbot, w.timeline.length, Qt.Key_A, Qt.ControlModifier)
    for key in (Qt.Key_3, Qt.Key_6):
        QTest.keyClick(w.windowHandle(), key)
    QTest.keyClick(w.windowHandle(), Qt.Key_S, Qt.ControlModifier)
    assert json.loads(project.read_text())["animation"]["frames"] == 36
    assert not w.doc.dirty and w.timeline.length.hasFocus()
    # a labelled slider's number
    number = w.deform_panel.params.widget("lambda_r").findChild(QLineEdit)
    typed(w, qtbot, number, Qt.Key_A, Qt.ControlModifier)
    for key in (Qt.Key_0, Qt.Key_Period, Qt.Key_8):
        QTest.keyClick(w.windowHandle(), key)
    QTest.keyClick(w.windowHandle(), Qt.Key_S, Qt.ControlModifier)
    assert json.loads(project.read_text())["params"]["lambda_r"] == 0.8 and not w.doc.dirty
    typed(w, qtbot, w.timeline.length, Qt.Key_A, Qt.ControlModifier)
    QTest.keyClick(w.windowHandle(), Qt.Key_9)
    dialogs.answers.append(QMessageBox.Cancel)
    assert not w.close()  # asked, and cancelled: the work stays
    assert dialogs.messages[-1] == "Save the changes to this project first?"
    assert w.doc.state.n_frames == 9 and w.doc.dirty
