"""Keyframe animation of a project: the ``animation`` section, frame rendering, exports.

A project's ``animation`` section (an extension of docs/design.md's project file)::

    "animation": {"fps": 24, "frames": 48, "interpolation": "catmull-rom",
                  "keyframes": [{"frame": 0, "targets": [[x, y], ...]}, ...]}

one target per handle, in the order of ``handles``. Exports (a GIF, an MP4,
or a folder of PNG frames) are written under a temporary name and renamed
when complete, so a cancelled or failed export leaves nothing under the
target name. A frames export writes a manifest, :data:`MANIFEST`, naming its
frames: a later export into that folder replaces those and refuses a folder
holding anything else.
"""
from __future__ import annotations

import contextlib
import ctypes
import json
import math
import os
import re
import signal
import stat
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from PIL import Image

from ebd.solver.animation import (INTERPOLATIONS, FrameResult, Keyframe,
                                  interpolate_targets, solve_frames)
from ebd.solver.limits import MAX_FRAMES

from . import defaults
from .errors import UserError
from .files import (AtomicFile, atomic_write, check_writable, new_file_mode, remove_leftovers,
                    save_json, temp_path, to_pil, write_error)
from .values import number, point, whole

KINDS = ("gif", "mp4", "png")
#: Frame rates an export accepts, in frames per second.
FPS_RANGE = (0.1, 240.0)
#: A GIF stores delays in hundredths of a second, and players slow down those under 2.
GIF_MAX_FPS = 50.0
PR_SET_PDEATHSIG = 1


@dataclass
class Timeline:
    """Frame rate, length and interpolation: what an animation's objects share."""

    fps: float = defaults.FPS
    frames: int = defaults.FRAMES
    interpolation: str = defaults.INTERPOLATION

    def to_json(self) -> dict:
        return {"fps": self.fps, "frames": self.frames, "interpolation": self.interpolation}


@dataclass
class Animation(Timeline):
    """A timeline and one track of keyframes per object (each at least one key)."""

    tracks: list[list[Keyframe]] = field(default_factory=list)

    def targets(self, frame: float) -> np.ndarray:
        """Every object's handle targets at a frame, in object order."""
        return np.concatenate([interpolate_targets(t, frame, self.interpolation)
                               for t in self.tracks]).reshape(-1, 2)


def keyframes_json(keys: list[Keyframe]) -> list[dict]:
    return [{"frame": int(k.frame), "targets": np.asarray(k.targets).tolist()}
            for k in sorted(keys, key=lambda k: k.frame)]


def parse_timeline(doc) -> Timeline:
    """Check a project's ``animation`` section (its keyframes aside); a UserError names
    any problem."""
    if not isinstance(doc, dict):
        raise UserError("the project's 'animation' must be an object")
    fps = number(doc.get("fps", defaults.FPS), "animation.fps")
    if not FPS_RANGE[0] <= fps <= FPS_RANGE[1]:
        raise UserError(f"animation.fps must be in {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} "
                        f"(got {fps:g})")
    frames = whole(doc.get("frames"), "animation.frames", 1, MAX_FRAMES,
                   default=defaults.FRAMES)
    mode = doc.get("interpolation", defaults.INTERPOLATION)
    if mode not in INTERPOLATIONS:
        raise UserError(f"unknown interpolation {mode!r} (choose from {', '.join(INTERPOLATIONS)})")
    return Timeline(fps, frames, mode)


def parse_keyframes(keys_doc, n_handles: int, frames: int, owner: str = "project"
                    ) -> list[Keyframe]:
    """Check one object's keyframes (one target per handle of the ``owner``, frames in
    0..frames-1)."""
    if not isinstance(keys_doc, list):
        raise UserError("keyframes must be a list")
    keys, seen = [], set()
    for i, k in enumerate(keys_doc):
        if not isinstance(k, dict) or "frame" not in k or "targets" not in k:
            raise UserError(f"keyframe {i + 1} must be an object with 'frame' and 'targets'")
        f = k["frame"]
        if not isinstance(f, int) or isinstance(f, bool) or not 0 <= f < frames:
            raise UserError(f"keyframe {i + 1}: frame {f!r} is outside 0..{frames - 1}")
        if f in seen:
            raise UserError(f"keyframe {i + 1}: frame {f} has two keyframes")
        seen.add(f)
        t = k["targets"]
        if not isinstance(t, list) or len(t) != n_handles:
            got = len(t) if isinstance(t, list) else "no"
            raise UserError(f"keyframe {i + 1} (frame {f}) has {got} targets; "
                            f"the {owner} has {n_handles} handles")
        pts = [point(p, f"keyframe {i + 1} target") for p in t]
        keys.append(Keyframe(f, np.asarray(pts, dtype=np.float64).reshape(-1, 2)))
    return sorted(keys, key=lambda k: k.frame)


def project_animation(project) -> Animation:
    """A project's animation; an object without keyframes holds its handle targets."""
    timeline = project.timeline or Timeline()
    tracks = [o.keyframes or [Keyframe(0, o.targets())] for o in project.objects]
    return Animation(timeline.fps, timeline.frames, timeline.interpolation, tracks)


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


def _child_setup() -> Callable[[], None] | None:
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
def _signals_held() -> Iterator[None]:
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
            with _signals_held():
                self._proc = subprocess.Popen([exe, *self._args], stdin=subprocess.PIPE,
                                              stdout=subprocess.DEVNULL, stderr=self._log,
                                              start_new_session=True,
                                              preexec_fn=_child_setup())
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
                   str(path)], path.name)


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
            doc = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
            if isinstance(doc, dict) and isinstance(doc.get("frames"), list):
                listed = {n for n in doc["frames"] if isinstance(n, str)}
            names.remove(MANIFEST)
        frames = [n for n in names if n in listed and FRAME_NAME.fullmatch(n)
                  and stat.S_ISREG(os.lstat(folder / n).st_mode)]
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot write frames into {folder}: {exc}") from None
    foreign = [n for n in names if n not in frames]
    if foreign:
        raise UserError(f"cannot write frames into {folder}: it holds {foreign[0]!r}, which no "
                        "earlier frames export wrote; use an empty or new folder")
    return frames


class FrameWriter:
    """Collects frames and commits them to ``path`` (or aborts, leaving nothing).

    A GIF or MP4 replaces ``path`` atomically. PNG frames go into a new folder,
    an empty one, or one that holds only an earlier frames export (see
    :func:`earlier_frames`); only that export's files are replaced, each whole,
    and nothing else in the folder is ever touched.
    """

    def __init__(self, path: str | Path, fps: float):
        self.kind = export_kind(path)
        self.fps = check_fps(fps, self.kind)
        self.count = 0
        self._gif: list[Image.Image] = []
        self._palette: Image.Image | None = None
        self._mp4: Ffmpeg | None = None
        self._file: AtomicFile | None = None
        self._tmp: Path | None = None
        if self.kind != "png":
            self.path = check_writable(path)
            if self.kind == "mp4":
                self._file = AtomicFile(self.path)
            return
        self.path = Path(path).resolve()  # ".", "..", symlinks: the real folder
        if self.path.exists() and not self.path.is_dir():
            raise UserError(f"cannot write frames into {self.path}: it is a file")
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

    def _add(self, rgba: np.ndarray) -> None:
        if self.kind == "png":
            to_pil(rgba, True).save(self._tmp / f"frame_{self.count:05d}.png")
        elif self.kind == "gif":
            rgb = Image.fromarray(rgba, "RGBA").convert("RGB")
            if not self._gif:  # one palette for all frames: steady colours, small deltas
                self._palette = rgb.quantize(255, method=Image.Quantize.MEDIANCUT)
            self._gif.append(rgb.quantize(palette=self._palette, dither=Image.Dither.NONE))
        else:
            rgb = np.ascontiguousarray(rgba[..., :3])
            h, w = rgb.shape[:2]
            rgb = np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")  # yuv420p: even
            if self._mp4 is None:
                if h % 2 or w % 2:
                    sys.stderr.write(f"note: {w}x{h} padded to {rgb.shape[1]}x{rgb.shape[0]} "
                                     "(H.264 video needs even sizes)\n")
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
            atomic_write(self.path, lambda tmp: self._gif[0].save(
                tmp, format="GIF", save_all=True, append_images=self._gif[1:], loop=0,
                duration=round(1000 / self.fps), disposal=1))
        elif self.kind == "mp4":
            self._mp4.close()
            self._file.commit()
        else:
            try:
                self._commit_frames()
            except OSError as exc:
                raise write_error(self.path, exc) from None

    def _commit_frames(self) -> None:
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
        if self._mp4 is not None:
            self._mp4.kill()
        if self._file is not None:
            self._file.discard()
        if self._tmp is not None and self._tmp.is_dir():
            with contextlib.suppress(OSError):
                for frame in os.scandir(self._tmp):
                    os.unlink(frame.path)
                os.rmdir(self._tmp)


def frame_renderer(job, size: tuple[int, int] | None, background: str):
    """A function drawing a job's mesh at given vertices: over transparency or over the
    inpainted original, on the job's canvas (:attr:`ebd.deforming.DeformJob.frame`) scaled
    by ``size`` (default: the image's; the canvas at the image's scale), headless."""
    from .platform import headless_renderer

    h, w = job.image.shape[:2]
    frame = job.frame
    zoom = 1.0 if size is None else size[0] / w
    out_size = size if frame.size == (w, h) and size else tuple(
        math.ceil(v * zoom) for v in frame.size)
    offset = tuple(round(v * zoom) for v in frame.offset)
    renderer = headless_renderer()
    renderer.set_image(job.image)
    renderer.set_mesh(job.mesh.points, job.prepared.drawn_triangles)
    bg = job.prepared.background if background == "original" else None

    def render(vertices: np.ndarray) -> np.ndarray:
        renderer.update_positions(vertices)
        return renderer.render(out_size, background=bg, samples=4, zoom=zoom, offset=offset)
    return render


def frames_solved(job, anim: Animation,
                  progress: Callable[[int, int, object], bool] | None = None
                  ) -> Iterator[FrameResult]:
    """Solve every frame, each from its own targets, in order.

    ``progress(done, total, frame_result)`` is called after each frame has been
    used; when it returns False, KeyboardInterrupt is raised.
    """
    for done, res in enumerate(solve_frames(job.solver.solve, anim.targets,
                                            range(anim.frames)), 1):
        yield res
        if progress is not None and progress(done, anim.frames, res) is False:
            raise KeyboardInterrupt


def write_frames(job, anim: Animation, writer: FrameWriter,
                 render: Callable[[np.ndarray], np.ndarray],
                 progress: Callable[[int, int, object], bool] | None = None,
                 solved: list | None = None) -> list:
    """Solve (:func:`frames_solved`; or take the frames ``solved`` already), render and
    write every frame; a cancel through ``progress`` aborts the export. Returns the frame
    results."""
    results = []
    try:
        for res in frames_solved(job, anim, progress) if solved is None else solved:
            writer.add(render(res.vertices))
            results.append(res)
        writer.commit()
    except BaseException:
        writer.abort()
        raise
    return results


def mesh_animation_document(job, anim: Animation, results: list) -> dict:
    """The rest mesh, texture coordinates and per-frame vertices, for game pipelines."""
    h, w = job.image.shape[:2]
    rest = job.mesh.points
    from .deforming import MESH_VERSION, object_documents

    return {
        "version": MESH_VERSION,
        "kind": "triangle-animation",
        "image_size": [w, h],
        "output_size": list(job.frame.size),
        "canvas_offset": list(job.frame.offset),
        "fps": anim.fps,
        "rest": rest.tolist(),
        "uv": (rest / np.array([w, h])).tolist(),
        "faces": job.mesh.triangles.tolist(),
        "handles": job.mesh.handles.tolist(),
        "draw_order": job.prepared.draw_order.tolist(),
        "objects": object_documents(job.prepared),
        "frames": [{"frame": r.frame, "vertices": np.round(r.vertices, 4).tolist(),
                    "iterations": r.iterations} for r in results],
    }
