"""Deformation speed per mesh size; prints a Markdown table (medians).

    .venv/bin/python -m benchmarks.bench_deform [--repeats N]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import moderngl
import numpy as np
from PIL import Image

from benchmarks.timing import median_time
from ebd.render.platform import standalone_context
from ebd.render.renderer import MeshRenderer, pixel_view
from ebd.solver.deform import DeformSolver
from ebd.solver.trimesh import triangulate

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    ctx = standalone_context()
    renderer = MeshRenderer(ctx)
    rng = np.random.default_rng(0)
    photo = Image.open(ROOT / "assets" / "rocket.jpg").convert("RGBA").resize((1024, 768))
    renderer.set_image(np.asarray(photo))
    theta = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    contour = np.stack([512 + 380 * np.cos(theta), 384 + 300 * np.sin(theta)], 1)
    handles = [(200, 384), (824, 384), (512, 150), (512, 600)]
    print("| vertices | triangles | triangulate ms | factorise ms | local step ms | "
          "global step ms | drag event, 4 iterations ms | drag event to convergence, predicted "
          "start ms (iterations) | draw 1024x768 ms (bilinear) | render + read back (4x MSAA) ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for area in (320.0, 62.0, 15.5):
        t_tri, mesh = median_time(lambda: triangulate(contour, handles, area), 5)
        sal = rng.random(len(mesh.triangles))
        t_fac, solver = median_time(lambda: DeformSolver(mesh, sal, "ebd"), 5)
        targets = mesh.handle_points + [[0, 0], [60, -80], [20, 10], [0, 0]]
        prev = solver.solve(targets).vertices
        t_loc, (G, _) = median_time(lambda: solver.local(prev), args.repeats)
        t_glob, _ = median_time(lambda: solver.global_step(G, targets), args.repeats)
        events, start = [], prev
        for k in range(args.repeats):
            t = targets + [[0, 0], [2.0 * k, 1.0 * k], [0, 0], [0, 0]]
            t0 = time.perf_counter()
            prev = solver.solve(t, start=prev, max_iterations=4).vertices
            events.append(time.perf_counter() - t0)
        # the same drag solved to convergence from a start extrapolated along the drag
        history, converged, its = [(targets, start)], [], []
        for k in range(1, args.repeats + 1):
            t = targets + [[0, 0], [2.0 * k, 1.0 * k], [0, 0], [0, 0]]
            t0 = time.perf_counter()
            res = solver.solve(t, start=solver.predict(history, t))
            converged.append(time.perf_counter() - t0)
            its.append(res.iterations)
            history = [history[-1], (t, res.vertices)]
        prev = res.vertices
        renderer.set_mesh(mesh.points, mesh.triangles, prev)
        fbo = ctx.simple_framebuffer((1024, 768))

        def draw():
            fbo.use()
            fbo.clear(0.0, 0.0, 0.0, 0.0)
            renderer.update_positions(prev)
            renderer.draw(pixel_view(1024, 768))
            ctx.finish()
        renderer.texture.filter = (moderngl.LINEAR, moderngl.LINEAR)  # the editor's, while moving
        t_draw, _ = median_time(draw, 10)
        renderer.texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        t_ren, _ = median_time(lambda: renderer.render((1024, 768), samples=4), 10)
        print(f"| {len(mesh.points)} | {len(mesh.triangles)} | {t_tri:.1f} | {t_fac:.1f} | "
              f"{t_loc:.2f} | {t_glob:.2f} | {statistics.median(events) * 1e3:.2f} | "
              f"{statistics.median(converged) * 1e3:.2f} ({statistics.median(its):.0f}) | "
              f"{t_draw:.1f} | {t_ren:.1f} |")


if __name__ == "__main__":
    main()
