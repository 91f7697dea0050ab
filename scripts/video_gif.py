"""The README's side-by-side GIF of a video widened to 16:9: each frame resized as a
single image (left) and with the temporal term and smoothed saliency (right), the grid
drawn over each.

Run as ``.venv/bin/python -m scripts.video_gif [OUT.gif]`` (default docs/video-jitter.gif).
The clip is the pan over assets/astronaut.jpg of benchmarks/clips.py.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
from benchmarks import clips
from ebd.exports.frames import FrameWriter
from ebd.jobs import video, video_files
from ebd.jobs.resizing import SizeRule, draw_grid
from ebd.model.prepare import prepare
from ebd.render.platform import headless_renderer
from ebd.solver.grid import make_grid

SIZE, FRAMES, FPS = (160, 120), 24, 10.0


def with_grid(rgba: np.ndarray, vertices: np.ndarray, grid, label: str) -> np.ndarray:
    """A drawn frame with its grid's lines and a label."""
    out = np.ascontiguousarray(rgba[..., :3])
    rows, cols = len(grid.ys), len(grid.xs)
    points = np.round(vertices.reshape(rows, cols, 2) * 16).astype(np.int32)  # 4 bits
    lines = ([points[r] for r in range(rows)]
             + [np.ascontiguousarray(points[:, c]) for c in range(cols)])
    cv2.polylines(out, lines, False, (255, 230, 0), 1, cv2.LINE_AA, shift=4)
    cv2.putText(out, label, (4, out.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main(argv: list[str]) -> int:
    target = Path(argv[0]) if argv else ROOT / "docs" / "video-jitter.gif"
    options = video.VideoOptions(SizeRule(aspect="16:9"))
    with tempfile.TemporaryDirectory() as tmp:
        info = video_files.probe(clips.pan_clip(Path(tmp, "pan.mp4"), size=SIZE, frames=FRAMES))
        out_size = options.output_size(info.size)
        grid = make_grid(*info.size, options.cell)
        triangles, renderer = grid.triangles(), headless_renderer()
        writer = FrameWriter(target, FPS)
        try:
            for frame in video.solve_video(info, out_size, options):
                single = prepare(options.problem(frame.rgba)).solver.solve(out_size)
                sides = [with_grid(draw_grid(renderer, frame.rgba, grid.rest, triangles,
                                             vertices, out_size), vertices, grid, label)
                         for vertices, label in ((single.vertices, "each frame alone"),
                                                 (frame.result.vertices, "temporal term"))]
                gap = np.full((out_size[1], 4, 3), 255, np.uint8)
                both = np.concatenate([sides[0], gap, sides[1]], axis=1)
                writer.add(cv2.cvtColor(both, cv2.COLOR_RGB2RGBA))
            writer.commit()
        except BaseException:
            writer.abort()
            raise
    print(f"{target}: {FRAMES} frames, {target.stat().st_size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
