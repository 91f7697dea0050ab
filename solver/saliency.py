"""The image-detail measure lambda(x) = K * |grad I(x)| and its per-element means."""
from __future__ import annotations

import numpy as np
from scipy import ndimage

#: Pixel gradients are normalised by this percentile of their magnitude, then
#: clipped to 1, so one very sharp edge does not flatten the whole map.
NORMALISING_PERCENTILE = 99.0


def luminance(image: np.ndarray) -> np.ndarray:
    """Rec. 601 luma in [0, 1] of an (H, W), (H, W, 3) or (H, W, 4) uint8/float image."""
    arr = np.asarray(image)
    img = arr.astype(np.float64)
    if np.issubdtype(arr.dtype, np.integer):
        img /= float(np.iinfo(arr.dtype).max)
    if img.ndim == 2:
        return img
    return img[..., 0] * 0.299 + img[..., 1] * 0.587 + img[..., 2] * 0.114


def gradient_magnitude(image: np.ndarray) -> np.ndarray:
    """|grad I| of the luminance by Sobel filters (per pixel, unnormalised)."""
    lum = luminance(image)
    gx = ndimage.sobel(lum, axis=1, mode="nearest") / 8.0
    gy = ndimage.sobel(lum, axis=0, mode="nearest") / 8.0
    return np.hypot(gx, gy)


def saliency_map(image: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Per-pixel lambda in [0, 1]: the gradient magnitude normalised over ``region``.

    ``region`` is an optional boolean mask (the shape being deformed); the
    normalising constant K is taken from the pixels inside it.
    """
    mag = gradient_magnitude(image)
    values = mag[region] if region is not None else mag.ravel()
    scale = np.percentile(values, NORMALISING_PERCENTILE) if values.size else 0.0
    if scale <= 0:
        return np.zeros_like(mag)
    return np.clip(mag / scale, 0.0, 1.0)


def quad_means(lam: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Mean of the pixel map ``lam`` over each grid cell, row-major (Q,).

    Pixel (i, j) covers [j, j+1) x [i, i+1); grid lines are integers here.
    """
    xi = np.round(xs).astype(int)
    yi = np.round(ys).astype(int)
    integral = np.zeros((lam.shape[0] + 1, lam.shape[1] + 1))
    integral[1:, 1:] = lam.cumsum(0).cumsum(1)
    y0, y1 = yi[:-1, None], yi[1:, None]
    x0, x1 = xi[None, :-1], xi[None, 1:]
    sums = integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]
    areas = (y1 - y0) * (x1 - x0)
    return (sums / np.maximum(areas, 1)).ravel()


def triangle_means(lam: np.ndarray, points: np.ndarray, triangles: np.ndarray,
                   max_samples: int = 4_000_000) -> np.ndarray:
    """Mean of the pixel map ``lam`` over each triangle (T,).

    Sampled on a barycentric lattice about one pixel apart (bilinear lookup),
    fully vectorised; the lattice is coarsened if it would exceed ``max_samples``.
    """
    tri = points[triangles]  # (T, 3, 2)
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
    n = int(np.clip(np.ceil(edges.max(initial=1.0)), 2, 64))
    while n > 2 and len(triangles) * (n + 1) * (n + 2) // 2 > max_samples:
        n -= 1
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    # sample at the lattice's cell centres pulled slightly inside
    w1 = (i[keep] + 1.0 / 3.0) / (n + 1.0)
    w2 = (j[keep] + 1.0 / 3.0) / (n + 1.0)
    w0 = 1.0 - w1 - w2
    weights = np.stack([w0, w1, w2], axis=1)  # (S, 3)
    samples = np.einsum("sk,tkd->tsd", weights, tri)  # (T, S, 2)
    # pixel centres are at integer + 0.5
    coords = [samples[..., 1].ravel() - 0.5, samples[..., 0].ravel() - 0.5]
    values = ndimage.map_coordinates(lam, coords, order=1, mode="nearest")
    return values.reshape(len(triangles), -1).mean(axis=1)
