"""The editor on a photograph bigger than the screen: a screen-size proxy texture with a
level of detail, full-resolution coordinates, the mesh density's vertex figures, and the
full-resolution export in a worker thread (a generated image of moderate size, with a
small monkeypatched screen, stands for a camera photograph)."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from PIL import Image
from PySide6.QtCore import QPointF, QThreadPool
from PySide6.QtWidgets import QProgressDialog

from ebd.editor.canvas import Canvas
from ebd.project.document import Handle, Project, SceneObject
from ebd.project.edits import EditState
from ebd.solver.trimesh import estimate_vertices, max_area_for_vertices

from .conftest import run_cli
from .test_editor import dialogs, drawn, editor, frame_array  # noqa: F401 - the fixtures

SIZE = (1200, 800)
SCREEN = (300, 240)  # the proxy is 300x200: a quarter of the image a side
# an ellipse around the middle, with two handles
T = np.linspace(0, 2 * np.pi, 90, endpoint=False)
CONTOUR = np.stack([600 + 420 * np.cos(T), 400 + 280 * np.sin(T)], axis=1)
HANDLES = [(330.0, 400.0), (870.0, 400.0)]


@pytest.fixture
def small_screen(monkeypatch):
    monkeypatch.setattr(Canvas, "proxy_bound", lambda self: SCREEN)


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    """A sharp, detailed picture (smooth colour under a fine random pattern) as a PNG."""
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:SIZE[1], 0:SIZE[0]]
    smooth = np.stack([x * 200 / SIZE[0], y * 200 / SIZE[1], (x + y) * 100 / sum(SIZE)], -1)
    fine = rng.integers(0, 56, (SIZE[1], SIZE[0], 1))
    rgb = np.clip(smooth + fine, 0, 255).astype(np.uint8)
    path = tmp_path_factory.mktemp("photo") / "photo.png"
    Image.fromarray(rgb).save(path)
    return path


def photo_project(folder, photo, max_area=400.0, targets=None):
    """A project in ``folder`` on a copy of ``photo`` there, the object's right handle moved."""
    targets = targets or [(330.0, 400.0), (930.0, 300.0)]
    image = folder / photo.name
    shutil.copyfile(photo, image)
    project = Project(image, [SceneObject([tuple(p) for p in CONTOUR],
                                          [Handle(r, t) for r, t in zip(HANDLES, targets)],
                                          max_area=max_area)])
    path = folder / "photo.ebd.json"
    project.save(path)
    return path


def test_a_photo_is_drawn_from_a_mipmapped_screen_size_proxy(editor, qtbot, small_screen,
                                                             photo):
    w, c = editor, editor.canvas
    assert w.open_path(photo)
    qtbot.waitUntil(lambda: c.image_renderer is not None and c.image_renderer.texture
                    is not None, timeout=5000)
    drawn(c, qtbot)
    assert w.doc.size == SIZE and c.scene_size() == SIZE  # coordinates: the image's pixels
    assert c.proxy.shape == (200, 300, 4) and c.proxy_scale == 0.25
    c.makeCurrent()
    try:
        texture = c.image_renderer.texture
        assert texture.size == (300, 200)
        level1 = np.frombuffer(texture.read(level=1), np.uint8).reshape(100, 150, 4)
    finally:
        c.doneCurrent()
    # the first mipmap level is the proxy averaged over 2x2 blocks
    blocks = c.proxy.reshape(100, 2, 150, 2, 4).mean(axis=(1, 3))
    assert np.abs(level1.astype(float) - blocks).max() <= 1.0
    # the proxy is the image averaged over 4x4 blocks
    image = np.asarray(Image.open(photo).convert("RGBA"), float)
    assert np.abs(c.proxy - image.reshape(200, 4, 300, 4, 4).mean(axis=(1, 3))).max() <= 1.0


def test_zoomed_in_the_canvas_draws_a_level_of_detail(editor, qtbot, small_screen, photo,
                                                      tmp_path):
    w, c = editor, editor.canvas
    assert w.open_path(photo_project(tmp_path, photo, targets=HANDLES))
    assert w.wait_converged()
    dpr = c.devicePixelRatio()
    # 100%: one device pixel per image pixel, about an image point inside the object
    c.zoom_by(1.0 / (c.zoom * dpr), QPointF(*c.to_widget(np.array([500.0, 350.0]))))
    qtbot.waitUntil(lambda: c.detail is not None and c.detail.scale == 1.0, timeout=5000)
    c.zoom, c.offset = 1.0 / dpr, np.round(c.offset * dpr) / dpr  # texels on pixels
    drawn(c, qtbot)
    x0, y0, x1, y1 = c.view_rect()
    rect = c.detail.rect
    assert rect[0] <= x0 and rect[1] <= y0 and x1 <= rect[2] and y1 <= rect[3]
    c.makeCurrent()
    try:
        assert c.image_renderer.detail.size == (rect[2] - rect[0], rect[3] - rect[1])
    finally:
        c.doneCurrent()
    # the frame shows the image's own pixels, not the blurred proxy's
    frame = frame_array(c)[..., :3].astype(float)
    image = np.asarray(Image.open(photo).convert("RGB"), float)
    ox, oy = int(np.ceil(x0)) + 2, int(np.ceil(y0)) + 2
    sx, sy = int(round((ox - x0) * c.zoom * dpr)), int(round((oy - y0) * c.zoom * dpr))
    shown = frame[sy:sy + 64, sx:sx + 64]
    sharp = image[oy:oy + 64, ox:ox + 64]
    assert np.abs(shown - sharp).mean() < 1.0
    blurred = np.kron(c.proxy[oy // 4:oy // 4 + 16, ox // 4:ox // 4 + 16, :3], np.ones((4, 4, 1)))
    assert np.abs(blurred - sharp).mean() > 8.0  # what the proxy alone would show
    # zoomed out until the proxy is no longer magnified, the detail goes
    c.zoom_by(0.9 * c.proxy_scale / (c.zoom * dpr))
    qtbot.waitUntil(lambda: c.detail is None, timeout=5000)


def test_a_new_photo_gets_the_density_and_cell_of_its_size_on_screen(editor, qtbot, photo,
                                                                      tmp_path):
    w, c = editor, editor.canvas
    assert w.open_path(photo)
    zoom = c.display_scale(SIZE)
    assert zoom < 1
    s = w.doc.state
    assert s.max_area == round(60.0 / zoom ** 2, 1) and s.cell == round(16.0 / zoom)
    # an image shown at full size keeps the defaults in image pixels
    small = tmp_path / "small.png"
    Image.open(photo).resize((300, 200)).save(small)
    assert w.open_path(small)
    assert (w.doc.state.max_area, w.doc.state.cell) == (60.0, 16.0)
    assert EditState.for_image(SIZE, 0.5).max_area == 240.0


def test_the_density_control_says_the_vertices_it_makes(editor, qtbot, photo, tmp_path):
    w = editor
    assert w.open_path(photo_project(tmp_path, photo))
    density = w.deform_panel.params.widget("max_area")
    assert w.wait_converged()
    assert density.label.text().startswith(f"this object: {len(w.mesh.rest):,}\u00a0vertices")
    # a vertex budget: the estimate before meshing, then the count of the mesh made
    density.slider.setValue(np.log2(3000))
    area = w.doc.state.max_area
    assert area == pytest.approx(max_area_for_vertices(CONTOUR, 3000), rel=1e-3)
    estimate = estimate_vertices(CONTOUR, area)
    assert density.label.text().startswith(f"this object: about {estimate:,.0f}\u00a0vertices")
    qtbot.waitUntil(lambda: w.mesh is not None
                    and w.mesh.prepared.problem.objects[0].max_area == area, timeout=10000)
    made = len(w.mesh.rest)
    assert density.label.text().startswith(f"this object: {made:,}\u00a0vertices")
    assert made == pytest.approx(3000, rel=0.12)


def test_exported_vertices_are_the_previews_in_image_pixels(editor, qtbot, small_screen,
                                                           photo, tmp_path):
    w, c = editor, editor.canvas
    assert w.open_path(photo_project(tmp_path, photo))
    assert w.wait_converged()
    assert w.export(tmp_path / "mesh.json")
    mesh = json.loads((tmp_path / "mesh.json").read_text())
    assert mesh["image_size"] == list(SIZE)
    assert np.array_equal(np.array(mesh["deformed"]), c.vertices)  # scale 1, exactly
    assert np.array_equal(np.array(mesh["rest"]), w.mesh.rest)
    assert np.array(mesh["deformed"])[:, 0].max() > 1000  # the object reaches x = 1020 + 60


@pytest.mark.parametrize("background", ["transparent", "original"])
def test_the_export_equals_the_command_lines_picture(editor, qtbot, small_screen, photo,
                                                    tmp_path, background):
    w = editor
    project = photo_project(tmp_path, photo)
    assert w.open_path(project)
    w.deform_panel.params["background"] = background
    assert w.wait_converged()
    assert w.export(tmp_path / "editor.png")
    code, err = run_cli("deform", project, "-o", tmp_path / "cli.png",
                        "--background", background)
    assert code == 0, err
    ours = np.asarray(Image.open(tmp_path / "editor.png"))
    theirs = np.asarray(Image.open(tmp_path / "cli.png"))
    assert ours.shape == theirs.shape == (SIZE[1], SIZE[0], 4 if background ==
                                          "transparent" else 3)
    assert np.array_equal(ours, theirs)


def test_a_cancelled_export_leaves_nothing_behind(editor, qtbot, small_screen, photo,
                                                  tmp_path, monkeypatch):
    w = editor
    out = tmp_path / "out"
    out.mkdir()
    assert w.open_path(photo_project(tmp_path, photo))
    w.deform_panel.params["background"] = "original"
    assert w.wait_converged()
    target = out / "picture.png"
    target.write_bytes(b"an earlier export")
    steps = []

    def cancel_at_drawing(self, text):
        steps.append(text)
        if text.startswith("Drawing"):
            self.cancel()
    monkeypatch.setattr(QProgressDialog, "setLabelText", cancel_at_drawing)
    assert not w.export(target)
    assert "cancelled" in w.statusBar().currentMessage()
    QThreadPool.globalInstance().waitForDone()  # the worker stops at its next step
    assert steps[0].startswith("Filling") and steps[-1].startswith("Drawing")
    assert [p.name for p in out.iterdir()] == ["picture.png"]
    assert target.read_bytes() == b"an earlier export"
    monkeypatch.undo()
    assert w.export(target)  # and a whole export replaces it
    assert Image.open(target).size == SIZE


def test_a_resize_export_equals_the_command_lines(editor, qtbot, small_screen, photo,
                                                  tmp_path):
    w = editor
    assert w.open_path(photo)
    w.set_mode("resize")
    w.resize_panel.params["width"] = 1500
    assert w.wait_converged()
    cell = w.doc.state.cell
    assert cell > 16  # the default follows the size on screen
    assert w.export(tmp_path / "editor.png")
    code, err = run_cli("resize", photo, "-o", tmp_path / "cli.png", "--size", "1500x800",
                        "--cell", f"{cell:g}")
    assert code == 0, err
    ours = np.asarray(Image.open(tmp_path / "editor.png"))
    assert ours.shape == (800, 1500, 3)
    assert np.array_equal(ours, np.asarray(Image.open(tmp_path / "cli.png")))
