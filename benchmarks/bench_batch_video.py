"""Videos in ``ebd batch``: one clip of several shots resized by ``ebd resize`` (the
whole-video pass, one process) against ``ebd batch`` on a local Dask cluster of 1 and 2
workers (one task per shot), and where a batch's time on the video goes (its stages in
this process: the shots found, each shot solved, the video drawn and written); prints
Markdown tables of medians.

    .venv/bin/python -m benchmarks.bench_batch_video [--size 720x540] [--shots 4]
        [--frames 40] [--repeats 1]

Each command's seconds include its process's start and, for a batch, its cluster's.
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

from benchmarks import clips
from ebd.jobs import video
from ebd.jobs.resizing import SizeRule

RULE = ["--aspect", "16:9"]


def seconds(command: list[str]) -> float:
    """Wall seconds of one ``ebd`` command."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ebd", *command], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def stages_table(clip: Path, out: Path, repeats: int) -> None:
    """Medians of the stages of a batch's video, run here one after another: find_shots
    and write_video run once a video, solve_shot once a shot (in parallel on a cluster);
    the whole-video pass of ebd resize beside them."""
    options = video.VideoOptions(SizeRule(aspect="16:9"))

    def median(fn) -> float:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return statistics.median(times)

    shots = video.find_shots(clip)
    found = median(lambda: video.find_shots(clip))
    solved = [median(lambda shot=shot: video.solve_shot(clip, shot, options)) for shot in shots]
    grids = [g for shot in shots for g in video.resize_shot(clip, shot, options)]
    written = median(lambda: video.write_video(clip, out, options, iter(grids)))
    whole = median(lambda: video.resize_video(clip, out, options))
    print("\n| find_shots s | solve_shot s, each | solve_shot s, all | write_video s | "
          "sum s | whole-video pass s |")
    print("|---|---|---|---|---|---|")
    print(f"| {found:.2f} | {' '.join(f'{t:.2f}' for t in solved)} | {sum(solved):.2f} | "
          f"{written:.2f} | {found + sum(solved) + written:.2f} | {whole:.2f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="720x540", help="the clip's frame size, WxH")
    parser.add_argument("--shots", type=int, default=4)
    parser.add_argument("--frames", type=int, default=40, help="frames of each shot")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each row")
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory(prefix="bench-batch-video-") as tmp:
        work = Path(tmp)
        clip = clips.shots_clip(work / "clip.mp4", size, args.shots, args.frames)
        found = len(video.find_shots(clip))
        frames = args.shots * args.frames
        print(f"a {size[0]}x{size[1]} clip of {frames} frames in {found} shots made 16:9; "
              f"{os.cpu_count()} cores; median of {args.repeats} run(s)\n")
        print("| how | workers | seconds | frames/s | x ebd resize |")
        print("|---|---|---|---|---|")
        rows = [("`ebd resize` (whole-video pass)", 1,
                 ["resize", str(clip), "-o", str(work / "single.mp4"), *RULE])]
        rows += [("`ebd batch`, a task per shot", workers,
                  ["batch", str(clip), "-o", str(work / f"out{workers}"), *RULE, "--workers",
                   str(workers), "--overwrite", "--no-progress"]) for workers in (1, 2)]
        base = None
        for how, workers, command in rows:
            median = statistics.median(seconds(command) for _ in range(args.repeats))
            base = base or median
            print(f"| {how} | {workers} | {median:.1f} | {frames / median:.1f} | "
                  f"{base / median:.2f} |")
        stages_table(clip, work / "stages.mp4", args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
