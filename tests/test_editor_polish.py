"""What an artist hit in the editor: Ctrl+E in a number field, the view after a new
output width, the panel's figures after another image, flipped elements on a red
subject, the compare view's zoom and "Use this method", the fill of the vacated area."""
from __future__ import annotations

import numpy as np
from PIL import Image
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFileDialog

from .test_editor import (  # noqa: F401
    COFFEE,
    SAMPLE,
    dialogs,
    drawn,
    editor,
    frame_array,
    make_window,
    open_small_coffee_to_resize,
)


def test_ctrl_e_in_a_number_field_opens_the_export_dialog(editor, qtbot, monkeypatch):
    w = editor
    asked = []
    monkeypatch.setattr(QFileDialog, "getSaveFileName",
                        lambda *args, **kw: asked.append(args) or ("", ""))
    w.open_path(COFFEE)
    w.set_mode("resize")
    w.activateWindow()
    qtbot.waitActive(w)
    box = w.resize_panel.params.widget("width")
    box.setFocus()
    qtbot.waitUntil(box.hasFocus)
    qtbot.keyClick(box, Qt.Key_E, Qt.ControlModifier)
    assert len(asked) == 1
    box.lineEdit().selectAll()
    qtbot.keyClicks(box, "480")  # the field still takes its own keys
    qtbot.keyClick(box, Qt.Key_Return)
    assert w.doc.state.out_size[0] == 480


def test_a_new_output_width_refits_the_view(editor, qtbot):
    w, c = editor, editor.canvas
    w.open_path(COFFEE)
    w.set_mode("resize")
    assert w.wait_converged()
    assert c.zoom == c._fit_zoom((600, 400))
    w.resize_panel.params["width"] = 300  # a narrower picture fits at a larger zoom
    assert w.wait_converged()
    assert w.last_frame.output_size == (300, 400)
    assert c.zoom == c._fit_zoom((300, 400)) != c._fit_zoom((600, 400))


def test_another_image_leaves_no_old_figures_in_the_panel(editor, qtbot):
    w = editor
    w.open_path(COFFEE)
    w.set_mode("resize")
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    assert "grid triangles" in w.resize_panel.info.text()
    frames = []
    w.worker.signals.frame.connect(frames.append)
    assert w.open_path(SAMPLE)  # a deformation: the grid's figures go
    sample = w.generation
    assert w.resize_panel.info.text() == ""
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    assert "vertices" in w.deform_panel.info.text()
    w.open_path(COFFEE)  # no contour there yet: nothing to precompute
    # the solver's last word on the sample, its settled frame, has come: nothing follows
    qtbot.waitUntil(lambda: any(f.generation == sample and f.converged for f in frames),
                    timeout=30000)
    assert w.deform_panel.info.text() == "" and w.resize_panel.info.text() == ""
    assert "Precomputing" not in w.statusBar().currentMessage()


def test_flipped_elements_show_on_a_red_subject(editor, qtbot, tmp_path):
    """Flipped triangles are hatched black and white: on pure red, both show."""
    w, c = editor, editor.canvas
    red = tmp_path / "red.png"
    Image.new("RGB", (300, 200), (230, 20, 10)).save(red)
    assert w.open_path(red)
    w.set_mode("resize")
    assert w.wait_converged()
    n = len(w.mesh.triangles)
    c.set_vertices(w.mesh.rest, c.shown_seq, np.arange(n // 2), (300, 200))
    drawn(c, qtbot)
    x0, y0 = np.round(c.to_widget((10, 10)) * c.devicePixelRatio()).astype(int)
    x1, y1 = np.round(c.to_widget((290, 190)) * c.devicePixelRatio()).astype(int)
    rgb = frame_array(c)[y0:y1, x0:x1, :3].astype(int)
    dark = (rgb.max(axis=2) < 60).mean()
    light = (rgb.min(axis=2) > 190).mean()
    assert dark > 0.1 and light > 0.1, (dark, light)


def test_compare_view_zooms_and_uses_a_method_in_one_undo_step(editor, qtbot, tmp_path):
    w = editor
    open_small_coffee_to_resize(w, tmp_path)
    dialog = w.compare_methods()
    label, pixmap = dialog.pictures["ebd"]
    dialog.zoom.setValue(200)
    assert label.pixmap().height() == 2 * pixmap.height() == 200
    dialog.zoom.setValue(50)
    assert label.pixmap().height() == 50
    assert not dialog.use_buttons["seam"].isEnabled()  # the editor has no seam carving
    steps = w.doc.undo_stack.count()
    qtbot.mouseClick(dialog.use_buttons["oss"], Qt.LeftButton)
    assert w.doc.state.resize_method == "oss" and w.resize_panel.params["resize_method"] == "oss"
    assert w.doc.undo_stack.count() == steps + 1
    w.doc.undo_stack.undo()
    assert w.doc.state.resize_method == "ebd"
    dialog.close()


def test_the_fill_combo_sets_the_state_and_refills_on_the_same_mesh(editor, qtbot):
    w = editor
    assert w.open_path(SAMPLE)
    qtbot.waitUntil(lambda: w.mesh is not None and w.canvas.vacated is not None,
                    timeout=20000)
    mesh_rest, telea = w.mesh.rest, w.canvas.vacated
    w.deform_panel.params["fill"] = "shiftmap"
    assert w.doc.state.fill == "shiftmap"
    qtbot.waitUntil(lambda: w.mesh is not None and w.mesh.prepared.problem.fill == "shiftmap"
                    and w.canvas.vacated is not None, timeout=20000)
    assert w.mesh.rest is mesh_rest  # kept: the fill is not the mesh's
    assert not np.array_equal(w.canvas.vacated, telea)
    assert w.doc.to_project().fill == "shiftmap"


def wrapped_lines(text: str, font, width: float) -> list[str]:
    """``text`` broken into lines of ``width`` px as a word-wrapped label breaks it."""
    from PySide6.QtGui import QTextLayout, QTextOption

    layout = QTextLayout(text, font)
    option = QTextOption()
    option.setWrapMode(QTextOption.WordWrap)
    layout.setTextOption(option)
    lines = []
    layout.beginLayout()
    while (line := layout.createLine()).isValid():
        line.setLineWidth(width)
        lines.append(text[line.textStart():line.textStart() + line.textLength()])
    layout.endLayout()
    return lines


def test_the_panel_says_which_vertices_are_the_objects_and_which_the_scenes(editor, qtbot,
                                                                          tmp_path):
    """Two objects: the density control counts the edited one's mesh, the info line the
    whole scene's; neither label ever starts a line with a unit."""
    from .test_objects import scene_doc, write

    w = editor
    assert w.open_path(write(tmp_path, scene_doc(tmp_path)))
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    density = w.deform_panel.params.widget("max_area").label
    own = len(w.active_part().mesh.points)
    assert own < len(w.mesh.rest)
    assert density.text().startswith(f"this object: {own:,}\u00a0vertices (largest triangle ")
    info = w.deform_panel.info
    assert info.text().startswith(f"scene: {len(w.mesh.rest)}\u00a0vertices, ")
    for label in (density, info):
        widths = [label.contentsRect().width(), *range(40, 400, 3)]
        for width in widths:
            for line in wrapped_lines(label.text(), label.font(), width)[1:]:
                assert not line.startswith(("px", "vertices", "triangles", "ms")), (width, line)


def test_the_status_bar_says_when_no_fold_free_map_reaches_the_handles(editor):
    """A settled frame whose fold_free is False: the one line names the folding triangles."""
    from ebd.editor.worker import Frame

    frame = Frame(0, 0, np.zeros((3, 2)), 5, True, [1.0], 2.0, np.arange(4), None, False)
    editor.show_solve_status(frame)
    assert editor.status_time.text().endswith(
        "; no fold-free map reaches these handles; 4 triangles fold")
    editor.show_solve_status(Frame(0, 0, np.zeros((3, 2)), 5, True, [1.0], 2.0, np.arange(4)))
    assert editor.status_time.text().endswith(", 4 flipped")
