"""Shape deformation of a project: prepare, solve, render, write."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ebd.errors import UserError
from ebd.exports.openraster import Layer, cropped
from ebd.io.files import image_size, load_image
from ebd.io.psd import PSD_BYTES_PER_PIXEL, Pictures, is_psd, load_psd, psd_size
from ebd.model.outline import trace_alpha_objects
from ebd.model.prepare import Prepared, prepare
from ebd.model.problems import SceneProblem
from ebd.project.document import Project, check_bones_inside
from ebd.render.platform import check_memory, check_output_size, own_renderer
from ebd.render.renderer import MeshRenderer
from ebd.solver.deform import DeformSolver
from ebd.solver.protocol import SolveResult
from ebd.solver.scene import SceneSolver
from ebd.solver.trimesh import TriMesh

BACKGROUNDS = ("transparent", "original")
#: An output's canvas: the image's, or grown to fit the deformed objects (:func:`fit_canvas`).
CANVASES = ("image", "fit")
#: Transparent pixels a fit canvas keeps beyond the deformed objects (their antialiasing).
CANVAS_MARGIN = 1
#: The version of MESH.json, the lossless mesh format (docs/design.md); 2 added the
#: objects, their handles' depths and angles, and the draw order.
MESH_VERSION = 2


@dataclass(frozen=True)
class Canvas:
    """An output's frame: ``size`` (W, H) px, the image's top-left corner at ``offset``
    (x, y) in it (an image pixel p is output pixel p + offset)."""

    size: tuple[int, int]
    offset: tuple[int, int] = (0, 0)


def default_canvas(background: str, problem) -> str:
    """The canvas an output of ``problem`` gets unless told: the image's over an opaque
    original (the picture is the photograph, whose frame stays), else one that fits what
    is drawn (a cut-out is never cut off: over transparency, or over an original with
    transparent parts, :func:`see_through`, which has no frame to keep)."""
    return "image" if background == "original" and not see_through(problem) else "fit"


def see_through(problem) -> bool:
    """Whether what a problem's objects are drawn over with the background "original" (a
    layered file's backdrop, else the image) has transparent parts: a cut-out's."""
    under = getattr(problem, "backdrop", None)
    if under is None:
        under = problem.objects[0].image if hasattr(problem, "objects") else problem.image
    return bool((under[..., 3] < 255).any())


def fit_canvas(image_size: tuple[int, int], frames: list[np.ndarray], canvas: str = "fit"
               ) -> Canvas:
    """The canvas of an output: the image's (``canvas`` "image"), or the image grown to hold
    every frame's vertices (N, 2) and ``CANVAS_MARGIN`` px around them, refused (a
    :class:`UserError` with the size it would have had) beyond the output limits."""
    if canvas not in CANVASES:
        raise UserError(f"unknown canvas {canvas!r} (choose from {', '.join(CANVASES)})")
    w, h = image_size
    if canvas == "image" or not frames:
        return Canvas((w, h))
    points = np.concatenate([np.asarray(v, float).reshape(-1, 2) for v in frames])
    if not np.isfinite(points).all():
        raise UserError("the deformed mesh has vertices that are not finite numbers")
    low = np.minimum(np.floor(points.min(axis=0)) - CANVAS_MARGIN, 0)
    high = np.maximum(np.ceil(points.max(axis=0)) + CANVAS_MARGIN, (w, h))
    size = tuple(int(v) for v in high - low)
    check_output_size(size, "the fit canvas (--canvas fit)")
    return Canvas(size, (int(-low[0]), int(-low[1])))


@dataclass
class DeformJob:
    """A prepared (and usually solved) project deformation: what rendering and the
    reports need, all read from its :class:`Prepared` problem."""

    project: Project
    prepared: Prepared
    result: SolveResult | None = None  # None until solved (an animation solves its frames)
    canvas: Canvas | None = None  # the output's (None: the image's)

    @property
    def image(self) -> np.ndarray:
        return self.prepared.problem.image

    @property
    def mesh(self) -> TriMesh:
        return self.prepared.mesh

    @property
    def solver(self) -> DeformSolver | SceneSolver:
        return self.prepared.solver

    @property
    def saliency(self) -> np.ndarray:
        return self.prepared.solver.saliency

    @property
    def times(self) -> dict:
        return self.prepared.times

    @property
    def frame(self) -> Canvas:
        """The output's canvas: :attr:`canvas`, else the image's."""
        h, w = self.image.shape[:2]
        return self.canvas or Canvas((w, h))

    def fit(self, canvas: str) -> None:
        """Set the output's canvas (:func:`fit_canvas`) around the solved result."""
        h, w = self.image.shape[:2]
        self.canvas = fit_canvas((w, h), [self.result.vertices], canvas)


def load_pictures(project: Project) -> Pictures:
    """A project's pictures, bounded from the file's header before any pixel is decoded:
    a flat image, or a Photoshop file (its objects' layers over the composite of the
    others where they name layers, else its flattened picture)."""
    layered = is_psd(project.image)
    w, h = psd_size(project.image) if layered else image_size(project.image)
    check_output_size((w, h), "the image")
    check_memory(f"deforming {project.image.name} ({w}x{h})", (w, h), (w, h),
                 PSD_BYTES_PER_PIXEL * w * h if layered else 0)
    if layered:
        return load_psd(project.image, [o.layer for o in project.objects if o.layer])
    return Pictures(*load_image(project.image))


def load_traced(project: Project) -> Pictures:
    """A project's pictures (:func:`load_pictures`), its objects of ``"contour": "alpha"``
    or a layer given the outlines traced from them, in place."""
    pictures = load_pictures(project)
    trace_alpha_objects(project, pictures.image, pictures.has_alpha, pictures.alphas)
    return pictures


def prepare_project(project: Project, method: str = "ebd", fill: str | None = None
                    ) -> DeformJob:
    """Load the image, trace the objects from alpha, mesh and precompute a project's
    deformation (``result`` is None); ``fill`` (default: the project's) fills the areas
    the objects leave."""
    t0 = time.perf_counter()
    pictures = load_pictures(project)
    load_time = time.perf_counter() - t0
    h, w = pictures.image.shape[:2]
    check_output_size((w, h), "the image")
    project.check_targets((w, h))
    trace_alpha_objects(project, pictures.image, pictures.has_alpha, pictures.alphas)
    for i, obj in enumerate(project.objects):
        if obj.from_alpha:  # the others' bones were checked as the project was read
            try:
                check_bones_inside(obj)
            except UserError as exc:
                raise UserError(f"object {i + 1}: {exc}") from None
    problem = SceneProblem.from_project(project, pictures.image, method, fill,
                                          pictures.backdrop)
    job = DeformJob(project, prepare(problem))
    job.times["load"] = load_time
    return job


def solve_project(project: Project, method: str = "ebd", fill: str | None = None
                  ) -> DeformJob:
    """Load the image, mesh, precompute and solve a project's deformation."""
    job = prepare_project(project, method, fill)
    job.result = job.prepared.solve(project.targets())
    job.times["solve"] = job.result.solve_time
    return job


def render_deformation(job: DeformJob, background: str = "transparent",
                       renderer: MeshRenderer | None = None) -> np.ndarray:
    """The deformed objects over transparency or over the original with the areas they
    left filled (the backdrop, for layered input) (H, W, 4)."""
    if background not in BACKGROUNDS:
        raise UserError(f"unknown background {background!r} (choose from {', '.join(BACKGROUNDS)})")
    bg = None
    if background == "original":
        t0 = time.perf_counter()
        bg = job.prepared.vacated
        job.times["background"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    with own_renderer(renderer) as drawing:
        out = _render(job, drawing, job.prepared.drawn_triangles, bg)
    job.times["render"] = time.perf_counter() - t0
    return out


def _render(job: DeformJob, renderer: MeshRenderer, triangles: np.ndarray, background
            ) -> np.ndarray:
    """``triangles`` of the deformed mesh, in their order, over ``background`` (None:
    transparency), on the job's canvas."""
    frame = job.frame
    renderer.set_image(job.image)
    renderer.set_mesh(job.mesh.points, triangles, job.result.vertices)
    return renderer.render(frame.size, background=background, samples=4, offset=frame.offset)


def output_has_alpha(job: DeformJob, background: str) -> bool:
    """Whether a picture drawn over ``background`` keeps its alpha: over transparency, over
    a picture with transparent parts (the image, or a layered file's backdrop), or on a
    canvas grown beyond the image."""
    h, w = job.image.shape[:2]
    return (background == "transparent" or see_through(job.prepared.problem)
            or job.frame.size != (w, h))


def render_layers(job: DeformJob, background: str = "transparent",
                  renderer: MeshRenderer | None = None) -> tuple[list[Layer], np.ndarray]:
    """A deformation's layers, bottom to top, and the picture they composite to
    (:func:`render_deformation`): the background (the backdrop, or the image with the
    objects' areas inpainted; shown with ``background`` "original") and each object
    deformed alone over transparency, cropped, named after its layer, stacked by where
    its frontmost triangle is drawn."""
    with own_renderer(renderer) as drawing:
        merged = render_deformation(job, background, drawing)
        back = job.prepared.background
        layers = [Layer("background", back, job.frame.offset,
                        visible=background == "original")]
        order, start = job.prepared.draw_order, 0
        drawn = []
        for i, part in enumerate(job.prepared.objects):
            count = len(part.mesh.triangles)
            ranks = np.flatnonzero((order >= start) & (order < start + count))
            obj = job.project.objects[i]
            picture = _render(job, drawing, job.mesh.triangles[order[ranks]], None)
            drawn.append((int(ranks.max(initial=-1)),
                          cropped(obj.layer or f"object {i + 1}", picture)))
            start += count
    layers += [layer for _, layer in sorted(drawn, key=lambda item: item[0])]
    return layers, merged


def mesh_document(job: DeformJob) -> dict:
    """MESH.json for a deformation (docs/design.md's contract): coordinates are the image's
    pixels, which are the output's less ``canvas_offset``."""
    res, p = job.result, job.project
    h, w = job.image.shape[:2]
    frame = job.frame
    return {
        "version": MESH_VERSION,
        "kind": "triangle",
        "method": res.method,
        "image_size": [w, h],
        "output_size": list(frame.size),
        "canvas_offset": list(frame.offset),
        "rest": job.mesh.points.tolist(),
        "deformed": res.vertices.tolist(),
        "faces": job.mesh.triangles.tolist(),
        "saliency": job.saliency.tolist(),
        "params": {"lambda_s": p.lambda_s, "lambda_r": p.lambda_r, "eta": p.eta},
        "handles": job.mesh.handles.tolist(),
        "draw_order": job.prepared.draw_order.tolist(),
        "objects": object_documents(job.prepared),
        "iterations": res.iterations,
        "converged": bool(res.converged),
        "energy": [float(e) for e in res.energies],
        **bones_document(p),
    }


def bones_document(project: Project) -> dict:
    """The bones of a project's objects in MESH.json (none: nothing), each with its
    object's index and its ``angle`` in the still pose; each object's bone points are the
    last of its ``handles``."""
    bones = [dict(b.to_json(), object=i, angle=float(b.angle))
             for i, o in enumerate(project.objects) for b in o.bones]
    return {"bones": bones} if bones else {}


def object_documents(prepared: Prepared) -> list[dict]:
    """Each object's share of a scene's mesh (its vertices ``vertex_offset`` on, its
    triangles ``triangle_offset`` on) and its settings."""
    docs, v0, t0 = [], 0, 0
    for part in prepared.objects:
        obj, mesh = part.problem, part.mesh
        angles = [None if np.isnan(a) else float(a) for a in obj.angles]
        docs.append({"vertex_offset": v0, "vertices": len(mesh.points),
                     "triangle_offset": t0, "triangles": len(mesh.triangles),
                     "max_area": obj.max_area, "saliency": obj.saliency_enabled,
                     "handles": [{"vertex": int(v + v0), "depth": float(d), "angle": a}
                                 for v, d, a in zip(mesh.handles, obj.depths, angles)]})
        v0, t0 = v0 + len(mesh.points), t0 + len(mesh.triangles)
    return docs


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
        "handle_error_px": float(np.abs(res.vertices[job.mesh.handles] - job.solver.vertex_targets(
            job.project.targets())).max(initial=0.0)),
        "times_s": {k: round(v, 6) for k, v in job.times.items()},
    }
