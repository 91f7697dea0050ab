"""Frame exports: an animated GIF, an H.264 MP4 through ffmpeg, or a folder of PNG frames,
each written whole or not at all.
"""
from __future__ import annotations

import contextlib
import ctypes
import math
import os
import re
import signal
import stat
import subprocess
import sys
import tempfile
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from fractions import Fraction
from pathlib import Path
from typing import BinaryIO, Callable, Iterator

import numpy as np
from PIL import GifImagePlugin, Image, ImageChops

from ebd.errors import UserError
from ebd.io import interrupts
from ebd.io.files import (
    AtomicFile,
    check_writable,
    image_size,
    laid_over,
    new_file_mode,
    remove_leftovers,
    save_json,
    temp_path,
    to_pil,
    write_error,
)
from ebd.io.paths import ffmpeg_file
from ebd.io.psd import PSD_BYTES_PER_PIXEL, is_psd, psd_size
from ebd.io.values import read_json
from ebd.project.timeline import FPS_RANGE
from ebd.solver.limits import EXPORT_BYTES_PER_FRAME_PIXEL

KINDS = ("gif", "mp4", "png")


#: A GIF stores delays in hundredths of a second, and players slow down those under 2.
GIF_MAX_FPS = 50.0


PR_SET_PDEATHSIG = 1


def export_kind(path: str | Path) -> str:
    """``gif``, ``mp4`` or ``png`` (a folder of frames: a path ending in / or without suffix)."""
    text = str(path)
    suffix = Path(text).suffix.lower()
    if suffix == ".gif":
        return "gif"
    if suffix == ".mp4":
        return "mp4"
    if text.endswith(("/", os.sep)) or suffix == "":
        return "png"
    raise UserError(f"cannot write {path}: use a .gif, .mp4, .glb, .gltf or .spine.json file, "
                    "or a folder for PNG frames")


def check_fps(fps: float, kind: str) -> float:
    """Refuse a frame rate outside :data:`FPS_RANGE` (GIF: up to :data:`GIF_MAX_FPS`)."""
    low, high = FPS_RANGE
    if kind == "gif":
        high = GIF_MAX_FPS
    if not (math.isfinite(fps) and low <= fps <= high):
        why = (" (a GIF's frame delays are whole hundredths of a second, and players slow "
               "down delays under 2/100 s: use MP4 for more)" if kind == "gif" and fps > high
               else "")
        what = "PNG frames" if kind == "png" else kind.upper()
        raise UserError(f"{fps:g} fps is outside {low:g}..{high:g} for {what}{why}")
    return fps


def picture_size(project) -> tuple[int, int]:
    """The (W, H) of a project's picture, read from its file's header."""
    return psd_size(project.image) if is_psd(project.image) else image_size(project.image)


def export_bytes(kind: str, frame_size: tuple[int, int], held: int = 0) -> int:
    """The bytes an export of ``kind`` needs beyond its deformation: the few frames in
    flight, whatever the frame count (every export streams its frames), and ``held``
    bytes it keeps for every frame (a mesh export's vertices)."""
    return EXPORT_BYTES_PER_FRAME_PIXEL.get(kind, 0) * frame_size[0] * frame_size[1] + held


def check_export_memory(kind: str, frame_size: tuple[int, int], frames: int, held: int = 0,
                        project=None) -> None:
    """Refuse an export past the machine's available memory, before any work: with the
    ``project`` (the command line, its picture not loaded yet) its deformation's memory
    too; without (the editor, which holds the picture) the export's own."""
    from ebd.render.platform import check_free, check_memory

    what = f"an export of {frames} frames of {frame_size[0]}x{frame_size[1]} to {kind}"
    need = export_bytes(kind, frame_size, held)
    advice = "use a smaller --size" if kind in KINDS else "use fewer frames or a coarser mesh"
    if project is None:
        check_free(what, need, advice)
        return
    size = picture_size(project)
    layered = PSD_BYTES_PER_PIXEL * size[0] * size[1] if is_psd(project.image) else 0
    check_memory(what, size, frame_size, need + layered, advice)


def child_setup() -> Callable[[], None] | None:
    """On Linux, a ``preexec_fn`` that has the kernel kill the child when this process (the
    thread that starts it) dies, even by SIGKILL; elsewhere the writer's cleanup kills it."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    parent = os.getpid()

    def setup() -> None:
        prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)
    return setup


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back during the block (in the main thread, where handlers
    live) and deliver them after it, so that a child process started inside is always
    recorded before a handler interrupts: a signal landing inside ``Popen`` once left an
    unrecorded ffmpeg that wrote its file after the export had been cleaned up."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    signums = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: held.append(signum)) for s in signums}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in held:
            signal.raise_signal(s)


class Ffmpeg:
    """imageio-ffmpeg's ffmpeg with the arguments ``args``, writing ``name``, run directly
    so that its exit status and error output are checked (a failed trailer is a failed
    export), in its own session (a terminal's Ctrl+C reaches ebd, which stops it) and
    dying with this process.

    Made first and :meth:`start`-ed once its owner holds it, so that a signal at any
    point leaves a process that :meth:`kill` finds."""

    def __init__(self, args: list[str], name: str):
        self._args = ["-nostdin", "-y", "-v", "error", *args]
        self.name = name
        self._proc: subprocess.Popen | None = None
        self._log = None

    def start(self) -> None:
        """Start ffmpeg (a UserError when it cannot be found or started)."""
        import imageio_ffmpeg

        try:
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError as exc:  # none found
            raise UserError(str(exc)) from None
        self._log = tempfile.TemporaryFile()
        try:
            with signals_held():
                self._proc = subprocess.Popen([exe, *self._args], stdin=subprocess.PIPE,
                                              stdout=subprocess.DEVNULL, stderr=self._log,
                                              start_new_session=True,
                                              preexec_fn=child_setup())
        except OSError as exc:
            self._log.close()
            raise UserError(f"cannot start ffmpeg: {exc.strerror or exc}") from None

    def write(self, rgb: np.ndarray) -> None:
        """Send one frame."""
        try:
            self._proc.stdin.write(rgb.tobytes())
        except OSError:  # a broken pipe: ffmpeg has stopped
            raise self._finish(5.0, failed=True) from None

    def close(self) -> None:
        """Finish the video; an error ffmpeg reports, or a non-zero exit, is a UserError."""
        error = self._finish(None)
        if error is not None:
            raise error

    def kill(self) -> None:
        """Stop ffmpeg at once."""
        self._finish(0.0)

    def _finish(self, timeout: float | None, failed: bool = False) -> UserError | None:
        """Close ffmpeg's input, wait up to ``timeout`` s (then kill it) and return the error
        it reported, if any."""
        if self._proc is None or self._log.closed:
            return None
        with contextlib.suppress(OSError):
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._log.seek(0)
        lines = self._log.read().decode("utf-8", "replace").strip().splitlines()
        self._log.close()
        if not (failed or lines or self._proc.returncode):
            return None
        return UserError(f"ffmpeg failed writing {self.name} (exit status "
                         f"{self._proc.returncode}): {lines[-1] if lines else 'no message'}")


def h264_encoder(path: Path, size: tuple[int, int], fps: float | Fraction) -> Ffmpeg:
    """An H.264 MP4 encoder of (H, W, 3) uint8 frames of ``size`` (even sides) written
    to its :meth:`Ffmpeg.write`, without audio."""
    w, h = size
    return Ffmpeg(["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
                   "-r", str(Fraction(fps).limit_denominator(1001)), "-i", "pipe:0", "-an",
                   "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "10", "-f", "mp4",
                   ffmpeg_file(path)], path.name)


FRAME_NAME = re.compile(r"frame_\d{5}\.png")


#: The file an export of PNG frames writes beside them, naming them.
MANIFEST = ".ebd-frames.json"


def earlier_frames(folder: Path) -> list[str]:
    """The frames an earlier export left in ``folder`` ([] when it is empty).

    A folder holding anything else (a file its manifest does not name, or no
    manifest) is refused with a UserError: an export replaces only its own files.
    """
    try:
        names = sorted(os.listdir(folder))
        listed: set[str] = set()
        if MANIFEST in names and stat.S_ISREG(os.lstat(folder / MANIFEST).st_mode):
            doc = read_json(folder / MANIFEST, "the frames manifest")
            if isinstance(doc, dict) and isinstance(doc.get("frames"), list):
                listed = {n for n in doc["frames"] if isinstance(n, str)}
            names.remove(MANIFEST)
        frames = [n for n in names if n in listed and FRAME_NAME.fullmatch(n)
                  and stat.S_ISREG(os.lstat(folder / n).st_mode)]
    except (OSError, ValueError, UserError) as exc:
        raise UserError(f"cannot write frames into {folder}: {exc}") from None
    foreign = [n for n in names if n not in frames]
    if foreign:
        raise UserError(f"cannot write frames into {folder}: it holds {foreign[0]!r}, which no "
                        "earlier frames export wrote; use an empty or new folder")
    return frames


#: What a GIF's or MP4's transparent parts are laid over: white, as a JPEG's by default.
OPAQUE_UNDER = (255, 255, 255)


class FrameWriter:
    """Streams frames to ``path`` as they come and commits them (or aborts, leaving nothing).

    A GIF or MP4 replaces ``path`` atomically. PNG frames go into a new folder,
    an empty one, or one that holds only an earlier frames export (see
    :func:`earlier_frames`); only that export's files are replaced, each whole,
    and nothing else in the folder is ever touched. A PNG frame is compressed on a
    thread of its own while the next is drawn (zlib lets go of the GIL), one at a time.
    """

    def __init__(self, path: str | Path, fps: float):
        self.kind = export_kind(path)
        self.fps = check_fps(fps, self.kind)
        self.count = 0
        #: whether a GIF's or MP4's frame had transparent parts, laid over :data:`OPAQUE_UNDER`
        self.flattened = False
        #: an MP4's odd size made even, in words (None: as drawn)
        self.padded: str | None = None
        self._gif: GifStream | None = None
        self._gif_file: BinaryIO | None = None
        self._mp4: Ffmpeg | None = None
        self._file: AtomicFile | None = None
        self._tmp: Path | None = None
        #: The PNG frame being written, on :attr:`_png_thread`.
        self._png: Future | None = None
        self._png_thread: ThreadPoolExecutor | None = None
        if self.kind != "png":
            self.path = check_writable(path)
            self._file = AtomicFile(self.path)
            return
        # refused by the name given (/dev/stdout is a FIFO, not /proc/.../fd/pipe:[...]),
        # then as the real folder (".", "..", symlinks followed)
        given = check_writable(path, folder=True)
        self.path = given.resolve()
        if self.path.exists() and not self.path.is_dir():
            raise UserError(f"cannot write frames into {given}: it is a file")
        if self.path.is_dir():
            remove_leftovers(self.path / MANIFEST)  # a killed commit's temporary manifest
            earlier_frames(self.path)
        check_writable(self.path, folder=True)
        remove_leftovers(self.path)
        try:
            self._tmp = temp_path(self.path, folder=True)
        except OSError as exc:
            raise write_error(self.path, exc) from None

    def add(self, rgba: np.ndarray) -> None:
        """Append one (H, W, 4) uint8 frame."""
        try:
            self._add(rgba)
        except OSError as exc:
            raise write_error(self.path, exc) from None
        self.count += 1

    def _opaque(self, rgba: np.ndarray) -> np.ndarray:
        """A GIF's or MP4's frame (neither has transparency): its transparent parts laid
        over :data:`OPAQUE_UNDER`, as a JPEG's are (they had shown black)."""
        if rgba[..., 3].min() == 255:
            return rgba
        self.flattened = True
        return laid_over(rgba, OPAQUE_UNDER)

    def _add(self, rgba: np.ndarray) -> None:
        if self.kind == "png":
            image = to_pil(rgba, True)
            self._png_written()
            if self._png_thread is None:
                self._png_thread = ThreadPoolExecutor(1, thread_name_prefix="ebd-png")
            self._png = self._png_thread.submit(image.save,
                                                self._tmp / f"frame_{self.count:05d}.png")
        elif self.kind == "gif":
            if self._gif is None:
                self._gif_file = open(self._file.tmp, "wb")  # noqa: SIM115 - closed by commit
                self._gif = GifStream(self._gif_file, self.fps)
            self._gif.add(Image.fromarray(self._opaque(rgba), "RGBA").convert("RGB"))
        else:
            rgb = np.ascontiguousarray(self._opaque(rgba)[..., :3])
            h, w = rgb.shape[:2]
            rgb = np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")  # yuv420p: even
            if self._mp4 is None:
                if h % 2 or w % 2:
                    self.padded = (f"{w}x{h} padded to {rgb.shape[1]}x{rgb.shape[0]} "
                                   "(H.264 video needs even sizes)")
                self._mp4 = h264_encoder(self._file.tmp, (rgb.shape[1], rgb.shape[0]),
                                         self.fps)
                self._mp4.start()
            self._mp4.write(rgb)

    def commit(self) -> None:
        """Move the finished export to its path; a failure of the writer is a UserError and
        leaves what was there."""
        if self.count == 0:
            self.abort()
            raise UserError("no frames to write")
        if self.kind == "gif":
            try:
                self._gif.close()
                self._gif_file.close()
            except OSError as exc:
                self.abort()
                raise write_error(self.path, exc) from None
            self._file.commit()
        elif self.kind == "mp4":
            self._mp4.close()
            self._file.commit()
        else:
            try:
                self._png_written()
                self._commit_frames()
            except OSError as exc:
                raise write_error(self.path, exc) from None
            finally:
                self._end_png_thread()

    def _png_written(self) -> None:
        """Wait for the PNG frame being written; its error raised here."""
        png, self._png = self._png, None
        if png is not None:
            png.result()

    def _end_png_thread(self) -> None:
        """End the PNG thread, once the frame it writes is written."""
        if self._png_thread is not None:
            self._png_thread.shutdown()
            self._png_thread, self._png = None, None

    def _commit_frames(self) -> None:
        interrupts.committing()  # a folder half replaced by a signal is no export
        new = sorted(os.listdir(self._tmp))
        if not self.path.exists():
            save_json(self._tmp / MANIFEST, {"fps": self.fps, "frames": new})
            os.chmod(self._tmp, new_file_mode(0o777))
            os.rename(self._tmp, self.path)  # fails if a non-empty folder appeared meanwhile
            return
        old = earlier_frames(self.path)  # checked again, just before replacing
        # the manifest lists every frame in the folder at every step: if this process is
        # killed half-way, the folder is still recognised as an earlier export
        save_json(self.path / MANIFEST, {"fps": self.fps, "frames": sorted(set(old) | set(new))})
        for name in new:
            os.replace(self._tmp / name, self.path / name)
        for name in sorted(set(old) - set(new)):
            os.unlink(self.path / name)
        save_json(self.path / MANIFEST, {"fps": self.fps, "frames": new})
        os.rmdir(self._tmp)

    def abort(self) -> None:
        """Drop everything written so far."""
        self._end_png_thread()  # the frame being written first
        if self._mp4 is not None:
            self._mp4.kill()
        if self._gif_file is not None:
            self._gif_file.close()
        if self._file is not None:
            self._file.discard()
        if self._tmp is not None and self._tmp.is_dir():
            with contextlib.suppress(OSError):
                for frame in os.scandir(self._tmp):
                    os.unlink(frame.path)
                os.rmdir(self._tmp)


#: The longest delay a GIF frame holds: 65,535 hundredths of a second.
MAX_GIF_DELAY_MS = 655_350


def gif_delay_ms(frame: int, fps: float) -> int:
    """How long (ms, a whole number of hundredths of a second, as a GIF holds it) frame
    ``frame`` of an animation at ``fps`` shows: from its start rounded to a hundredth
    to the next frame's."""
    def start(n: int) -> int:
        return math.floor(100 * n / fps + 0.5)
    return 10 * (start(frame + 1) - start(frame))


class GifStream:
    """A looping GIF written to ``fp`` a frame at a time, as Pillow's multi-frame save
    writes it, without holding every frame as that save does: one palette (the first
    frame's) for all frames, so colours stay steady; each later frame only where it differs
    from the one before, its unchanged pixels transparent; a frame equal to the one before
    lengthens that one's delay. At most three frames are held: the one shown, the one
    waiting for its delay, and the one coming in. A hold longer than a GIF's longest
    delay (:data:`MAX_GIF_DELAY_MS`) goes on in a frame that changes nothing.

    A GIF's delays are in hundredths of a second: frame ``n`` shows from ``n / fps``
    rounded to one (:func:`gif_delay_ms`), so that the delays add up to the animation's
    length at any rate (every frame's 1/24 s had been 4/100, a 4% faster animation)."""

    def __init__(self, fp: BinaryIO, fps: float):
        self._fp = fp
        self._fps = fps
        self._count = 0  # frames taken
        self._palette: Image.Image | None = None
        self._clear = 0  # a palette index no colour uses: a later frame's unchanged pixels
        self._shown: Image.Image | None = None
        self._waiting: tuple[Image.Image, tuple[int, int], dict] | None = None
        self._started = False
        #: The frames handed to the file so far.
        self.written = 0

    @property
    def held(self) -> int:
        """The frames held now."""
        return (self._shown is not None) + (self._waiting is not None)

    def add(self, rgb: Image.Image) -> None:
        """Take one RGB frame."""
        if self._palette is None:
            self._palette = rgb.quantize(255, method=Image.Quantize.MEDIANCUT)
            self._clear = len(self._palette.getpalette()) // 3
        frame = rgb.quantize(palette=self._palette, dither=Image.Dither.NONE)
        delay = gif_delay_ms(self._count, self._fps)
        self._count += 1
        if self._shown is None:
            self._waiting = (frame, (0, 0), {"duration": delay})
            self._shown = frame
            return
        delta = ImageChops.subtract_modulo(frame, self._shown)
        box = delta.getbbox(alpha_only=False)
        if box is None:  # as shown: the frame shown stays longer
            if self._waiting[2]["duration"] + delay <= MAX_GIF_DELAY_MS:
                self._waiting[2]["duration"] += delay
                return
            self._flush()  # as long as a delay holds: then a frame that changes nothing
            nothing = self._shown.crop((0, 0, 1, 1))
            nothing.putpixel((0, 0), self._clear)
            self._waiting = (nothing, (0, 0), {"duration": delay, "transparency": self._clear})
            return
        self._flush()
        patch = frame.copy()
        patch.paste(self._clear, mask=delta.point([255, *(0,) * 255], "1"))
        del delta
        self._waiting = (patch.crop(box), box[:2],
                         {"duration": delay, "transparency": self._clear})
        self._shown = frame

    def _flush(self) -> None:
        """Write the waiting frame (after the file's header, before the first)."""
        im, offset, params = self._waiting
        if not self._started:
            header, _ = GifImagePlugin.getheader(im, info={"loop": 0, **params})
            self._fp.write(b"".join(header))
            self._started = True
        self._fp.write(b"".join(GifImagePlugin.getdata(im, offset, disposal=1, **params)))
        self._waiting = None
        self.written += 1

    def close(self) -> None:
        """Write the last frame and end the file (one frame: a still, as Pillow saves it)."""
        if self._waiting is None:
            raise ValueError("no frames")
        if self._started:
            self._flush()
            self._fp.write(b";")
        else:
            im, _, params = self._waiting
            im.save(self._fp, format="GIF", loop=0, disposal=1, **params)
            self._waiting = None
            self.written += 1
        self._shown = None
