"""The editor's protection: the feathered brush over the live result, keep-size painting,
putting the brush down, the amount slider, and Protect Faces / Skin Tones, through a real
window (pytest-qt)."""
from __future__ import annotations

import json

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QMessageBox

from .conftest import ROOT
from .test_editor import dialogs, editor, frame_array, key, make_window, mouse  # noqa: F401

ASTRONAUT = ROOT / "assets" / "astronaut.jpg"
COFFEE = ROOT / "assets" / "coffee.jpg"


def resize_mode(w, path=ASTRONAUT, width=768):
    w.open_path(path)
    w.set_mode("resize")
    w.resize_panel.params["width"] = width
    assert w.wait_converged()


def test_brush_paints_feathered_over_the_live_result_and_puts_down(editor):
    """The brush shows the mask over the resized picture (the output's size, not the
    source's), paints the image point the grid shows under the cursor, feathered by its
    hardness; B again or Escape returns to no tool."""
    w, c = editor, editor.canvas
    resize_mode(w)
    w.resize_panel.params["hardness"] = 0.25
    w.tool_actions["brush"].trigger()
    assert c.tool is w.tools["brush"] and c.show_mask
    assert c.scene_size() == (768, 512)  # the live result, not the source
    # on the 1.5x wide output, x = 600 shows about image x = 400 (the edges stay put)
    q = w.tools["brush"]._image_point((600.0, 256.0))
    assert 300 < q[0] < 500 and abs(q[1] - 256) < 30
    mouse(c, "press", (600, 256))
    mouse(c, "release", (600, 256))
    mask = w.doc.state.protect
    x, y = np.round(q).astype(int)
    r = w.tools["brush"].radius
    assert mask[y, x] == 255 and mask[y, int(x + 0.9 * r)] not in (0, 255)  # feathered
    assert mask[y, int(x + 1.2 * r)] == 0
    assert c.mask_rgba is not None and w.wait_converged()
    pixels = frame_array(c)
    assert (pixels[..., 0].astype(int) - pixels[..., 2] > 80).any()  # the red overlay
    w.tool_actions["brush"].trigger()  # B again
    assert c.tool is w.tools["none"] and not c.show_mask
    assert not any(a.isChecked() for a in w.tool_actions.values())
    w.set_tool("brush")
    key(c, Qt.Key_Escape)
    assert c.tool is w.tools["none"]
    w.doc.undo_stack.undo()
    assert w.doc.state.protect is None


def test_keep_size_brush_and_amount_survive_save_and_undo(editor, qtbot, tmp_path, dialogs):
    w, c = editor, editor.canvas
    resize_mode(w, COFFEE, 900)
    w.resize_panel.params["paints"] = "keep size"
    w.set_tool("brush")
    mouse(c, "press", (450, 200), button=Qt.LeftButton)
    mouse(c, "release", (450, 200))
    assert w.doc.state.keep is not None and w.doc.state.keep.max() == 255
    assert w.doc.state.protect is None
    w.resize_panel.params["amount"] = 0.4
    assert w.doc.state.amount == 0.4
    assert w.wait_converged()
    shown = c.vertices.copy()
    path = tmp_path / "coffee.ebd.json"
    assert w.files.save_to(path)
    section = json.loads(path.read_text())["resize"]
    assert section["amount"] == 0.4 and section["keep_png"]
    saved = w.doc.snapshot()
    w2 = make_window(qtbot)
    dialogs.answers.append(QMessageBox.Yes)  # the image is outside the project's folder
    assert w2.open_path(path)
    assert w2.doc.state.same(saved) and w2.wait_converged()
    assert np.abs(w2.canvas.vertices - shown).max() <= 0.05  # the same picture
    w2.close()
    w.doc.undo_stack.undo()  # the amount
    assert w.doc.state.amount == 1.0 and w.resize_panel.params["amount"] == 1.0
    w.doc.undo_stack.undo()  # the stroke
    assert w.doc.state.keep is None or not w.doc.state.keep.any()


def test_protect_faces_and_skin_paint_one_undo_step_each(editor):
    w = editor
    resize_mode(w)
    depth = w.doc.undo_stack.index()
    w.protect_actions["faces"].trigger()
    assert w.doc.undo_stack.index() == depth + 1
    mask = w.doc.state.protect
    assert mask[115, 225] == 255 and mask[450, 50] == 0  # the face, not the suit
    assert "Protected 1 face" in w.statusBar().currentMessage()
    w.resize_panel.params.widget("skin").click()  # the panel's button
    assert w.doc.undo_stack.index() == depth + 2
    assert (w.doc.state.protect >= mask).all() and w.doc.state.protect.sum() > mask.sum()
    assert w.wait_converged()
    w.doc.undo_stack.undo()
    assert np.array_equal(w.doc.state.protect, mask)
    w.doc.undo_stack.undo()
    assert w.doc.state.protect is None


def test_no_face_is_a_note_and_keeps_the_work(editor):
    w, c = editor, editor.canvas
    resize_mode(w, COFFEE, 800)
    w.set_tool("brush")
    mouse(c, "press", (100, 100))
    mouse(c, "release", (100, 100))
    kept = w.doc.snapshot()
    depth = w.doc.undo_stack.index()
    w.protect_actions["faces"].trigger()
    assert "No faces found" in w.statusBar().currentMessage()
    assert w.doc.undo_stack.index() == depth and w.doc.state.same(kept)
