"""Content-aware resizing of an image file: saliency, solve, render, write."""
from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ebd import defaults
from ebd.errors import UserError
from ebd.io.files import held_lock, image_size, load_image
from ebd.model.prepare import check_masks, prepare
from ebd.model.problems import ResizeProblem
from ebd.render.platform import check_memory, check_output_size, own_renderer
from ebd.render.renderer import MeshRenderer
from ebd.solver.limits import MAX_SEAM_WORK, MAX_SIDE
from ebd.solver.local_global import StopCriterion
from ebd.solver.protocol import SolveResult
from ebd.solver.resize import METHODS as GRID_METHODS
from ebd.solver.resize import ResizeSolver
from ebd.solver.saliency import luminance

#: Every resizing method: the grid-based ones and seam carving (the seam-carving package).
METHODS = GRID_METHODS + ("seam",)


@dataclass
class ResizeJob:
    """A solved resize with everything needed to render and report it."""

    problem: ResizeProblem
    has_alpha: bool
    solver: ResizeSolver | None  # None for seam carving, which has no mesh
    result: SolveResult
    solver_kind: str  # "accelerated" or "paper" (plain iterations, the 0.5 px rule)
    times: dict = field(default_factory=dict)
    carved: np.ndarray | None = None  # seam carving's output image
    #: what was protected automatically: ``faces`` (how many were found), ``skin``
    protection: dict = field(default_factory=dict)

    @property
    def image(self) -> np.ndarray:
        return self.problem.image


def target_size(width: int, height: int, size: str | None, new_w: int | None,
                new_h: int | None) -> tuple[int, int]:
    """The output size from ``--size WxH`` or ``--width`` / ``--height`` (other side
    kept); :class:`SizeRule` gives the other rules."""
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


#: How ``--aspect`` reaches its ratio: by growing the side that is short for it, or by
#: shrinking the one that is long.
FITS = ("grow", "shrink")


def parse_aspect(text: str) -> float:
    """Width over height from ``A:B`` (for example 16:9 or 2.39:1; positive, finite, at
    most ``MAX_SIDE`` either way)."""
    try:
        a, b = (float(part) for part in text.split(":"))
    except ValueError:
        raise UserError(f"bad --aspect {text!r}: expected A:B, for example 16:9") from None
    ratio = a / b if b > 0 else float("nan")
    if not (a > 0 and 1.0 / MAX_SIDE <= ratio <= MAX_SIDE):
        raise UserError(f"bad --aspect {text!r}: A and B must be positive, A/B from "
                        f"1/{MAX_SIDE} to {MAX_SIDE}")
    return ratio


@dataclass(frozen=True)
class SizeRule:
    """How an output size follows from an input's: ``size`` (WxH), ``width`` or ``height``
    (the other side kept), ``aspect`` (A:B, reached by one side as ``fit`` says) or
    ``scale`` (both sides)."""

    size: str | None = None
    width: int | None = None
    height: int | None = None
    aspect: str | None = None
    scale: float | None = None
    fit: str = "grow"

    def output_size(self, width: int, height: int) -> tuple[int, int]:
        """The output (W, H) of a ``width`` x ``height`` input, refused in one line when
        it is not a size the renderer can make."""
        if self.aspect is not None:
            ratio = parse_aspect(self.aspect)
            narrower = width / height < ratio
            if narrower == (self.fit == "grow"):  # the width changes
                return target_size(width, height, None, round(height * ratio), None)
            return target_size(width, height, None, None, round(width / ratio))
        if self.scale is not None:
            if not self.scale > 0:
                raise UserError(f"--scale must be positive (got {self.scale:g})")
            return target_size(width, height, None, max(1, round(width * self.scale)),
                               max(1, round(height * self.scale)))
        return target_size(width, height, self.size, self.width, self.height)


@dataclass(frozen=True)
class ResizeOptions:
    """What ``ebd resize`` does to any image: the method and its parameters, the automatic
    protection and the solver (the size and the files are the caller's)."""

    method: str = defaults.RESIZE_METHOD
    cell: float = defaults.CELL
    gamma: float = defaults.GAMMA
    beta: float = defaults.BETA
    amount: float = 1.0
    protect_faces: bool = False
    protect_skin: bool = False
    solver: str = "accelerated"  # or "paper": plain iterations, the 0.5 px rule
    max_iterations: int = 100

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise UserError("--max-iterations must be at least 1")


def resize_file(image: str | Path, rule: SizeRule, options: ResizeOptions,
                protect: str | Path | None = None, keep: str | Path | None = None,
                renderer: MeshRenderer | None = None) -> tuple[ResizeJob, np.ndarray]:
    """Resize one image file as ``ebd resize`` does: the job bounded from the header, then
    loaded, protected by the ``protect`` and ``keep`` mask files and the automatic
    protection, solved and rendered (by ``renderer``, else a new headless one). Returns the
    job and its (H', W', 4) uint8 picture."""
    w, h = image_size(image)
    out_size = rule.output_size(w, h)
    check_output_size((w, h), "the image")
    check_output_size(out_size, "the output")
    check_memory(f"resizing {w}x{h} to {out_size[0]}x{out_size[1]}", (w, h), out_size)
    t0 = time.perf_counter()
    rgba, has_alpha = load_image(image)
    load_time = time.perf_counter() - t0
    protect_weights = protect_mask(protect, (h, w)) if protect else None
    keep_weights = protect_mask(keep, (h, w), "keep-size") if keep else None
    protect_weights, protection = auto_protect(rgba, protect_weights, options.protect_faces,
                                               options.protect_skin)
    problem = ResizeProblem(rgba, protect_weights, options.cell, options.gamma, options.beta,
                            options.method, keep_weights, options.amount)
    job = solve_resize(problem, out_size, options.solver, options.max_iterations, has_alpha)
    job.protection = protection
    job.times["load"] = load_time
    return job, render_resize(job, renderer)


def protect_mask(path: str | Path, shape: tuple[int, int], name: str = "protect"
                 ) -> np.ndarray:
    """Weights in [0, 1] (float32): the luminance of a mask image of the input's size
    (white protects fully, grey in part)."""
    rgba, _ = load_image(path)
    if rgba.shape[:2] != shape:
        raise UserError(f"{name} mask {path} is {rgba.shape[1]}x{rgba.shape[0]}, "
                        f"the image is {shape[1]}x{shape[0]}: they must match")
    return np.clip(luminance(rgba[..., :3]), 0.0, 1.0)


def auto_protect(image: np.ndarray, protect: np.ndarray | None, faces: bool, skin: bool
                 ) -> tuple[np.ndarray | None, dict]:
    """``protect`` with the image's faces and skin tones added (the larger weight wins),
    and what was added: ``faces`` (the number found) and ``skin`` where asked for."""
    from ebd.model.protection import face_mask, skin_mask

    found: dict = {}
    added = []
    if faces:
        mask, found["faces"] = face_mask(image)
        added.append(mask)
    if skin:
        added.append(skin_mask(image))
        found["skin"] = True
    for mask in added:
        protect = mask if protect is None else np.maximum(protect, mask)
    return protect, found


def check_method(problem: ResizeProblem) -> None:
    """Refuse a method this command does not know (the grid's parameters are checked by
    :func:`ebd.model.prepare`)."""
    if problem.method not in METHODS:
        raise UserError(f"unknown method {problem.method!r} (choose from {', '.join(METHODS)})")


def check_seam_work(size: tuple[int, int], out_size: tuple[int, int]) -> None:
    """Refuse a seam carving whose seams times pixels exceed ``MAX_SEAM_WORK``."""
    (w, h), (out_w, out_h) = size, out_size
    seams = abs(out_w - w) + abs(out_h - h)
    work = float(seams) * max(w, out_w) * max(h, out_h)
    if work > MAX_SEAM_WORK:
        raise UserError(f"seam carving {w}x{h} to {out_w}x{out_h} moves {seams} seams over up to "
                        f"{max(w, out_w) * max(h, out_h)} pixels ({work:.3g} seam-pixels; at most "
                        f"{MAX_SEAM_WORK:.3g}): use another method or a smaller change")


def solve_resize(problem: ResizeProblem, out_size: tuple[int, int],
                 solver_kind: str = "accelerated", max_iterations: int = 100,
                 has_alpha: bool = False) -> ResizeJob:
    """Compute saliency, precompute and solve one resize."""
    check_method(problem)
    if problem.method == "seam":
        h, w = problem.image.shape[:2]
        check_masks((w, h), problem)
        check_seam_work((w, h), out_size)
        return _carve(problem, out_size, has_alpha)
    prepared = prepare(problem)
    solver, times = prepared.solver, dict(prepared.times)
    t0 = time.perf_counter()
    if solver_kind == "paper":  # plain iterations from the uniform scaling, the 0.5 px rule
        result = solver.solve(out_size, solver.uniform(out_size), accelerate=False,
                              stop=StopCriterion("paper", 0.5, 1.0, max_iterations))
    else:
        result = solver.solve(out_size, max_iterations=max_iterations)
    times["iterations"] = time.perf_counter() - t0
    return ResizeJob(problem, has_alpha, solver, result, solver_kind, times)


def _compile_lock() -> Path:
    """The lock that one user's processes take in turn to import seam-carving: its
    functions are compiled at import and cached beside it, and processes that did so at
    once (a batch's workers) could load each other's half-written cache."""
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "ebd" / "compile.lock"


def _carve(problem: ResizeProblem, out_size, has_alpha: bool) -> ResizeJob:
    """Seam carving (Avidan and Shamir 2007, with forward energy as Rubinstein et al. 2008)
    by the seam-carving package; protected pixels are never carved."""
    try:
        with contextlib.ExitStack() as held:  # its first import compiles and caches (numba)
            with contextlib.suppress(OSError):  # no lock to be had: import all the same
                held.enter_context(held_lock(_compile_lock()))
            import seam_carving
    except ImportError:
        if getattr(sys, "frozen", False):  # the app bundle leaves it out (docs/install.md)
            raise UserError("seam carving is not in this app: it comes with the Python "
                            'package, pip install "ebd-editor[baselines]"') from None
        raise UserError('seam carving needs the seam-carving package: '
                        'pip install "ebd-editor[baselines]"') from None
    rgba, protect, times = problem.image, problem.protect, {}
    if has_alpha:
        sys.stderr.write("note: seam carving keeps no transparency; the output is opaque\n")
    t0 = time.perf_counter()
    rgb = seam_carving.resize(np.ascontiguousarray(rgba[..., :3]), tuple(out_size),
                              energy_mode="forward", order="width-first",
                              keep_mask=None if protect is None else protect >= 0.5)
    times["iterations"] = time.perf_counter() - t0
    out = np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    result = SolveResult(np.zeros((0, 2)), "seam", 0, True, [], float("nan"), 0,
                         tuple(out_size))
    result.solve_time = times["iterations"]
    return ResizeJob(problem, False, None, result, "seam", times, carved=out)


def render_resize(job: ResizeJob, renderer: MeshRenderer | None = None) -> np.ndarray:
    """Render the resized image, (H', W', 4) uint8."""
    if job.carved is not None:
        job.times["render"] = 0.0
        return job.carved.copy()
    t0 = time.perf_counter()
    with own_renderer(renderer) as drawing:
        out = draw_grid(drawing, job.image, job.solver.grid.rest, job.solver.triangles,
                        job.result.vertices, job.result.output_size)
    if not job.has_alpha:
        out[..., 3] = 255
    job.times["render"] = time.perf_counter() - t0
    return out


def draw_grid(renderer: MeshRenderer, image: np.ndarray, rest: np.ndarray,
              triangles: np.ndarray, vertices: np.ndarray, size: tuple[int, int]
              ) -> np.ndarray:
    """``image`` (H, W, 4) uint8 drawn on a grid moved from ``rest`` to ``vertices``, at
    ``size``: (H', W', 4) uint8."""
    renderer.set_image(image)
    renderer.set_mesh(rest, triangles, vertices)
    return renderer.render(size)


def mesh_document(job: ResizeJob) -> dict:
    """The MESH.json contents (docs/design.md's contract) of a resize."""
    if job.solver is None:
        raise UserError("seam carving has no mesh: --mesh-out needs a grid-based method")
    grid, res, p = job.solver.grid, job.result, job.problem
    return {
        "kind": "quad",
        "method": res.method,
        "image_size": [grid.width, grid.height],
        "output_size": [int(res.output_size[0]), int(res.output_size[1])],
        "rest": grid.rest.tolist(),
        "deformed": res.vertices.tolist(),
        "faces": grid.quads.tolist(),
        "saliency": job.solver.saliency.tolist(),
        "params": {"gamma": p.gamma, "beta": p.beta, "cell": p.cell, "solver": job.solver_kind,
                   "amount": p.amount, "protect": p.protect is not None,
                   "keep_size": p.keep is not None, **job.protection},
        # each quad's protect and keep-size weight, the mean of its mask's pixels (None
        # for oss, whose protection is in its saliency)
        "protect": _listed(getattr(job.solver, "protect", None)),
        "keep_size": _listed(getattr(job.solver, "keep", None)),
        "iterations": res.iterations,
        "converged": bool(res.converged),
        "energy": [float(e) for e in res.energies],
    }


def _listed(values: np.ndarray | None) -> list | None:
    return None if values is None else values.tolist()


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
        "solver": job.solver_kind,
        "image_size": [w, h],
        "output_size": [int(res.output_size[0]), int(res.output_size[1])],
        "grid": {"vertices": len(job.solver.grid.rest), "quads": len(job.solver.grid.quads)},
        "iterations": res.iterations,
        "coarse_iterations": res.extra.get("coarse_iterations", 0),
        "converged": bool(res.converged),
        "initial_energy": float(res.initial_energy),
        "energies": [float(e) for e in res.energies],
        "foldovers": res.flipped,
        "rejected_accelerations": res.rejected,
        "times_s": {k: round(v, 6) for k, v in job.times.items()},
    }
