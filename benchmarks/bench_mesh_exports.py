"""glTF and Spine exports of the sample animation: the time to write each (medians), its
files' size, and how far vertices blended linearly between the keyframes (what
per-keyframe morph targets or Spine keys would play) are from the solved frames.
Markdown tables.

    .venv/bin/python -m benchmarks.bench_mesh_exports [--repeats N]
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.timing import median_time
from ebd.exports.mesh.motion import export_files
from ebd.exports.mesh.save import save_mesh_export
from ebd.jobs import animating, deforming
from ebd.project import timeline
from ebd.project.document import load_project
from ebd.solver.animation import INTERPOLATIONS

ROOT = Path(__file__).resolve().parent.parent
SWAY = ROOT / "assets" / "rocket-sway.ebd.json"


def keyframe_blend_error(frames: np.ndarray, keys: list[int]) -> float:
    """The largest distance (px) between the solved frames and the frames blended linearly
    between the solved keyframes."""
    worst = 0.0
    for a, b in zip(keys, keys[1:]):
        for f in range(a + 1, b):
            t = (f - a) / (b - a)
            blend = (1 - t) * frames[a] + t * frames[b]
            worst = max(worst, float(np.linalg.norm(frames[f] - blend, axis=1).max()))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    project = load_project(SWAY)
    job = deforming.prepare_project(project)
    base = timeline.project_animation(project)
    keys = [k.frame for k in base.tracks[0]]
    print(f"rocket-sway: {base.frames} frames at {base.fps:g} fps, {len(job.mesh.points)} "
          f"vertices, keyframes at {keys}\n")
    print("| interpolation | largest distance of the keyframes' linear blend from the "
          "solved frames (px) |")
    print("|---|---|")
    solved = {}
    for mode in INTERPOLATIONS:
        anim = dataclasses.replace(base, interpolation=mode)
        solved[mode] = np.array([r.vertices for r in animating.frames_solved(job, anim)])
        print(f"| {mode} | {keyframe_blend_error(solved[mode], keys):.2f} |")
    print("\n| export | interpolation | median time (ms) | size (kB, all files) |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for name in ("sway.glb", "sway.gltf", "sway.spine.json"):
            for mode in ("linear", "catmull-rom"):
                anim = dataclasses.replace(base, interpolation=mode)
                out = Path(folder) / name
                ms, _ = median_time(lambda: save_mesh_export(out, job.prepared, job.image,
                                                             list(solved[mode]), anim),
                                    args.repeats)
                size = sum(f.stat().st_size for f in export_files(out)) / 1e3
                print(f"| {name} | {mode} | {ms:.0f} | {size:.0f} |")


if __name__ == "__main__":
    main()
