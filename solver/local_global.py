"""The local-global iteration (Figure 2 of the paper), plain or Anderson-accelerated.

A problem supplies ``local(u) -> (state, energy)``: the local step at the free
coordinates ``u`` and the energy ``E[u] = min_g E[u, g]``; and
``global_step(state) -> u``: the global step's minimiser for those ``g``.

Plain iteration is the paper's. The accelerated default applies Anderson
acceleration (type II) to the fixed-point map ``u -> global(local(u))`` and
keeps a candidate only if its energy is not above the current one; otherwise
it takes the plain step, so the recorded energy never increases (Theorem 1).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Literal

import numpy as np

StopRule = Literal["relative", "paper"]


@dataclass
class IterationResult:
    """Outcome of a local-global solve."""

    u: np.ndarray
    state: Any
    iterations: int
    converged: bool
    energies: list[float] = field(default_factory=list)
    initial_energy: float = float("nan")
    rejected: int = 0


@dataclass
class StopCriterion:
    """When to stop.

    ``relative``: no coordinate moved more than ``tol`` times ``scale`` (a
    length of the problem itself, such as the deformed cell size) and the
    last energy decrease is at most ``energy_tol`` of the whole decrease so
    far; both are ratios, so equivalent requests at different scales stop at
    equivalent iterates, and many small moves that still lower the energy do
    not stop the iteration early. The whole decrease is measured from
    ``reference_energy`` when that is higher than the start's energy: the
    energy of the problem's natural start (uniform scaling, LSCM), so that a
    warm start near the minimum is not held to a stricter rule than a cold one.
    ``paper``: no coordinate moved more than ``tol`` pixels (0.5 in the paper).
    """

    rule: StopRule = "relative"
    tol: float = 1e-3
    scale: float = 1.0
    max_iterations: int = 100
    energy_tol: float = 1e-3
    reference_energy: float = float("-inf")

    def threshold(self) -> float:
        """The largest move (in the problem's units) that counts as converged."""
        return self.tol * self.scale if self.rule == "relative" else self.tol

    def converged(self, move: float, e_initial: float, e_prev: float, e_now: float) -> bool:
        """Whether an iteration that moved ``move`` and took the energy from
        ``e_prev`` to ``e_now`` (``e_initial`` at the start) ends the solve."""
        if move > self.threshold():
            return False
        if self.rule == "paper":
            return True
        top = max(e_initial, self.reference_energy)
        return e_prev - e_now <= self.energy_tol * max(top - e_now, 0.0)


class _Anderson:
    """Type-II Anderson mixing over a sliding window of ``m`` past iterates.

    The differences live in two preallocated ring buffers, and the small
    least-squares problem is solved through its (column-scaled, slightly
    regularised) normal equations: an ``m x m`` solve instead of an SVD of
    the whole ``n x m`` matrix. Their Gram matrix is kept, one new row and
    column a step, instead of being recomputed (``m`` dot products, not ``m^2``).
    """

    def __init__(self, m: int):
        self.m = m
        self.prev_f: np.ndarray | None = None
        self.prev_g: np.ndarray | None = None
        self.dF: np.ndarray | None = None
        self.dG: np.ndarray | None = None
        self.gram = np.zeros((m, m))
        self.count = 0
        self.head = 0

    def reset(self) -> None:
        self.prev_f = self.prev_g = None
        self.count = self.head = 0

    def step(self, u: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Given ``u`` and ``g = G(u)``, return the extrapolated next iterate."""
        f = g - u
        if self.prev_f is not None:
            if self.dF is None or self.dF.shape[1] != len(u):  # one difference a row
                self.dF = np.empty((self.m, len(u)))
                self.dG = np.empty((self.m, len(u)))
            row = self.head
            np.subtract(f, self.prev_f, out=self.dF[row])
            np.subtract(g, self.prev_g, out=self.dG[row])
            self.head = (self.head + 1) % self.m
            self.count = min(self.count + 1, self.m)
            products = self.dF[:self.count] @ self.dF[row]
            self.gram[row, :self.count] = self.gram[:self.count, row] = products
        self.prev_f, self.prev_g = f, g
        if self.count == 0:
            return g
        F, G = self.dF[:self.count], self.dG[:self.count]
        gram = self.gram[:self.count, :self.count].copy()
        norms = np.sqrt(np.diag(gram)).copy()
        norms[norms == 0] = 1.0
        gram /= np.outer(norms, norms)
        gram[np.diag_indices_from(gram)] += 1e-10
        try:
            theta = np.linalg.solve(gram, (F @ f) / norms)
        except np.linalg.LinAlgError:
            return g
        return g - (theta / norms) @ G


def iterate(local: Callable[[np.ndarray], tuple[Any, float]],
            global_step: Callable[[Any], np.ndarray],
            u0: np.ndarray,
            stop: StopCriterion,
            accelerate: bool = True,
            window: int = 12,
            callback: Callable[[int, float], None] | None = None,
            interrupt: Callable[[], bool] | None = None,
            measure_last: bool = True) -> IterationResult:
    """Run local-global iterations from ``u0`` until ``stop`` says so.

    ``interrupt`` is asked before each iteration; when it returns true the
    solve ends there, unconverged, possibly with no iteration at all (an
    editor's solver thread uses it to give way to a newer request). Without
    ``measure_last``, a plain (not extrapolated) iteration that reaches
    ``stop.max_iterations`` skips the local step at its result: ``state`` is
    then None and the last energy is not recorded (a caller that goes on from
    ``u`` measures it there; the editor shows a drag's first iterate one local
    step sooner).
    """
    u = np.asarray(u0, dtype=np.float64).copy()
    state, energy = local(u)
    result = IterationResult(u=u, state=state, iterations=0, converged=False,
                             initial_energy=float(energy))
    anderson = _Anderson(window) if accelerate else None
    for k in range(1, stop.max_iterations + 1):
        if interrupt is not None and interrupt():
            break
        g = global_step(state)
        candidate = anderson.step(u, g) if anderson is not None else g
        if k == stop.max_iterations and not measure_last and candidate is g:
            result.u, result.state, result.iterations = candidate, None, k
            return result
        cand_state, cand_energy = local(candidate)
        if anderson is not None and candidate is not g and not cand_energy <= energy:
            # the extrapolation raised the energy: take the plain step instead
            result.rejected += 1
            anderson.reset()
            candidate = g
            cand_state, cand_energy = local(candidate)
        move = float(np.max(np.abs(candidate - u), initial=0.0))
        e_prev = energy
        u, state, energy = candidate, cand_state, cand_energy
        result.energies.append(float(energy))
        result.iterations = k
        if callback is not None:
            callback(k, float(energy))
        if stop.converged(move, result.initial_energy, e_prev, energy):
            result.converged = True
            break
    result.u, result.state = u, state
    return result


def extrapolate(history: list[tuple[np.ndarray, np.ndarray]], params,
                max_step: float = 2.0) -> tuple[np.ndarray, np.ndarray] | None:
    """Extrapolate solutions that move smoothly with their parameters (a slider, a drag).

    From the last two ``(params, solution)`` pairs of ``history``, the solution
    at ``params`` projected onto the line through their parameters: returns
    ``(solution, projected params)``, or None with fewer than two pairs, equal
    parameters, or a projection more than ``max_step`` steps beyond the last.
    """
    if len(history) < 2:
        return None
    (p1, u1), (p2, u2) = history[-2], history[-1]
    step = np.ravel(np.subtract(p2, p1, dtype=float))
    norm = float(step @ step)
    if norm == 0:
        return None
    t = float(np.ravel(np.subtract(params, p2, dtype=float)) @ step) / norm
    if abs(t) > max_step:
        return None
    reached = np.asarray(p2, float) + t * step.reshape(np.shape(p2))
    return u2 + t * (u2 - u1), reached
