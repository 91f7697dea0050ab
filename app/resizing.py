"""Content-aware resizing of an image file: saliency, solve, render, write."""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solver.grid import GridError, check_grid
from solver.limits import MAX_BETA, MAX_GAMMA, MAX_SEAM_WORK, MAX_SIDE
from solver.local_global import StopCriterion
from solver.resize import METHODS as GRID_METHODS
from solver.resize import ResizeResult, ResizeSolver, build_resize_solver
from solver.saliency import luminance, saliency_map

from .errors import UserError
from .files import load_image
from .renderer import MeshRenderer, standalone_context

#: Every resizing method: the grid-based ones and seam carving (the seam-carving package).
METHODS = GRID_METHODS + ("seam",)


@dataclass
class ResizeOptions:
    """What a resize request asks for."""

    method: str = "ebd"
    cell: float = 16.0
    gamma: float = 2.0
    beta: float = 20.0
    solver: str = "accelerated"  # or "paper": plain iteration, 0.5 px rule
    max_iterations: int = 100


@dataclass
class ResizeJob:
    """A solved resize with everything needed to render and report it."""

    image: np.ndarray
    has_alpha: bool
    solver: ResizeSolver | None  # None for seam carving, which has no mesh
    result: ResizeResult
    options: ResizeOptions
    times: dict = field(default_factory=dict)
    carved: np.ndarray | None = None  # seam carving's output image


def target_size(width: int, height: int, size: str | None, new_w: int | None,
                new_h: int | None) -> tuple[int, int]:
    """The output size from ``--size WxH`` or ``--width`` / ``--height`` (other side kept)."""
    if size is not None:
        try:
            w_text, h_text = size.lower().split("x")
            out = (int(w_text), int(h_text))
        except ValueError:
            raise UserError(f"bad --size {size!r}: expected WxH, for example 800x600") from None
    else:
        out = (new_w if new_w is not None else width, new_h if new_h is not None else height)
    for name, value in zip(("width", "height"), out):
        if value <= 0:
            raise UserError(f"the target {name} must be positive (got {value})")
        if value > MAX_SIDE:
            raise UserError(f"the target {name} {value} is too large (at most {MAX_SIDE} px)")
    return out


def protect_mask(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """Boolean mask of the white pixels of a protect image of the same size as the input."""
    rgba, _ = load_image(path)
    if rgba.shape[:2] != shape:
        raise UserError(f"protect mask {path} is {rgba.shape[1]}x{rgba.shape[0]}, "
                        f"the image is {shape[1]}x{shape[0]}: they must match")
    return luminance(rgba[..., :3]) > 0.5


def image_saliency(rgba: np.ndarray, protect: np.ndarray | None = None) -> np.ndarray:
    """Per-pixel lambda of an image, forced to 1 where ``protect`` is set."""
    lam = saliency_map(rgba[..., :3])
    if protect is not None:
        lam = np.where(protect, 1.0, lam)
    return lam


def check_options(width: int, height: int, options: ResizeOptions) -> None:
    """Refuse parameters the solver cannot use, naming them."""
    if options.method not in METHODS:
        raise UserError(f"unknown method {options.method!r} (choose from {', '.join(METHODS)})")
    if not options.cell > 0:
        raise UserError("the cell size must be positive")
    if options.method != "seam":
        try:
            check_grid(width, height, options.cell)
        except GridError as exc:
            raise UserError(str(exc)) from None
    if not 1.0 <= options.gamma <= MAX_GAMMA:
        raise UserError(f"gamma must be from 1 to {MAX_GAMMA:g} (got {options.gamma:g})")
    if not 0.0 <= options.beta <= MAX_BETA:
        raise UserError(f"beta must be from 0 to {MAX_BETA:g} (got {options.beta:g})")


def check_seam_work(size: tuple[int, int], out_size: tuple[int, int]) -> None:
    """Refuse a seam carving whose seams times pixels exceed ``MAX_SEAM_WORK``."""
    (w, h), (out_w, out_h) = size, out_size
    seams = abs(out_w - w) + abs(out_h - h)
    work = float(seams) * max(w, out_w) * max(h, out_h)
    if work > MAX_SEAM_WORK:
        raise UserError(f"seam carving {w}x{h} to {out_w}x{out_h} moves {seams} seams over up to "
                        f"{max(w, out_w) * max(h, out_h)} pixels ({work:.3g} seam-pixels; at most "
                        f"{MAX_SEAM_WORK:.3g}): use another method or a smaller change")


def solve_resize(rgba: np.ndarray, out_size: tuple[int, int], options: ResizeOptions,
                 protect: np.ndarray | None = None, has_alpha: bool = False) -> ResizeJob:
    """Compute saliency, precompute and solve one resize."""
    height, width = rgba.shape[:2]
    check_options(width, height, options)
    if options.method == "seam":
        check_seam_work((width, height), out_size)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    lam = image_saliency(rgba, protect)
    times["saliency"] = time.perf_counter() - t0
    if options.method == "seam":
        return _carve(rgba, out_size, options, protect, has_alpha, times)
    t0 = time.perf_counter()
    paper = options.solver == "paper"
    solver = build_resize_solver(lam, options.cell, options.method, options.gamma, options.beta)
    times["precompute"] = time.perf_counter() - t0
    out_w, out_h = out_size
    if paper:
        stop = StopCriterion("paper", 0.5, 1.0, options.max_iterations)
    else:
        stop = solver.default_stop(out_w, out_h)
        stop.max_iterations = options.max_iterations
    t0 = time.perf_counter()
    result = solver.solve(out_w, out_h, accelerate=not paper, stop=stop, multilevel=not paper)
    times["iterations"] = time.perf_counter() - t0
    return ResizeJob(rgba, has_alpha, solver, result, options, times)


def _carve(rgba, out_size, options, protect, has_alpha, times) -> ResizeJob:
    """Seam carving (Avidan and Shamir 2007, with forward energy as Rubinstein et al. 2008)
    by the seam-carving package; protected pixels are never carved."""
    import seam_carving

    if has_alpha:
        sys.stderr.write("note: seam carving keeps no transparency; the output is opaque\n")
    t0 = time.perf_counter()
    rgb = seam_carving.resize(np.ascontiguousarray(rgba[..., :3]), tuple(out_size),
                              energy_mode="forward", order="width-first", keep_mask=protect)
    times["iterations"] = time.perf_counter() - t0
    out = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    result = ResizeResult(np.zeros((0, 2)), tuple(out_size), "seam", 0, True, [], float("nan"),
                          0)
    result.solve_time = times["iterations"]
    return ResizeJob(rgba, False, None, result, options, times, carved=out)


def render_resize(job: ResizeJob, renderer: MeshRenderer | None = None) -> np.ndarray:
    """Render the resized image, (H', W', 4) uint8."""
    if job.carved is not None:
        job.times["render"] = 0.0
        return job.carved.copy()
    t0 = time.perf_counter()
    if renderer is None:
        renderer = MeshRenderer(standalone_context())
    renderer.set_image(job.image)
    renderer.set_mesh(job.solver.grid.rest, job.solver.grid.triangles(), job.result.deformed)
    out = renderer.render(job.result.output_size)
    if not job.has_alpha:
        out[..., 3] = 255
    job.times["render"] = time.perf_counter() - t0
    return out


def mesh_document(job: ResizeJob) -> dict:
    """The MESH.json contents (DESIGN.md's contract) of a resize."""
    if job.solver is None:
        raise UserError("seam carving has no mesh: --mesh-out needs a grid-based method")
    grid, res, opt = job.solver.grid, job.result, job.options
    return {
        "kind": "quad",
        "method": res.method,
        "image_size": [grid.width, grid.height],
        "output_size": [int(res.output_size[0]), int(res.output_size[1])],
        "rest": grid.rest.tolist(),
        "deformed": res.deformed.tolist(),
        "faces": grid.quads.tolist(),
        "saliency": job.solver.saliency.tolist(),
        "params": {"gamma": opt.gamma, "beta": opt.beta, "cell": opt.cell, "solver": opt.solver},
        "iterations": res.iterations,
        "converged": bool(res.converged),
        "energy": [float(e) for e in res.energies],
    }


def report_document(job: ResizeJob) -> dict:
    """The report JSON of a resize: convergence, foldovers and timings."""
    res = job.result
    h, w = job.image.shape[:2]
    if job.solver is None:
        return {"method": res.method, "image_size": [w, h],
                "output_size": [int(res.output_size[0]), int(res.output_size[1])],
                "iterations": None, "converged": True, "foldovers": None,
                "times_s": {k: round(v, 6) for k, v in job.times.items()}}
    return {
        "method": res.method,
        "solver": job.options.solver,
        "image_size": [w, h],
        "output_size": [int(res.output_size[0]), int(res.output_size[1])],
        "grid": {"vertices": len(job.solver.grid.rest), "quads": len(job.solver.grid.quads)},
        "iterations": res.iterations,
        "coarse_iterations": res.extra.get("coarse_iterations", 0),
        "converged": bool(res.converged),
        "initial_energy": float(res.initial_energy),
        "energies": [float(e) for e in res.energies],
        "foldovers": res.foldovers,
        "rejected_accelerations": res.rejected,
        "times_s": {k: round(v, 6) for k, v in job.times.items()},
    }
