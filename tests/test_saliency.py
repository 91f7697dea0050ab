"""The saliency map and its per-element means, against the float64 SciPy definition and
brute force; the cropped saliency and inpainting of a deformed object against the whole
image's."""
import json

import cv2
import numpy as np
import pytest
from scipy import ndimage

from ebd.model import fill
from ebd.model.fill import fill_mask, inpaint_vacated
from ebd.model.outline import Outline, polygon_mask
from ebd.model.prepare import mesh_saliency
from ebd.solver import saliency
from ebd.solver.grid import make_grid
from ebd.solver.saliency import (
    grid_means,
    percentile,
    quad_means,
    saliency_map,
    triangle_means,
)
from ebd.solver.trimesh import triangulate

from .conftest import ROOT, SAMPLES


def reference_map(rgb: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """The definition in float64: Rec. 601 luma, Sobel / 8 with the edge repeated, |grad|
    over its 99th percentile in ``region``, clipped to 1."""
    lum = rgb.astype(np.float64) / 255.0 @ np.array([0.299, 0.587, 0.114])
    mag = np.hypot(ndimage.sobel(lum, axis=1, mode="nearest") / 8.0,
                   ndimage.sobel(lum, axis=0, mode="nearest") / 8.0)
    values = mag[region] if region is not None else mag
    return np.clip(mag / np.percentile(values, 99.0), 0.0, 1.0)


def reference_triangle_means(lam, points, triangles, n):
    """The lattice means looked up by SciPy in float64 (the former implementation)."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    w1, w2 = (i[keep] + 1 / 3) / (n + 1), (j[keep] + 1 / 3) / (n + 1)
    weights = np.stack([1 - w1 - w2, w1, w2], axis=1)
    samples = np.einsum("sk,tkd->tsd", weights, points[triangles])
    values = ndimage.map_coordinates(lam.astype(np.float64), [samples[..., 1].ravel() - 0.5,
                                     samples[..., 0].ravel() - 0.5], order=1, mode="nearest")
    return values.reshape(len(triangles), -1).mean(axis=1)


@pytest.mark.parametrize("name", SAMPLES)
def test_map_equals_the_float64_definition(sample_images, name):
    rgb = sample_images[name][..., :3]
    lam = saliency_map(rgb)
    assert lam.dtype == np.float32
    assert np.abs(lam - reference_map(rgb)).max() <= 2e-6
    h, w = rgb.shape[:2]
    region = polygon_mask(np.array([[w * 0.2, h * 0.1], [w * 0.9, h * 0.4], [w * 0.3, h]]),
                          (w, h))
    assert np.abs(saliency_map(rgb, region) - reference_map(rgb, region)).max() <= 2e-6


def test_flat_image_has_zero_saliency():
    assert not saliency_map(np.full((20, 30, 3), 77, np.uint8)).any()


@pytest.mark.parametrize("size", [1, 2, 3, 100, 1001])
def test_percentile_by_selection_equals_numpy(size):
    values = np.random.default_rng(size).random(size).astype(np.float32)
    for q in (0.0, 37.5, 99.0, 100.0):
        assert percentile(values, q) == pytest.approx(float(np.percentile(values, q)),
                                                      rel=1e-6, abs=1e-12)


def test_grid_means_of_every_level_from_one_integral_equal_brute_force():
    lam = np.random.default_rng(3).random((203, 331)).astype(np.float32)
    grids = [make_grid(331, 203, cell) for cell in (64, 32, 16, 10.5)]
    means = grid_means(lam, [(g.xs, g.ys) for g in grids])
    for g, m in zip(grids, means):
        xs, ys = np.round(g.xs).astype(int), np.round(g.ys).astype(int)
        brute = [lam[ys[r]:ys[r + 1], xs[c]:xs[c + 1]].astype(np.float64).mean()
                 for r in range(len(ys) - 1) for c in range(len(xs) - 1)]
        assert m.shape == (len(g.quads),)
        assert np.abs(m - brute).max() <= 1e-6
        assert np.abs(m - quad_means(lam, g.xs, g.ys)).max() <= 1e-7


def _mesh(w, h, max_area):
    contour = np.array([[w * 0.1, h * 0.2], [w * 0.8, h * 0.05], [w * 0.95, h * 0.7],
                        [w * 0.4, h * 0.95], [w * 0.05, h * 0.6]])
    return triangulate(contour, [(w * 0.5, h * 0.5)], max_area)


def test_triangle_means_of_a_linear_map_are_its_centroid_values():
    """The lattice's mean is the centroid, so a linear map's mean over a triangle is its
    value there (bilinear lookups are exact for it, up to remap's 1/32 px)."""
    h, w = 120, 200
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    lam = (0.2 + 0.003 * xs + 0.002 * ys).astype(np.float32)
    mesh = _mesh(w, h, 40.0)
    centroid = mesh.points[mesh.triangles].mean(axis=1)
    expected = 0.2 + 0.003 * centroid[:, 0] + 0.002 * centroid[:, 1]
    inside = (centroid > 1).all(axis=1) & (centroid < [w - 1, h - 1]).all(axis=1)
    got = triangle_means(lam, mesh.points, mesh.triangles)
    assert np.abs(got - expected)[inside].max() <= 1e-4


@pytest.mark.parametrize("big_map_path", [False, True])
def test_triangle_means_equal_the_float64_lookups(sample_images, monkeypatch, big_map_path):
    if big_map_path:  # maps of 32767 px or more a side are read by SciPy, not cv2.remap
        monkeypatch.setattr(saliency, "_REMAP_MAX_SIDE", 10)
    rgb = sample_images["coffee.jpg"][..., :3]
    lam = saliency_map(rgb)
    for max_area in (8.0, 60.0):
        mesh = _mesh(600, 400, max_area)
        edges = np.linalg.norm(mesh.points[mesh.triangles]
                               - np.roll(mesh.points[mesh.triangles], 1, axis=1), axis=2)
        n = int(np.clip(np.ceil(edges.max()), 2, 64))
        ref = reference_triangle_means(lam, mesh.points, mesh.triangles, n)
        got = triangle_means(lam, mesh.points, mesh.triangles)
        assert np.abs(got - ref).max() <= (1e-6 if big_map_path else 2e-3)
        assert np.abs(got - ref).mean() <= (1e-7 if big_map_path else 2e-4)


@pytest.mark.parametrize("project", ["rocket-bend.ebd.json", "chelsea-tilt.ebd.json"])
def test_cropped_mesh_saliency_equals_the_whole_images(sample_images, project):
    doc = json.loads((ROOT / "assets" / project).read_text())
    image = sample_images[doc["image"]]
    h, w = image.shape[:2]
    mesh = triangulate(doc["contour"], [hd["rest"] for hd in doc["handles"]],
                       doc["mesh"]["max_area"])
    whole = triangle_means(saliency_map(image[..., :3], polygon_mask(mesh.contour, (w, h))),
                           mesh.points, mesh.triangles)
    # the same map; lookups differ only where a shifted coordinate rounds to another 1/32 px
    assert np.abs(mesh_saliency(image, mesh) - whole).max() <= 1e-5


def whole_image_inpaint(image, contour):
    """The vacated area inpainted on the whole image (the former implementation)."""
    h, w = image.shape[:2]
    mask = fill_mask([Outline(contour)], (w, h)).astype(np.uint8) * 255
    out = image.copy()
    out[..., :3] = cv2.inpaint(np.ascontiguousarray(image[..., :3]), mask, 6,
                               cv2.INPAINT_TELEA)
    return out


def test_cropped_inpainting_equals_the_whole_images():
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (150, 200, 4), dtype=np.uint8)
    image[..., 3] = 255  # opaque: the vacated area keeps the alpha around it
    contours = [rng.uniform([-10, -10], [210, 160], (3, 2)) for _ in range(12)]
    contours.append(np.array([[0.3, 0.2], [60, 0.4], [30, 40]]))  # at the image's corner
    for contour in contours:
        assert np.array_equal(inpaint_vacated(image, [Outline(contour)], "telea"),
                              whole_image_inpaint(image, contour))


def test_a_large_vacated_region_is_filled_at_a_reduced_scale(monkeypatch):
    """Over MAX_INPAINT_PIXELS the fill is computed at a smaller scale and blended at full
    resolution along the edge: none of the object's colour is left, the rest of the
    image is untouched, and the smooth ramp underneath is continued as well as by the
    fill at full resolution."""
    monkeypatch.setattr(fill, "MAX_INPAINT_PIXELS", 2000)  # 37,000 pixels: an 8x smaller fill
    ys, xs = np.mgrid[0:300, 0:400]
    ramp = np.dstack([xs * 0.5, ys * 0.6, np.full((300, 400), 90.0)])
    image = np.dstack([ramp, np.full((300, 400), 255.0)]).astype(np.uint8)
    contour = np.array([[100.0, 60.0], [330.0, 90.0], [280.0, 250.0], [80.0, 220.0]])
    image[polygon_mask(contour, (400, 300))] = (255, 0, 255, 255)  # a magenta object
    mask = fill_mask([Outline(contour)], (400, 300))
    out = inpaint_vacated(image, [Outline(contour)], "telea")
    full = whole_image_inpaint(image, contour)
    assert np.array_equal(out[~mask], image[~mask])
    filled = out[mask][:, :3].astype(float)
    assert not ((filled[:, 0] > 200) & (filled[:, 1] < 40)).any()
    ours = np.abs(filled - ramp[mask]).mean()
    assert ours <= 1.25 * np.abs(full[mask][:, :3] - ramp[mask]).mean()
    assert np.abs(filled - full[mask][:, :3]).mean() <= 5.0


def test_the_gradient_magnitude_is_the_same_bit_for_bit_on_every_call(sample_images):
    """cv2.magnitude changed its result by an ulp from call to call on the same pixels."""
    import cv2

    from ebd.solver.saliency import gradient_magnitude, luminance

    image = sample_images["chelsea.png"]
    lum = luminance(image)
    gx, gy = (cv2.Sobel(lum, cv2.CV_32F, dx, 1 - dx, ksize=3, scale=0.125,
                        borderType=cv2.BORDER_REPLICATE) for dx in (1, 0))
    expected = np.sqrt(gx * gx + gy * gy)  # float32 throughout, each step rounded once
    for k in range(20):
        shifted = [np.empty(j % 13 + 1, np.float32) for j in range(k)]  # other alignments
        assert np.array_equal(gradient_magnitude(image), expected)
        del shifted
