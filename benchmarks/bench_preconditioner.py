"""The fold-free refinement's preconditioner: the cotangent system's factor updated by
Woodbury's identity for the barrier's triangles, against a factorisation of the sum.

On the twisted ellipse of ``bench_gestures`` (its refinement sees the most barrier
triangles), the barrier's triangles of the largest set the solve met are taken in
growing numbers; for each, a Markdown table row of the median of 5 times (ms) of making
the solver and ten solves with it (one making per ten iterations): the update with none
of its columns of the inverse solved yet, with all of them kept from before, and the
factorisation. ``solver.fold_free.UPDATE_ROWS_PER_FREE`` is chosen from these.

    OMP_NUM_THREADS=1 .venv/bin/python -m benchmarks.bench_preconditioner [--scale S ...]
"""
from __future__ import annotations

import argparse

import numpy as np

from benchmarks import bench_gestures
from benchmarks.timing import median_time
from ebd.solver import fold_free
from ebd.solver.deform import DeformSolver

REPEATS = 5


def largest_update(scale: float):
    """(problem, scale, active, weights) of the largest update the ellipse's solve made."""
    seen = []
    update = fold_free.FoldFreeProblem.updated_solver

    def kept(problem, s, active, weights, columns):
        seen.append((problem, s, active.copy(), weights.copy()))
        return update(problem, s, active, weights, columns)
    fold_free.FoldFreeProblem.updated_solver = kept
    try:
        g = bench_gestures.ellipse_twist(scale)
        DeformSolver(g.mesh, g.saliency, "ebd", angles=g.angles).solve(g.targets)
    finally:
        fold_free.FoldFreeProblem.updated_solver = update
    return max(seen, key=lambda call: len(call[2]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scale", type=float, nargs="+", default=[1.0, 0.3])
    args = parser.parse_args(argv)
    # every size updated here, past the solver's own choice
    fold_free.MAX_UPDATE, fold_free.UPDATE_ROWS_PER_FREE = 10 ** 6, float("inf")
    print("| free vertices | rows (4 a triangle) | update, no columns | update, columns kept "
          "| factorisation |")
    print("|---|---|---|---|---|")
    for scale in args.scale:
        problem, s, active, weights = largest_update(scale)
        base = problem.base_hessian(s)
        r = np.random.default_rng(0).normal(size=(len(problem.free), 2))
        for m in (5, 25, 50, 100, 150, 200):
            if m > len(active):
                break
            a, w, columns = active[:m], weights[:m], {}
            problem.updated_solver(s, a, w, columns)

            def ten(make):
                def run():
                    solve = make()
                    for _ in range(10):
                        solve(r)
                return run
            cold = median_time(ten(lambda: problem.updated_solver(s, a, w, {})), REPEATS)[0]
            warm = median_time(ten(lambda: problem.updated_solver(s, a, w, columns)),
                               REPEATS)[0]
            factored = median_time(ten(lambda: problem.hessian_solver(base, a, w)), REPEATS)[0]
            print(f"| {len(problem.free)} | {4 * m} | {cold:.1f} | {warm:.1f} | "
                  f"{factored:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
