"""Photoshop files (``.psd``, ``.psb``) read with psd-tools: the flattened picture, or
some pixel layers as objects over the composite of the others.

A file is checked from its 26-byte header before psd-tools parses it: the fields'
ranges of Adobe's file format specification (1 to 56 channels, sides of 1 to 30,000
px, 300,000 in a PSB), RGB or greyscale at 8 bits per channel, at most Pillow's
decompression-bomb limit of
pixels (the largest image ebd reads), and within the machine's memory. Whatever
psd-tools raises on a corrupt file becomes one line; it also bounds what it
allocates for a layer (``max_alloc_bytes``) and what it parses (``ParseLimits``).
"""
from __future__ import annotations

import io
import os
import struct
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.errors import UserError
from ebd.io.files import to_rgba
from ebd.io.paths import input_file

#: The length of a Photoshop file's header.
HEADER_BYTES = 26
#: The header's fields: signature, version, (6 reserved bytes), channels, height, width,
#: depth and colour mode, big-endian.
HEADER_FORMAT = ">4sH6xHIIHH"
#: The channel counts a Photoshop file may have.
CHANNELS = range(1, 57)
#: The largest side (px) of a Photoshop file by version: 1 a PSD, 2 a PSB.
MAX_SIDES = {1: 30_000, 2: 300_000}
#: The suffixes read as Photoshop files.
PSD_SUFFIXES = (".psd", ".psb")
#: psd-tools may allocate this many bytes per canvas pixel for one layer or composite
#: (its estimate of the peak, with float intermediates), plus a fixed 64 MiB.
ALLOC_BYTES_PER_PIXEL = 64
ALLOC_BASE_BYTES = 64 << 20
#: Memory a layered picture takes per canvas pixel beyond a flat image's: psd-tools'
#: float composite of a layer and of the backdrop (4 channels of float64), the
#: backdrop itself and the layers' alphas.
PSD_BYTES_PER_PIXEL = 48
#: The largest file read: 2 GiB, the PSD format's own limit.
MAX_FILE_BYTES = 2 << 30
#: The colour modes read, by psd-tools' number (ColorMode.GRAYSCALE and RGB).
COLOUR_MODES = {1: "greyscale", 3: "RGB"}
#: The names of the colour modes refused, for the message.
MODE_NAMES = {0: "bitmap", 2: "indexed", 4: "CMYK", 7: "multichannel", 8: "duotone", 9: "Lab"}
#: How far (px) a layer's alpha is read beyond its bounding box, so that its outline is
#: traced as from the whole canvas (the tracing grows a region by a pixel or two).
TRACE_MARGIN = 4


def is_psd(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a Photoshop file (by its suffix)."""
    return Path(path).suffix.lower() in PSD_SUFFIXES


@dataclass(frozen=True, eq=False)
class LayerAlpha:
    """A layer's alpha (h, w) uint8 around its pixels, its top-left corner at ``origin``
    (x, y) on the canvas."""

    alpha: np.ndarray
    origin: tuple[int, int]


@dataclass(frozen=True, eq=False)
class Pictures:
    """What a project deforms: ``image`` (H, W, 4) RGBA, the pixels its objects are
    textured from, whether it has alpha, and for layered input the ``backdrop``
    (H, W, 4), the composite of the other visible layers, and each object layer's
    alpha by name (a flat picture: ``backdrop`` None, no alphas)."""

    image: np.ndarray
    has_alpha: bool
    backdrop: np.ndarray | None = None
    alphas: dict[str, LayerAlpha] = field(default_factory=dict)


def psd_size(path: str | os.PathLike) -> tuple[int, int]:
    """The (W, H) of a Photoshop file, read from its header alone, refusing what ebd
    does not read (see the module's docstring) in one line."""
    return _header(Path(path))[0]


def _header(path: Path) -> tuple[tuple[int, int], int]:
    """(W, H) and the PSD version of a checked header."""
    from psd_tools.psd.header import FileHeader

    path = input_file(path, "image")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise UserError(f"cannot read {path}: over {MAX_FILE_BYTES >> 30} GiB")
    try:
        with open(path, "rb") as f:
            start = f.read(HEADER_BYTES)
    except OSError as exc:
        raise UserError(f"cannot read image {path}: {exc.strerror or exc}") from None
    _check_fields(path, start)
    try:
        header = FileHeader.read(io.BytesIO(start))
    except Exception as exc:  # noqa: BLE001 - psd-tools' validators raise many kinds
        raise UserError(f"cannot read {path}: not a Photoshop file ({_reason(exc)})") from None
    mode = int(header.color_mode)
    if mode not in COLOUR_MODES:
        name = MODE_NAMES.get(mode, f"colour mode {mode}")
        article = "an" if name[0] in "aeiou" else "a"
        raise UserError(f"cannot read {path}: {article} {name} Photoshop file; ebd reads RGB "
                        "and greyscale (convert it to RGB, 8 bits)")
    if header.depth != 8:
        raise UserError(f"cannot read {path}: {header.depth} bits per channel; ebd reads 8 "
                        "(convert it to 8 bits per channel)")
    w, h = header.width, header.height
    if w * h > Image.MAX_IMAGE_PIXELS:
        raise UserError(f"image {path} is too large ({w}x{h}: over Pillow's decompression-"
                        f"bomb limit of {Image.MAX_IMAGE_PIXELS} pixels)")
    return (w, h), header.version


def _check_fields(path: Path, start: bytes) -> None:
    """Refuse in one line a header whose version, channel count or sides are out of the
    specification's range (psd-tools' own message names no field or range); a short
    header or another signature is left to psd-tools to name."""
    if len(start) < HEADER_BYTES or start[:4] != b"8BPS":
        return
    _, version, channels, height, width, _, _ = struct.unpack(HEADER_FORMAT, start)
    why = None
    if version not in MAX_SIDES:
        why = f"version {version}; 1 is a PSD, 2 a PSB"
    elif channels not in CHANNELS:
        why = f"{channels} channels; a Photoshop file has {CHANNELS[0]} to {CHANNELS[-1]}"
    elif not (1 <= width <= MAX_SIDES[version] and 1 <= height <= MAX_SIDES[version]):
        kind = "PSD" if version == 1 else "PSB"
        why = f"{width}x{height} px; a {kind} is 1 to {MAX_SIDES[version]} px a side"
    if why is not None:
        raise UserError(f"cannot read {path}: not a Photoshop file ({why})")


def _reason(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _open(path: Path):
    """The file parsed by psd-tools (checked header, bounded allocations)."""
    from psd_tools import PSDImage

    (w, h), _ = _header(path)
    budget = ALLOC_BASE_BYTES + ALLOC_BYTES_PER_PIXEL * w * h
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # psd-tools warns of parts it skips
            psd = PSDImage.open(path, max_alloc_bytes=budget)
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - a corrupt file can raise anything
        raise UserError(f"cannot read {path}: corrupt Photoshop file ({_reason(exc)})") from None
    if not pixel_layers(psd):
        raise UserError(f"cannot read {path}: it has no pixel layers")
    return psd


def pixel_layers(psd) -> list:
    """The file's pixel layers, groups opened, bottom to top."""
    return [layer for layer in psd.descendants() if layer.kind == "pixel"]


def layer_name(layer) -> str:
    """A layer's name as the user sees it: Krita, for one, ends the Unicode name it
    writes with a NUL, which psd-tools keeps."""
    return layer.name.rstrip("\x00")


def layer_names(path: str | os.PathLike) -> list[str]:
    """The names of the visible pixel layers, bottom to top: the objects a file offers."""
    return [layer_name(layer) for layer in pixel_layers(_open(Path(path)))
            if layer.is_visible()]


def _decoded(path: Path, what: str, make):
    """``make()``, a psd-tools decode, with its failures in one line."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return make()
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - a corrupt channel can raise anything
        raise UserError(f"cannot read {what} of {path}: {_reason(exc)}") from None


def _rgba(im: Image.Image | None, size: tuple[int, int]) -> tuple[np.ndarray, bool]:
    """A composite as RGBA (transparent when psd-tools made nothing)."""
    if im is None:
        return np.zeros((size[1], size[0], 4), np.uint8), True
    return to_rgba(im)


def load_psd(path: str | os.PathLike, layers: Sequence[str] = ()) -> Pictures:
    """A Photoshop file's pictures: with no ``layers``, its flattened composite (the
    picture Photoshop stored, as a flat file is read); else the named pixel layers laid
    into one image in the file's order (each with its opacity and masks, as
    psd-tools composites a layer alone) and the composite of the other visible layers
    as the backdrop. A UserError names a missing, repeated or empty layer."""
    path = Path(path)
    psd = _open(path)
    size = psd.size
    if not layers:
        image, has_alpha = _rgba(_decoded(path, "the picture", psd.composite), size)
        return Pictures(image, has_alpha)
    chosen = _chosen_layers(path, pixel_layers(psd), layers)
    ids = {id(layer) for layer in chosen.values()}
    viewport = (0, 0, *size)
    image = np.zeros((size[1], size[0], 4), np.uint8)
    alphas = {}
    for name, layer in sorted(chosen.items(), key=lambda item: _depth(psd, item[1])):
        pixels, _ = _rgba(_decoded(path, f"layer {name!r}", lambda: layer.composite(
            viewport, layer_filter=lambda other: other is layer or other.is_visible())), size)
        opaque = pixels[..., 3] > 0
        if not opaque.any():
            raise UserError(f"layer {name!r} of {path} has no pixels on the canvas")
        image[opaque] = _over(pixels[opaque], image[opaque])
        alphas[name] = _alpha_around(pixels[..., 3], opaque)
    backdrop, _ = _rgba(_decoded(path, "the other layers", lambda: psd.composite(
        viewport, color=0.0, alpha=0.0, ignore_preview=True,
        layer_filter=lambda other: other.is_visible() and id(other) not in ids)), size)
    return Pictures(image, True, backdrop, alphas)


def _chosen_layers(path: Path, layers: list, names: Sequence[str]) -> dict:
    """The pixel layers named, by name; a UserError for a name that names none or
    several."""
    chosen = {}
    for name in names:
        found = [layer for layer in layers if layer_name(layer) == name]
        if not found:
            known = ", ".join(repr(layer_name(layer)) for layer in layers[:8])
            raise UserError(f"{path} has no pixel layer {name!r} (it has {known}"
                            f"{', …' if len(layers) > 8 else ''})")
        if len(found) > 1:
            raise UserError(f"{path} has {len(found)} pixel layers named {name!r}: rename "
                            "them apart")
        chosen[name] = found[0]
    return chosen


def _depth(psd, layer) -> int:
    """A layer's place in the file's stack, bottom first."""
    return next(i for i, other in enumerate(psd.descendants()) if other is layer)


def _over(top: np.ndarray, under: np.ndarray) -> np.ndarray:
    """Straight-alpha uint8 RGBA ``top`` over ``under`` (n, 4), rounded."""
    a, b = top[:, 3:4] / 255.0, under[:, 3:4] / 255.0
    out_a = a + b * (1.0 - a)
    rgb = (top[:, :3] * a + under[:, :3] * b * (1.0 - a)) / np.maximum(out_a, 1e-12)
    return np.rint(np.concatenate([rgb, out_a * 255.0], axis=1)).clip(0, 255).astype(np.uint8)


def _alpha_around(alpha: np.ndarray, opaque: np.ndarray) -> LayerAlpha:
    """The part of a canvas-sized alpha around its non-zero pixels (``TRACE_MARGIN``
    beyond, within the canvas)."""
    ys, xs = np.nonzero(opaque)
    h, w = alpha.shape
    x0, y0 = max(int(xs.min()) - TRACE_MARGIN, 0), max(int(ys.min()) - TRACE_MARGIN, 0)
    x1, y1 = min(int(xs.max()) + 1 + TRACE_MARGIN, w), min(int(ys.max()) + 1 + TRACE_MARGIN, h)
    return LayerAlpha(alpha[y0:y1, x0:x1].copy(), (x0, y0))
