"""What every solver offers (resizing, OSS, deformation): one request in, one result out.

A *request* is what changes between solves of one precomputed problem: the handle
targets (H, 2) of a deformation, or the output size ``(width, height)`` of a resize.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .local_global import StopCriterion


def handle_floats(values, handles: int, what: str, unit: str = "") -> np.ndarray:
    """One float per handle (H,) from ``values``, or a ValueError: "handle {what} must
    be numbers{unit}" or "N handle {what} for H handles"."""
    try:
        out = np.array(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"handle {what} must be numbers{unit}") from None
    if len(out) != handles:
        raise ValueError(f"{len(out)} handle {what} for {handles} handles")
    return out

#: The last solutions of a drag or a slider, ``[(request, vertices), ...]``, oldest first.
History = list[tuple[np.ndarray, np.ndarray]]


@dataclass
class SolveResult:
    """Deformed vertices and how the solve went."""

    vertices: np.ndarray
    method: str
    iterations: int
    converged: bool
    energies: list[float]
    initial_energy: float
    flipped: int  # folded elements: flipped triangles, or quads with a flipped corner
    output_size: tuple[float, float] | None = None  # a resize's; None for a deformation
    rejected: int = 0  # extrapolations refused for raising the energy
    solve_time: float = 0.0
    extra: dict = field(default_factory=dict)  # per-method figures (scales, coarse iterations)
    #: True where a fold-free method's settled map folds nowhere, False where it found no
    #: fold-free map through the handles (the map kept folds), None where not settled so
    #: or the method has no fold-free stage.
    fold_free: bool | None = None


class Solver(Protocol):
    """A precomputed problem: its rest vertices and drawing triangles, and solves."""

    method: str
    rest: np.ndarray  # (N, 2) rest vertices
    triangles: np.ndarray  # (T, 3) the triangles drawn (a quad grid's are its halves)
    precompute_time: float

    def default_stop(self, request) -> StopCriterion:
        """The rule a settled solve of ``request`` stops by."""

    def solve(self, request, start: np.ndarray | None = None, *,
              stop: StopCriterion | None = None, max_iterations: int | None = None,
              accelerate: bool = True, interrupt: Callable[[], bool] | None = None,
              measure_last: bool = True) -> SolveResult:
        """Solve ``request`` from ``start`` (the problem's own start when None)."""

    def predict(self, history: History, request) -> np.ndarray | None:
        """A warm start for ``request`` from the last solutions (None without any)."""
