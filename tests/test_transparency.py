"""Transparency stays transparent: a cut-out's vacated area, the alpha over the original, a
canvas grown to hold an object deformed past the image's edge (its offset in MESH.json
and OpenRaster), and the editor's checkerboard under transparent pixels."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from PIL import Image

import ebd.jobs.deforming
import ebd.render.platform
from ebd.editor.settings import parse_backdrop
from ebd.editor.tools import shown_targets

from .conftest import ROOT, run_cli
from .test_editor import dialogs, editor, frame_array, mouse  # noqa: F401 - fixtures
from .test_openraster import assert_close, composite, read_ora

CUTOUT = ROOT / "assets" / "rocket-cutout.png"  # 110x320, a rocket over transparency
FOOT = [[40, 295], [64, 295]]  # the fins, pinned
NOSE = [52, 70]


def cutout_project(tmp_path, moves: list[tuple[list[float], list[float]]]) -> str:
    """A project of the cut-out, its object traced from alpha, with handles (rest, target)."""
    shutil.copy(CUTOUT, tmp_path / "rocket-cutout.png")
    path = tmp_path / "cut.ebd.json"
    path.write_text(json.dumps({
        "image": "rocket-cutout.png", "contour": "alpha", "mesh": {"max_area": 30},
        "handles": [{"rest": r, "target": t} for r, t in moves]}))
    return str(path)


def moved_away(tmp_path, dx: float = 150.0) -> str:
    return cutout_project(tmp_path, [(p, [p[0] + dx, p[1]]) for p in FOOT + [NOSE]])


def bent(tmp_path, dx: float, y: float = 100) -> str:
    """The rocket bent: its fins pinned, its nose ``dx`` px aside and at height ``y``."""
    return cutout_project(tmp_path, [(p, p) for p in FOOT] + [(NOSE, [NOSE[0] + dx, y])])


def source_alpha() -> np.ndarray:
    return np.asarray(Image.open(CUTOUT))[..., 3]


def test_a_cut_out_moved_away_leaves_alpha_zero_where_it_was(tmp_path):
    project = moved_away(tmp_path)
    out = tmp_path / "o.png"
    code, err = run_cli("deform", project, "-o", out, "--background", "original",
                        "--canvas", "image")
    assert code == 0, err
    im = Image.open(out)
    assert "A" in im.getbands() and im.size == (110, 320)
    alpha = np.asarray(im.convert("RGBA"))[..., 3]
    assert (source_alpha() > 0).sum() > 5000
    assert alpha.max() == 0  # the object left the image, and its area is not filled black
    # by default, a canvas that holds it: a cut-out's original has no frame to keep
    code, err = run_cli("deform", project, "-o", out, "--background", "original")
    assert code == 0, err
    im = Image.open(out)
    assert im.size == (240, 320)  # the image, and the rocket moved 150 px right of it


def test_over_the_original_keeps_the_alpha_channel(tmp_path):
    project = bent(tmp_path, 40)
    out, moved = tmp_path / "o.png", tmp_path / "t.png"
    for path, background in ((out, "original"), (moved, "transparent")):
        code, err = run_cli("deform", project, "-o", path, "--background", background,
                            "--canvas", "image")
        assert code == 0, err
    im = Image.open(out)
    assert im.mode == "RGBA"
    alpha = np.asarray(im)[..., 3].astype(int)
    drawn = np.asarray(Image.open(moved))[..., 3] > 0
    src = source_alpha().astype(int)
    # where the object neither was nor is, the image's own alpha; where it was, transparency
    assert np.array_equal(alpha[(src == 0) & ~drawn], src[(src == 0) & ~drawn])
    vacated = (src == 255) & ~drawn
    assert vacated.sum() > 1000 and alpha[vacated].max() == 0
    # and the same picture over transparency where the object is
    over = np.asarray(Image.open(moved))[..., 3].astype(int)
    assert np.abs(alpha[drawn] - over[drawn]).max() <= 1


def test_a_bend_past_the_edge_is_whole_in_a_fit_canvas_with_its_offset(tmp_path):
    project = bent(tmp_path, -170, 160)  # past the left edge, at about its length
    fit, clipped, mesh = tmp_path / "fit.png", tmp_path / "image.png", tmp_path / "m.json"
    code, err = run_cli("deform", project, "-o", fit, "--mesh-out", mesh)  # fit: the default
    assert code == 0, err
    code, err = run_cli("deform", project, "-o", clipped, "--canvas", "image")
    assert code == 0, err
    alpha = np.asarray(Image.open(fit))[..., 3]
    h, w = alpha.shape
    assert w > 200 and h == 320
    for border in (alpha[0], alpha[-1], alpha[:, 0], alpha[:, -1]):
        assert border.max() == 0  # nothing touches the edge: nothing was cut off
    rest_area = source_alpha().astype(float).sum()
    assert abs(alpha.astype(float).sum() / rest_area - 1) < 0.1
    cut = np.asarray(Image.open(clipped))[..., 3].astype(float).sum()
    assert cut < 0.7 * rest_area
    doc = json.loads(mesh.read_text())
    assert doc["output_size"] == [w, h] and doc["image_size"] == [110, 320]
    offset = np.array(doc["canvas_offset"])
    assert offset[0] > 100 and offset[1] == 0
    # the vertices on the object's opaque pixels at rest, deformed and moved by the offset,
    # lie on the object's pixels (the others are the mesh's margin over transparency)
    rest = np.floor(np.array(doc["rest"])).astype(int)
    inside = source_alpha()[rest[:, 1].clip(0, 319), rest[:, 0].clip(0, 109)] == 255
    pixels = np.floor(np.array(doc["deformed"]) + offset).astype(int)
    on = alpha[pixels[:, 1].clip(0, h - 1), pixels[:, 0].clip(0, w - 1)] > 0
    assert inside.sum() > 100 and on[inside].mean() > 0.98
    # the image's own pixels sit at the offset: the rest pose there draws the cut-out
    code, err = run_cli("deform", cutout_project(tmp_path, [(p, p) for p in FOOT]), "-o",
                        tmp_path / "rest.png")
    assert code == 0, err
    assert np.asarray(Image.open(tmp_path / "rest.png")).shape[:2] == (320, 110)


def test_an_openraster_file_of_a_fit_canvas_places_its_layers_by_the_offset(tmp_path):
    project = bent(tmp_path, -240)
    ora, png = tmp_path / "o.ora", tmp_path / "o.png"
    for path in (ora, png):
        code, err = run_cli("deform", project, "-o", path, "--background", "original",
                            "--canvas", "fit")
        assert code == 0, err
    stack = read_ora(ora)
    merged = np.asarray(Image.open(png))
    root = stack["root"]
    assert (int(root.get("w")), int(root.get("h"))) == merged.shape[1::-1]
    assert_close(composite(stack), merged)  # the layers, at their places, make the picture
    background = next(layer for layer in stack["layers"] if layer["name"] == "background")
    assert background["x"] > 150 and background["y"] == 0  # the image, at the offset
    assert merged[:, :background["x"] - 2, 3].sum() > 0  # the bent rocket, left of it


@pytest.mark.parametrize("command", ["deform", "animate"])
def test_a_canvas_over_the_limits_is_refused_with_its_size(tmp_path, monkeypatch, command):
    """Once the solve says how large the fit canvas is (ebd animate: every frame solved),
    and before anything is drawn or written."""
    monkeypatch.setattr(ebd.render.platform, "headless_max_side", lambda: 320)  # the image's height
    drawn = []

    def no_drawing():
        drawn.append(True)
        raise AssertionError("a renderer was made")
    monkeypatch.setattr(ebd.render.platform, "headless_renderer", no_drawing)
    if command == "deform":
        project, out = bent(tmp_path, -240), tmp_path / "o.png"
    else:
        project, out = bent_animation(tmp_path), tmp_path / "frames"
    before = sorted(tmp_path.iterdir())
    code, err = run_cli(command, project, "-o", f"{out}/" if command == "animate" else out,
                        "--canvas", "fit", "--mesh-out", tmp_path / "m.json")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "fit canvas" in err and "x320 px" in err and "at most 320" in err
    width = int(err.split("fit canvas (--canvas fit) is ")[1].split("x")[0])
    assert width > 320  # the size it would have had: the bent nose's 240 px beyond
    assert not drawn and sorted(tmp_path.iterdir()) == before  # nothing drawn or written


def bent_animation(tmp_path) -> str:
    """The cut-out's nose bent 240 px past the image's left edge over three frames."""
    project = json.loads(open(bent(tmp_path, -240)).read())
    project["animation"] = {"fps": 4, "frames": 3, "keyframes": [
        {"frame": 0, "targets": [FOOT[0], FOOT[1], NOSE]},
        {"frame": 2, "targets": [FOOT[0], FOOT[1], [NOSE[0] - 240, 100]]}]}
    path = tmp_path / "anim.ebd.json"
    path.write_text(json.dumps(project))
    return str(path)


def frame_pictures(folder) -> list[np.ndarray]:
    return [np.asarray(Image.open(p)) for p in sorted(folder.glob("*.png"))]


def untouched_border(picture: np.ndarray) -> bool:
    """No pixel of the picture's edge is drawn: nothing was cut off."""
    alpha = picture[..., 3]
    return max(alpha[0].max(), alpha[-1].max(), alpha[:, 0].max(), alpha[:, -1].max()) == 0


def test_animate_fits_the_canvas_to_every_frame(tmp_path):
    path = bent_animation(tmp_path)
    frames, mesh = tmp_path / "frames/", tmp_path / "m.json"
    code, err = run_cli("animate", path, "-o", str(frames) + "/", "--mesh-out", mesh)
    assert code == 0, err
    pictures = frame_pictures(frames)
    assert len(pictures) == 3 and len({p.shape for p in pictures}) == 1
    doc = json.loads(mesh.read_text())
    assert doc["output_size"] == list(pictures[0].shape[1::-1]) and doc["canvas_offset"][0] > 150
    assert all(untouched_border(picture) for picture in pictures)


def test_the_editors_animation_export_offers_the_canvas(editor, qtbot, tmp_path):  # noqa: F811
    w = editor
    path = bent_animation(tmp_path)
    assert w.open_path(path)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    assert w.deform_panel.params["canvas"] == "auto"  # as the command line: fit here
    fit, clipped, cli = tmp_path / "fit/", tmp_path / "image/", tmp_path / "cli/"
    w.deform_panel.params["canvas"] = "fit"
    assert w.export_animation(str(fit) + "/")
    w.deform_panel.params["canvas"] = "image"
    assert w.export_animation(str(clipped) + "/")
    code, err = run_cli("animate", path, "-o", str(cli) + "/", "--canvas", "fit")
    assert code == 0, err
    ours, theirs, cut = frame_pictures(fit), frame_pictures(cli), frame_pictures(clipped)
    assert len(ours) == len(theirs) == len(cut) == 3
    assert ours[-1].shape[1] > 300 and cut[-1].shape[:2] == (320, 110)
    assert all(untouched_border(picture) for picture in ours)
    assert not untouched_border(cut[-1])  # the image's canvas cuts the bent nose off
    for mine, reference in zip(ours, theirs):
        assert np.array_equal(mine, reference)  # the command line's frames, pixel for pixel


def gif_frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        out = []
        for i in range(im.n_frames):
            im.seek(i)
            out.append(np.asarray(im.convert("RGB")))
        return out


def test_a_cut_outs_gif_is_whole_and_laid_over_white(tmp_path):
    """A GIF has no transparency: a cut-out's animation over its original (itself
    transparent, with no frame to keep) gets a canvas that fits it, its transparent parts
    are white (they were black), a note says so; the same from the editor's export."""
    path = bent_animation(tmp_path)
    code, err = run_cli("animate", path, "-o", tmp_path / "cli.gif")
    assert code == 0, err
    assert "GIF has no transparency" in err and "laid over white" in err
    pictures = gif_frames(tmp_path / "cli.gif")
    assert len(pictures) == 3 and pictures[-1].shape[1] > 300  # not the image's 110 px
    for picture in pictures:
        edge = np.concatenate([picture[0], picture[-1], picture[:, 0], picture[:, -1]])
        assert (edge >= 245).all()  # white (up to the palette) where nothing is drawn, and
        # nothing cut off
        assert (picture.min(axis=2) < 128).any()  # the rocket's darker parts are drawn
    # a PNG frame of the same animation over the original, laid over white, gives the GIF's
    # colours up to its palette
    code, err = run_cli("animate", path, "-o", str(tmp_path / "png") + "/", "--background",
                        "original")
    assert code == 0 and "no transparency" not in err, err
    png = frame_pictures(tmp_path / "png")[-1].astype(float)
    over_white = png[..., :3] * png[..., 3:] / 255 + 255 * (1 - png[..., 3:] / 255)
    assert np.abs(over_white - pictures[-1]).mean() < 8


def test_the_editors_gif_of_a_cut_out_says_it_is_laid_over_white(editor, qtbot,  # noqa: F811
                                                                  tmp_path):
    w = editor
    path = bent_animation(tmp_path)
    assert w.open_path(path)
    qtbot.waitUntil(lambda: w.mesh is not None, timeout=10000)
    assert w.export_animation(tmp_path / "ours.gif")
    assert w.statusBar().currentMessage().endswith(
        "; it has no transparency: its transparent parts are white (PNG frames keep them)")
    code, err = run_cli("animate", path, "-o", tmp_path / "cli.gif")
    assert code == 0, err
    assert (tmp_path / "ours.gif").read_bytes() == (tmp_path / "cli.gif").read_bytes()


def test_a_backdrop_that_is_not_a_colour_is_one_line_and_exit_2():
    from ebd.editor.main import main

    assert parse_backdrop("checkerboard") is None and parse_backdrop("#ff0000") == (255, 0, 0)
    with pytest.raises(SystemExit) as exc:
        main(["--backdrop", "sky-ish"])
    assert exc.value.code == 2


def test_the_canvas_shows_the_checkerboard_where_a_cut_out_was(editor, qtbot,  # noqa: F811
                                                               tmp_path):
    w = editor
    assert w.open_path(moved_away(tmp_path, 130))
    assert w.wait_converged(background=True)
    canvas = w.canvas

    def shown() -> np.ndarray:
        with qtbot.waitSignal(canvas.frameSwapped):
            canvas.update()
        return frame_array(canvas)[..., :3].astype(int)

    picture = shown()
    Image.fromarray(picture.astype(np.uint8)).save(tmp_path / "canvas.png")
    dpr = canvas.devicePixelRatio()
    ys, xs = np.nonzero(source_alpha() == 255)
    points = np.stack([xs, ys], axis=1)[::37] + 0.5
    at = np.floor(np.array([canvas.to_widget(p) for p in points]) * dpr).astype(int)
    colours = picture[at[:, 1], at[:, 0]]
    grey = (colours.max(axis=1) - colours.min(axis=1)) <= 2
    light, dark = np.abs(colours[:, 0] - 204) <= 2, np.abs(colours[:, 0] - 153) <= 2
    assert grey.all() and (light | dark).all() and light.any() and dark.any()
    canvas.set_transparency((255, 0, 0))  # a backdrop colour instead
    colours = shown()[at[:, 1], at[:, 0]]
    assert (np.abs(colours - [255, 0, 0]) <= 2).all()


def test_a_handle_on_a_cut_outs_rim_is_taken_where_it_is_drawn(editor, qtbot, tmp_path):
    """On the cut-out's rim a handle is held by the mesh vertex beside its point, and is
    drawn there, 5 px from its point: a press on the drawn handle drags it (it had
    started a rubber band), and a band around it selects it."""
    w = editor
    rim = [55.0, 45.0]
    shutil.copy(CUTOUT, tmp_path / "rocket-cutout.png")
    (tmp_path / "rim.ebd.json").write_text(json.dumps({  # the editor's default mesh
        "image": "rocket-cutout.png", "contour": "alpha",
        "handles": [{"rest": p, "target": p} for p in (FOOT[0], rim)]}))
    assert w.open_path(str(tmp_path / "rim.ebd.json"))
    assert w.wait_converged(background=True)
    w.set_tool("handles")
    w.canvas.zoom_by(3.0)
    drawn = shown_targets(w)[1]
    assert np.linalg.norm(drawn - rim) * w.canvas.zoom > 8  # outside the pick radius of rim
    steps = w.doc.undo_stack.count()
    mouse(w.canvas, "press", drawn)
    for t in np.linspace(0, 1, 5)[1:]:
        mouse(w.canvas, "move", drawn + t * np.array([20.0, 10.0]))
    mouse(w.canvas, "release", drawn + [20.0, 10.0])
    assert np.allclose(w.doc.state.targets[1], np.add(rim, [20.0, 10.0]))
    assert w.doc.undo_stack.count() == steps + 1
    w.doc.undo_stack.undo()
    assert w.wait_converged(background=True)
    tool = w.tools["handles"]
    tool.selected = set()
    drawn = shown_targets(w)[1]
    mouse(w.canvas, "press", drawn - [6.0, 6.0])  # a band around the drawn handle alone
    mouse(w.canvas, "move", drawn + [1.0, 1.0])
    mouse(w.canvas, "release", drawn + [1.0, 1.0])
    assert tool.selected == {1}
