"""Shape deformation of a project: mesh, saliency, solve, render, write."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from PIL import Image, ImageDraw

from solver.deform import DeformResult, DeformSolver
from solver.saliency import saliency_map, triangle_means
from solver.trimesh import ContourError, TriMesh, triangulate

from .errors import UserError
from .files import load_image
from .project import Project
from .renderer import MeshRenderer, check_render_size, standalone_context

BACKGROUNDS = ("transparent", "original")


def polygon_mask(contour: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Boolean mask (H, W) of the pixels whose centres lie inside a polygon."""
    im = Image.new("L", size, 0)
    ImageDraw.Draw(im).polygon([(float(x) - 0.5, float(y) - 0.5) for x, y in contour], fill=255)
    return np.asarray(im) > 0


@dataclass
class DeformJob:
    """A prepared (and usually solved) deformation with what is needed to render and report it."""

    project: Project
    image: np.ndarray
    mesh: TriMesh
    saliency: np.ndarray
    solver: DeformSolver
    result: DeformResult | None  # None until solved (an animation solves its frames)
    times: dict = field(default_factory=dict)


def build_mesh(project: Project, image_size: tuple[int, int]) -> TriMesh:
    """Triangulate the project's contour with its handles, refusing bad geometry
    and targets far outside the image."""
    w, h = image_size
    project.check_targets(image_size)
    pts = np.asarray(project.contour, dtype=np.float64).reshape(-1, 2)
    if len(pts) and ((pts < 0).any() or (pts[:, 0] > w).any() or (pts[:, 1] > h).any()):
        k = int(np.flatnonzero((pts < 0).any(1) | (pts[:, 0] > w) | (pts[:, 1] > h))[0])
        raise UserError(f"contour point {k + 1} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies outside the "
                        f"{w}x{h} image; refusing (move it inside)")
    try:
        return triangulate(project.contour, project.rest_points(), project.max_area)
    except ContourError as exc:
        raise UserError(str(exc)) from None


def mesh_saliency(image: np.ndarray, mesh: TriMesh, enabled: bool = True) -> np.ndarray:
    """Per-triangle lambda: the mean over the triangle of the gradient magnitude
    normalised over the shape's region."""
    if not enabled:
        return np.zeros(len(mesh.triangles))
    h, w = image.shape[:2]
    region = polygon_mask(mesh.contour, (w, h))
    lam = saliency_map(image[..., :3], region if region.any() else None)
    return triangle_means(lam, mesh.points, mesh.triangles)


def prepare_project(project: Project, method: str = "ebd", image: np.ndarray | None = None,
                    ) -> DeformJob:
    """Load the image, mesh and precompute a project's deformation (``result`` is None)."""
    times: dict[str, float] = {}
    if image is None:
        image, _ = load_image(project.image)
    h, w = image.shape[:2]
    check_render_size((w, h), "the image")
    t0 = time.perf_counter()
    mesh = build_mesh(project, (w, h))
    times["triangulation"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sal = mesh_saliency(image, mesh, project.saliency_enabled)
    times["saliency"] = time.perf_counter() - t0
    try:
        solver = DeformSolver(mesh, sal, method, project.lambda_s, project.lambda_r, project.eta)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    times["precompute"] = solver.precompute_time
    return DeformJob(project, image, mesh, sal, solver, None, times)


def solve_project(project: Project, method: str = "ebd", image: np.ndarray | None = None,
                  ) -> DeformJob:
    """Load the image, mesh, precompute and solve a project's deformation."""
    job = prepare_project(project, method, image)
    job.result = job.solver.solve(project.targets())
    job.times["solve"] = job.result.solve_time
    return job


def inpaint_vacated(image: np.ndarray, contour: np.ndarray, radius: int = 6) -> np.ndarray:
    """The image with the object's original region filled in (OpenCV's Telea inpainting)."""
    h, w = image.shape[:2]
    mask = polygon_mask(contour, (w, h)).astype(np.uint8) * 255
    mask = cv2.dilate(mask, np.ones((5, 5), np.uint8))
    rgb = np.ascontiguousarray(image[..., :3])
    filled = cv2.inpaint(rgb, mask, radius, cv2.INPAINT_TELEA)
    out = image.copy()
    out[..., :3] = filled
    return out


def render_deformation(job: DeformJob, background: str = "transparent",
                       renderer: MeshRenderer | None = None) -> np.ndarray:
    """The deformed object over transparency or over the inpainted original (H, W, 4)."""
    if background not in BACKGROUNDS:
        raise UserError(f"unknown background {background!r} (choose from {', '.join(BACKGROUNDS)})")
    t0 = time.perf_counter()
    renderer = renderer or MeshRenderer(standalone_context())
    h, w = job.image.shape[:2]
    renderer.set_image(job.image)
    renderer.set_mesh(job.mesh.points, job.mesh.triangles, job.result.vertices)
    bg = inpaint_vacated(job.image, job.mesh.contour) if background == "original" else None
    out = renderer.render((w, h), background=bg, samples=4)
    job.times["render"] = time.perf_counter() - t0
    return out


def mesh_document(job: DeformJob) -> dict:
    """MESH.json for a deformation (DESIGN.md's contract)."""
    res, p = job.result, job.project
    h, w = job.image.shape[:2]
    return {
        "kind": "triangle",
        "method": res.method,
        "image_size": [w, h],
        "rest": job.mesh.points.tolist(),
        "deformed": res.vertices.tolist(),
        "faces": job.mesh.triangles.tolist(),
        "saliency": job.saliency.tolist(),
        "params": {"lambda_s": p.lambda_s, "lambda_r": p.lambda_r, "eta": p.eta,
                   "max_area": p.max_area, "saliency": p.saliency_enabled},
        "handles": job.mesh.handles.tolist(),
        "iterations": res.iterations,
        "converged": bool(res.converged),
        "energy": [float(e) for e in res.energies],
    }


def report_document(job: DeformJob) -> dict:
    """The report JSON of a deformation."""
    res = job.result
    return {
        "method": res.method,
        "mesh": {"vertices": len(job.mesh.points), "triangles": len(job.mesh.triangles),
                 "handles": len(job.mesh.handles)},
        "iterations": res.iterations,
        "converged": bool(res.converged),
        "initial_energy": None if np.isnan(res.initial_energy) else float(res.initial_energy),
        "energies": [float(e) for e in res.energies],
        "flipped_triangles": res.flipped,
        "handle_error_px": float(np.abs(res.vertices[job.mesh.handles]
                                        - job.project.targets()).max(initial=0.0)),
        "times_s": {k: round(v, 6) for k, v in job.times.items()},
    }
