"""The editor on a Photoshop file: its layers offered as objects, the picture of the
layers over the others, undo back to the flat picture, and the OpenRaster export."""
from __future__ import annotations

import numpy as np
from PIL import Image
from PySide6.QtCore import Qt

from ebd.editor.layers import LayerDialog
from ebd.project.document import load_project

from .conftest import run_cli
from .test_editor import dialogs, editor  # noqa: F401 - fixtures
from .test_mesh_exports import read_gltf
from .test_objects import scene_doc, write
from .test_openraster import assert_close, composite, flat, read_ora
from .test_psd import background_pixels, make_psd


def test_the_layer_dialog_checks_all_but_the_bottom_layer(qtbot):
    dialog = LayerDialog(["background", "ball", "box"])
    qtbot.addWidget(dialog)
    assert [dialog.list.item(i).text() for i in range(3)] == ["box", "ball", "background"]
    assert dialog.chosen() == ["ball", "box"]
    dialog.list.item(0).setCheckState(Qt.Unchecked)
    assert dialog.chosen() == ["ball"]


def test_layers_become_objects_over_the_other_layers_and_export_as_ora(editor, qtbot,  # noqa: F811
                                                                        tmp_path):
    w = editor
    path = make_psd(tmp_path / "art.psd")
    assert w.open_path(path)
    assert w.doc.layer_names == ["background", "ball", "box"]
    assert w.layers_button.isVisibleTo(w) and w.doc.backdrop is None
    flat_image = w.doc.image
    w.timeline.set_frame(5)
    w.rig.auto_key_action.setChecked(True)
    assert w.objects_from_layers(["ball", "box"])
    # the same document with other pictures: its frame and Auto-Key stay
    assert w.current_frame == 5 and w.rig.auto_key_action.isChecked()
    w.rig.auto_key_action.setChecked(False)
    s = w.doc.state
    assert s.layers() == ("ball", "box") and all(o.closed for o in s.objects)
    assert np.array_equal(w.doc.backdrop, background_pixels())
    assert w.doc.image[5, 5, 3] == 0  # the layers' own pixels, transparent elsewhere
    assert not w.layers_button.isVisibleTo(w)

    def pose(state) -> None:
        state.select_object(0)
        state.add_handle((35, 60), (41, 66))
        state.add_handle((55, 60), (61, 66))
        state.select_object(1)
        state.add_handle((110, 50), (110, 50))
    assert w.objects.edit("Pose", pose)
    assert w.wait_converged()
    assert w.canvas.showing_vacated  # the other layers are shown under the objects
    ora, png = tmp_path / "out.ora", tmp_path / "out.png"
    w.deform_panel.params["background"] = "original"
    assert w.export(ora) and w.export(png)
    stack = read_ora(ora)
    assert sorted(layer["name"] for layer in stack["layers"][:2]) == ["ball", "box"]
    assert_close(composite(stack), flat(png))
    # the saved project draws the same picture on the command line
    project = tmp_path / "art.ebd.json"
    assert w.files.save_to(project)
    assert [o.layer for o in load_project(project).objects] == ["ball", "box"]
    code, err = run_cli("deform", project, "-o", tmp_path / "cli.png", "--background", "original")
    assert code == 0, err
    assert np.abs(flat(tmp_path / "cli.png") - flat(png)).max() <= 1
    # undo goes back to the flat picture, and redo to the layers
    while w.doc.undo_stack.canUndo():
        w.doc.undo_stack.undo()
    assert w.doc.backdrop is None and np.array_equal(w.doc.image, flat_image)
    assert w.doc.state.layers() == ()
    w.doc.undo_stack.redo()
    assert w.doc.state.layers() == ("ball", "box") and w.doc.backdrop is not None
    # the saved project opens on its layers again
    w.doc.undo_stack.setClean()
    assert w.open_path(project)
    assert w.doc.state.layers() == ("ball", "box")
    assert np.array_equal(w.doc.backdrop, background_pixels())
    assert [len(o.rest) for o in w.doc.state.objects] == [2, 1]


def test_a_file_without_layers_offers_none(editor, tmp_path, dialogs):  # noqa: F811
    w = editor
    Image.fromarray(background_pixels()).save(tmp_path / "flat.png")
    assert w.open_path(tmp_path / "flat.png")
    assert not w.layers_action.isEnabled() and not w.layers_button.isVisibleTo(w)
    assert not w.objects_from_layers(["ball"])


def layered_window(w, tmp_path):
    """The two-layer file opened, its ball and box made the objects, the ball given two
    handles (no keyframes: the timeline holds still)."""
    assert w.open_path(make_psd(tmp_path / "art.psd"))
    assert w.objects_from_layers(["ball", "box"])

    def pose(state) -> None:
        state.select_object(0)
        state.add_handle((35, 60), (41, 66))
        state.add_handle((55, 60), (61, 66))
    assert w.objects.edit("Pose", pose)
    assert w.wait_converged()


def test_a_timeline_that_holds_still_is_exported_as_a_still_and_said_so(editor, tmp_path):  # noqa: F811
    w = editor
    layered_window(w, tmp_path)
    assert w.export_animation(tmp_path / "still.glb")
    message = w.statusBar().currentMessage()
    assert "still pose" in message and "frames" not in message, message
    doc, _ = read_gltf(tmp_path / "still.glb")
    assert "animations" not in doc and len(doc["nodes"]) == 2


def test_the_fill_is_off_while_the_objects_are_layers(editor, tmp_path):  # noqa: F811
    w = editor
    combo = w.deform_panel.params.widget("fill")
    assert w.open_path(make_psd(tmp_path / "art.psd"))
    assert combo.isEnabled()
    assert w.objects_from_layers(["ball"])
    assert not combo.isEnabled() and "other layers" in combo.toolTip()
    w.doc.undo_stack.undo()
    assert combo.isEnabled() and "shiftmap" in combo.toolTip()


def test_editor_exports_never_replace_the_open_image_or_project(editor, tmp_path,  # noqa: F811
                                                                dialogs):  # noqa: F811
    w = editor
    project = write(tmp_path, scene_doc(tmp_path), "squares.ebd.json")
    assert w.open_path(project)
    assert w.wait_converged()
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for name in ("squares.png", "squares.ebd.json"):
        assert not w.export(tmp_path / name)
        assert "same file" in dialogs.messages[-1], dialogs.messages
    assert not w.export_animation(tmp_path / "squares.ebd.json")
    assert "same file" in dialogs.messages[-1]
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert w.export(tmp_path / "squares.spine.json")  # its page is squares.spine.png
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert {name: after[name] for name in before} == before
    assert (tmp_path / "squares.atlas").read_text().splitlines()[0] == "squares.spine.png"
