"""Automatic protect masks: faces (OpenCV's Haar cascade) and skin tones (a YCrCb rule).

Both return per-pixel weights in [0, 1] of the image's size, feathered at the edge, to
be painted into a resize's protect mask (``numpy.maximum`` with it). Both work on a copy
of the image of at most ``DETECTION_SIDE`` px a side, so their cost is bounded whatever
the photograph's size; only the returned mask is at full resolution.
"""
from __future__ import annotations

import cv2
import numpy as np

#: The longest side (px) of the copy faces and skin are found on: a 24-megapixel
#: photograph's faces are found in about as long as a 640 px image's.
DETECTION_SIDE = 640
#: The frontal-face cascade of OpenCV's own data (``cv2.data.haarcascades``).
FACE_CASCADE = "haarcascade_frontalface_default.xml"
#: A detected face's box covers the eyes to the mouth: the protected ellipse is this
#: much wider and taller, to hold the forehead, hair and chin.
FACE_GROW = (1.3, 1.6)
#: Chai and Ngan's skin-tone box in YCrCb ("Face segmentation using skin-color map in
#: videophone applications", 1999): 133 <= Cr <= 173, 77 <= Cb <= 127.
SKIN_CR = (133, 173)
SKIN_CB = (77, 127)
#: Kovac, Peer and Solina's daylight rule in RGB ("Human skin colour clustering for face
#: detection", 2003), which the YCrCb box is combined with: it drops the greys and
#: beiges (walls, paper) that share skin's Cr and Cb.
KOVAC_MIN = (95, 40, 20)
KOVAC_SPREAD = 15
#: Skin blobs smaller than this fraction of the detection copy's area are dropped
#: (specks of wood, sand or brick that share the tone).
MIN_SKIN_FRACTION = 0.002


def _small_copy(image: np.ndarray) -> tuple[np.ndarray, float]:
    """An RGB uint8 copy of at most DETECTION_SIDE px a side, and its scale (<= 1)."""
    rgb = np.ascontiguousarray(np.asarray(image)[..., :3])
    if rgb.dtype != np.uint8:
        rgb = (rgb.astype(np.float64) / (np.iinfo(rgb.dtype).max if rgb.dtype.kind in "ui"
                                         else 1.0) * 255).clip(0, 255).astype(np.uint8)
    h, w = rgb.shape[:2]
    scale = min(1.0, DETECTION_SIDE / max(h, w))
    if scale < 1.0:
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    return rgb, scale


def _feathered(small: np.ndarray, size: tuple[int, int], feather: float) -> np.ndarray:
    """A 0/255 uint8 mask of the detection copy, blurred by ``feather`` px there, at
    ``size`` = (W, H) as float32 weights in [0, 1]."""
    soft = small.astype(np.float32) / 255.0
    if feather > 0:
        soft = cv2.GaussianBlur(soft, (0, 0), feather)
    out = cv2.resize(soft, size, interpolation=cv2.INTER_LINEAR)
    return np.clip(out, 0.0, 1.0, out=out)


def face_boxes(image: np.ndarray) -> np.ndarray:
    """Frontal faces as (N, 4) boxes ``x, y, w, h`` in the image's pixels."""
    rgb, scale = _small_copy(image)
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + FACE_CASCADE)
    if cascade.empty():
        raise RuntimeError(f"OpenCV's {FACE_CASCADE} could not be loaded")
    grey = cv2.equalizeHist(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    side = max(24, min(grey.shape) // 20)
    boxes = cascade.detectMultiScale(grey, scaleFactor=1.1, minNeighbors=5,
                                     minSize=(side, side))
    return np.asarray(boxes, np.float64).reshape(-1, 4) / scale


def face_mask(image: np.ndarray) -> tuple[np.ndarray, int]:
    """Protect weights (H, W) float32 of the image's frontal faces, each an ellipse
    grown by ``FACE_GROW`` about its box, feathered; and the number of faces."""
    h, w = image.shape[:2]
    rgb, scale = _small_copy(image)
    boxes = face_boxes(image)
    small = np.zeros(rgb.shape[:2], np.uint8)
    for x, y, bw, bh in boxes * scale:
        centre = (round(x + bw / 2), round(y + bh / 2 + 0.05 * bh))
        axes = (round(bw * FACE_GROW[0] / 2), round(bh * FACE_GROW[1] / 2))
        cv2.ellipse(small, centre, axes, 0, 0, 360, 255, -1)
    feather = 0.08 * float(np.median(boxes[:, 2]) * scale) if len(boxes) else 0.0
    return _feathered(small, (w, h), feather), len(boxes)


def skin_mask(image: np.ndarray) -> np.ndarray:
    """Protect weights (H, W) float32 of the skin-toned pixels: Chai and Ngan's YCrCb box
    (``SKIN_CR``, ``SKIN_CB``) and Kovac's RGB rule together, opened to remove specks, blobs under
    ``MIN_SKIN_FRACTION`` of the image dropped, closed and feathered."""
    h, w = image.shape[:2]
    rgb, _ = _small_copy(image)
    ycrcb = cv2.cvtColor(rgb, cv2.COLOR_RGB2YCrCb)
    small = cv2.inRange(ycrcb, (0, SKIN_CR[0], SKIN_CB[0]), (255, SKIN_CR[1], SKIN_CB[1]))
    r, g, b = (rgb[..., i].astype(np.int16) for i in range(3))
    kovac = ((r > KOVAC_MIN[0]) & (g > KOVAC_MIN[1]) & (b > KOVAC_MIN[2])
             & (rgb.max(axis=2).astype(np.int16) - rgb.min(axis=2) > KOVAC_SPREAD)
             & (np.abs(r - g) > KOVAC_SPREAD) & (r > g) & (r > b))
    small[~kovac] = 0
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    small = cv2.morphologyEx(small, cv2.MORPH_OPEN, kernel)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(small, connectivity=8)
    big = stats[:, cv2.CC_STAT_AREA] >= MIN_SKIN_FRACTION * small.size
    big[0] = False  # the background
    small = np.where(big[labels], 255, 0).astype(np.uint8)
    small = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, iterations=2)
    return _feathered(small, (w, h), 2.0)
