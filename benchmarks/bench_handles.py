"""Instant handles: adding, removing or moving a handle on a kept mesh and factorisation.

For meshes of about 1k, 5k and 20k vertices on a photograph, prints a Markdown table of
medians: a full precompute (mesh, saliency and factorisation, what every handle change
cost before), and ``model.prepare`` of the same problem with one handle added, one
removed and one handle's rest point moved, given the previous prepared problem (the
editor's path: the mesh, saliency and factorisation are kept, the handles imposed by a
Schur complement), with the largest difference of the settled pictures from a full
rebuild.

    .venv/bin/python -m benchmarks.bench_handles [--repeats N]
"""
from __future__ import annotations

import argparse

import numpy as np

from benchmarks.timing import median_time, rocket_ellipse
from ebd.model.prepare import prepare
from ebd.model.problems import DeformProblem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    image, contour, rest = rocket_ellipse()
    changes = {"add": rest + [(600.0, 420.0)], "remove": rest[:3],
               "move rest point": rest[:3] + [(540.0, 560.0)]}
    header = ("| vertices | full precompute ms | " + " | ".join(f"{k} ms" for k in changes)
              + " | settled vs full rebuild px |")
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for area in (300.0, 62.0, 15.5):
        problem = DeformProblem(image, contour, rest, max_area=area)
        full_ms, base = median_time(lambda: prepare(problem), args.repeats)
        row, gap = [], 0.0
        for hp in changes.values():
            changed = DeformProblem(image, contour, hp, max_area=area)
            ms, quick = median_time(lambda: prepare(changed, base), args.repeats)
            row.append(f"{ms:.1f}")
            targets = np.array(hp) + 20.0
            fresh = prepare(changed)
            gap = max(gap, float(np.abs(quick.solver.solve(targets).vertices
                                        - fresh.solver.solve(targets).vertices).max()))
        print(f"| {len(base.mesh.points)} | {full_ms:.0f} | " + " | ".join(row)
              + f" | {gap:.1e} |")


if __name__ == "__main__":
    main()
