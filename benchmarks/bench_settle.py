"""Settling a deformation: the state's own picture, solved from LSCM to the default rule.

For meshes of about 1k, 5k and 20k vertices on a photograph (real saliency), prints a
Markdown table of medians: the settle (the cold solve the editor runs once the mouse
rests, and that ``ebd deform`` and every animation frame run), a preview drag event (4
warm iterations), and a warm-started solve to the same rule, against the paper's 3-4
iterations. With ``--check``, also how far the settled picture is from 20,000 further
plain iterations (slow: minutes at 20k vertices).

    .venv/bin/python -m benchmarks.bench_settle [--repeats N] [--check] [--methods ebd,arap]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from benchmarks.timing import rocket_ellipse
from ebd.model.prepare import mesh_saliency
from ebd.solver.deform import DeformSolver
from ebd.solver.local_global import StopCriterion
from ebd.solver.trimesh import triangulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--check", action="store_true",
                        help="compare with 20,000 further plain iterations")
    parser.add_argument("--methods", default="ebd,ebd-paper,arap")
    args = parser.parse_args()
    image, contour, handles = rocket_ellipse()
    bend = np.array([[0, 0], [60, -80], [20, 10], [0, 0]], float)
    header = ("| method | vertices | settle ms | settle iterations | drag event ms (4 it.) | "
              "warm solve to the rule ms (iterations) |")
    if args.check:
        header += " energy left vs 20k more | largest move in 20k more px |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for area in (300.0, 62.0, 15.5):
        mesh = triangulate(contour, handles, area)
        sal = mesh_saliency(image, mesh)
        for method in args.methods.split(","):
            solver = DeformSolver(mesh, sal, method)
            targets = mesh.handle_points + bend
            settle_ms, res = [], None
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                res = solver.solve(targets)
                settle_ms.append((time.perf_counter() - t0) * 1e3)
            settled = res
            # a drag of one handle from the settled picture: previews, then warm solves
            events, warm_ms, warm_its, prev = [], [], [], settled.vertices
            history = [(targets, prev)]
            for k in range(1, args.repeats + 1):
                t = targets + [[0, 0], [2.0 * k, 1.0 * k], [0, 0], [0, 0]]
                t0 = time.perf_counter()
                preview = solver.solve(t, start=solver.predict(history, t), max_iterations=4)
                events.append((time.perf_counter() - t0) * 1e3)
                t0 = time.perf_counter()
                warm = solver.solve(t, start=preview.vertices)
                warm_ms.append((time.perf_counter() - t0) * 1e3)
                warm_its.append(warm.iterations + 4)
                history = [history[-1], (t, warm.vertices)]
            row = (f"| {method} | {len(mesh.points)} | {statistics.median(settle_ms):.0f} | "
                   f"{settled.iterations} | {statistics.median(events):.1f} | "
                   f"{statistics.median(warm_ms):.0f} ({statistics.median(warm_its):.0f}) |")
            if args.check:
                further = solver.solve(targets, start=settled.vertices, accelerate=False,
                                       stop=StopCriterion("paper", 0.0, 1.0, 20000))
                e, e_min = settled.energies[-1], further.energies[-1]
                move = np.abs(further.vertices - settled.vertices).max()
                row += f" {(e - e_min) / e_min:.1e} | {move:.3f} |"
            print(row, flush=True)


if __name__ == "__main__":
    main()
