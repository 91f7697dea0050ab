"""Reading images and writing output files safely (atomic replace).

Every output is written under a temporary name beside its target,
``.NAME.ebd-PID-XXXXXXXX.part``, and renamed over the target only once it is
complete; the PID lets a later write of the same target remove what a killed
process left behind.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
import tempfile
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

import cv2
import numpy as np
from PIL import ExifTags, Image, ImageOps, UnidentifiedImageError

from ebd.errors import UserError, WriteError
from ebd.io import interrupts
from ebd.io.paths import check_name, existing_kind, input_file, shown

#: Output formats by file extension.
IMAGE_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG"}
#: The only formats the loader opens: raster formats Pillow decodes itself (never EPS, PS or
#: PDF, which run Ghostscript, whatever the file's name).
RASTER_FORMATS = ("PNG", "JPEG", "TIFF", "BMP", "WEBP", "GIF", "TGA", "PPM")
TEMP_SUFFIX = ".part"
#: JPEG quality of written pictures.
JPEG_QUALITY = 95
#: zlib level of written PNGs: a 24-megapixel photograph takes 1.8 s at 1 and 7.2 s at
#: Pillow's default of 6, for a file 22% larger.
PNG_COMPRESS_LEVEL = 1


@contextlib.contextmanager
def _opened(path: str | os.PathLike) -> Iterator[Image.Image]:
    """An image file opened by Pillow (its header read, no pixels decoded), with bad files
    refused in one line: only :data:`RASTER_FORMATS`, nothing over Pillow's
    decompression-bomb limit."""
    path = input_file(path, "image")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path, formats=RASTER_FORMATS) as im:
                yield im
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise UserError(f"image {path} is too large (over Pillow's decompression-bomb "
                        f"limit of {Image.MAX_IMAGE_PIXELS} pixels)") from None
    except UnidentifiedImageError:
        raise UserError(f"cannot read image {path}: not an image file of a known raster format "
                        f"({', '.join(RASTER_FORMATS)})") from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise UserError(f"cannot read image {path}: corrupt or truncated ({exc})") from None


def image_size(path: str | os.PathLike) -> tuple[int, int]:
    """The (W, H) that :func:`load_image` gives an image (its EXIF orientation applied),
    read from its header alone, so that the work can be bounded before any pixel is
    decoded."""
    with _opened(path) as im:
        w, h = im.size
        turned = im.getexif().get(ExifTags.Base.Orientation, 1) in (5, 6, 7, 8)
        return (h, w) if turned else (w, h)


def load_image(path: str | os.PathLike) -> tuple[np.ndarray, bool]:
    """An image as (H, W, 4) uint8 RGBA and whether it had an alpha channel.

    Only :data:`RASTER_FORMATS` are opened. The EXIF orientation is applied, as
    viewers do. Greyscale, palette and CMYK images are converted; 16- and 32-bit
    integer images are scaled from 0-65535 (Pillow's ``I`` mode holds 16-bit
    PNGs too) and float images from 0-1, whatever their content. Images over
    Pillow's decompression-bomb limit are refused.
    """
    with _opened(path) as im:
        im.load()
        ImageOps.exif_transpose(im, in_place=True)
        return to_rgba(im)


def to_rgba(im: Image.Image) -> tuple[np.ndarray, bool]:
    """A decoded Pillow image as (H, W, 4) uint8 RGBA and whether it had alpha (see
    :func:`load_image`)."""
    has_alpha = im.mode in ("RGBA", "LA", "PA", "La", "RGBa") or (
        im.mode == "P" and "transparency" in im.info)
    if im.mode in ("I;16", "I;16B", "I;16L", "I;16N", "I", "F"):
        arr = np.asarray(im, dtype=np.float64)
        top = 1.0 if im.mode == "F" else 65535.0
        grey = np.clip(np.rint(np.nan_to_num(arr) / top * 255.0), 0, 255).astype(np.uint8)
        im = Image.fromarray(grey, "L")
    if im.mode == "RGB":  # most photographs: a third faster than Pillow's conversion
        rgba = cv2.cvtColor(np.asarray(im, dtype=np.uint8), cv2.COLOR_RGB2RGBA)
    else:
        rgba = np.asarray(im.convert("RGBA"), dtype=np.uint8)
    if rgba.ndim != 3 or rgba.shape[0] == 0 or rgba.shape[1] == 0:
        raise ValueError("empty image")
    return np.ascontiguousarray(rgba), has_alpha


def _read_only(path: Path) -> bool:
    """Whether ``path`` has no write permission bit (read-only whoever writes, root too)."""
    return not path.stat().st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def check_writable(path: str | os.PathLike, folder: bool = False) -> Path:
    """Refuse an output path whose folder is missing, not writable or read-only, that is
    a folder (unless ``folder``: the output is one), a read-only file or a special file (a
    device, a FIFO, a socket), a name the system cannot hold
    (:func:`ebd.outputs.check_name`) and a symlink loop."""
    path = check_name(path, "output")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise UserError(f"cannot write {path}: folder {parent} does not exist")
    if (not os.access(parent, os.W_OK, effective_ids=os.access in os.supports_effective_ids)
            or _read_only(parent)):
        raise UserError(f"cannot write {path}: folder {parent} is not writable")
    kind = existing_kind(path, "output")  # a symlink loop is refused
    if kind not in (None, "file", "folder"):
        raise UserError(f"cannot write {path}: it is {kind}; only regular files are replaced")
    if path.is_dir() and not folder:
        raise UserError(f"cannot write {path}: it is a folder")
    if path.is_file() and _read_only(path):
        raise UserError(f"cannot write {path}: the file is read-only")
    return path


def _read_umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


#: Read once, at import, before any thread could create a file while it is briefly 0.
_UMASK = _read_umask()


def new_file_mode(base: int = 0o666) -> int:
    """The permissions the umask gives a new file (``base`` 0o666) or folder (0o777)."""
    return base & ~_UMASK


def write_error(path: str | os.PathLike, exc: OSError) -> WriteError:
    """One line for a failed write, such as a full disk (its ``errno`` kept)."""
    return WriteError(f"cannot write {path}: {exc.strerror or exc or type(exc).__name__}",
                      exc.errno)


#: The longest target name a temporary name holds whole, in bytes: with the dot, the
#: ``.ebd-PID-`` part, mkstemp's 8 characters and :data:`TEMP_SUFFIX`, the temporary
#: name stays within the 255 bytes a file name can have.
_TEMP_STEM_MAX = 220


def _temp_stem(name: str) -> str:
    """The target's name as its temporary names hold it: itself, or where it is longer
    than :data:`_TEMP_STEM_MAX` bytes, its first 200 bytes and a hash of the whole."""
    raw = os.fsencode(name)
    if len(raw) <= _TEMP_STEM_MAX:
        return name
    return os.fsdecode(raw[:200]) + "~" + hashlib.sha256(raw).hexdigest()[:12]


def temp_path(path: Path, folder: bool = False) -> Path:
    """A new private temporary file (or folder) beside ``path``, named after it and this
    process."""
    prefix = f".{_temp_stem(path.name)}.ebd-{os.getpid()}-"
    if folder:
        return Path(tempfile.mkdtemp(prefix=prefix, suffix=TEMP_SUFFIX, dir=path.parent))
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=TEMP_SUFFIX, dir=path.parent)
    os.close(fd)
    return Path(tmp)


def _alive(pid: int) -> bool:
    if os.name != "posix":
        return True  # no harmless probe: keep what may be another writer's
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process
    return not _zombie(pid)


def _zombie(pid: int) -> bool:
    """Whether ``pid`` has exited but not been reaped (Linux says so in /proc): a killed
    writer whose parent died too stays a zombie where nothing reaps orphans."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as stat:
            return stat.read().rpartition(")")[2].split()[:1] == ["Z"]
    except OSError:
        return False


#: The name of a temporary file of :func:`temp_path`: ``.NAME.ebd-PID-XXXXXXXX.part``.
_TEMP_NAME = r"\.(?P<name>.+)\.ebd-(?P<pid>\d+)-[a-z0-9_]+" + re.escape(TEMP_SUFFIX)


def remove_leftovers(path: Path) -> None:
    """Remove the temporary files and folders of ``path`` that a killed writer left beside
    it (those of live processes are kept). A folder loses only its plain files."""
    _remove_dead(path.parent, re.escape(_temp_stem(path.name)))


def remove_folder_leftovers(folder: Path) -> None:
    """Remove what killed writers left in ``folder`` and its subfolders, for any target
    (:func:`remove_leftovers` for the writes of a whole folder, in one pass)."""
    for parent, _, _ in os.walk(folder):
        _remove_dead(Path(parent), ".+")


def _remove_dead(folder: Path, name: str) -> None:
    """Remove the temporary files and folders in ``folder`` of targets whose names match
    the regular expression ``name``, written by processes that are no longer alive."""
    pattern = re.compile(_TEMP_NAME.replace("(?P<name>.+)", name))
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is None or _alive(int(match["pid"])):
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                for inner in os.scandir(entry.path):
                    if inner.is_file(follow_symlinks=False):
                        os.unlink(inner.path)
                os.rmdir(entry.path)
            else:
                os.unlink(entry.path)
        except OSError:
            continue  # not ours to force: left as it is


class AtomicFile:
    """A temporary file beside ``path`` that :meth:`commit` renames over ``path`` (with the
    umask's permissions, never the old file's) and :meth:`discard` deletes. What killed
    writers of ``path`` left is removed first, unless ``clean`` is false (a batch cleans
    its folder once, not one scan of it per file)."""

    def __init__(self, path: str | os.PathLike, clean: bool = True):
        self.path = check_writable(path)
        if clean:
            remove_leftovers(self.path)
        try:
            self.tmp = temp_path(self.path)
        except OSError as exc:
            raise write_error(self.path, exc) from None

    def commit(self) -> None:
        """Flush the temporary file to disk and rename it over the target (from here on,
        the command line holds interrupts back: :mod:`ebd.io.interrupts`)."""
        interrupts.committing()
        try:
            with open(self.tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.chmod(self.tmp, new_file_mode())
            os.replace(self.tmp, self.path)
        except OSError as exc:
            self.discard()
            raise write_error(self.path, exc) from None

    def discard(self) -> None:
        """Delete the temporary file."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.tmp)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None],
                 clean: bool = True) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it over ``path``
    (``clean``: :class:`AtomicFile`'s).

    An existing file at ``path`` is either kept whole or replaced whole; a failed
    write (a full disk, say) is a :class:`WriteError`.
    """
    atomic_write_all([(path, write)], clean)


def atomic_write_all(writes: Iterable[tuple[str | os.PathLike, Callable[[Path], None]]],
                     clean: bool = True) -> None:
    """Write several files as :func:`atomic_write` writes one: every ``write(tmp)`` runs
    before any target is replaced, so a failure leaves every target as it was; then they
    are renamed over their targets in reverse order (the first, the file that names the
    others, last)."""
    outs: list[AtomicFile] = []
    try:
        for path, write in writes:
            outs.append(AtomicFile(path, clean))
            try:
                write(outs[-1].tmp)
            except OSError as exc:
                raise write_error(outs[-1].path, exc) from None
    except BaseException:
        for out in outs:
            out.discard()
        raise
    for i, out in reversed(list(enumerate(outs))):
        try:
            out.commit()
        except UserError:
            for earlier in outs[:i]:
                earlier.discard()
            raise


def image_format(path: str | os.PathLike) -> str:
    """Pillow format name for an output path, or a UserError for an unknown extension."""
    ext = Path(path).suffix.lower()
    if ext not in IMAGE_FORMATS:
        raise UserError(f"cannot write {path}: unknown image type {ext or '(none)'} "
                        f"(use {', '.join(sorted(IMAGE_FORMATS))})")
    return IMAGE_FORMATS[ext]


def is_grey(rgba: np.ndarray) -> bool:
    """Whether every pixel's colour channels are equal (a sparse look first: a colour
    photograph is told apart without a full scan)."""
    for sample in (rgba[::97, ::89], rgba):
        if not (np.array_equal(sample[..., 0], sample[..., 1])
                and np.array_equal(sample[..., 1], sample[..., 2])):
            return False
    return True


def to_pil(rgba: np.ndarray, alpha: bool, jpeg: bool = False) -> Image.Image:
    """RGBA, RGB, LA or L: greyscale (equal colour channels) is written as greyscale.

    Colour is not copied where Pillow can read the array itself: RGBA, or for ``jpeg``
    RGB read from the RGBA pixels with the alpha bytes as padding (mode RGBX).
    """
    rgba = np.ascontiguousarray(rgba, dtype=np.uint8)
    h, w = rgba.shape[:2]
    im = Image.frombuffer("RGBA", (w, h), rgba, "raw", "RGBA", 0, 1)
    if is_grey(rgba):
        return im.convert("LA" if alpha else "L")
    if alpha:
        return im
    if jpeg:
        return Image.frombuffer("RGBX", (w, h), rgba, "raw", "RGBX", 0, 1)
    return im.convert("RGB")


def save_image(path: str | os.PathLike, rgba: np.ndarray, keep_alpha: bool = True,
               jpeg_background: tuple[int, int, int] = (255, 255, 255),
               clean: bool = True) -> bool:
    """Write an (H, W, 4) uint8 image atomically as PNG or JPEG (:func:`encode_image`;
    ``clean``: :class:`AtomicFile`'s).

    Returns whether JPEG flattened transparency.
    """
    fmt = image_format(path)
    flattened: list[bool] = []
    atomic_write(path, lambda tmp: flattened.append(
        encode_image(tmp, fmt, rgba, keep_alpha, jpeg_background)), clean)
    return flattened[0]


def laid_over(rgba: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    """An (H, W, 4) uint8 picture composited over an opaque ``colour``: what a format
    without transparency (JPEG, GIF, MP4) shows of it."""
    under = Image.new("RGBA", (rgba.shape[1], rgba.shape[0]), (*colour, 255))
    return np.asarray(Image.alpha_composite(under, Image.fromarray(rgba, "RGBA")))


def encode_image(path: str | os.PathLike, fmt: str, rgba: np.ndarray, keep_alpha: bool = True,
                 jpeg_background: tuple[int, int, int] = (255, 255, 255)) -> bool:
    """Write an (H, W, 4) uint8 image as ``fmt`` (PNG or JPEG) to ``path`` directly (a
    temporary file: :func:`save_image` and :class:`AtomicFile` replace targets).

    A greyscale picture is written as greyscale. JPEG has no alpha: with
    ``keep_alpha``, transparent parts are laid over ``jpeg_background``. Returns
    whether that flattening happened.
    """
    rgba = np.asarray(rgba, dtype=np.uint8)
    flatten = fmt == "JPEG" and keep_alpha and bool((rgba[..., 3] < 255).any())
    if flatten:
        rgba = laid_over(rgba, jpeg_background)
    im = to_pil(rgba, keep_alpha and fmt == "PNG", jpeg=fmt == "JPEG")
    kwargs: dict[str, Any] = ({"quality": JPEG_QUALITY} if fmt == "JPEG"
                              else {"compress_level": PNG_COMPRESS_LEVEL})
    im.save(path, format=fmt, **kwargs)
    return flatten


def save_json(path: str | os.PathLike, data: Any) -> None:
    """Write JSON atomically (finite numbers only)."""
    text = json.dumps(data, indent=1, allow_nan=False)
    atomic_write(path, lambda tmp: tmp.write_text(text + "\n", encoding="utf-8"))


@contextlib.contextmanager
def held_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive advisory lock (POSIX ``flock``; nothing elsewhere) on the file
    ``path``, made with its folder where missing, until the block ends: a regular file,
    never opened through a symlink nor blocking on a FIFO (an OSError otherwise)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    with open(os.open(path, flags, 0o666), "rb") as lock:
        if not stat.S_ISREG(os.fstat(lock.fileno()).st_mode):
            raise OSError(f"{shown(path)} is not a regular file")
        try:
            import fcntl
        except ImportError:
            yield
            return
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)

