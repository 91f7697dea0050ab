"""Frames per second of ``ebd animate`` on a ~5k-vertex project at 1024x768; Markdown table.

    .venv/bin/python -m benchmarks.bench_animate [--frames N]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.exports import frames as exports_frames
from ebd.jobs import animating, deforming
from ebd.project import timeline
from ebd.project.document import load_project

ROOT = Path(__file__).resolve().parent.parent


def make_project(folder: Path, frames: int) -> Path:
    Image.open(ROOT / "assets" / "rocket.jpg").convert("RGB").resize((1024, 768)).save(
        folder / "rocket-1024.png")
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([512 + 380 * np.cos(t), 384 + 300 * np.sin(t)], 1).round(2).tolist()
    rest = [[200, 384], [824, 384], [512, 150], [512, 600]]
    bent = [[200, 384], [790, 300], [560, 140], [512, 600]]
    doc = {"image": "rocket-1024.png", "contour": contour,
           "handles": [{"rest": r, "target": r} for r in rest], "mesh": {"max_area": 62},
           "animation": {"fps": 24, "frames": frames, "interpolation": "catmull-rom",
                         "keyframes": [{"frame": 0, "targets": rest},
                                       {"frame": frames // 2, "targets": bent},
                                       {"frame": frames - 1, "targets": rest}]}}
    (folder / "bench.ebd.json").write_text(json.dumps(doc))
    return folder / "bench.ebd.json"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=48)
    args = parser.parse_args()
    print("| output | vertices | frames | total s | frames per second | solve ms per frame "
          "(median) | iterations per frame (median, max) |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        project = load_project(make_project(folder, args.frames))
        anim = timeline.project_animation(project)
        for name in ("out.gif", "out.mp4", "frames/"):
            t0 = time.perf_counter()
            job = deforming.prepare_project(project)
            render = animating.frame_renderer(job, None, "original" if name != "frames/"
                                              else "transparent")
            solve_times = []
            solve = job.solver.solve

            def timed_solve(*a, **k):
                s0 = time.perf_counter()
                res = solve(*a, **k)
                solve_times.append(time.perf_counter() - s0)
                return res
            job.solver.solve = timed_solve
            results = animating.write_frames(job, anim, exports_frames.FrameWriter(folder / name,
                                                                              anim.fps), render)
            total = time.perf_counter() - t0
            its = [r.iterations for r in results[1:]]
            print(f"| {name} | {len(job.mesh.points)} | {len(results)} | {total:.1f} | "
                  f"{len(results) / total:.1f} | {statistics.median(solve_times) * 1e3:.1f} | "
                  f"{statistics.median(its):.0f}, {max(its)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
