"""Straight and premultiplied alpha, and resampling that averages colours by their alpha.

Pictures are straight-alpha uint8 RGBA everywhere in ebd but inside the renderers and
while resampling: filtering straight colours would blend toward the invisible colour of
transparent pixels (usually black, a dark fringe at an object's edge), so every filter
runs on premultiplied colours, and straight ones are divided out only where a picture
is handed back.
"""
from __future__ import annotations

import cv2
import numpy as np


def is_opaque(rgba: np.ndarray) -> bool:
    """Whether every pixel of (H, W, 4) ``rgba`` has alpha 255."""
    return cv2.countNonZero(cv2.inRange(np.ascontiguousarray(rgba[..., 3]), 0, 254)) == 0


def premultiply(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied uint8 RGBA from straight uint8 RGBA, rounded to the nearest level;
    an opaque ``rgba`` is returned as it is (premultiplying changes nothing there)."""
    if is_opaque(rgba):
        return rgba
    wide = np.asarray(rgba, dtype=np.uint16)
    wide[..., :3] = (wide[..., :3] * wide[..., 3:4] + 127) // 255
    return wide.astype(np.uint8)


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """Straight-alpha uint8 RGBA from premultiplied uint8 RGBA, in place.

    Only partly transparent pixels need work, so opaque frames cost one scan.
    """
    alpha = np.ascontiguousarray(rgba[..., 3])
    partial = cv2.inRange(alpha, 1, 254)
    if cv2.countNonZero(partial):
        ys, xs = np.nonzero(partial)
        px = rgba[ys, xs].astype(np.uint32)
        a = px[:, 3:4]
        px[:, :3] = np.minimum((px[:, :3] * 255 + a // 2) // a, 255)
        rgba[ys, xs] = px.astype(np.uint8)
    return rgba


def area_resize(rgba: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Straight uint8 RGBA ``rgba`` at ``size`` (W, H) by area averaging of its
    premultiplied colours (for an opaque image, plain area averaging)."""
    if is_opaque(rgba):
        return cv2.resize(rgba, size, interpolation=cv2.INTER_AREA)
    return unpremultiply(cv2.resize(premultiply(rgba), size, interpolation=cv2.INTER_AREA))
