"""Filling the area objects leave: Telea, shift-map and FSR inpainting of the vacated
regions.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from ebd import defaults
from ebd.errors import UserError
from ebd.model.outline import Outline, region_mask
from ebd.render.renderer import Patch
from ebd.solver.limits import MAX_FILL_PIXELS, MAX_INPAINT_PIXELS

#: Telea inpainting's radius (px).
INPAINT_RADIUS = 6


#: The margin (px) a vacated region is grown by before it is filled: ``FILL_MARGIN_PX``
#: plus ``FILL_MARGIN_FRACTION`` of the square root of the object's area. An outline
#: misses the object's anti-aliased edge (1-2 px) and, drawn roughly or by GrabCut, a
#: rim that grows with the object (stray hair, a GrabCut edge: a few per cent of its
#: size). The margin is filled too, so none of its pixels is ever a source of any fill.
FILL_MARGIN_PX = 3


FILL_MARGIN_FRACTION = 0.04


#: Width (px) of the band along a large vacated region's edge inpainted at full
#: resolution after the region was filled at a reduced scale (Telea).
INPAINT_BAND = 12


#: The fills of a vacated area: xphoto's shift-map (pieces of the image's own texture),
#: Telea's (smooth; made for thin scratches) and FSR, fast (frequency-selective
#: reconstruction). benchmarks/bench_inpaint.py measures them.
FILLS = defaults.FILLS


#: How far (px, at least) around a vacated area shift-map and FSR read the image they
#: copy from or fit; the box is grown by half its larger side where that is more.
FILL_CONTEXT = 32


def crop_box(contour: np.ndarray, size: tuple[int, int], margin: int
             ) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the pixels of a ``size`` = (W, H) image within ``margin`` px of a
    contour's bounding box."""
    w, h = size
    reach = np.array([w, h], float) + margin + 1.0  # past it, every box is the same
    lo = np.floor(np.clip(contour.min(axis=0), -margin - 1.0, reach)).astype(int) - margin
    hi = np.ceil(np.clip(contour.max(axis=0), -margin - 1.0, reach)).astype(int) + margin
    return max(int(lo[0]), 0), max(int(lo[1]), 0), min(int(hi[0]), w), min(int(hi[1]), h)


def inpaint_vacated(image: np.ndarray, regions: list[Outline], fill: str = defaults.FILL
                    ) -> np.ndarray:
    """The image with the objects' original regions filled in (:func:`inpaint_patch`), as
    transparent as the image around them (:func:`transparent_vacated`)."""
    return transparent_vacated(image, regions, inpaint_patch(image, regions, fill)
                               ).applied_to(image)


def transparent_vacated(image: np.ndarray, regions: list[Outline], patch: Patch) -> Patch:
    """``patch``, a fill of the objects' vacated ``regions``, with the vacated pixels' alpha
    taken from the nearest pixel of the image outside them: a cut-out's vacated area stays
    transparent, an opaque picture's opaque, and only the colours come from the fill."""
    if image.ndim < 3 or image.shape[2] < 4:
        return patch  # no alpha: nothing to keep
    h, w = image.shape[:2]
    (px, py), (ph, pw) = patch.origin, patch.pixels.shape[:2]
    x0, y0 = max(px - 2, 0), max(py - 2, 0)
    x1, y1 = min(px + pw + 2, w), min(py + ph + 2, h)
    (bx0, by0, bx1, by1), grown = _region(regions, (w, h), 0)  # what the fill replaced
    mask = np.zeros((y1 - y0, x1 - x0), bool)
    ox0, oy0, ox1, oy1 = max(bx0, x0), max(by0, y0), min(bx1, x1), min(by1, y1)
    mask[oy0 - y0:oy1 - y0, ox0 - x0:ox1 - x0] = grown[oy0 - by0:oy1 - by0,
                                                       ox0 - bx0:ox1 - bx0] > 0
    if not mask.any() or mask.all():
        return patch
    alpha = image[y0:y1, x0:x1, 3]
    _, (iy, ix) = ndimage.distance_transform_edt(mask, return_indices=True)
    inside = mask[py - y0:py - y0 + ph, px - x0:px - x0 + pw]
    nearest = alpha[iy, ix][py - y0:py - y0 + ph, px - x0:px - x0 + pw]
    pixels = patch.pixels.copy()
    pixels[..., 3] = np.where(inside, nearest, pixels[..., 3])
    return Patch(pixels, patch.origin)


def inpaint_patch(image: np.ndarray, regions: list[Outline], fill: str = defaults.FILL
                  ) -> Patch:
    """The objects' original regions, less their holes (which show the background and
    are not vacated), filled in together by ``fill`` (one of :data:`FILLS`), as a patch
    of the image: only the regions' bounding box and the pixels the fill reads around it
    are changed or read. Each region is grown by its :func:`fill_margin` first and the
    grown area is filled whole, so no pixel of an object or of its rim is a source."""
    if fill not in FILLS:
        raise UserError(f"unknown fill {fill!r} (choose from {', '.join(FILLS)})")
    if fill == "telea":
        return _telea_patch(image, regions)
    return _exemplar_patch(image, regions, fill)


def fill_margin(region: Outline) -> int:
    """The margin (px) a vacated region is grown by: ``FILL_MARGIN_PX`` plus
    ``FILL_MARGIN_FRACTION`` of the square root of its area."""
    area = max(float(region.polygon().area), 0.0)
    return FILL_MARGIN_PX + int(np.ceil(FILL_MARGIN_FRACTION * np.sqrt(area)))


def fill_mask(regions: list[Outline], size: tuple[int, int]) -> np.ndarray:
    """The pixels (bool (H, W), of an image of ``size`` = (W, H)) that a fill of
    ``regions`` replaces and never reads: each region, less its holes, grown by its
    :func:`fill_margin`."""
    (x0, y0, x1, y1), mask = _region(regions, size, 0)
    out = np.zeros((size[1], size[0]), bool)
    out[y0:y1, x0:x1] = mask > 0
    return out


def _outline_points(regions: list[Outline]) -> np.ndarray:
    """The regions' outer contour points, together (N, 2)."""
    return np.concatenate([np.asarray(r.contour, float).reshape(-1, 2) for r in regions])


def _region(regions: list[Outline], size: tuple[int, int], margin: int
            ) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The box of the regions grown by their fill margins and ``margin`` px, and the
    area to fill in it (uint8, 255 inside the regions, less their holes, each grown by
    its :func:`fill_margin`)."""
    import cv2

    w, h = size
    grow = max(fill_margin(r) for r in regions)
    box = x0, y0, x1, y1 = crop_box(_outline_points(regions), (w, h), grow + margin)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    for r in regions:
        own = region_mask(r.contour - (x0, y0), [g - (x0, y0) for g in r.holes],
                          (x1 - x0, y1 - y0)).astype(np.uint8) * 255
        k = 2 * fill_margin(r) + 1
        mask |= cv2.dilate(own, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    return box, mask


def _reduction(pixels: int, cap: int) -> int:
    """The smallest power of two that, as a scale's divisor, brings ``pixels`` under ``cap``."""
    scale = 1
    while pixels > cap * scale * scale:
        scale *= 2
    return scale


def _reduced_mask(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``mask`` at ``size``: a reduced pixel is to be filled if any of its pixels is, so
    none of the object's colours reaches the reduced image."""
    import cv2

    small = cv2.resize(mask, size, interpolation=cv2.INTER_AREA)
    small[small > 0] = 255
    return small


def _telea_patch(image: np.ndarray, regions: list[Outline], radius: int = INPAINT_RADIUS
                 ) -> Patch:
    """OpenCV's Telea inpainting of the region. A region of more than
    ``MAX_INPAINT_PIXELS`` is first filled at a reduced scale (the smallest power of two
    that brings it under the cap), then inpainted again at full resolution in a band of
    ``INPAINT_BAND`` px along its edge, from the image outside and the scaled fill inside."""
    import cv2

    h, w = image.shape[:2]
    (x0, y0, x1, y1), mask = _region(regions, (w, h), radius + 2)
    rgb = image[y0:y1, x0:x1, :3].copy()  # C-contiguous, and never the caller's
    scale = _reduction(int(np.count_nonzero(mask)), MAX_INPAINT_PIXELS)
    if scale > 1:
        size = (max(1, rgb.shape[1] // scale), max(1, rgb.shape[0] // scale))
        small = cv2.inpaint(cv2.resize(rgb, size, interpolation=cv2.INTER_AREA),
                            _reduced_mask(mask, size), radius, cv2.INPAINT_TELEA)
        fill = cv2.resize(small, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)
        cv2.copyTo(fill, mask, rgb)
        core = cv2.erode(mask, np.ones((2 * INPAINT_BAND + 1,) * 2, np.uint8))
        mask = cv2.subtract(mask, core)
    pixels = image[y0:y1, x0:x1].copy()
    pixels[..., :3] = cv2.inpaint(rgb, mask, radius, cv2.INPAINT_TELEA)
    return Patch(pixels, (x0, y0))


def _exemplar_patch(image: np.ndarray, regions: list[Outline], fill: str) -> Patch:
    """xphoto's shift-map or FSR (fast) fill of the region, from the image around it (the
    box grown by ``FILL_CONTEXT`` px or half its larger side). A box of more than
    ``MAX_FILL_PIXELS`` is filled at a reduced scale (a power of two) and enlarged.
    Pixels shift-map leaves unset (it can copy from outside the box: Lab (0, 0, 0), no
    colour of an 8-bit image) are filled by Telea's method."""
    import cv2

    pts = _outline_points(regions)
    side = float((pts.max(axis=0) - pts.min(axis=0)).max())
    h, w = image.shape[:2]
    (x0, y0, x1, y1), mask = _region(regions, (w, h), max(FILL_CONTEXT, int(side / 2)))
    if not mask.any():  # no pixel centre inside (xphoto crashes on an empty area)
        return Patch(image[y0:y1, x0:x1].copy(), (x0, y0))
    rgb = image[y0:y1, x0:x1, :3].copy()  # C-contiguous, and never the caller's
    scale = _reduction(rgb.shape[0] * rgb.shape[1], MAX_FILL_PIXELS)
    work, work_mask = rgb, mask
    if scale > 1:
        size = (max(1, rgb.shape[1] // scale), max(1, rgb.shape[0] // scale))
        work = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        work_mask = _reduced_mask(mask, size)
    known = cv2.bitwise_not(work_mask)  # xphoto's masks mark the pixels to keep
    if fill == "shiftmap":  # it compares colours as Lab
        lab = cv2.cvtColor(work, cv2.COLOR_RGB2Lab)
        out = np.zeros_like(lab)
        cv2.xphoto.inpaint(lab, known, out, cv2.xphoto.INPAINT_SHIFTMAP)
        unset = ((out == 0).all(axis=2) & (work_mask > 0)).astype(np.uint8) * 255
        filled = cv2.cvtColor(out, cv2.COLOR_Lab2RGB)
        if unset.any():
            filled = cv2.inpaint(filled, unset, INPAINT_RADIUS, cv2.INPAINT_TELEA)
    else:  # FSR takes OpenCV's BGR order (given RGB, its blocks turn green)
        bgr = np.ascontiguousarray(work[..., ::-1])
        out = np.zeros_like(bgr)
        cv2.xphoto.inpaint(bgr, known, out, cv2.xphoto.INPAINT_FSR_FAST)
        filled = np.ascontiguousarray(out[..., ::-1])
    if scale > 1:
        filled = cv2.resize(filled, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)
    cv2.copyTo(filled, mask, rgb)
    # the patch is the region's own box: the image around it was only read
    bx0, by0, bx1, by1 = crop_box(pts, (w, h), max(fill_margin(r) for r in regions) + 1)
    pixels = image[by0:by1, bx0:bx1].copy()
    pixels[..., :3] = rgb[by0 - y0:by1 - y0, bx0 - x0:bx1 - x0]
    return Patch(pixels, (bx0, by0))
