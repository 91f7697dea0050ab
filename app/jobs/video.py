"""Content-aware resizing of a video, shot by shot, with temporal coherence.

A video is cut into shots where two consecutive frames' colour histograms differ
(:func:`find_shots`); within a shot each frame is resized from the previous frame's grid
with the temporal term and a running average of the saliency
(:class:`ebd.solver.temporal.ShotResizer`), and each shot starts afresh, its first frame
resized as a single image is. A frame's grid is therefore a function of the frames of its
shot up to it: :func:`resize_shot` of a shot's frame range gives the same grids, bit for
bit, as the whole-video pass (:func:`resize_video`), so a cluster can map it over
:func:`find_shots` and join the grids with :func:`write_video`.

Frames are streamed through imageio-ffmpeg's ffmpeg (never a whole video in memory) and
encoded as H.264; the first audio track is copied into the output packet for packet (or
encoded as AAC where MP4 cannot hold its codec). Outputs are replaced atomically
(:mod:`ebd.jobs.video_files` reads and writes the files).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator

import cv2
import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.jobs.resizing import ResizeOptions, SizeRule, draw_grid
from ebd.jobs.video_files import Shot, VideoInfo, VideoWriter, probe, read_frames
from ebd.model.prepare import check_grid_parameters, image_saliency, prepare
from ebd.model.problems import ResizeProblem
from ebd.render.platform import check_memory, check_output_size, own_renderer
from ebd.solver.grid import make_grid
from ebd.solver.limits import MAX_SHOT_GRID_BYTES
from ebd.solver.protocol import SolveResult
from ebd.solver.saliency import quad_means
from ebd.solver.temporal import Jitter, ShotResizer

#: Resizing methods a video can use (the temporal term is ``ebd``'s).
VIDEO_METHODS = ("ebd", "uniform")
#: ``VideoOptions`` fields of videos alone (``ebd resize``'s and ``ebd batch``'s "video"
#: options).
VIDEO_FLAGS = ("temporal_weight", "saliency_smoothing", "cut_threshold")
#: ``ResizeOptions`` fields of images alone: a video is resized without them.
IMAGE_ONLY_FIELDS = ("protect_faces", "protect_skin", "solver")
#: Bytes of one frame's grid vertex (two float64 coordinates).
GRID_BYTES_PER_VERTEX = 16
#: Histogram bins of hue, saturation and value for the cut detection, and the width
#: frames are reduced to first (INTER_AREA), which makes it cheap at any frame size.
HISTOGRAM_BINS = (16, 4, 4)
HISTOGRAM_WIDTH = 160


@dataclass(frozen=True)
class VideoOptions:
    """How to resize a video: the size rule (``ebd resize``'s; odd sides are made even for
    yuv420p), the grid's method and parameters, and the temporal ones."""

    rule: SizeRule = SizeRule()
    method: str = defaults.RESIZE_METHOD
    cell: float = defaults.CELL
    gamma: float = defaults.GAMMA
    beta: float = defaults.BETA
    amount: float = 1.0
    temporal_weight: float = defaults.TEMPORAL_WEIGHT
    saliency_smoothing: float = defaults.SALIENCY_SMOOTHING
    cut_threshold: float = defaults.CUT_THRESHOLD
    max_iterations: int = 100

    def __post_init__(self) -> None:
        if self.method not in VIDEO_METHODS:
            raise UserError(f"a video is resized by {' or '.join(VIDEO_METHODS)} "
                            f"(not {self.method})")
        if not 0.0 <= self.temporal_weight <= 1e6:  # NaN fails too
            raise UserError(f"the temporal weight must be from 0 to 1e6 "
                            f"(got {self.temporal_weight:g})")
        if not 0.0 <= self.saliency_smoothing < 1.0:
            raise UserError(f"the saliency smoothing must be from 0 to below 1 "
                            f"(got {self.saliency_smoothing:g})")
        if not 0.0 < self.cut_threshold <= 1.0:
            raise UserError(f"the cut threshold must be above 0 and at most 1 "
                            f"(got {self.cut_threshold:g})")
        if self.max_iterations < 1:
            raise UserError("--max-iterations must be at least 1")

    @classmethod
    def of(cls, rule: SizeRule, resize: ResizeOptions, **video_flags: float) -> VideoOptions:
        """The options of ``ebd resize``'s ``resize`` options (their grid's method and
        parameters) and ``video_flags`` (``temporal_weight``, ``saliency_smoothing``,
        ``cut_threshold``: those given; the others keep their defaults)."""
        return cls(rule, resize.method, resize.cell, resize.gamma, resize.beta, resize.amount,
                   max_iterations=resize.max_iterations, **video_flags)

    def output_size(self, frame_size: tuple[int, int]) -> tuple[int, int]:
        """The output frames' size for frames of ``frame_size``: the size rule's, each
        odd side one more (H.264's yuv420p needs even sides)."""
        w, h = self.rule.output_size(*frame_size)
        return w + w % 2, h + h % 2

    def problem(self, rgba: np.ndarray) -> ResizeProblem:
        """One frame's resize problem (the single-image one)."""
        return ResizeProblem(rgba, None, self.cell, self.gamma, self.beta, self.method, None,
                             self.amount)


@dataclass(eq=False)
class VideoReport:
    """How a video's resize went: what :func:`resize_video` returns and ``--report``
    writes."""

    info: VideoInfo
    output_size: tuple[int, int]
    options: VideoOptions
    shots: list[Shot] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    converged: int = 0
    jitter: float = float("nan")
    audio: str = "none"  # "copied", "encoded as AAC" or "none"
    times: dict[str, float] = field(default_factory=dict)

    def document(self) -> dict:
        """The report as JSON."""
        o = self.options
        return {"kind": "video", "method": o.method, "image_size": list(self.info.size),
                "output_size": list(self.output_size), "frames": self.info.frames,
                "fps": float(self.info.fps), "shots": [[s.start, s.stop] for s in self.shots],
                "params": {"cell": o.cell, "gamma": o.gamma, "beta": o.beta,
                           "amount": o.amount, "temporal_weight": o.temporal_weight,
                           "saliency_smoothing": o.saliency_smoothing,
                           "cut_threshold": o.cut_threshold},
                "iterations": self.iterations, "converged_frames": self.converged,
                "jitter_px": None if np.isnan(self.jitter) else self.jitter,
                "audio": self.audio,
                "times_s": {k: round(v, 6) for k, v in self.times.items()}}


# --- shots ------------------------------------------------------------------------
def frame_histogram(rgba: np.ndarray) -> np.ndarray:
    """A frame's normalised HSV histogram (:data:`HISTOGRAM_BINS`), of a copy
    :data:`HISTOGRAM_WIDTH` px wide."""
    h, w = rgba.shape[:2]
    small_h = max(1, round(h * HISTOGRAM_WIDTH / w))
    small = cv2.resize(rgba[..., :3], (HISTOGRAM_WIDTH, small_h), interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    hist = cv2.calcHist([hsv], [0, 1, 2], None, list(HISTOGRAM_BINS), [0, 180, 0, 256, 0, 256])
    return cv2.normalize(hist, None, 1.0, 0.0, cv2.NORM_L1)


def cut_distance(before: np.ndarray, after: np.ndarray) -> float:
    """The Bhattacharyya distance of two frames' histograms (0 the same colours, 1 none
    in common)."""
    return float(cv2.compareHist(before, after, cv2.HISTCMP_BHATTACHARYYA))


class _CutDetector:
    """Says, frame after frame, whether a frame starts a shot (the first one does)."""

    def __init__(self, threshold: float):
        self.threshold = threshold
        self._last: np.ndarray | None = None

    def starts_shot(self, rgba: np.ndarray) -> bool:
        hist = frame_histogram(rgba)
        last, self._last = self._last, hist
        return last is None or cut_distance(last, hist) > self.threshold


def find_shots(path: str | Path, threshold: float = defaults.CUT_THRESHOLD) -> list[Shot]:
    """The shots of a video, in order, covering all its frames: a shot ends where
    :func:`cut_distance` of consecutive frames exceeds ``threshold``."""
    info = probe(path)
    detector, starts = _CutDetector(threshold), []
    for index, rgba in enumerate(read_frames(info)):
        if detector.starts_shot(rgba):
            starts.append(index)
    return [Shot(a, b) for a, b in zip(starts, starts[1:] + [info.frames])]


# --- solving ----------------------------------------------------------------------
class _ShotSolver:
    """Solves one shot's frames in order: the first as a single image, the others with
    the temporal term (:class:`ebd.solver.temporal.ShotResizer`)."""

    def __init__(self, out_size: tuple[int, int], options: VideoOptions):
        self.out_size, self.options = out_size, options
        self._resizer: ShotResizer | None = None

    def solve(self, rgba: np.ndarray) -> SolveResult:
        o = self.options
        if self._resizer is None:
            solver = prepare(o.problem(rgba)).solver
            self._resizer = ShotResizer(solver, self.out_size, o.temporal_weight,
                                        o.saliency_smoothing, o.max_iterations)
            self._grid = solver.grid
            return self._resizer.first()
        saliency = quad_means(image_saliency(rgba), self._grid.xs, self._grid.ys)
        return self._resizer.next(saliency)


@dataclass
class SolvedFrame:
    """One frame of a video's resize: its index, its shot's index, its pixels and grid."""

    index: int
    shot: int
    rgba: np.ndarray
    result: SolveResult


def image_only_options(resize: ResizeOptions) -> list[str]:
    """The fields of :data:`IMAGE_ONLY_FIELDS` that ``resize`` sets (not their defaults)."""
    default = ResizeOptions()
    return [name for name in IMAGE_ONLY_FIELDS if getattr(resize, name) != getattr(default, name)]


def check_video(path: str | Path, options: VideoOptions) -> tuple[VideoInfo, tuple[int, int]]:
    """A video's info and output size, refused when too big for the output or memory."""
    info = probe(path)
    out_size = options.output_size(info.size)
    check_output_size(out_size, "the output")
    check_memory(f"resizing {info.size[0]}x{info.size[1]} frames to "
                 f"{out_size[0]}x{out_size[1]}", info.size, out_size)
    # the grid's parameters, checked before any frame is decoded
    check_grid_parameters(*info.size, options.problem(np.zeros((1, 1, 4), np.uint8)))
    return info, out_size


def solve_video(info: VideoInfo, out_size: tuple[int, int], options: VideoOptions
                ) -> Iterator[SolvedFrame]:
    """Every frame of a video, resized in order, each shot afresh (the whole-video pass
    that :func:`resize_video` draws)."""
    detector, shot, solver = _CutDetector(options.cut_threshold), -1, None
    for index, rgba in enumerate(read_frames(info)):
        if detector.starts_shot(rgba):
            shot, solver = shot + 1, _ShotSolver(out_size, options)
        yield SolvedFrame(index, shot, rgba, solver.solve(rgba))


def check_grid_bytes(frames: int, vertices: int, limit: int, what: str, advice: str) -> int:
    """The bytes of ``frames`` grids of ``vertices`` vertices, refused above ``limit``."""
    size = frames * vertices * GRID_BYTES_PER_VERTEX
    if size > limit:
        raise UserError(f"the grids of {what}, {frames} frames of {vertices} vertices, take "
                        f"{size / 1e6:.0f} MB (at most {limit / 1e6:.0f} MB): {advice}")
    return size


@dataclass(frozen=True)
class ShotGrids:
    """One shot's resize: each frame's grid (frames, N, 2), iterations and foldovers, and
    the seconds it took."""

    shot: Shot
    grids: np.ndarray
    iterations: list[int]
    foldovers: list[int]
    seconds: float


def solve_shot(path: str | Path, shot: Shot, options: VideoOptions) -> ShotGrids:
    """One shot's frames resized on their own (see :func:`resize_shot`), with each frame's
    iterations and foldovers. A shot whose grids exceed :data:`MAX_SHOT_GRID_BYTES` is
    refused: it cannot be split, since each frame's grid follows from the one before."""
    t0 = time.perf_counter()
    info, out_size = check_video(path, options)
    grid = make_grid(*info.size, options.cell)
    check_grid_bytes(len(shot), len(grid.rest), MAX_SHOT_GRID_BYTES,
                     f"frames {shot.start} to {shot.stop - 1} (one shot)",
                     "choose a larger cell")
    solver = _ShotSolver(out_size, options)
    results = [solver.solve(rgba) for rgba in read_frames(info, shot)]
    return ShotGrids(shot, np.stack([r.vertices for r in results]),
                     [r.iterations for r in results], [r.flipped for r in results],
                     time.perf_counter() - t0)


def resize_shot(path: str | Path, shot: Shot, options: VideoOptions) -> np.ndarray:
    """The grids (frames, N, 2) of one shot's frames, resized on their own: the same, bit
    for bit, as those frames' grids in the whole-video pass when ``shot`` is one of
    :func:`find_shots` (a cluster maps this over them)."""
    return solve_shot(path, shot, options).grids


def _write(path: str | Path, out_size: tuple[int, int], info: VideoInfo, cell: float,
           grids: Iterable[tuple[np.ndarray, np.ndarray]], times: dict[str, float]) -> str:
    """Draw each (frame, grid) pair and encode them into ``path`` (atomically); returns
    what became of the audio. ``times`` gets the drawing's and encoding's seconds."""
    grid = make_grid(*info.size, cell)
    triangles = grid.triangles()
    with own_renderer() as renderer:
        writer = VideoWriter(path, out_size, info)
        try:
            times.setdefault("render", 0.0)
            for rgba, vertices in grids:
                t0 = time.perf_counter()
                out = draw_grid(renderer, rgba, grid.rest, triangles, vertices, out_size)
                times["render"] += time.perf_counter() - t0
                writer.add(out)
            t0 = time.perf_counter()
            writer.commit()
            times["finish"] = time.perf_counter() - t0
        except BaseException:
            writer.abort()
            raise
    return writer.audio


def resize_video(path: str | Path, output: str | Path, options: VideoOptions,
                 progress: Callable[[int, int, SolveResult], object] | None = None
                 ) -> VideoReport:
    """Resize the video ``path`` into the MP4 ``output`` (the whole-video pass): its
    frames in one stream, cut into shots, each resized with temporal coherence, drawn,
    encoded, and its audio copied. ``progress(done, total, result)`` follows each frame.
    Anything wrong is one UserError, and ``output`` is then as it was."""
    t_start = time.perf_counter()
    info, out_size = check_video(path, options)
    report = VideoReport(info, out_size, options)
    jitter = Jitter()

    def solved() -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for frame in solve_video(info, out_size, options):
            if frame.shot == len(report.shots):
                report.shots.append(Shot(frame.index, frame.index + 1))
            else:
                report.shots[-1] = replace(report.shots[-1], stop=frame.index + 1)
            res = frame.result
            report.iterations.append(res.iterations)
            report.converged += bool(res.converged)
            jitter.add(res.vertices, new_shot=report.shots[-1].start == frame.index)
            yield frame.rgba, res.vertices
            if progress is not None:
                progress(frame.index + 1, info.frames, res)

    report.audio = _write(output, out_size, info, options.cell, solved(), report.times)
    report.jitter = jitter.value
    report.times["total"] = time.perf_counter() - t_start
    return report


def write_video(path: str | Path, output: str | Path, options: VideoOptions,
                grids: Iterable[np.ndarray]) -> str:
    """Draw the video ``path``'s frames on ``grids`` (one per frame, in order: the
    :func:`resize_shot` arrays of its shots, joined) and encode them into ``output`` with
    its audio, as :func:`resize_video` does; returns what became of the audio."""
    info, out_size = check_video(path, options)

    def pairs() -> Iterator[tuple[np.ndarray, np.ndarray]]:
        try:
            yield from zip(read_frames(info), grids, strict=True)
        except ValueError:  # zip's: one ran out before the other
            raise UserError(f"the grids are not one for each of the {info.frames} frames of "
                            f"{path}") from None

    return _write(output, out_size, info, options.cell, pairs(), {})
