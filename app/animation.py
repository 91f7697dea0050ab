"""Keyframe animation of a project: the ``animation`` section, frame rendering, exports.

A project's ``animation`` section (an extension of DESIGN.md's project file)::

    "animation": {"fps": 24, "frames": 48, "interpolation": "catmull-rom",
                  "keyframes": [{"frame": 0, "targets": [[x, y], ...]}, ...]}

one target per handle, in the order of ``handles``. Exports (a GIF, an MP4,
or a folder of PNG frames) are written under a temporary name and renamed
when complete, so a cancelled or failed export leaves nothing under the
target name.
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from PIL import Image

from solver.animation import INTERPOLATIONS, Keyframe, interpolate_targets
from solver.limits import MAX_FRAMES

from .errors import UserError
from .files import check_writable, default_mode
from .values import check_near_image, number, point, whole

KINDS = ("gif", "mp4", "png")


@dataclass
class Animation:
    """Frame rate, length, interpolation and keyframes."""

    fps: float = 24.0
    frames: int = 48
    interpolation: str = "linear"
    keyframes: list[Keyframe] = field(default_factory=list)

    def targets(self, frame: float) -> np.ndarray:
        """The handle targets at a frame."""
        return interpolate_targets(self.keyframes, frame, self.interpolation)

    def to_json(self) -> dict:
        return {"fps": self.fps, "frames": self.frames, "interpolation": self.interpolation,
                "keyframes": [{"frame": int(k.frame), "targets": np.asarray(k.targets).tolist()}
                              for k in sorted(self.keyframes, key=lambda k: k.frame)]}


def parse_animation(doc, n_handles: int) -> Animation:
    """Check a project's ``animation`` section; a UserError names any problem."""
    if not isinstance(doc, dict):
        raise UserError("the project's 'animation' must be an object")
    fps = number(doc.get("fps", 24), "animation.fps")
    if not 0 < fps <= 240:
        raise UserError(f"animation.fps must be in (0, 240] (got {fps:g})")
    frames = whole(doc.get("frames"), "animation.frames", 1, MAX_FRAMES, default=48)
    mode = doc.get("interpolation", "linear")
    if mode not in INTERPOLATIONS:
        raise UserError(f"unknown interpolation {mode!r} (choose from {', '.join(INTERPOLATIONS)})")
    keys_doc = doc.get("keyframes", [])
    if not isinstance(keys_doc, list):
        raise UserError("animation.keyframes must be a list")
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
                            f"the project has {n_handles} handles")
        pts = [point(p, f"keyframe {i + 1} target") for p in t]
        keys.append(Keyframe(f, np.asarray(pts, dtype=np.float64).reshape(-1, 2)))
    return Animation(fps, frames, mode, keys)


def check_keyframes(anim: Animation, size: tuple[int, int]) -> None:
    """Refuse keyframe targets far outside the ``size`` = (W, H) image."""
    for key in anim.keyframes:
        check_near_image(key.targets, size, f"keyframe at frame {key.frame}: target")


def project_animation(project) -> Animation:
    """A project's animation; without keyframes, one key holding its handle targets."""
    anim = parse_animation(project.extra.get("animation", {}), len(project.handles))
    if not anim.keyframes:
        anim.keyframes = [Keyframe(0, project.targets())]
    return anim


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
    raise UserError(f"cannot write {path}: use a .gif or .mp4 file, or a folder for PNG frames")


class FrameWriter:
    """Collects frames and commits them to ``path`` atomically (or aborts, leaving nothing)."""

    def __init__(self, path: str | Path, fps: float):
        self.kind = export_kind(path)
        self.path = Path(str(path).rstrip("/" + os.sep) or ".")
        self.fps = fps
        if self.kind == "png" and self.path.exists() and not self.path.is_dir():
            raise UserError(f"cannot write frames into {self.path}: it is a file")
        parent = self.path.parent
        # a folder of frames is checked like a file in its parent folder
        check_writable(parent / f"{self.path.name}.part" if self.kind == "png" else self.path)
        self.count = 0
        self._gif: list[Image.Image] = []
        self._palette: Image.Image | None = None
        self._mp4 = None
        self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", suffix=".part",
                                          dir=parent))

    def add(self, rgba: np.ndarray) -> None:
        """Append one (H, W, 4) uint8 frame."""
        if self.kind == "png":
            Image.fromarray(rgba, "RGBA").save(self._tmp / f"frame_{self.count:05d}.png")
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
                import imageio.v2 as imageio
                self._mp4 = imageio.get_writer(self._tmp / "out.mp4", fps=self.fps,
                                               codec="libx264", quality=8, macro_block_size=1,
                                               ffmpeg_log_level="error")
            self._mp4.append_data(rgb)
        self.count += 1

    def commit(self) -> None:
        """Move the finished export to its path (replacing what was there)."""
        if self.count == 0:
            self.abort()
            raise UserError("no frames to write")
        if self.kind == "png":
            os.chmod(self._tmp, default_mode(self.path, 0o777))
            for frame in self._tmp.iterdir():
                os.chmod(frame, default_mode(frame, 0o666))
            if self.path.is_dir():
                shutil.rmtree(self.path)
            os.replace(self._tmp, self.path)
            return
        if self.kind == "gif":
            out = self._tmp / "out.gif"
            self._gif[0].save(out, save_all=True, append_images=self._gif[1:], loop=0,
                              duration=max(int(round(1000 / self.fps)), 10), disposal=1)
        else:
            self._mp4.close()
            out = self._tmp / "out.mp4"
        os.chmod(out, default_mode(self.path, 0o666))
        os.replace(out, self.path)
        shutil.rmtree(self._tmp, ignore_errors=True)

    def abort(self) -> None:
        """Drop everything written so far."""
        if self._mp4 is not None:
            try:
                self._mp4.close()
            except Exception:  # a half-written video may fail to finalise; it is deleted
                pass
        shutil.rmtree(self._tmp, ignore_errors=True)


def frame_renderer(job, size: tuple[int, int] | None, background: str):
    """A function drawing a job's mesh at given vertices: over transparency or over the
    inpainted original, at ``size`` (default: the image's), on a headless context."""
    from .deforming import inpaint_vacated
    from .renderer import MeshRenderer, standalone_context

    h, w = job.image.shape[:2]
    out_size = size or (w, h)
    renderer = MeshRenderer(standalone_context())
    renderer.set_image(job.image)
    renderer.set_mesh(job.mesh.points, job.mesh.triangles)
    bg = inpaint_vacated(job.image, job.mesh.contour) if background == "original" else None

    def render(vertices: np.ndarray) -> np.ndarray:
        renderer.update_positions(vertices)
        return renderer.render(out_size, background=bg, samples=4, zoom=out_size[0] / w)
    return render


def write_frames(job, anim: Animation, writer: FrameWriter,
                 render: Callable[[np.ndarray], np.ndarray],
                 progress: Callable[[int, int, object], bool] | None = None) -> list:
    """Solve (each frame warm-started from the last), render and write every frame.

    ``progress(done, total, frame_result)`` is called after each frame; when it
    returns False the export is aborted and KeyboardInterrupt raised. Returns the
    frame results.
    """
    from solver.animation import solve_frames

    results = []
    try:
        for res in solve_frames(job.solver.solve, anim.keyframes, range(anim.frames),
                                anim.interpolation):
            writer.add(render(res.vertices))
            results.append(res)
            if progress is not None and progress(len(results), anim.frames, res) is False:
                raise KeyboardInterrupt
        writer.commit()
    except BaseException:
        writer.abort()
        raise
    return results


def mesh_animation_document(job, anim: Animation, results: list) -> dict:
    """The rest mesh, texture coordinates and per-frame vertices, for game pipelines."""
    h, w = job.image.shape[:2]
    rest = job.mesh.points
    return {
        "kind": "triangle-animation",
        "image_size": [w, h],
        "fps": anim.fps,
        "rest": rest.tolist(),
        "uv": (rest / np.array([w, h])).tolist(),
        "faces": job.mesh.triangles.tolist(),
        "handles": job.mesh.handles.tolist(),
        "frames": [{"frame": r.frame, "vertices": np.round(r.vertices, 4).tolist(),
                    "iterations": r.iterations} for r in results],
    }
