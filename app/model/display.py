"""Display-resolution copies of an image, for the editor's canvas (no Qt).

The *proxy* is the image at screen size; a *detail* is a sharper copy of the part of
the image in view, made once the proxy's pixels would be magnified on screen (its
level of detail while zoomed in). Only textures are smaller: meshes, solves and
exports stay in the full image's pixels. Copies are averaged by alpha
(:func:`ebd.alpha.area_resize`), so a transparent image's edges keep their colour.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from ebd.model.outline import Outline
from ebd.render.alpha import area_resize

#: How far a detail reaches beyond the view on each side, as a fraction of the view's
#: size, so that a small pan needs no new one.
DETAIL_MARGIN = 0.25
#: A detail is made once the proxy would be magnified more than this on screen, and
#: replaced once its own texels would be magnified or shrunk more than this (it has no
#: mipmaps: drawn near its own scale, bilinear filtering is enough).
DETAIL_MAGNIFICATION = 1.25
#: The most pixels a detail has (its scale drops to stay under): a strongly deformed
#: mesh samples parts of the image far from the view.
DETAIL_PIXELS = 4_000_000

#: The display's inpainted background is made at no more than this many pixels a side and
#: enlarged: the fill is smooth, and inpainting costs in proportion to its area.
INPAINT_SIDE = 640

Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 in image pixels
Box = tuple[float, float, float, float]  # the same, not rounded


def fit_scale(size: tuple[int, int], bound: tuple[int, int]) -> float:
    """The scale (at most 1) that fits an image of ``size`` (W, H) into ``bound`` (W, H)."""
    return min(1.0, bound[0] / size[0], bound[1] / size[1])


def downscale(rgba: np.ndarray, scale: float) -> np.ndarray:
    """``rgba`` at ``scale`` by area averaging (``rgba`` itself at scale 1)."""
    if scale >= 1.0:
        return rgba
    h, w = rgba.shape[:2]
    return area_resize(rgba, (max(1, round(w * scale)), max(1, round(h * scale))))


def vacated_proxy(proxy: np.ndarray, regions: list[Outline],
                  inpaint: Callable[[np.ndarray, list[Outline]], np.ndarray]) -> np.ndarray:
    """The proxy with the ``regions`` (outlines in proxy pixels) filled by ``inpaint``
    (image, outlines -> image), made at most ``INPAINT_SIDE`` pixels a side: only the
    filled pixels are enlarged into the proxy."""
    ph, pw = proxy.shape[:2]
    small = downscale(proxy, fit_scale((pw, ph), (INPAINT_SIDE, INPAINT_SIDE)))
    if small is proxy:
        return inpaint(proxy, regions)
    sh, sw = small.shape[:2]
    filled = inpaint(small, [r.scaled((sw / pw, sh / ph)) for r in regions])
    changed = cv2.dilate(np.any(filled != small, axis=2).astype(np.uint8),
                         np.ones((3, 3), np.uint8))
    fill = cv2.resize(filled, (pw, ph), interpolation=cv2.INTER_LINEAR)
    mask = cv2.resize(changed, (pw, ph), interpolation=cv2.INTER_NEAREST)
    return np.where(mask[..., None] > 0, fill, proxy)


@dataclass(frozen=True)
class DetailRequest:
    """The part ``rect`` of the image wanted at ``scale`` texels per image pixel."""

    rect: Rect
    scale: float

    def serves(self, need: DetailRequest) -> bool:
        """Whether a detail made for this request can stand for one made for ``need``:
        it covers it, and is neither much blurrier nor much finer."""
        (x0, y0, x1, y1), (u0, v0, u1, v1) = self.rect, need.rect
        inside = x0 <= u0 and y0 <= v0 and u1 <= x1 and v1 <= y1
        low, high = need.scale / DETAIL_MAGNIFICATION, need.scale * DETAIL_MAGNIFICATION
        return inside and low <= self.scale <= high


def detail_request(view: Box, zoom: float, image_size: tuple[int, int], proxy_scale: float,
                   sampled: Box | None = None, margin: float = DETAIL_MARGIN
                   ) -> DetailRequest | None:
    """The detail for a ``view`` (image pixels) shown at ``zoom`` screen pixels per image
    pixel, reaching ``margin`` of the view's size beyond it, and over ``sampled``, the
    part the mesh in view samples where it is deformed; None while the proxy is sharp
    enough there."""
    if zoom <= proxy_scale * DETAIL_MAGNIFICATION:
        return None
    x0, y0, x1, y1 = view
    mx, my = margin * (x1 - x0), margin * (y1 - y0)
    box = (x0 - mx, y0 - my, x1 + mx, y1 + my)
    if sampled is not None:
        box = (min(box[0], sampled[0]), min(box[1], sampled[1]),
               max(box[2], sampled[2]), max(box[3], sampled[3]))
    rect = visible_rect(box, image_size)
    if rect is None:
        return None
    pixels = (rect[2] - rect[0]) * (rect[3] - rect[1])
    scale = min(1.0, zoom, float(np.sqrt(DETAIL_PIXELS / pixels)))
    if scale <= proxy_scale:
        return None
    return DetailRequest(rect, scale)


def visible_rect(box: Box, image_size: tuple[int, int]) -> Rect | None:
    """The whole pixels of the image that ``box`` touches; None when none."""
    w, h = image_size
    rect = (max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1]))),
            min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3]))))
    return rect if rect[0] < rect[2] and rect[1] < rect[3] else None


def make_detail(image: np.ndarray, request: DetailRequest) -> np.ndarray:
    """The part of the full ``image`` a request names, at its scale."""
    x0, y0, x1, y1 = request.rect
    crop = image[y0:y1, x0:x1]
    if request.scale >= 1.0:
        return np.ascontiguousarray(crop)
    size = (max(1, round((x1 - x0) * request.scale)), max(1, round((y1 - y0) * request.scale)))
    return area_resize(crop, size)


def vacated_detail(detail: np.ndarray, request: DetailRequest, image_size: tuple[int, int],
                   proxy: np.ndarray, vacated: np.ndarray) -> np.ndarray:
    """A detail of the image (of ``image_size``) with the object's area filled as in
    ``vacated``, the proxy with that area inpainted: the fill is smooth, so it is
    enlarged from the proxy, and the rest of the detail stays sharp."""
    h, w = detail.shape[:2]
    x0, y0, x1, y1 = request.rect
    ph, pw = proxy.shape[:2]
    ax, ay = pw / image_size[0], ph / image_size[1]  # proxy pixels per image pixel
    bx, by = (x1 - x0) / w, (y1 - y0) / h  # image pixels per detail pixel
    # the proxy point under each detail pixel's centre (pixel centres at +0.5 in both)
    to_proxy = np.array([[ax * bx, 0.0, ax * (x0 + 0.5 * bx) - 0.5],
                         [0.0, ay * by, ay * (y0 + 0.5 * by) - 0.5]])
    inverse = cv2.WARP_INVERSE_MAP
    fill = cv2.warpAffine(vacated, to_proxy, (w, h), flags=cv2.INTER_LINEAR | inverse,
                          borderMode=cv2.BORDER_REPLICATE)
    changed = cv2.dilate(np.any(vacated != proxy, axis=2).astype(np.uint8),
                         np.ones((3, 3), np.uint8))
    mask = cv2.warpAffine(changed, to_proxy, (w, h), flags=cv2.INTER_NEAREST | inverse)
    return np.where(mask[..., None] > 0, fill, detail)
