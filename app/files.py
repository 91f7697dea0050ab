"""Reading images and writing output files safely (atomic replace)."""
from __future__ import annotations

import json
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any, Callable

import numpy as np
from PIL import Image, UnidentifiedImageError

from .errors import UserError

#: Output formats by file extension.
IMAGE_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}


def load_image(path: str | os.PathLike) -> tuple[np.ndarray, bool]:
    """An image as (H, W, 4) uint8 RGBA and whether it had an alpha channel.

    Greyscale, palette, 16-bit and CMYK images are converted; images over
    Pillow's decompression-bomb limit are refused.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"cannot read image {path}: no such file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                im.load()
                return _to_rgba(im)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise UserError(f"image {path} is too large (over Pillow's decompression-bomb "
                        f"limit of {Image.MAX_IMAGE_PIXELS} pixels)") from None
    except UnidentifiedImageError:
        raise UserError(f"cannot read image {path}: not an image file Pillow recognises") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise UserError(f"cannot read image {path}: corrupt or truncated ({exc})") from None


def _to_rgba(im: Image.Image) -> tuple[np.ndarray, bool]:
    has_alpha = im.mode in ("RGBA", "LA", "PA", "La", "RGBa") or (
        im.mode == "P" and "transparency" in im.info)
    if im.mode in ("I;16", "I;16B", "I;16L", "I;16N", "I", "F"):
        arr = np.asarray(im, dtype=np.float64)
        top = 65535.0 if im.mode.startswith("I") and arr.max(initial=0) > 255 else 255.0
        grey = np.clip(np.rint(arr / top * 255.0), 0, 255).astype(np.uint8)
        im = Image.fromarray(grey, "L")
    rgba = np.asarray(im.convert("RGBA"), dtype=np.uint8)
    if rgba.ndim != 3 or rgba.shape[0] == 0 or rgba.shape[1] == 0:
        raise ValueError("empty image")
    return np.ascontiguousarray(rgba), has_alpha


def check_writable(path: str | os.PathLike) -> Path:
    """Refuse an output path whose folder is missing or not writable."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"cannot write {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UserError(f"cannot write {path}: folder {folder} is not writable")
    if path.is_dir():
        raise UserError(f"cannot write {path}: it is a folder")
    return path


def default_mode(path: Path, base: int) -> int:
    """The permissions a new file (``base`` 0o666) or folder (0o777) would get from the
    umask, or those of the file it replaces (temporary files are created private)."""
    if path.exists():
        return path.stat().st_mode & 0o7777
    umask = os.umask(0)
    os.umask(umask)
    return base & ~umask


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``.

    An existing file at ``path`` is either kept whole or replaced whole.
    """
    path = check_writable(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, default_mode(path, 0o666))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def image_format(path: str | os.PathLike) -> str:
    """Pillow format name for an output path, or a UserError for an unknown extension."""
    ext = Path(path).suffix.lower()
    if ext not in IMAGE_FORMATS:
        raise UserError(f"cannot write {path}: unknown image type {ext or '(none)'} "
                        f"(use {', '.join(sorted(IMAGE_FORMATS))})")
    return IMAGE_FORMATS[ext]


def save_image(path: str | os.PathLike, rgba: np.ndarray, keep_alpha: bool = True) -> None:
    """Write an (H, W, 4) uint8 image atomically as PNG or JPEG (JPEG drops alpha)."""
    fmt = image_format(path)
    im = Image.fromarray(np.ascontiguousarray(rgba, dtype=np.uint8), "RGBA")
    if fmt == "JPEG" or not keep_alpha:
        im = im.convert("RGB")
    kwargs: dict[str, Any] = {"quality": 95} if fmt == "JPEG" else {}
    atomic_write(path, lambda tmp: im.save(tmp, format=fmt, **kwargs))


def save_json(path: str | os.PathLike, data: Any) -> None:
    """Write JSON atomically (finite numbers only)."""
    text = json.dumps(data, indent=1, allow_nan=False)
    atomic_write(path, lambda tmp: tmp.write_text(text + "\n", encoding="utf-8"))
