"""Batch resizing: images per second of one ``ebd resize`` process per image against
``ebd batch`` on a local Dask cluster of 1 and 2 workers, and where one image's time
goes at 1 and 12 megapixels in a warm worker; prints Markdown tables (medians).

    .venv/bin/python -m benchmarks.bench_batch [--count 100] [--repeats 1] [--big-repeats 3]

The images are the bundled photographs, cropped at random places and scaled to about
1 MP (1224x816), each made 16:9 by growing its width (``--aspect 16:9``).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from ebd.io.files import save_image
from ebd.jobs.resizing import ResizeOptions, SizeRule, resize_file
from ebd.solver.resize_grid import grid_operators

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ["chelsea.png", "coffee.jpg", "rocket.jpg"]
RULE = ["--aspect", "16:9"]
ONE_MP, TWELVE_MP = (1224, 816), (4240, 2832)
GOAL = ("goal: ebd batch at least 2x the images per second per core of one process per "
        "image")


def make_images(folder: Path, count: int, size: tuple[int, int], seed: int = 0) -> list[Path]:
    """``count`` JPEGs of ``size``: random crops of the samples, scaled."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    sources = [Image.open(ROOT / "assets" / name).convert("RGB") for name in SAMPLES]
    paths = []
    for i in range(count):
        src = sources[i % len(sources)]
        w, h = src.size
        cw, ch = int(w * rng.uniform(0.6, 0.9)), int(h * rng.uniform(0.6, 0.9))
        x0, y0 = int(rng.integers(0, w - cw)), int(rng.integers(0, h - ch))
        picture = src.crop((x0, y0, x0 + cw, y0 + ch)).resize(size, Image.BICUBIC)
        paths.append(folder / f"img{i:04d}.jpg")
        picture.save(paths[-1], quality=92)
    return paths


def ebd_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "ebd", *args]


def one_process_per_image(paths: list[Path], out: Path) -> float:
    """Seconds to resize every image by its own ``ebd resize`` process, one at a time."""
    out.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    for path in paths:
        subprocess.run(ebd_command("resize", str(path), "-o", str(out / path.name), *RULE),
                       check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def batch(folder: Path, out: Path, workers: int) -> float:
    """Seconds of one ``ebd batch`` command over ``folder`` (its cluster's start-up in)."""
    t0 = time.perf_counter()
    subprocess.run(ebd_command("batch", str(folder), "-o", str(out), *RULE, "--workers",
                               str(workers), "--overwrite", "--no-progress"),
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def throughput_table(work: Path, count: int, repeats: int) -> None:
    paths = make_images(work / "in", count, ONE_MP)
    print(f"{count} images of {ONE_MP[0]}x{ONE_MP[1]} made 16:9; {os.cpu_count()} cores; "
          f"median of {repeats} run(s)\n")
    print("| how | workers | seconds | images/s | images/s per core | x one process per "
          "image, per core |")
    print("|---|---|---|---|---|---|")
    rows = [("one `ebd resize` process per image", 1,
             lambda: one_process_per_image(paths, work / "single"))]
    for workers in (1, 2):
        rows.append(("`ebd batch`, local cluster", workers,
                     lambda w=workers: batch(work / "in", work / f"out{w}", w)))
    base = None
    for how, workers, run in rows:
        seconds = statistics.median(run() for _ in range(repeats))
        rate = count / seconds
        base = base or rate
        print(f"| {how} | {workers} | {seconds:.1f} | {rate:.2f} | {rate / workers:.2f} | "
              f"{rate / workers / base:.2f} |")
    print(f"\n{GOAL}")


def cost_table(work: Path, repeats: int) -> None:
    """Where one image's time goes in a warm worker (its renderer made, its grids'
    operators cached or not), and the bytes it moves through storage."""
    from ebd.jobs.batch.worker import _renderer

    print("\n| image | precompute ms, grid cached | precompute ms, grid new | saliency ms | "
          "iterations ms | render ms | load ms | save ms | total ms | bytes in | bytes out |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rule, options = SizeRule(aspect="16:9"), ResizeOptions()
    for size in (ONE_MP, TWELVE_MP):
        paths = make_images(work / f"cost{size[0]}", 2, size, seed=size[0])
        out = work / f"cost{size[0]}" / "out.jpg"

        def one(path: Path, cold: bool) -> dict:
            if cold:
                grid_operators.cache_clear()
            t0 = time.perf_counter()
            job, picture = resize_file(path, rule, options, renderer=_renderer())
            t1 = time.perf_counter()
            save_image(out, picture, job.has_alpha)
            job.times["save"] = time.perf_counter() - t1
            job.times["total"] = time.perf_counter() - t0
            return job.times

        one(paths[0], False)  # the worker's first image: its renderer and imports
        warm = [one(paths[i % 2], False) for i in range(repeats)]
        cold = [one(paths[i % 2], True) for i in range(repeats)]
        ms = {k: statistics.median(t[k] for t in warm) * 1e3 for k in warm[0]}
        cold_pre = statistics.median(t["precompute"] for t in cold) * 1e3
        print(f"| {size[0]}x{size[1]} ({size[0] * size[1] / 1e6:.1f} MP) | "
              f"{ms['precompute']:.0f} | {cold_pre:.0f} | {ms['saliency']:.0f} | "
              f"{ms['iterations']:.0f} | {ms['render']:.0f} | {ms['load']:.0f} | "
              f"{ms['save']:.0f} | {ms['total']:.0f} | {paths[0].stat().st_size} | "
              f"{out.stat().st_size} |")


def startup_table(work: Path, repeats: int) -> None:
    """A worker's start-up: the local cluster's, and its first image's extra time (imports,
    the OpenGL context) over the next ones'."""
    from dask.distributed import Client, LocalCluster

    from ebd.jobs.batch.inputs import BatchItem, BatchSettings
    from ebd.jobs.batch.worker import run_item

    paths = make_images(work / "start", 3, ONE_MP, seed=7)
    settings, rule = BatchSettings(ResizeOptions(), overwrite=True), SizeRule(aspect="16:9")
    starts, firsts, nexts = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                          dashboard_address=":0") as cluster, Client(cluster) as client:
            starts.append(time.perf_counter() - t0)
            times = []
            for i, path in enumerate(paths):
                item = BatchItem(str(path), str(work / "start" / f"out{i}.jpg"), rule)
                t1 = time.perf_counter()
                client.submit(run_item, item, settings, pure=False).result()
                times.append(time.perf_counter() - t1)
            firsts.append(times[0])
            nexts.append(statistics.median(times[1:]))
    start, first, rest = (statistics.median(v) * 1e3 for v in (starts, firsts, nexts))
    print("\n| local cluster start, 1 worker, ms | worker's first 1 MP image ms | next images ms "
          "| first image's extra ms |")
    print("|---|---|---|---|")
    print(f"| {start:.0f} | {first:.0f} | {rest:.0f} | {first - rest:.0f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100, help="images of the throughput table")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each throughput row")
    parser.add_argument("--big-repeats", type=int, default=3,
                        help="images of the cost and start-up tables")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        work = Path(tmp)
        throughput_table(work, args.count, args.repeats)
        cost_table(work, args.big_repeats)
        startup_table(work, args.big_repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
