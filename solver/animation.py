"""Keyframed handle targets: interpolation between keys, and the frames they give."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np

INTERPOLATIONS = ("linear", "ease", "catmull-rom")


@dataclass
class Keyframe:
    """The handle targets (H, 2) at one frame."""

    frame: int
    targets: np.ndarray


def _ordered(keys: list[Keyframe]) -> list[Keyframe]:
    keys = sorted(keys, key=lambda k: k.frame)
    if len({k.frame for k in keys}) != len(keys):
        raise ValueError("two keyframes share a frame")
    return keys


def interpolate_targets(keys: list[Keyframe], frame: float,
                        mode: str = "linear") -> np.ndarray:
    """Handle targets at ``frame``: exactly a key's on a key frame, held before the
    first and after the last key.

    ``linear`` and ``ease`` (smoothstep in time) blend the two neighbouring keys;
    ``catmull-rom`` runs a uniform Catmull-Rom spline through every key (the end
    keys doubled), which is linear when there are only two.
    """
    if mode not in INTERPOLATIONS:
        raise ValueError(f"unknown interpolation {mode!r} "
                         f"(choose from {', '.join(INTERPOLATIONS)})")
    keys = _ordered(keys)
    if not keys:
        raise ValueError("no keyframes")
    pts = [np.asarray(k.targets, dtype=np.float64) for k in keys]
    if frame <= keys[0].frame:
        return pts[0].copy()
    if frame >= keys[-1].frame:
        return pts[-1].copy()
    i, t = span_at([k.frame for k in keys], frame)
    if mode == "ease":
        t = t * t * (3.0 - 2.0 * t)
    if mode != "catmull-rom" or len(keys) < 3:
        return (1.0 - t) * pts[i] + t * pts[i + 1]
    return catmull_rom_span(pts, i, t)


def span_at(frames: Sequence[float], frame: float) -> tuple[int, float]:
    """For a ``frame`` strictly between the first and last of the keys' sorted ``frames``,
    the key that starts its span and how far into the span it is (0..1)."""
    i = int(np.searchsorted(frames, frame, side="right")) - 1
    return i, (frame - frames[i]) / (frames[i + 1] - frames[i])


def catmull_rom_span(pts: Sequence[np.ndarray], i: int, t: float) -> np.ndarray:
    """The uniform Catmull-Rom spline through the keys ``pts`` (the end keys doubled) at
    ``t`` of the span from key ``i`` to key ``i + 1``."""
    p0 = pts[i - 1] if i > 0 else pts[i]
    p3 = pts[i + 2] if i + 2 < len(pts) else pts[i + 1]
    return catmull_rom(p0, pts[i], pts[i + 1], p3, t)


@dataclass
class FrameResult:
    """One solved frame."""

    frame: int
    targets: np.ndarray
    vertices: np.ndarray
    iterations: int
    converged: bool
    flipped: int = 0
    #: False where a fold-free method found no fold-free map through the handles.
    fold_free: bool | None = None


#: A frame's request: its handle targets (H, 2), and its handles' angles (H,), or None
#: where each handle keeps its one pinned angle.
Request = tuple[np.ndarray, "np.ndarray | None"]


def frame_targets(request_at: Callable[[int], Request], frames: range
                  ) -> Iterator[tuple[int, np.ndarray, np.ndarray | None, bool]]:
    """Each frame, its targets and angles (``request_at(frame)``), and whether it needs a
    solve of its own: a held pose (the same targets and angles as the frame before)
    reuses that frame's."""
    prev: Request | None = None
    for f in frames:
        targets, angles = request_at(f)
        new = prev is None or not np.array_equal(targets, prev[0]) or (
            angles is not None and not np.array_equal(angles, prev[1], equal_nan=True))
        yield f, targets, angles, new
        prev = (targets, angles)


def solve_posed(solver, targets: np.ndarray, angles: np.ndarray | None = None, **options):
    """``solver``'s solve of ``targets``, with its handles turned by ``angles`` (H,) where
    given: on the solver of its state (``state_solver``) with those angles, which keeps
    its factors where the same handles are angled, so that a frame equals the command
    line's still of it."""
    if angles is not None:
        solver = solver.state_solver().with_angles(angles)
    return solver.solve(targets, **options)


def frame_result(frame: int, targets: np.ndarray, res) -> FrameResult:
    """The :class:`FrameResult` of ``frame`` from a deformation solver's result ``res``."""
    return FrameResult(frame, targets, res.vertices, res.iterations, bool(res.converged),
                       int(getattr(res, "flipped", 0)), getattr(res, "fold_free", None))


def solve_frames(solve: Callable[..., object], request_at: Callable[[int], Request],
                 frames: range) -> Iterator[FrameResult]:
    """Solve each frame from its request alone (``request_at(frame)``, for instance an
    animation's interpolated keys: its targets, and its angles where keys turn pins).

    ``solve(targets, angles)`` is a deformation solve from its own start (LSCM; for
    instance :func:`solve_posed`), so a frame equals a still of the same targets and
    angles, whatever came before it; a held pose (the same request as the frame before)
    reuses that frame's solution (:func:`frame_targets`).
    """
    res = None
    for f, targets, angles, new in frame_targets(request_at, frames):
        if new:
            res = solve(targets, angles)
        yield frame_result(f, targets, res)


def catmull_rom(p0, p1, p2, p3, t: float):
    """The uniform Catmull-Rom spline through p1 (t = 0) and p2 (t = 1), as a weighted sum
    of the four keys: the weights sum to 1 and each lies in [-2/27, 1], so no single term
    can overflow where the keys are finite."""
    t2, t3 = t * t, t * t * t
    weights = 0.5 * np.array([-t + 2.0 * t2 - t3, 2.0 - 5.0 * t2 + 3.0 * t3,
                              t + 4.0 * t2 - 3.0 * t3, t3 - t2])
    with np.errstate(over="ignore"):  # only the final sum of keys near 1e308 can overflow
        out = sum(w * p for w, p in zip(weights, (p0, p1, p2, p3)))
    limit = np.finfo(np.float64).max
    return np.clip(out, -limit, limit)
