"""Every method on the same inputs in one run, times as ratios to ebd; Markdown tables.

    .venv/bin/python -m benchmarks.bench_methods [--repeats N]

Resizing: the three samples to width x1.5 (precompute and solve, medians).
Deformation: a ~5k-vertex ellipse on a 1024x768 image, four handles, one bend
(precompute and solve from LSCM, medians).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from benchmarks.timing import median_time
from ebd.jobs import compare, resizing
from ebd.model.problems import ResizeProblem
from ebd.solver.deform import DeformSolver
from ebd.solver.trimesh import triangulate

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ["chelsea.png", "coffee.jpg", "rocket.jpg"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    methods = compare.RESIZE_METHODS
    print("| image | size | " + " | ".join(f"{m} ms" for m in methods) + " | "
          + " | ".join(f"{m} / ebd" for m in methods if m != "ebd") + " |")
    print("|---|---|" + "---|" * (2 * len(methods) - 1))
    for name in SAMPLES:
        img = np.asarray(Image.open(ROOT / "assets" / name).convert("RGBA"))
        h, w = img.shape[:2]
        out = (round(w * 1.5), h)
        t = {m: median_time(lambda m=m: resizing.solve_resize(ResizeProblem(img, method=m), out),
                            1 if m == "seam" else args.repeats)[0]
             for m in methods}
        print(f"| {name} | {w}x{h} to {out[0]}x{out[1]} | "
              + " | ".join(f"{t[m]:.0f}" for m in methods) + " | "
              + " | ".join(f"{t[m] / t['ebd']:.2f}" for m in methods if m != "ebd") + " |")
    print()
    theta = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([512 + 380 * np.cos(theta), 384 + 300 * np.sin(theta)], 1)
    handles = [(200, 384), (824, 384), (512, 150), (512, 600)]
    mesh = triangulate(contour, handles, 62.0)
    sal = np.random.default_rng(0).random(len(mesh.triangles))
    targets = mesh.handle_points + [[0, 0], [60, -80], [20, 10], [0, 0]]
    dmethods = compare.DEFORM_COMPARE
    print("| mesh | method | precompute ms | solve ms | iterations | solve / ebd |")
    print("|---|---|---|---|---|---|")
    rows = {}
    for m in dmethods:
        pre, solver = median_time(lambda m=m: DeformSolver(mesh, sal, m), args.repeats)
        solve, res = median_time(lambda: solver.solve(targets), args.repeats)
        rows[m] = (pre, solve, res.iterations)
    for m in dmethods:
        pre, sol, its = rows[m]
        print(f"| {len(mesh.points)} vertices | {m} | {pre:.0f} | {sol:.1f} | {its} | "
              f"{sol / rows['ebd'][1]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
