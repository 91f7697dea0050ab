"""The command line on a 24-megapixel photograph: each stage's median, the peak memory,
and Pillow's resize of the same image as the anchor; then the two renderers at that
size, and what a saliency level of detail would cost in accuracy. Markdown tables.

    .venv/bin/python -m benchmarks.bench_big_photo [--repeats N] [--size WxH] [--stages-only]

A photo-like JPEG (the coffee sample upscaled, with grain) and a project of about 50k
vertices on it are generated in a temporary folder. Each ``ebd`` run is a process of
its own, as a user runs it; its stages come from ``--report``, its peak memory from the
kernel's high-water mark of that process (VmHWM). ``--stages-only`` prints the first
table alone (it uses only the command line, so it also measures other versions).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
#: Runs ``ebd`` in this process and writes its peak resident memory (bytes) to argv[1].
CHILD = """import sys
from ebd.cli import main
code = main(sys.argv[2:])
with open("/proc/self/status") as status:
    peak = next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmHWM"))
open(sys.argv[1], "w").write(str(peak))
sys.exit(code)
"""
STAGES = ("load", "saliency", "precompute", "iterations", "background", "render", "save")


def photo(size: tuple[int, int], path: Path) -> None:
    """A photograph-like JPEG: the coffee sample upscaled (bicubic) with a little grain."""
    im = Image.open(ROOT / "assets" / "coffee.jpg").convert("RGB").resize(size, Image.BICUBIC)
    grain = np.random.default_rng(0).normal(0.0, 3.0, (size[1], size[0], 3))
    Image.fromarray(np.clip(np.asarray(im) + grain, 0, 255).astype(np.uint8)).save(
        path, quality=92)


def project(size: tuple[int, int], path: Path, image: str) -> None:
    """The cup of the photograph, bent by two handles, meshed to about 50k vertices."""
    w, h = size
    contour = [[0.3 * w, 0.2 * h], [0.7 * w, 0.2 * h], [0.78 * w, 0.45 * h],
               [0.72 * w, 0.82 * h], [0.33 * w, 0.82 * h], [0.25 * w, 0.5 * h]]
    handles = [((0.33, 0.25), (0.33, 0.25)), ((0.67, 0.25), (0.67, 0.25)),
               ((0.5, 0.62), (0.57, 0.72)), ((0.72, 0.5), (0.8, 0.42))]
    doc = {"image": image, "contour": contour,
           "handles": [{"rest": [rx * w, ry * h], "target": [tx * w, ty * h]}
                       for (rx, ry), (tx, ty) in handles],
           "mesh": {"max_area": 110.0 * (w * h) / 24e6}}
    path.write_text(json.dumps(doc))


def run_ebd(args: list[str], folder: Path) -> dict:
    """One ``ebd`` process: its report's times, wall time and peak memory."""
    report, peak = folder / "report.json", folder / "peak.txt"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, str(peak), *args, "--report",
                           str(report)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"ebd {' '.join(args)} failed: {proc.stderr.strip()}")
    doc = json.loads(report.read_text())
    times = dict(doc["times_s"])
    times["iterations"] = times.get("iterations", times.get("solve"))
    times["total"], times["peak"] = wall, int(peak.read_text())
    times["vertices"] = (doc.get("grid") or doc.get("mesh"))["vertices"]
    return times


def pillow_anchor(src: Path, size: tuple[int, int], out: Path) -> dict:
    """Pillow's own load, bicubic resize and JPEG save of the same image, in this process."""
    t0 = time.perf_counter()
    im = Image.open(src)
    im.load()
    t1 = time.perf_counter()
    resized = im.resize(size, Image.BICUBIC)
    t2 = time.perf_counter()
    resized.save(out, quality=95)
    t3 = time.perf_counter()
    return {"load": t1 - t0, "render": t2 - t1, "save": t3 - t2, "total": t3 - t0}


def median_row(runs: list[dict]) -> dict:
    return {k: statistics.median(r[k] for r in runs) for k in runs[0] if runs[0][k] is not None}


def stage_table(size: tuple[int, int], repeats: int, folder: Path) -> None:
    w, h = size
    src, proj = folder / "photo.jpg", folder / "photo.ebd.json"
    photo(size, src)
    project(size, proj, src.name)
    wide = (round(1.5 * w), h)
    jobs = [(f"ebd resize --width {wide[0]}", ["resize", str(src), "-o", str(folder / "r.jpg"),
                                                "--width", str(wide[0])]),
            ("ebd deform, JPEG over the original", ["deform", str(proj), "-o",
                                                    str(folder / "d.jpg"), "--background",
                                                    "original"]),
            ("ebd deform, transparent PNG", ["deform", str(proj), "-o", str(folder / "d.png")])]
    rows = [(name, median_row([run_ebd(args, folder) for _ in range(repeats)]))
            for name, args in jobs]
    anchor = median_row([pillow_anchor(src, wide, folder / "p.jpg") for _ in range(repeats)])
    print(f"{w}x{h} photograph, medians of {repeats} runs, seconds (peak: the process's "
          "resident high-water mark)\n")
    print("| job | vertices | " + " | ".join(STAGES) + " | total | peak MB |")
    print("|---|---|" + "---|" * (len(STAGES) + 2))
    for name, row in rows + [(f"Pillow: load, resize to {wide[0]}x{h} (bicubic), save", anchor)]:
        cells = [f"{row[k]:.2f}" if k in row else "-" for k in STAGES + ("total",)]
        peak = f"{row['peak'] / 1e6:.0f}" if "peak" in row else "-"
        print(f"| {name} | {int(row['vertices']) if 'vertices' in row else '-'} | "
              + " | ".join(cells) + f" | {peak} |")
    print()


def renderer_table(size: tuple[int, int], repeats: int) -> None:
    """The OpenGL renderer (tiled) against the CPU warp, for the resize's grid and the
    deformation's mesh at the photograph's size."""
    from ebd.render.cpu_renderer import CpuRenderer
    from ebd.render.platform import standalone_context
    from ebd.render.renderer import MeshRenderer
    from ebd.solver.grid import make_grid
    from ebd.solver.trimesh import triangulate

    w, h = size
    rng = np.random.default_rng(0)
    image = np.dstack([rng.integers(0, 256, (h, w, 3), np.uint8),
                       np.full((h, w), 255, np.uint8)])
    grid = make_grid(w, h, 16)
    wide = grid.rest * [1.5, 1.0] + rng.normal(0.0, 0.3, grid.rest.shape)
    contour = np.array([[0.3 * w, 0.2 * h], [0.7 * w, 0.2 * h], [0.72 * w, 0.82 * h],
                        [0.3 * w, 0.8 * h]])
    mesh = triangulate(contour, [], 110.0 * w * h / 24e6)
    bent = mesh.points + [0.02 * w, 0.01 * h]
    cases = [("resize grid", (grid.rest, grid.triangles(), wide), (round(1.5 * w), h), 0),
             ("deform mesh, 4x antialiased", (mesh.points, mesh.triangles, bent), (w, h), 4)]
    renderers = [("OpenGL", MeshRenderer(standalone_context())), ("CPU", CpuRenderer())]
    print(f"Renderers at {w}x{h}: upload (image and mesh) and render, medians of {repeats}, "
          "seconds\n")
    print("| mesh | triangles | output | renderer | upload | render | render / OpenGL's |")
    print("|---|---|---|---|---|---|---|")
    for name, (rest, triangles, deformed), out, samples in cases:
        first = None
        for label, renderer in renderers:
            uploads, renders = [], []
            for _ in range(repeats):
                t0 = time.perf_counter()
                renderer.set_image(image)
                renderer.set_mesh(rest, triangles, deformed)
                t1 = time.perf_counter()
                renderer.render(out, samples=samples)
                renders.append(time.perf_counter() - t1)
                uploads.append(t1 - t0)
            render = statistics.median(renders)
            first = first or render
            print(f"| {name} | {len(triangles)} | {out[0]}x{out[1]} | {label} | "
                  f"{statistics.median(uploads):.2f} | {render:.2f} | {render / first:.2f} |")
    print()


def level_of_detail_table(size: tuple[int, int]) -> None:
    """How far solves move when the saliency is computed on the image averaged over 2x2 or
    4x4 blocks (each pixel taking its block's value) instead of at full resolution, and
    what that saves."""
    import cv2

    from ebd.model.outline import polygon_mask
    from ebd.solver.deform import DeformSolver
    from ebd.solver.resize import build_resize_solver
    from ebd.solver.saliency import saliency_map, triangle_means
    from ebd.solver.trimesh import triangulate

    w, h = size
    with tempfile.TemporaryDirectory() as tmp:
        photo(size, Path(tmp) / "p.jpg")
        rgb = np.asarray(Image.open(Path(tmp) / "p.jpg").convert("RGB"))
    contour = np.array([[0.3 * w, 0.2 * h], [0.7 * w, 0.2 * h], [0.78 * w, 0.45 * h],
                        [0.72 * w, 0.82 * h], [0.33 * w, 0.82 * h], [0.25 * w, 0.5 * h]])
    mesh = triangulate(contour, [(0.5 * w, 0.62 * h), (0.33 * w, 0.25 * h)],
                       800.0 * w * h / 24e6)
    targets = np.array([[0.57 * w, 0.72 * h], [0.33 * w, 0.25 * h]])
    region = polygon_mask(mesh.contour, (w, h))

    def lod_map(step: int, region_mask=None) -> tuple[np.ndarray, float]:
        t0 = time.perf_counter()
        small = rgb if step == 1 else cv2.resize(rgb, (w // step, h // step),
                                                 interpolation=cv2.INTER_AREA)
        mask = None if region_mask is None else cv2.resize(
            region_mask.astype(np.uint8), small.shape[1::-1], interpolation=cv2.INTER_NEAREST) > 0
        lam = saliency_map(small, mask)
        elapsed = time.perf_counter() - t0
        return cv2.resize(lam, (w, h), interpolation=cv2.INTER_NEAREST), elapsed

    print(f"A saliency level of detail on the {w}x{h} photograph (16 px cells; a "
          f"{len(mesh.points)}-vertex mesh): the largest move of a solved vertex against "
          "the full-resolution saliency's solve\n")
    print("| job | level of detail | map s | largest move px | mean move px |")
    print("|---|---|---|---|---|")
    base = {}
    for step in (1, 2, 4):
        lam, t_map = lod_map(step)
        resized = build_resize_solver(lam).solve((round(1.5 * w), h)).vertices
        lam, t_mesh = lod_map(step, region)
        bent = DeformSolver(mesh, triangle_means(lam, mesh.points, mesh.triangles)).solve(
            targets).vertices
        for job, vertices, t in (("resize", resized, t_map), ("deform", bent, t_mesh)):
            move = np.linalg.norm(vertices - base.setdefault(job, vertices), axis=1)
            print(f"| {job} | {'full' if step == 1 else f'{step}x{step} blocks'} | {t:.2f} | "
                  f"{move.max():.2f} | {move.mean():.2f} |")
    print()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--size", default="6000x4000", metavar="WxH")
    parser.add_argument("--stages-only", action="store_true")
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        stage_table(size, args.repeats, Path(tmp))
    if not args.stages_only:
        renderer_table(size, args.repeats)
        level_of_detail_table(size)
    return 0


if __name__ == "__main__":
    sys.exit(main())
