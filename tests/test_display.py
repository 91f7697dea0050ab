"""The display copies of an image (ebd.display): which level of detail a view needs, and
the inpainted fill enlarged from the proxy, checked against sampling by hand."""
import numpy as np
import pytest

from ebd.model import display
from ebd.model.display import (
    DetailRequest,
    detail_request,
    fit_scale,
    make_detail,
    vacated_detail,
    vacated_proxy,
)
from ebd.model.outline import Outline

SIZE = (6000, 4000)


def test_a_detail_is_wanted_once_the_proxy_is_magnified():
    proxy = fit_scale(SIZE, (1500, 1000))
    assert proxy == 0.25
    view = (1000.0, 1000.0, 1900.0, 1600.0)
    assert detail_request(view, 0.3, SIZE, proxy) is None  # magnified 1.2x: sharp enough
    request = detail_request(view, 1.0, SIZE, proxy)
    assert request.scale == 1.0
    assert request.rect == (775, 850, 2125, 1750)  # a quarter of the view beyond each side
    assert detail_request(view, 4.0, SIZE, proxy).scale == 1.0  # never beyond the image's
    assert detail_request(view, 0.5, SIZE, proxy).scale == 0.5
    # a view beyond the image is clipped to it
    assert detail_request((-500.0, -500.0, 400.0, 100.0), 1.0, SIZE, proxy).rect[:2] == (0, 0)


def test_a_detail_covers_what_the_mesh_samples_within_its_pixel_budget():
    view = (1000.0, 1000.0, 1900.0, 1600.0)
    far = (4000.0, 3000.0, 4100.0, 3100.0)  # rest positions of a part dragged into view
    request = detail_request(view, 1.0, SIZE, 0.25, sampled=far, margin=0.0)
    x0, y0, x1, y1 = request.rect
    assert (x0, y0, x1, y1) == (1000, 1000, 4100, 3100)
    assert request.scale == pytest.approx(np.sqrt(display.DETAIL_PIXELS / (3100 * 2100)))
    assert request.scale < 1.0


def test_a_detail_serves_views_it_covers_at_about_its_scale():
    have = DetailRequest((0, 0, 1000, 800), 1.0)
    assert have.serves(DetailRequest((10, 10, 900, 700), 0.9))
    assert not have.serves(DetailRequest((10, 10, 1100, 700), 1.0))  # not covered
    assert not have.serves(DetailRequest((10, 10, 900, 700), 0.5))  # would be shrunk 2x
    assert not DetailRequest((0, 0, 1000, 800), 0.5).serves(
        DetailRequest((10, 10, 900, 700), 1.0))  # would be magnified 2x


def _bilinear(image: np.ndarray, x: float, y: float) -> np.ndarray:
    """``image`` at a point (pixel centres at whole numbers), edges repeated."""
    h, w = image.shape[:2]
    x, y = min(max(x, 0.0), w - 1.0), min(max(y, 0.0), h - 1.0)
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    top = (1 - fx) * image[y0, x0] + fx * image[y0, x1]
    bottom = (1 - fx) * image[y1, x0] + fx * image[y1, x1]
    return (1 - fy) * top + fy * bottom


def test_the_vacated_detail_enlarges_the_proxys_fill_and_keeps_the_rest_sharp():
    rng = np.random.default_rng(0)
    size = (400, 300)  # image; its proxy is 100x75
    image = rng.integers(0, 256, (300, 400, 4), dtype=np.uint8)
    proxy = rng.integers(0, 256, (75, 100, 4), dtype=np.uint8)
    vacated = proxy.copy()
    vacated[30:50, 40:70] = rng.integers(0, 256, (20, 30, 4), dtype=np.uint8)  # "inpainted"
    request = DetailRequest((130, 90, 310, 230), 0.5)
    part = make_detail(image, request)
    assert part.shape == (70, 90, 4)
    out = vacated_detail(part, request, size, proxy, vacated)
    changed = np.zeros((75, 100), bool)
    changed[29:51, 39:71] = True  # the changed pixels grown by one
    for j in range(70):
        for i in range(90):
            x, y = 130 + (i + 0.5) * 2, 90 + (j + 0.5) * 2  # the pixel's centre, image px
            px, py = x / 4, y / 4  # in the proxy, pixel edges at whole numbers
            if changed[int(py), int(px)]:
                assert np.abs(out[j, i].astype(float) - _bilinear(
                    vacated.astype(float), px - 0.5, py - 0.5)).max() <= 1.0
            else:
                assert np.array_equal(out[j, i], part[j, i])


def test_the_display_inpainting_is_made_small_and_fills_only_its_area(monkeypatch):
    monkeypatch.setattr(display, "INPAINT_SIDE", 50)
    proxy = np.full((80, 120, 4), 200, np.uint8)
    proxy[..., 0] = np.arange(120, dtype=np.uint8)[None, :]
    seen = []

    def inpaint(small, regions):
        seen.append((small.shape, np.asarray(regions[0].contour)))
        out = small.copy()
        out[10:20, 15:25] = 0
        return out
    contour = np.array([[60.0, 40.0], [90.0, 40.0], [90.0, 60.0]])
    out = vacated_proxy(proxy, [Outline(contour)], inpaint)
    assert seen[0][0] == (33, 50, 4)  # made at 50 px a side
    assert np.allclose(seen[0][1], contour * (50 / 120, 33 / 80))
    assert out.shape == proxy.shape
    # only the filled 10x10 block (grown by one) of the 50x33 copy, enlarged, changed
    ys, xs = np.nonzero(np.any(out != proxy, axis=2))
    assert xs.min() >= int(14 * 120 / 50) and xs.max() <= int(26 * 120 / 50)
    assert ys.min() >= int(9 * 80 / 33) and ys.max() <= int(21 * 80 / 33)
    assert (out[30:42, 42:54, :3] < 60).all()  # the middle of the block is the fill
