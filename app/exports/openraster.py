"""OpenRaster (``.ora``) files, the layered format GIMP, Krita and MyPaint exchange,
written with the standard library's zipfile and Pillow.

An OpenRaster file (version 0.0.5 of the specification, openraster.org) is a zip
archive holding, in this order: ``mimetype`` (stored uncompressed, first, the bytes
``image/openraster``), ``stack.xml`` (the layer stack: its first child is the topmost
layer), the layers as PNGs under ``data/``, ``Thumbnails/thumbnail.png`` (at most
256x256) and ``mergedimage.png`` (the whole picture). Layers are straight-alpha RGBA,
placed by their ``x`` and ``y`` on the canvas and composited with ``svg:src-over``.
"""
from __future__ import annotations

import io
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
from PIL import Image

from ebd.errors import one_line
from ebd.io.files import PNG_COMPRESS_LEVEL, atomic_write

SUFFIX = ".ora"
MIMETYPE = b"image/openraster"
VERSION = "0.0.5"
THUMBNAIL_SIDE = 256


def is_openraster(path: str | os.PathLike) -> bool:
    """Whether ``path`` names an OpenRaster file (by its suffix)."""
    return Path(path).suffix.lower() == SUFFIX


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer: its ``name``, straight-alpha (h, w, 4) uint8 ``pixels`` with their
    top-left corner at ``origin`` (x, y) on the canvas, and whether it is shown."""

    name: str
    pixels: np.ndarray
    origin: tuple[int, int] = (0, 0)
    visible: bool = True


def cropped(name: str, rgba: np.ndarray, visible: bool = True) -> Layer:
    """A canvas-sized picture as a layer of its non-transparent pixels' bounding box
    (one transparent pixel where it has none)."""
    ys, xs = np.nonzero(rgba[..., 3])
    if not len(xs):
        return Layer(name, np.zeros((1, 1, 4), np.uint8), (0, 0), visible)
    x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
    return Layer(name, rgba[y0:y1, x0:x1], (x0, y0), visible)


def stack_xml(size: tuple[int, int], layers: list[Layer]) -> bytes:
    """``stack.xml`` for ``layers`` given bottom to top (the file lists them top first),
    the ``i``-th bottom-up layer's pixels at ``data/layer{i}.png``; control characters
    in names, which XML cannot hold, are escaped."""
    image = ElementTree.Element("image", version=VERSION, w=str(size[0]), h=str(size[1]))
    stack = ElementTree.SubElement(image, "stack")
    for i in reversed(range(len(layers))):
        layer = layers[i]
        ElementTree.SubElement(stack, "layer", {
            "name": one_line(layer.name), "src": f"data/layer{i}.png", "x": str(layer.origin[0]),
            "y": str(layer.origin[1]), "opacity": "1.0",
            "visibility": "visible" if layer.visible else "hidden",
            "composite-op": "svg:src-over"})
    return ElementTree.tostring(image, encoding="UTF-8", xml_declaration=True)


def _png(rgba: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgba, np.uint8), "RGBA").save(
        buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
    return buf.getvalue()


def thumbnail(rgba: np.ndarray) -> np.ndarray:
    """The picture scaled to fit ``THUMBNAIL_SIDE`` px a side, keeping its aspect (never
    enlarged)."""
    im = Image.fromarray(np.ascontiguousarray(rgba, np.uint8), "RGBA")
    im.thumbnail((THUMBNAIL_SIDE, THUMBNAIL_SIDE), Image.Resampling.LANCZOS)
    return np.asarray(im)


def write_openraster_to(path: str | os.PathLike, layers: list[Layer], merged: np.ndarray
                        ) -> None:
    """Write an OpenRaster file of ``layers`` (bottom to top) on the canvas of
    ``merged``, the (H, W, 4) picture they composite to, to ``path`` directly (a
    temporary file: :func:`write_openraster` replaces targets)."""
    h, w = merged.shape[:2]
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as z:
        z.writestr(zipfile.ZipInfo("mimetype"), MIMETYPE, compress_type=zipfile.ZIP_STORED)
        z.writestr("stack.xml", stack_xml((w, h), layers))
        for i, layer in enumerate(layers):
            # PNGs are compressed already: stored, not deflated again
            z.writestr(f"data/layer{i}.png", _png(layer.pixels),
                       compress_type=zipfile.ZIP_STORED)
        z.writestr("Thumbnails/thumbnail.png", _png(thumbnail(merged)),
                   compress_type=zipfile.ZIP_STORED)
        z.writestr("mergedimage.png", _png(merged), compress_type=zipfile.ZIP_STORED)


def write_openraster(path: str | os.PathLike, layers: list[Layer], merged: np.ndarray
                     ) -> None:
    """Write an OpenRaster file atomically (:func:`write_openraster_to`)."""
    atomic_write(path, lambda tmp: write_openraster_to(tmp, layers, merged))
