"""The paper's resizing claims, measured on the samples; prints Markdown tables.

    .venv/bin/python -m benchmarks.paper_claims

1. Width x2.4 (Figure 3): foldovers per method.
2. A uniform target scale gives uniform scaling: the largest vertex distance from
   the uniformly scaled grid (grid methods), or the PSNR against Pillow's
   uniform resize (seam carving, which has no grid).
3. Shrinking the width by k directly, or growing the height by 1/k and then
   scaling uniformly by k, agree: vertex distance and PSNR between the two.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.jobs import resizing
from ebd.model.problems import ResizeProblem
from ebd.solver.local_global import StopCriterion

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ["chelsea.png", "coffee.jpg", "rocket.jpg"]
K = 0.6


def psnr(a, b) -> float:
    mse = np.mean((a[..., :3].astype(float) - b[..., :3].astype(float)) ** 2)
    return 10 * np.log10(255.0 ** 2 / max(mse, 1e-12))


def resize(img, size, method, tight=False):
    job = resizing.solve_resize(ResizeProblem(img, method=method), size)
    if tight and job.solver is not None and method in ("ebd", "oss"):
        # to the minimum: what the claim is about (the default rules stop near it)
        stop = StopCriterion("relative", 1e-4, 16.0, 5000, 1e-7)
        job.result = job.solver.solve(size, stop=stop)
    return job, resizing.render_resize(job)


def main() -> int:
    images = {n: np.asarray(Image.open(ROOT / "assets" / n).convert("RGBA")) for n in SAMPLES}
    print("Width x2.4 (Figure 3): foldovers\n")
    methods = ("uniform", "oss", "ebd-global", "ebd")
    print("| image | " + " | ".join(methods) + " |")
    print("|---|" + "---|" * len(methods))
    for name, img in images.items():
        h, w = img.shape[:2]
        folds = [resizing.solve_resize(ResizeProblem(img, method=m),
                                       (round(w * 2.4), h)).result.flipped for m in methods]
        print(f"| {name} | " + " | ".join(str(f) for f in folds) + " |")
    print(f"\nUniform target scale x{K}: distance from uniform scaling\n")
    print("| image | ebd max px | oss max px | seam PSNR vs uniform resize dB |")
    print("|---|---|---|---|")
    for name, img in images.items():
        h, w = img.shape[:2]
        size = (round(w * K), round(h * K))
        cells = []
        for m in ("ebd", "oss"):
            job, _ = resize(img, size, m)
            uniform = job.solver.grid.rest * np.array([size[0] / w, size[1] / h])
            cells.append(f"{np.abs(job.result.vertices - uniform).max():.2e}")
        _, carved = resize(img, size, "seam")
        reference = np.asarray(Image.fromarray(img).resize(size, Image.BICUBIC))
        cells.append(f"{psnr(carved, reference):.1f}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"\nWidth x{K} directly, or height x{1 / K:.3g} then uniform x{K}\n")
    print("| image | ebd max px | oss max px | ebd PSNR dB | oss PSNR dB | seam PSNR dB |")
    print("|---|---|---|---|---|---|")
    for name, img in images.items():
        h, w = img.shape[:2]
        direct_size, tall_size = (round(w * K), h), (w, round(h / K))
        dist, quality = [], []
        for m in ("ebd", "oss", "seam"):
            job_d, out_d = resize(img, direct_size, m, tight=True)
            job_t, out_t = resize(img, tall_size, m, tight=True)
            if job_d.solver is not None:
                scale = np.array(direct_size) / np.array(tall_size)
                moved = np.abs(job_d.result.vertices - job_t.result.vertices * scale).max()
                dist.append(f"{moved:.2f}")
                out_d = resizing.render_resize(job_d)
                out_t = resizing.render_resize(job_t)
            indirect = np.asarray(Image.fromarray(out_t).resize(direct_size, Image.BICUBIC))
            quality.append(f"{psnr(out_d, indirect):.1f}")
        print(f"| {name} | " + " | ".join(dist + quality) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
