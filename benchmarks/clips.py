"""Video clips that the video benchmark, the README's GIF and the tests resize, made with
imageio-ffmpeg (H.264), optionally with a sine tone as an AAC audio track.

* :func:`moving_object_clip`: a textured square (detail) crossing a smooth background
  (little detail), then a hard cut to another scene whose square moves down.
* :func:`shots_clip`: several shots of such a square, each over a scene of its own
  colours, with hard cuts between.
* :func:`pan_clip`: a moving, slowly zooming crop of a real photograph (a pan over
  ``assets/astronaut.jpg`` by default), standing in for a real camera clip.

The benchmarks, scripts and tests import it as ``benchmarks.clips``.
"""
from __future__ import annotations

import colorsys
import subprocess
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent


def write_clip(path: Path, frames: list[np.ndarray], fps: float = 30.0,
               tone: bool = False) -> Path:
    """Encode (H, W, 3) uint8 ``frames`` as an H.264 MP4 (near-lossless, CRF 12) at
    ``path``; with ``tone`` a 440 Hz sine of the same length is added as AAC audio."""
    h, w = frames[0].shape[:2]
    video = path.with_name(path.stem + ".video.mp4") if tone else path
    writer = imageio_ffmpeg.write_frames(str(video), (w, h), fps=fps, macro_block_size=1,
                                         ffmpeg_log_level="error",
                                         output_params=["-crf", "12"])
    writer.send(None)
    for frame in frames:
        writer.send(np.ascontiguousarray(frame))
    writer.close()
    if tone:
        subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-y", "-i", str(video),
                        "-f", "lavfi", "-i", "sine=frequency=440:sample_rate=44100",
                        "-t", f"{len(frames) / fps:.6f}", "-map", "0:v", "-map", "1:a",
                        "-c:v", "copy", "-c:a", "aac", str(path)], check=True)
        video.unlink()
    return path


def _scene(w: int, h: int, colours: tuple[tuple[int, int, int], tuple[int, int, int]],
           vertical: bool) -> np.ndarray:
    """A smooth two-colour gradient, (H, W, 3) float."""
    t = np.linspace(0.0, 1.0, h if vertical else w)
    ramp = t[:, None, None] if vertical else t[None, :, None]
    a, b = (np.asarray(c, float) for c in colours)
    return np.broadcast_to(a + (b - a) * ramp, (h, w, 3)).copy()


def moving_object_clip(path: Path, size: tuple[int, int] = (192, 144), frames: int = 40,
                       cut: int | None = 24, tone: bool = False) -> Path:
    """A textured square crossing a smooth scene left to right at 3 px a frame; from frame
    ``cut`` on (None: no cut), another scene whose square moves down."""
    w, h = size
    rng = np.random.default_rng(7)
    side = h // 3
    texture = rng.integers(0, 256, (side // 4, side // 4, 3)).astype(float)
    texture = cv2.resize(texture, (side, side), interpolation=cv2.INTER_NEAREST)
    first = _scene(w, h, ((40, 90, 150), (90, 150, 200)), vertical=False)
    second = _scene(w, h, ((210, 170, 60), (240, 220, 120)), vertical=True)
    out = []
    for i in range(frames):
        if cut is None or i < cut:
            img, x, y = first.copy(), 4 + 3 * i, h // 3
        else:
            img, x, y = second.copy(), w // 2 - side // 2, 4 + 2 * (i - cut)
        x, y = min(x, w - side), min(y, h - side)
        img[y:y + side, x:x + side] = texture
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return write_clip(path, out, tone=tone)


def shots_clip(path: Path, size: tuple[int, int] = (192, 144), shots: int = 4,
               frames: int = 20) -> Path:
    """``shots`` shots of ``frames`` frames: in each, a textured square crossing a smooth
    scene at 3 px a frame; each scene's gradient runs the other way and is of other
    colours (hues a golden angle apart), so that a hard cut starts each shot."""
    w, h = size
    rng = np.random.default_rng(11)
    side = h // 3
    out = []
    for shot in range(shots):
        hue = (shot * 0.382) % 1.0
        colours = tuple(tuple(int(c) for c in 255 * np.array(colorsys.hsv_to_rgb(
            (hue + shift) % 1.0, 0.7, 0.8))) for shift in (0.0, 0.08))
        scene = _scene(w, h, colours, vertical=bool(shot % 2))
        texture = cv2.resize(rng.integers(0, 256, (side // 4, side // 4, 3)).astype(float),
                             (side, side), interpolation=cv2.INTER_NEAREST)
        for i in range(frames):
            img, x, y = scene.copy(), min(4 + 3 * i, w - side), (h - side) // 2
            img[y:y + side, x:x + side] = texture
            out.append(np.clip(img, 0, 255).astype(np.uint8))
    return write_clip(path, out)


def pan_clip(path: Path, photo: Path = ROOT / "assets" / "astronaut.jpg",
             size: tuple[int, int] = (192, 144), frames: int = 40, tone: bool = False) -> Path:
    """A crop of ``photo`` panning right and zooming in slowly (a camera move over a real
    photograph), drawn at ``size``."""
    image = np.asarray(Image.open(photo).convert("RGB"))
    ih, iw = image.shape[:2]
    w, h = size
    out = []
    for i in range(frames):
        t = i / max(frames - 1, 1)
        crop_h = ih * (0.8 - 0.15 * t)
        crop_w = crop_h * w / h
        x0, y0 = (iw - crop_w) * (0.1 + 0.8 * t), (ih - crop_h) * 0.3
        # an affine map of the crop onto the frame (sub-pixel, so the motion is smooth)
        m = np.array([[w / crop_w, 0, -x0 * w / crop_w], [0, h / crop_h, -y0 * h / crop_h]])
        out.append(cv2.warpAffine(image, m, (w, h), flags=cv2.INTER_AREA))
    return write_clip(path, out, tone=tone)
