"""Outlines from pixels (ebd.outline): alpha tracing with holes on generated shapes and a
real cut-out, counted for empty triangles and uncovered opaque pixels; expansion;
GrabCut from a rough selection; the masks' pixel convention; bad input."""

import cv2
import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from ebd.errors import UserError
from ebd.io.files import load_image
from ebd.model import outline as outline_module
from ebd.model.outline import (
    Outline,
    alpha_channel,
    coverage,
    expand,
    grabcut_outline,
    polygon_mask,
    region_mask,
    trace_alpha,
)
from ebd.resources import asset_path
from ebd.solver.limits import MAX_GRABCUT_PIXELS
from ebd.solver.trimesh import triangulate

#: Mesh densities (largest triangle, px^2): fine, the default, coarse.
DENSITIES = (5.0, 60.0, 500.0)


def _antialiased(draw, size=(300, 300), s=4) -> np.ndarray:
    """An alpha channel drawn at 4x and reduced with INTER_AREA (anti-aliased edges)."""
    big = np.zeros((size[1] * s, size[0] * s), np.uint8)
    draw(big, s)
    return cv2.resize(big, size, interpolation=cv2.INTER_AREA)


def annulus() -> np.ndarray:
    def draw(big, s):
        cv2.circle(big, (150 * s, 150 * s), 120 * s, 255, -1, cv2.LINE_AA)
        cv2.circle(big, (150 * s, 150 * s), 60 * s, 0, -1, cv2.LINE_AA)
    return _antialiased(draw)


def two_holes() -> np.ndarray:
    def draw(big, s):
        cv2.ellipse(big, (200 * s, 150 * s), (170 * s, 120 * s), 15, 0, 360, 255, -1,
                    cv2.LINE_AA)
        cv2.circle(big, (130 * s, 150 * s), 35 * s, 0, -1, cv2.LINE_AA)
        cv2.rectangle(big, (230 * s, 110 * s), (300 * s, 190 * s), 0, -1)
    return _antialiased(draw, (400, 300))


def cutout_alpha() -> np.ndarray:
    rgba, has_alpha = load_image(asset_path("rocket-cutout.png"))
    return alpha_channel(rgba, has_alpha)


@pytest.mark.parametrize("make, holes", [(annulus, 1), (two_holes, 2), (cutout_alpha, 0)])
def test_traced_meshes_have_no_empty_triangles_and_leave_no_opaque_pixel_out(make, holes):
    alpha = make()
    assert ((alpha > 0) & (alpha < 255)).sum() > 1000  # anti-aliased or feathered edges
    traced = trace_alpha(alpha)
    assert len(traced.holes) == holes
    for area in DENSITIES:
        mesh = triangulate(traced.contour, (), area, holes=traced.holes)
        assert coverage(mesh, alpha) == (0, 0), area
    # the opaque pixels' centres lie inside, the outline at most about 1.5 px beyond them
    inside = region_mask(traced.contour, traced.holes, alpha.shape[::-1])
    assert inside[alpha > 0].all()
    near = cv2.dilate((alpha > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert not (inside & ~near).any()


def test_coverage_counts_what_it_says():
    """A mesh of a shape twice as wide as the opaque square: the triangles wholly over
    the transparent half are empty; a mesh of half the square leaves its pixels out."""
    alpha = np.zeros((40, 80), np.uint8)
    alpha[:, :40] = 255
    whole = triangulate([(0, 0), (80, 0), (80, 40), (0, 40)], (), 50.0)
    counts = coverage(whole, alpha)
    centroids = whole.points[whole.triangles].mean(axis=1)
    assert counts.uncovered_pixels == 0
    assert 0 < counts.empty_triangles < np.count_nonzero(centroids[:, 0] > 40)
    half = triangulate([(0, 0), (20, 0), (20, 40), (0, 40)], (), 50.0)
    assert coverage(half, alpha) == (0, 20 * 40)


def test_the_pixel_centre_convention():
    """A pixel belongs to a polygon when its centre (x + 0.5, y + 0.5) does; a traced
    block of pixels covers exactly it and at most its ring of neighbours."""
    assert np.array_equal(np.argwhere(polygon_mask([(10, 10), (11, 10), (11, 11), (10, 11)],
                                                   (20, 20))), [[10, 10]])
    alpha = np.zeros((40, 40), np.uint8)
    alpha[10:20, 12:30] = 255
    traced = trace_alpha(alpha)
    inside = region_mask(traced.contour, traced.holes, (40, 40))
    assert inside[10:20, 12:30].all()
    ring = np.zeros_like(inside)
    ring[9:21, 11:31] = True
    assert not (inside & ~ring).any()
    lo, hi = traced.contour.min(axis=0), traced.contour.max(axis=0)
    assert np.all(lo >= (11.0, 9.0)) and np.all(lo <= (12.0, 10.0))  # beyond 12.5, 10.5
    assert np.all(hi >= (30.0, 20.0)) and np.all(hi <= (31.0, 21.0))  # beyond 29.5, 19.5


def test_region_masks_leave_the_holes_out():
    square = [(0, 0), (30, 0), (30, 30), (0, 30)]
    mask = region_mask(square, [[(10, 10), (20, 10), (20, 20), (10, 20)]], (30, 30))
    assert mask.sum() == 900 - 100 and not mask[10:20, 10:20].any()


def test_edges_at_the_image_border_and_specks():
    alpha = np.zeros((50, 60), np.uint8)
    alpha[:30, :25] = 255  # the object, at the top-left corner
    alpha[45, 55] = 255  # a speck
    alpha[12:14, 10:12] = 0  # a pinhole, filled by the tracing's dilation
    traced = trace_alpha(alpha)
    assert traced.holes == ()
    assert traced.contour.min() == 0.0 and traced.contour.max() <= 60
    inside = region_mask(traced.contour, (), (60, 50))
    assert inside[:30, :25].all() and not inside[45, 55]


@pytest.mark.parametrize("alpha, message", [
    (np.zeros((20, 20), np.uint8), "alpha channel is empty"),
    (np.full((20, 20), 255, np.uint8), "opaque everywhere"),
    (np.full((20, 20), 3, np.uint8), "opaque everywhere"),
    (np.zeros((20, 20), np.float32), "8-bit"),
    (np.zeros((20, 20, 2), np.uint8), "8-bit"),
])
def test_alpha_that_outlines_nothing_is_refused(alpha, message):
    with pytest.raises(UserError, match=message):
        trace_alpha(alpha)


def test_an_image_without_alpha_is_refused():
    rgba, has_alpha = load_image(asset_path("rocket.jpg"))
    with pytest.raises(UserError, match="no alpha channel"):
        alpha_channel(rgba, has_alpha)
    with pytest.raises(UserError, match="no alpha channel"):
        alpha_channel(rgba[..., :3])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 23), st.integers(0, 23), st.integers(1, 9),
                          st.integers(1, 9), st.booleans()), min_size=1, max_size=8),
       st.sampled_from([0.0, 0.3, 0.6, 1.0, 2.0]))
def test_traced_outlines_mesh_and_cover_the_largest_part(boxes, tolerance):
    """Any mask of painted and erased boxes: a one-line refusal, or an outline Triangle
    meshes that covers every opaque pixel of the part it traced."""
    alpha = np.zeros((24, 24), np.uint8)
    for x, y, w, h, paint in boxes:
        alpha[y:y + h, x:x + w] = 200 if paint else 0
    try:
        traced = trace_alpha(alpha, tolerance)
    except UserError as exc:
        assert "\n" not in str(exc)
        return
    mesh = triangulate(traced.contour, (), 20.0, holes=traced.holes)
    assert len(mesh.triangles)
    inside = region_mask(traced.contour, traced.holes, (24, 24))
    n, labels = cv2.connectedComponents((alpha > 0).astype(np.uint8))
    sizes = np.bincount(labels[alpha > 0])
    taken = [k for k in range(1, n) if inside[labels == k].all()]
    assert taken and max(sizes[taken]) == sizes.max()  # the largest part is in
    for k in range(1, n):  # a part is in or out, never cut
        assert k in taken or not inside[labels == k].any()


# --- expansion --------------------------------------------------------------------------------


def test_expanding_grows_the_shape_by_the_pixels():
    shape = Outline([(60, 60), (200, 70), (180, 200), (70, 170)],
                    ([(100, 100), (140, 100), (120, 140)],))
    assert expand(shape, 0.0, (300, 300)) is shape
    for pixels in (1.0, 2.0, 7.5, 40.0):
        grown = expand(shape, pixels, (300, 300))
        exact = shapely.buffer(shape.polygon(), pixels)
        assert grown.polygon().covers(shapely.buffer(shape.polygon(), pixels - 0.3))
        assert shapely.buffer(exact, 0.3).covers(grown.polygon())
        assert len(grown.holes) == (1 if pixels < 10 else 0)  # closed at 40
    assert expand(shape, 20.0, (300, 300)).holes == ()  # the hole closed
    clipped = expand(shape, 80.0, (300, 300))  # clipped to the image
    assert clipped.contour.min() == 0.0 and clipped.contour.max() <= 300.0
    with pytest.raises(UserError, match="expansion must be from 0"):
        expand(shape, -1.0, (300, 300))


def test_the_default_expansion_keeps_anti_aliased_edges():
    """A contour drawn along an anti-aliased edge (the exact shape, as a hand-drawn
    contour would follow it) leaves its partly transparent pixels out; the default
    expansion brings them in."""
    from ebd.defaults import EXPANSION

    alpha = two_holes()
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    angle = np.deg2rad(15)
    x, y = 170 * np.cos(t), 120 * np.sin(t)
    drawn = Outline(np.stack([200 + x * np.cos(angle) - y * np.sin(angle),
                              150 + x * np.sin(angle) + y * np.cos(angle)], axis=1))
    partial = (alpha > 0) & (alpha < 255)
    outer = partial & (np.hypot(*np.mgrid[0:300, 0:400][::-1] - np.array([200, 150])[:, None,
                                                                                      None]) > 100)
    counts = {}
    for pixels in (0.0, 1.0, EXPANSION):
        grown = expand(drawn, pixels, (400, 300))
        counts[pixels] = int(np.count_nonzero(outer & ~region_mask(grown.contour, (),
                                                                     (400, 300))))
    assert counts[0.0] > 100 and counts[EXPANSION] == 0


# --- GrabCut ------------------------------------------------------------------------------------

#: A rough rectangle around the rocket of assets/rocket.jpg, and what was checked by eye
#: on the photograph: the nose's tip at y 127 (its top, to y 145, is a dark grey that
#: GrabCut gives to the dusk sky), the rocket's foot on the pad at y 407, the white body
#: between x 313 and 331 from y 150 to 400; sky above the nose and beside.
ROCKET_RECT = (296, 120, 354, 410)
ROCKET_BODY = shapely.box(316, 150, 328, 395)
SKY = shapely.points([(322, 110), (290, 250), (365, 250)])


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


def test_grabcut_finds_the_rocket_from_a_rough_rectangle(monkeypatch):
    rgba, _ = load_image(asset_path("rocket.jpg"))
    runs = []
    real = cv2.grabCut

    def spy(img, *args):
        runs.append((img.shape[0] * img.shape[1],))
        return real(img, *args)

    monkeypatch.setattr(cv2, "grabCut", spy)
    found = grabcut_outline(rgba, ROCKET_RECT)
    monkeypatch.undo()
    # its work is bounded: one run on a crop of at most the cap's pixels
    assert len(runs) == 1 and runs[0][0] <= MAX_GRABCUT_PIXELS
    shape = found.polygon()
    assert shape.covers(ROCKET_BODY) and not shape.intersects(SKY).any()
    x0, y0, x1, y1 = shape.bounds
    assert 125 <= y0 <= 147 and 400 <= y1 <= 410 and x0 >= 296 and x1 <= 354
    # the reference: GrabCut on the whole photograph, not cropped or reduced
    mask = np.zeros(rgba.shape[:2], np.uint8)
    x0, y0, x1, y1 = ROCKET_RECT
    cv2.grabCut(np.ascontiguousarray(rgba[..., 2::-1]), mask, (x0, y0, x1 - x0, y1 - y0),
                np.zeros((1, 65)), np.zeros((1, 65)), 5, cv2.GC_INIT_WITH_RECT)
    reference = (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
    ours = region_mask(found.contour, found.holes, (640, 427))
    print("IoU with GrabCut on the whole photograph", _iou(ours, reference))
    assert _iou(ours, reference) > 0.7  # 0.75: the struts and the nose differ


def test_grabcut_reduces_a_large_selection_first(monkeypatch):
    rgba, _ = load_image(asset_path("rocket.jpg"))
    full = region_mask(*_parts(grabcut_outline(rgba, ROCKET_RECT)), (640, 427))
    monkeypatch.setattr(outline_module, "MAX_GRABCUT_PIXELS", 40_000)  # half of it
    reduced = region_mask(*_parts(grabcut_outline(rgba, ROCKET_RECT)), (640, 427))
    print("IoU of the reduced selection's outline", _iou(full, reduced))
    assert _iou(full, reduced) > 0.7  # 0.78: a 25 px wide rocket at 0.68 scale


def _parts(shape: Outline):
    return shape.contour, shape.holes


def test_grabcut_from_a_lasso():
    rgba, _ = load_image(asset_path("rocket.jpg"))
    lasso = np.array([(322, 115), (345, 200), (358, 412), (290, 412), (300, 200)], float)
    shape = grabcut_outline(rgba, lasso=lasso).polygon()
    assert shape.covers(ROCKET_BODY) and not shape.intersects(SKY).any()
    assert shapely.Polygon(lasso).buffer(1).covers(shape)


@pytest.mark.parametrize("kwargs, message", [
    ({"rect": (10, 10, 14, 60)}, "too small"),
    ({"rect": (700, 10, 900, 60)}, "too small"),
    ({"rect": (0, 0, 60, 60), "lasso": [(0, 0), (5, 0), (0, 5)]}, "a rectangle or a lasso"),
    ({"lasso": [(0, 0), (5, 0)]}, "at least 3 points"),
    ({"rect": (5, 5, 60, 60), "iterations": 0}, "iterations"),
])
def test_bad_selections_are_refused(kwargs, message):
    rgba, _ = load_image(asset_path("rocket.jpg"))
    with pytest.raises(UserError, match=message):
        grabcut_outline(rgba, **kwargs)


def test_grabcut_on_a_blank_selection_says_so():
    image = np.full((80, 80, 4), 128, np.uint8)
    with pytest.raises(UserError) as caught:
        grabcut_outline(image, (20, 20, 60, 60))
    assert "GrabCut" in str(caught.value) and "\n" not in str(caught.value)


def test_the_cutout_asset_is_small():
    path = asset_path("rocket-cutout.png")
    assert path.stat().st_size < 150_000
    with Image.open(path) as im:
        assert im.mode == "RGBA"


# --- the model ------------------------------------------------------------------------------


def test_the_model_meshes_holes_and_expansion():
    from ebd.model.fill import inpaint_patch
    from ebd.model.prepare import build_mesh, prepare, same_mesh
    from ebd.model.problems import DeformProblem

    square = [(40, 40), (160, 40), (160, 140), (40, 140)]
    hole = [(80, 70), (120, 70), (120, 110), (80, 110)]
    plain = build_mesh(square, [(50, 50)], 60.0, (200, 180))
    assert np.array_equal(plain.points, triangulate(square, [(50, 50)], 60.0).points)
    grown = build_mesh(square, [(50, 50)], 60.0, (200, 180), [hole], 3.0)
    assert grown.points[:, 0].min() == pytest.approx(37.0, abs=0.3)
    (inner,) = grown.holes
    assert inner[:, 0].min() == pytest.approx(83.0, abs=0.3)  # the hole shrank
    with pytest.raises(UserError, match="lies in a hole"):
        build_mesh(square, [(100, 90)], 60.0, (200, 180), [hole])
    with pytest.raises(UserError, match="hole 1 is not inside"):
        build_mesh(square, [], 60.0, (200, 180), [[(150, 70), (190, 70), (190, 110)]])
    image = np.zeros((180, 200, 4), np.uint8)
    image[..., 0] = np.arange(200)[None, :]
    image[..., 3] = 255
    a = DeformProblem(image, square, [(50, 50)], holes=[hole], expansion=3.0)
    assert not same_mesh(a, DeformProblem(image, square, [(50, 50)], expansion=3.0))
    assert not same_mesh(a, DeformProblem(image, square, [(50, 50)], holes=[hole]))
    assert same_mesh(a, DeformProblem(image, square, [(60, 60)], holes=[hole], expansion=3.0))
    prepared = prepare(a)
    assert len(prepared.mesh.holes) == 1
    # the hole shows the background: it is not inpainted; the vacated ring is
    image[90, 100, :3] = (255, 255, 255)
    patch = inpaint_patch(image, prepared.regions)
    x0, y0 = patch.origin
    filled = patch.pixels[90 - y0, 100 - x0, :3]
    assert tuple(filled) == (255, 255, 255)
    whole = inpaint_patch(image, [Outline(prepared.mesh.contour)])
    assert tuple(whole.pixels[90 - y0, 100 - x0, :3]) != (255, 255, 255)
