"""Frames per second of ``ebd animate`` at 1024x768, serial against frames solved ahead on
worker processes, in one run; Markdown table of medians.

    .venv/bin/python -m benchmarks.bench_animate [--frames N] [--repeats R]
        [--vertices 1000,5000,20000] [--outputs gif,mp4,frames]

Each export runs as the command line runs it: prepare, start the workers (parallel),
make the renderer, then solve, draw and write every frame. "total" is all of that;
"frames only" leaves out the preparation and the renderer. Both modes' files are
compared byte for byte.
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
from ebd.jobs import animating, deforming, frame_workers
from ebd.project import timeline
from ebd.project.document import load_project

ROOT = Path(__file__).resolve().parent.parent
#: The mesh's largest triangle area (px) that gives about each vertex count.
MAX_AREA = {1000: 290.0, 5000: 62.0, 20000: 14.5}
OUTPUTS = {"gif": "out.gif", "mp4": "out.mp4", "frames": "frames/"}


def make_project(folder: Path, frames: int, max_area: float = 62.0) -> Path:
    Image.open(ROOT / "assets" / "rocket.jpg").convert("RGB").resize((1024, 768)).save(
        folder / "rocket-1024.png")
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([512 + 380 * np.cos(t), 384 + 300 * np.sin(t)], 1).round(2).tolist()
    rest = [[200, 384], [824, 384], [512, 150], [512, 600]]
    bent = [[200, 384], [790, 300], [560, 140], [512, 600]]
    doc = {"image": "rocket-1024.png", "contour": contour,
           "handles": [{"rest": r, "target": r} for r in rest], "mesh": {"max_area": max_area},
           "animation": {"fps": 24, "frames": frames, "interpolation": "catmull-rom",
                         "keyframes": [{"frame": 0, "targets": rest},
                                       {"frame": frames // 2, "targets": bent},
                                       {"frame": frames - 1, "targets": rest}]}}
    (folder / "bench.ebd.json").write_text(json.dumps(doc))
    return folder / "bench.ebd.json"


def export(project, anim, out: Path, parallel: bool) -> tuple[float, float, int, int, float]:
    """One export as ``ebd animate`` runs it: (total s, frames-only s, vertices, workers,
    mean iterations per frame). Parallel runs on the command line's number of workers, at
    least one."""
    t0 = time.perf_counter()
    job = deforming.prepare_project(project)
    vertices = len(job.mesh.points)
    count = max(1, frame_workers.worker_count(anim.frames, vertices)) if parallel else 0
    workers = frame_workers.FrameWorkers(job.prepared.solver, count) if count else None
    try:
        render = animating.frame_renderer(job, None, "transparent" if out.suffix == ""
                                          else "original")
        t1 = time.perf_counter()
        done = animating.write_frames(job, anim, exports_frames.FrameWriter(out, anim.fps),
                                      render, workers=workers)
    finally:
        if workers is not None:
            workers.close()
    end = time.perf_counter()
    return end - t0, end - t1, vertices, count, done.iterations / done.count


def files(path: Path) -> dict[str, bytes]:
    """An export's bytes: a file's, or each of a folder's files by name."""
    if path.is_file():
        return {"": path.read_bytes()}
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--vertices", default="1000,5000,20000",
                        help=f"about how many vertices (of {', '.join(map(str, MAX_AREA))})")
    parser.add_argument("--outputs", default="gif,mp4,frames")
    args = parser.parse_args(argv)
    sizes = [int(v) for v in args.vertices.split(",")]
    outputs = args.outputs.split(",")
    print(f"{frame_workers.available_cpus()} CPUs; medians of {args.repeats}; "
          f"{args.frames} frames")
    print()
    print("| vertices | output | mode | workers | total s | frames per second | frames only s "
          "| frames per second, frames only | iterations per frame | same bytes |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for size in sizes:
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            project = load_project(make_project(folder, args.frames, MAX_AREA[size]))
            anim = timeline.project_animation(project)
            for kind in outputs:
                runs = {False: [], True: []}
                written = {}
                for r in range(args.repeats):  # the modes alternate: drift meets both
                    for parallel in (False, True):
                        out = folder / f"{'parallel' if parallel else 'serial'}-{r}"
                        out = out / "frames" if kind == "frames" else out.with_suffix(
                            "." + kind)
                        out.parent.mkdir(exist_ok=True)
                        runs[parallel].append(export(project, anim, out, parallel))
                        written.setdefault(parallel, files(out))
                same = "yes" if written[True] == written[False] else "NO"
                for parallel in (False, True):
                    total = statistics.median(r[0] for r in runs[parallel])
                    loop = statistics.median(r[1] for r in runs[parallel])
                    _, _, vertices, count, iterations = runs[parallel][0]
                    print(f"| {vertices} | {OUTPUTS[kind]} | "
                          f"{'parallel' if parallel else 'serial'} | {count} | {total:.2f} | "
                          f"{anim.frames / total:.1f} | {loop:.2f} | {anim.frames / loop:.1f} | "
                          f"{iterations:.1f} | {same if parallel else '-'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
