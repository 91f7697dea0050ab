"""The factorisation: QDLDL (what ebd uses) against CHOLMOD through cholespy.

For the cotangent systems of deformation meshes of about 1k, 5k, 20k and 70k vertices
(handles eliminated), prints a Markdown table of medians: the factorisation, and a
back-substitution of two right-hand sides (a deformation's global step, here one after
the other) and of one. (A resize's grid systems are not factored: see
``ebd.solver.resize_grid.grid_system``.)
cholespy comes with the ``bench`` extra: ``pip install -e ".[bench]"``.

    .venv/bin/python -m benchmarks.bench_factor [--repeats N]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import qdldl
import scipy.sparse as sp

from ebd.solver.deform import DeformSolver
from ebd.solver.trimesh import triangulate

CUP = np.array([(180, 80), (420, 80), (470, 180), (430, 330), (200, 330), (150, 200)]) * 10.0


def median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def systems():
    """(name, reduced SPD matrix) pairs."""
    for area in (6000.0, 1200.0, 300.0, 80.0):
        mesh = triangulate(CUP, [(2000, 3000), (4200, 1100), (3000, 2000)], area)
        s = DeformSolver(mesh, method="arap")
        free = s.system.free
        yield f"mesh, {len(mesh.points)} vertices", s.L[free][:, free].tocsc()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    try:
        from cholespy import CholeskySolverD, MatrixType
    except ImportError:
        raise SystemExit('cholespy is missing: pip install -e ".[bench]"') from None
    print("| system | QDLDL factor ms | CHOLMOD factor ms | QDLDL solve x2 ms | "
          "CHOLMOD solve x2 ms | QDLDL solve ms | CHOLMOD solve ms |")
    print("|---|---|---|---|---|---|---|")
    for name, A in systems():
        n, coo, upper = A.shape[0], A.tocoo(), sp.triu(A, format="csc")

        def cholmod():
            return CholeskySolverD(n, coo.row.astype(np.int32), coo.col.astype(np.int32),
                                   coo.data, MatrixType.COO)

        q, c = qdldl.Solver(upper), cholmod()
        b2, b1 = np.random.default_rng(0).random((n, 2)), np.random.default_rng(1).random(n)
        x2, x1 = np.zeros_like(b2), np.zeros_like(b1)
        cols = [np.ascontiguousarray(b2[:, 0]), np.ascontiguousarray(b2[:, 1])]
        row = [median_ms(lambda: qdldl.Solver(upper), args.repeats),
               median_ms(cholmod, args.repeats),
               median_ms(lambda: [q.solve(col) for col in cols], 3 * args.repeats),
               median_ms(lambda: c.solve(b2, x2), 3 * args.repeats),
               median_ms(lambda: q.solve(b1), 3 * args.repeats),
               median_ms(lambda: c.solve(b1, x1), 3 * args.repeats)]
        print(f"| {name} | " + " | ".join(f"{v:.2f}" for v in row) + " |")


if __name__ == "__main__":
    main()
