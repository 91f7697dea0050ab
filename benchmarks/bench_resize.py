"""Resizing speed and convergence; prints Markdown tables (medians).

    .venv/bin/python -m benchmarks.bench_resize [--repeats N]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from PIL import Image

from benchmarks.timing import median_time
from ebd.render.platform import standalone_context
from ebd.render.renderer import MeshRenderer
from ebd.solver.local_global import StopCriterion
from ebd.solver.resize import build_resize_solver
from ebd.solver.saliency import saliency_map

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ["chelsea.png", "coffee.jpg", "rocket.jpg"]


def speed_table(repeats: int) -> None:
    ctx = standalone_context()
    renderer = MeshRenderer(ctx)
    src = Image.open(ROOT / "assets" / "coffee.jpg").convert("RGBA")
    print("| image | grid vertices | precompute ms | ms per iteration | iterations "
          "(accelerated) | full solve ms | slider re-solve ms | re-solve iterations | render ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for w, h in [(640, 480), (1024, 768), (1920, 1080)]:
        img = np.asarray(src.resize((w, h), Image.BICUBIC))
        lam = saliency_map(img[..., :3])
        t_pre, solver = median_time(lambda: build_resize_solver(lam), max(3, repeats // 4))
        target = (int(w * 1.5), h)
        uniform = solver.uniform(target)
        plain = solver.solve(target, uniform, accelerate=False,
                             stop=StopCriterion("relative", 0.0, 1.0, 20))
        t_plain, _ = median_time(lambda: solver.solve(target, uniform, accelerate=False,
                                                      stop=StopCriterion("relative", 0.0, 1.0, 20)),
                                 repeats)
        t_full, res = median_time(lambda: solver.solve(target), repeats)
        # slider: many small steps, each warm-started from the previous one
        widths = np.linspace(w * 1.5, w * 1.2, repeats + 1).astype(int)
        history, steps, its = [(target, res.vertices)], [], []
        for nw in widths[1:]:
            t0 = time.perf_counter()
            r = solver.solve((nw, h), solver.predict(history, (nw, h)))
            steps.append(time.perf_counter() - t0)
            its.append(r.iterations)
            history = [history[-1], ((nw, h), r.vertices)]
        renderer.set_image(img)
        renderer.set_mesh(solver.rest, solver.triangles, res.vertices)
        t_render, _ = median_time(lambda: renderer.render(target), repeats)
        print(f"| {w}x{h} | {len(solver.grid.rest)} | {t_pre:.1f} | "
              f"{t_plain / plain.iterations:.2f} | {res.iterations} "
              f"(+{res.extra['coarse_iterations']} coarse) | {t_full:.1f} | "
              f"{statistics.median(steps) * 1e3:.2f} | {statistics.median(its):.0f} | "
              f"{t_render:.1f} |")


def convergence_table() -> None:
    rows = []
    for name in SAMPLES:
        img = np.asarray(Image.open(ROOT / "assets" / name).convert("RGB"))
        h, w = img.shape[:2]
        lam = saliency_map(img)
        solver = build_resize_solver(lam)
        for fx, fy in [(0.5, 1.0), (0.75, 1.0), (1.5, 1.0), (2.4, 1.0), (1.0, 0.5), (1.0, 1.5)]:
            tw, th = round(w * fx), round(h * fy)
            ref = solver.solve((tw, th), stop=StopCriterion("relative", 0.0, 1.0, 2000))
            paper = solver.solve((tw, th), solver.uniform((tw, th)), accelerate=False,
                                 stop=StopCriterion("paper", 0.5, 1.0, 500))
            acc = solver.solve((tw, th))
            e_min = min(ref.energies + paper.energies + acc.energies)
            e0 = paper.initial_energy
            span = max(e0 - e_min, 1e-300)
            rows.append((name, (tw, th), paper.iterations, (paper.energies[-1] - e_min) / span,
                         acc.iterations, acc.extra["coarse_iterations"],
                         (acc.energies[-1] - e_min) / span))
    print("| image | target | paper iterations | paper: reducible energy left | "
          "accelerated iterations (+coarse) | accelerated: reducible energy left |")
    print("|---|---|---|---|---|---|")
    for name, size, pi, pl, ai, ac, al in rows:
        print(f"| {name} | {size[0]}x{size[1]} | {pi} | {pl:.1%} | {ai} (+{ac}) | {al:.2%} |")
    pi = [r[2] for r in rows]
    ai = [r[4] for r in rows]
    pl = [r[3] for r in rows]
    al = [r[6] for r in rows]
    print(f"\n{len(rows)} resizings. Paper's rule: {np.mean(pi):.1f} iterations on average, "
          f"{max(pi)} at most (the paper reports 7.4 and 12), {np.mean(pl):.1%} of the reducible "
          f"energy left on average, {max(pl):.1%} at most. Accelerated: {np.mean(ai):.1f} "
          f"iterations on average, {max(ai)} at most, {np.mean(al):.2%} left on average, "
          f"{max(al):.2%} at most.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    print("## Resizing speed (16 px cells, width x1.5)\n")
    speed_table(args.repeats)
    print("\n## Convergence over resizings of the samples\n")
    convergence_table()


if __name__ == "__main__":
    main()
