"""The resize masks of the editor's state, and their coding as PNGs embedded in a project
file."""
from __future__ import annotations

import base64
import io
import itertools
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.errors import UserError

#: The resize masks a brush paints: protect (keep the shape) and keep (keep the size too).
MASKS = ("protect", "keep")
#: The masks' content versions (:attr:`ebd.project.edits.EditState.mask_version`): a number
#: is never given twice, so that an undone and repainted mask is never taken for the other.
MASK_VERSIONS = itertools.count(1)


def mask_to_png(mask: np.ndarray) -> str:
    buf = io.BytesIO()
    weights = mask.astype(np.uint8) * np.uint8(255) if mask.dtype == bool else mask
    Image.fromarray(np.asarray(weights, np.uint8)).save(buf, "PNG", optimize=True)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def mask_from_png(text: str, size: tuple[int, int], path: Path, name: str = "protect"
                   ) -> np.ndarray:
    """A mask's uint8 weights from its embedded PNG (a bool mask's PNG reads as 0 and 255)."""
    try:
        im = Image.open(io.BytesIO(base64.b64decode(text, validate=True)), formats=["PNG"])
        im.load()
    except Exception:
        raise UserError(f"project {path}: the {name} mask is not a readable PNG") from None
    if im.size != size:
        raise UserError(f"project {path}: the {name} mask is {im.size[0]}x{im.size[1]}, "
                        f"the image {size[0]}x{size[1]}")
    return np.array(im.convert("L"), np.uint8)


class MaskEdits:
    """The edits of a state's resize masks (its ``protect`` and ``keep`` arrays, None for
    none, and its ``mask_version``): the editor's state takes them in."""

    protect: np.ndarray | None
    keep: np.ndarray | None
    mask_version: int

    def mask_to_paint(self, size: tuple[int, int], name: str = "protect") -> np.ndarray:
        """A copy of the mask ``name`` (:data:`MASKS`; empty when none, uint8 of the
        image's ``size``) that becomes the state's, for a brush stroke to paint into:
        arrays handed out before, to a solver or an undo step, stay as they were."""
        w, h = size
        mask = getattr(self, name)
        mask = np.zeros((h, w), np.uint8) if mask is None else mask.copy()
        setattr(self, name, mask)
        self.masks_changed()
        return mask

    def masks_changed(self) -> None:
        """Say that a mask was set or painted (:attr:`mask_version`)."""
        self.mask_version = next(MASK_VERSIONS)

    def clear_masks(self) -> None:
        """Remove the protect and keep masks."""
        self.protect = self.keep = None
        self.masks_changed()

    def add_to_mask(self, weights: np.ndarray, name: str = "protect") -> None:
        """Paint ``weights`` (H, W) in [0, 1] into the mask ``name`` (the larger wins)."""
        h, w = weights.shape
        mask = self.mask_to_paint((w, h), name)
        np.maximum(mask, np.round(weights * 255.0).astype(np.uint8), out=mask)
        self.masks_changed()
