"""The model: a deformation or resize problem as a frozen value, and the one ``prepare()``
that the command line, the editor's solver thread, the exporter and the compare view
build their solvers with.

A problem holds what a precompute depends on; a *request* (handle targets, an output
size) is what changes between solves of one prepared problem (:mod:`ebd.solver.protocol`).
"""
from __future__ import annotations

import dataclasses
import itertools
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy import ndimage

from ebd.solver.deform import DeformSolver, HandleConflict
from ebd.solver.depth import scene_draw_order
from ebd.solver.grid import GridError, check_grid
from ebd.solver.limits import (DEFORM_BYTES_PER_VERTEX, MAX_BETA, MAX_FILL_PIXELS, MAX_GAMMA,
                                MAX_INPAINT_PIXELS, MAX_STEINER_POINTS)
from ebd.solver.linear import SingularSystemError
from ebd.solver.protocol import Solver, SolveResult
from ebd.solver.resize import METHODS as GRID_METHODS
from ebd.solver.resize import build_resize_solver
from ebd.solver.saliency import FILTER_MARGIN, saliency_map, triangle_means
from ebd.solver.scene import SceneSolver
from ebd.solver.trimesh import (ContourError, TriMesh, estimate_vertices, triangulate,
                                validate_contour, validate_holes)

from . import defaults
from .errors import UserError
from .outline import Outline, expand, polygon_mask, region_mask
from .platform import available_memory
from .renderer import Patch

#: Telea inpainting's radius (px).
INPAINT_RADIUS = 6
#: The margin (px) a vacated region is grown by before it is filled: ``FILL_MARGIN_PX``
#: plus ``FILL_MARGIN_FRACTION`` of the square root of the object's area. An outline
#: misses the object's anti-aliased edge (1-2 px) and, drawn roughly or by GrabCut, a
#: rim that grows with the object (stray hair, a GrabCut edge: a few per cent of its
#: size). The margin is filled too, so none of its pixels is ever a source of any fill.
FILL_MARGIN_PX = 3
FILL_MARGIN_FRACTION = 0.04
#: Width (px) of the band along a large vacated region's edge inpainted at full
#: resolution after the region was filled at a reduced scale (Telea).
INPAINT_BAND = 12
#: The fills of a vacated area: xphoto's shift-map (pieces of the image's own texture),
#: Telea's (smooth; made for thin scratches) and FSR, fast (frequency-selective
#: reconstruction). benchmarks/bench_inpaint.py measures them.
FILLS = defaults.FILLS
#: How far (px, at least) around a vacated area shift-map and FSR read the image they
#: copy from or fit; the box is grown by half its larger side where that is more.
FILL_CONTEXT = 32


def _frozen(value, dtype=np.float64, shape=None) -> np.ndarray:
    """A read-only copy (so no later edit of the caller's array reaches a problem)."""
    arr = np.array(value, dtype=dtype)
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class DeformProblem:
    """An object to deform: the image, its contour, handle rest points, mesh and energy,
    the holes its mesh leaves out and how far (px) the mesh reaches beyond the contour.

    ``image`` is (H, W, 3 or 4) uint8 and is not copied (callers replace images, they do
    not paint into them); the contour, holes and rest points are copied, read-only.
    """

    image: np.ndarray
    contour: np.ndarray  # (C, 2)
    rest: np.ndarray  # (K, 2) handle rest points
    max_area: float = defaults.MAX_AREA
    saliency_enabled: bool = True
    lambda_s: float = defaults.LAMBDA_S
    lambda_r: float = defaults.LAMBDA_R
    eta: float = defaults.ETA
    method: str = defaults.DEFORM_METHOD
    angles: np.ndarray = ()  # (K,) degrees, NaN: none; empty: none at all
    depths: np.ndarray = ()  # (K,) higher in front; empty: all 0
    holes: tuple[np.ndarray, ...] = ()  # each (K, 2)
    expansion: float = 0.0
    fill: str = defaults.FILL  # of the area the object leaves (FILLS); not the mesh's

    def __post_init__(self) -> None:
        object.__setattr__(self, "contour", _frozen(self.contour, shape=(-1, 2)))
        object.__setattr__(self, "rest", _frozen(self.rest, shape=(-1, 2)))
        object.__setattr__(self, "holes", tuple(_frozen(h, shape=(-1, 2)) for h in self.holes))
        k = len(self.rest)
        angles = np.full(k, np.nan) if len(self.angles) == 0 else self.angles
        depths = np.zeros(k) if len(self.depths) == 0 else self.depths
        object.__setattr__(self, "angles", _frozen(angles, shape=(-1,)))
        object.__setattr__(self, "depths", _frozen(depths, shape=(-1,)))
        if len(self.angles) != k or len(self.depths) != k:
            raise ValueError("one angle and one depth per handle")

    @classmethod
    def from_object(cls, obj, project, image: np.ndarray, method: str | None = None,
                    fill: str | None = None) -> "DeformProblem":
        """One object of a project (``project``: what holds the shared ``lambda_s``,
        ``lambda_r``, ``eta`` and ``fill``, a Project or the editor's state; the default
        method unless ``method`` is given, the project's fill unless ``fill`` is)."""
        return cls(image, obj.contour, obj.rest_points(), obj.max_area, obj.saliency_enabled,
                   project.lambda_s, project.lambda_r, project.eta,
                   method or defaults.DEFORM_METHOD, obj.angles(), obj.depths(),
                   tuple(np.asarray(h, float) for h in obj.holes), obj.expansion,
                   fill or project.fill)

    @property
    def ready(self) -> bool:
        """Whether there is a shape to mesh (a contour still being drawn has none)."""
        return len(self.contour) >= 3


@dataclass(frozen=True, eq=False)
class SceneProblem:
    """The objects of one image, each deformed on its own mesh and all drawn together
    in their depth order; its request is every object's handle targets, in order.

    ``backdrop`` (H, W, 4), where given, is what they are drawn over (layered input:
    the other layers; not copied); else the image with the objects' areas inpainted.
    """

    objects: tuple[DeformProblem, ...]
    backdrop: np.ndarray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        if not self.objects:
            raise ValueError("a scene needs an object")
        if len({o.fill for o in self.objects}) > 1:
            raise ValueError("a scene's vacated areas are filled together, by one fill")

    @classmethod
    def from_project(cls, project, image: np.ndarray, method: str | None = None,
                     fill: str | None = None, backdrop: np.ndarray | None = None
                     ) -> "SceneProblem":
        """A project's objects (the default method unless ``method`` is given, the
        project's fill unless ``fill`` is), over ``backdrop`` if given."""
        return cls(tuple(DeformProblem.from_object(o, project, image, method, fill)
                         for o in project.objects), backdrop)

    @property
    def image(self) -> np.ndarray:
        return self.objects[0].image

    @property
    def method(self) -> str:
        return self.objects[0].method

    @property
    def fill(self) -> str:
        """How the vacated areas are filled (all objects' together, so one fill)."""
        return self.objects[0].fill

    @property
    def ready(self) -> bool:
        return all(o.ready for o in self.objects)

    def with_method(self, method: str) -> "SceneProblem":
        return dataclasses.replace(self, objects=tuple(
            dataclasses.replace(o, method=method) for o in self.objects))


@dataclass(frozen=True, eq=False)
class ResizeProblem:
    """An image to resize on a quad grid, with its masks and parameters.

    ``protect`` and ``keep`` are (H, W) weights in [0, 1] (bool is taken as 0 or 1,
    uint8 as 0 to 255, the editor's masks), copied as float32: protected regions keep
    their shape (they may scale uniformly), kept ones their size too. ``amount`` blends the result with the uniform scaling
    (0: uniform, 1: the method's own).
    """

    image: np.ndarray
    protect: np.ndarray | None = None  # (H, W) float32 in [0, 1], copied
    cell: float = defaults.CELL
    gamma: float = defaults.GAMMA
    beta: float = defaults.BETA
    method: str = defaults.RESIZE_METHOD
    keep: np.ndarray | None = None  # (H, W) float32 in [0, 1], copied
    amount: float = 1.0

    def __post_init__(self) -> None:
        for name in ("protect", "keep"):
            mask = getattr(self, name)
            if mask is not None:
                mask = np.asarray(mask)
                if mask.dtype == np.uint8:
                    mask = mask * np.float32(1.0 / 255.0)
                object.__setattr__(self, name, _frozen(mask, dtype=np.float32))

    ready = True


@dataclass(eq=False)
class Prepared:
    """A precomputed problem: its solver, and what drawing and reporting need.

    A scene's ``parts`` are its objects, each prepared on its own; its ``mesh`` is
    theirs joined (vertices, triangles and handles in object order) and its
    ``solver`` solves each part (:class:`ebd.solver.scene.SceneSolver`, or the one
    part's own solver).
    """

    problem: DeformProblem | SceneProblem | ResizeProblem
    solver: Solver
    kind: str  # "triangle" (a deformation's mesh) or "quad" (a resize's grid)
    handles: np.ndarray  # vertex ids of the handles (none on a grid)
    mesh: TriMesh | None = None
    times: dict = field(default_factory=dict)
    parts: tuple["Prepared", ...] = ()

    def solve(self, request, **options) -> SolveResult:
        """The solver's solve of ``request`` (its ``options`` passed on); a request it
        cannot solve (handles that pull one vertex apart) is a UserError."""
        try:
            return self.solver.solve(request, **options)
        except (HandleConflict, SingularSystemError) as exc:
            raise UserError(str(exc)) from None

    def check_request(self, request) -> None:
        """A UserError where :meth:`solve` would refuse ``request`` for its handle targets,
        found before any solve."""
        if self.kind == "triangle":
            try:
                self.solver.check_targets(request)
            except HandleConflict as exc:
                raise UserError(str(exc)) from None

    @property
    def objects(self) -> tuple["Prepared", ...]:
        """The prepared objects: a scene's parts, or this deformation alone."""
        return self.parts or ((self,) if self.mesh is not None else ())

    @property
    def regions(self) -> list[Outline]:
        """The objects' original areas (their meshes' outlines), in image pixels."""
        return [Outline(p.mesh.contour, p.mesh.holes) for p in self.objects]

    @cached_property
    def vacated(self) -> Patch | np.ndarray | None:
        """What the objects are drawn over: the scene's backdrop (layered input), else
        the objects' original areas inpainted, as a patch of the image (None for a
        grid)."""
        if self.mesh is None:
            return None
        backdrop = getattr(self.problem, "backdrop", None)
        if backdrop is not None:
            return backdrop
        image, regions = self.problem.image, self.regions
        return transparent_vacated(image, regions, inpaint_patch(image, regions,
                                                                 self.problem.fill))

    @cached_property
    def background(self) -> np.ndarray | None:
        """The picture the objects are drawn over, whole: the backdrop, or the image with
        the objects' original areas inpainted (None for a grid)."""
        under = self.vacated
        return under if under is None or isinstance(under, np.ndarray) else under.applied_to(
            self.problem.image)

    @cached_property
    def draw_order(self) -> np.ndarray:
        """The order the mesh's triangles are drawn in, back to front: by the depth the
        handles' depths give each triangle (:mod:`ebd.solver.depth`), objects in order
        where depths tie (None for a grid)."""
        if self.mesh is None:
            return None
        return scene_draw_order([p.solver for p in self.objects],
                                [p.problem.depths for p in self.objects])

    @cached_property
    def drawn_triangles(self) -> np.ndarray:
        """The triangles in :attr:`draw_order` (a grid's as they are)."""
        order = self.draw_order
        return self.solver.triangles if order is None else self.mesh.triangles[order]


def prepare(problem: DeformProblem | SceneProblem | ResizeProblem,
            previous: Prepared | None = None) -> Prepared:
    """Check, mesh (or grid), compute the saliency and precompute ``problem``'s solver.

    When ``previous`` is the same deformation but for its handles (their rest points,
    angles and depths), its mesh, saliency and factorisation are kept: the handles
    are attached to the mesh and imposed by a small Schur complement
    (:meth:`ebd.solver.deform.DeformSolver.with_handles`), which gives the same
    solutions; a scene does so object by object. Bad values raise
    :class:`UserError` naming the problem.
    """
    if isinstance(problem, SceneProblem):
        return _prepare_scene(problem, previous)
    if isinstance(problem, DeformProblem):
        if previous is not None and same_mesh(previous.problem, problem):
            return _rehandle(previous, problem)
        return _prepare_deform(problem)
    return _prepare_resize(problem)


def _prepare_scene(scene: SceneProblem, previous: Prepared | None) -> Prepared:
    """Each object prepared on its own (from its match in ``previous``, if any), and
    the parts joined."""
    earlier = list(previous.objects) if previous is not None else []
    contours = [o.contour for o in scene.objects if o.ready]
    if not (len(earlier) == len(contours) and all(
            np.array_equal(p.problem.contour, c) for p, c in zip(earlier, contours))):
        h, w = scene.image.shape[:2]
        check_separate(contours, (w, h))  # checked once for the same contours
    parts = []
    for i, obj in enumerate(scene.objects):
        match = _earlier_object(earlier, i, obj)
        parts.append(match if match is not None and _same_handles(match.problem, obj)
                     else prepare(obj, match))
    out = _joined_scene(scene, parts)
    if (previous is not None and _same_regions(previous.regions, out.regions)
            and getattr(previous.problem, "backdrop", None) is scene.backdrop):
        _keep_fill(previous, out)
    return out


def _same_regions(a: list[Outline], b: list[Outline]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x.contour, y.contour) and len(x.holes) == len(y.holes)
        and all(np.array_equal(g, h) for g, h in zip(x.holes, y.holes)) for x, y in zip(a, b))


def _keep_fill(previous: Prepared, new: Prepared) -> None:
    """Hand ``previous``'s inpainted area on to ``new``, whose objects have the same
    contours (it depends on them and the fill alone)."""
    if previous.problem.fill != new.problem.fill:
        return
    for name in ("vacated", "background"):
        if name in vars(previous):
            setattr(new, name, getattr(previous, name))


def _joined_scene(scene: SceneProblem, parts: list[Prepared]) -> Prepared:
    """A scene of prepared objects."""
    solver = parts[0].solver if len(parts) == 1 else SceneSolver([p.solver for p in parts])
    mesh = parts[0].mesh if len(parts) == 1 else _joined(
        [p.mesh for p in parts], solver.vertex_offsets)
    times: dict[str, float] = {}
    for p in parts:
        for key, value in p.times.items():
            times[key] = times.get(key, 0.0) + value
    return Prepared(scene, solver, "triangle", mesh.handles, mesh, times, tuple(parts))


def _earlier_object(earlier: list[Prepared], index: int, obj: DeformProblem
                    ) -> Prepared | None:
    """The earlier prepared object with ``obj``'s mesh: the one at the same place, else
    the first."""
    if index < len(earlier) and same_mesh(earlier[index].problem, obj):
        return earlier[index]
    return next((p for p in earlier if same_mesh(p.problem, obj)), None)


def _same_handles(a: DeformProblem, b: DeformProblem) -> bool:
    return (np.array_equal(a.rest, b.rest) and np.array_equal(a.angles, b.angles, equal_nan=True)
            and np.array_equal(a.depths, b.depths))


def _joined(meshes: list[TriMesh], offsets: np.ndarray) -> TriMesh:
    """Several meshes as one (vertex ids offset); its contour is empty: the objects'
    own are in their parts."""
    return TriMesh(np.concatenate([m.points for m in meshes]),
                   np.concatenate([m.triangles + o for m, o in zip(meshes, offsets)]),
                   np.concatenate([m.handles + o for m, o in zip(meshes, offsets)]),
                   np.zeros((0, 2)),
                   np.concatenate([m.handle_points for m in meshes]).reshape(-1, 2))


def check_separate(contours: list[np.ndarray], size: tuple[int, int]) -> None:
    """Refuse objects whose areas overlap (more than a pixel's width along a shared
    edge), naming the first two."""
    boxes = [crop_box(c, size, 0) for c in contours]
    for i, j in itertools.combinations(range(len(contours)), 2):
        (ax0, ay0, ax1, ay1), (bx0, by0, bx1, by1) = boxes[i], boxes[j]
        x0, y0, x1, y1 = max(ax0, bx0), max(ay0, by0), min(ax1, bx1), min(ay1, by1)
        if x0 >= x1 or y0 >= y1:
            continue
        both = np.ones((y1 - y0, x1 - x0), bool)
        for c in (contours[i], contours[j]):
            inside = polygon_mask(c - (x0, y0), (x1 - x0, y1 - y0))
            both &= ndimage.binary_erosion(inside, border_value=1)
        if both.any():
            raise UserError(f"objects {i + 1} and {j + 1} overlap; an object's contour must "
                            "not reach into another's")


def same_mesh(a: DeformProblem | SceneProblem | ResizeProblem, b: DeformProblem) -> bool:
    """Whether two deformation problems differ at most in their handles."""
    return (isinstance(a, DeformProblem) and a.image is b.image
            and np.array_equal(a.contour, b.contour)
            and len(a.holes) == len(b.holes)
            and all(np.array_equal(p, q) for p, q in zip(a.holes, b.holes))
            and (a.max_area, a.saliency_enabled, a.lambda_s, a.lambda_r, a.eta, a.method,
                 a.expansion)
            == (b.max_area, b.saliency_enabled, b.lambda_s, b.lambda_r, b.eta, b.method,
                b.expansion))


def _rehandle(previous: Prepared, problem: DeformProblem) -> Prepared:
    """``previous`` with ``problem``'s handles (see :func:`prepare`)."""
    t0 = time.perf_counter()
    try:
        mesh = previous.mesh.with_handles(problem.rest)
    except ContourError as exc:
        raise UserError(str(exc)) from None
    try:
        solver = previous.solver.with_handles(mesh, problem.angles)
    except ValueError as exc:  # angles that do not fit (HandleConflict, ...)
        raise UserError(str(exc)) from None
    times = dict(previous.times, handles=time.perf_counter() - t0)
    out = Prepared(problem, solver, "triangle", mesh.handles, mesh, times)
    _keep_fill(previous, out)
    return out


def _prepare_deform(problem: DeformProblem) -> Prepared:
    times: dict[str, float] = {}
    h, w = problem.image.shape[:2]
    t0 = time.perf_counter()
    mesh = build_mesh(problem.contour, problem.rest, problem.max_area, (w, h), problem.holes,
                      problem.expansion)
    times["triangulation"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sal = mesh_saliency(problem.image, mesh, problem.saliency_enabled)
    times["saliency"] = time.perf_counter() - t0
    return _deform_solver(problem, mesh, sal, times)


def _deform_solver(problem: DeformProblem, mesh: TriMesh, saliency: np.ndarray,
                   times: dict[str, float]) -> Prepared:
    """The precomputed solver of ``problem`` on an already built mesh and saliency."""
    try:
        solver = DeformSolver(mesh, saliency, problem.method, problem.lambda_s,
                              problem.lambda_r, problem.eta, problem.angles)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    times["precompute"] = solver.precompute_time
    return Prepared(problem, solver, "triangle", mesh.handles, mesh, times)


def prepare_methods(problem: SceneProblem, methods) -> Iterator[Prepared]:
    """``problem`` prepared under each of ``methods`` in turn, each object meshed and its
    saliency computed once (the compare view's and ``ebd compare``'s shared mesh)."""
    first = prepare(problem.with_method(methods[0]))
    yield first
    for method in methods[1:]:
        parts = [_deform_solver(dataclasses.replace(p.problem, method=method), p.mesh,
                                p.solver.saliency, dict(p.times)) for p in first.objects]
        yield _joined_scene(problem.with_method(method), parts)


def _prepare_resize(problem: ResizeProblem) -> Prepared:
    h, w = problem.image.shape[:2]
    check_grid_parameters(w, h, problem)
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    lam = image_saliency(problem.image, problem.protect)
    times["saliency"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        solver = build_resize_solver(lam, problem.cell, problem.method, problem.gamma,
                                     problem.beta, protect=problem.protect, keep=problem.keep,
                                     amount=problem.amount)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    times["precompute"] = time.perf_counter() - t0
    return Prepared(problem, solver, "quad", np.zeros(0, dtype=np.int64), None, times)


def check_grid_parameters(width: int, height: int, problem: ResizeProblem) -> None:
    """Refuse grid parameters the solver cannot use, naming them (before any allocation:
    the grid's size is counted, not built)."""
    if problem.method not in GRID_METHODS:
        raise UserError(f"unknown method {problem.method!r} "
                        f"(choose from {', '.join(GRID_METHODS)})")
    if not problem.cell > 0:
        raise UserError("the cell size must be positive")
    try:
        check_grid(width, height, problem.cell)
    except GridError as exc:
        raise UserError(str(exc)) from None
    if not 1.0 <= problem.gamma <= MAX_GAMMA:
        raise UserError(f"gamma must be from 1 to {MAX_GAMMA:g} (got {problem.gamma:g})")
    if not 0.0 <= problem.beta <= MAX_BETA:
        raise UserError(f"beta must be from 0 to {MAX_BETA:g} (got {problem.beta:g})")
    check_masks((width, height), problem)


def check_masks(size: tuple[int, int], problem: ResizeProblem) -> None:
    """Refuse masks of another size than the image's, weights outside [0, 1], an amount
    outside [0, 1], and what a method cannot do: the amount and keep-size regions are
    ``ebd``'s (and the amount ``ebd-global``'s and ``uniform``'s)."""
    if not 0.0 <= problem.amount <= 1.0:  # NaN fails too
        raise UserError(f"the amount must be from 0 to 1 (got {problem.amount:g})")
    for name, mask in (("protect", problem.protect), ("keep-size", problem.keep)):
        if mask is None:
            continue
        if mask.shape != (size[1], size[0]):
            raise UserError(f"the {name} mask is {mask.shape[1]}x{mask.shape[0]}, "
                            f"the image {size[0]}x{size[1]}: they must match")
        if not np.all((mask >= 0.0) & (mask <= 1.0)):
            raise UserError(f"the {name} mask's weights must be from 0 to 1")
    if problem.keep is not None and problem.keep.any() and problem.method != "ebd":
        raise UserError(f"keep-size regions need the ebd method (not {problem.method})")
    if problem.amount != 1.0 and problem.method not in ("ebd", "ebd-global", "uniform"):
        raise UserError(f"the amount applies to ebd and ebd-global (not {problem.method})")


def build_mesh(contour, rest, max_area: float, image_size: tuple[int, int], holes=(),
               expansion: float = 0.0) -> TriMesh:
    """Triangulate a contour less its ``holes`` inside a ``image_size`` image, grown by
    ``expansion`` px (:func:`ebd.outline.expand`, clipped to the image), and attach its
    handles, refusing bad geometry with a :class:`UserError`."""
    w, h = image_size
    pts = np.asarray(contour, dtype=np.float64).reshape(-1, 2)
    outside = (pts < 0).any(1) | (pts[:, 0] > w) | (pts[:, 1] > h)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise UserError(f"contour point {k + 1} ({pts[k, 0]:g}, {pts[k, 1]:g}) lies outside the "
                        f"{w}x{h} image; refusing (move it inside)")
    try:
        poly = validate_contour(pts)
        if not len(holes) and not expansion:
            check_factorisable(poly, max_area)
            return triangulate(pts, rest, max_area)
        shape = expand(Outline(poly, validate_holes(holes, poly)), expansion, (w, h))
        check_factorisable(shape.contour, max_area, shape.holes)
        return triangulate(shape.contour, rest, max_area, holes=shape.holes)
    except ContourError as exc:
        raise UserError(str(exc)) from None


def check_factorisable(contour: np.ndarray, max_area: float, holes=()) -> None:
    """Refuse a mesh whose deformation needs more memory than the machine has free
    (estimated from the contour, holes and density, before anything is made)."""
    if not (np.isfinite(max_area) and max_area > 0):
        return  # triangulate names the bad density
    vertices = estimate_vertices(contour, max_area, holes=tuple(holes))
    if vertices > MAX_STEINER_POINTS:
        return  # triangulate refuses it with the cap
    need, free = vertices * DEFORM_BYTES_PER_VERTEX, available_memory()
    if free is not None and need > free:
        raise UserError(f"the mesh would have about {vertices:.3g} vertices, which need about "
                        f"{need / 1e9:.1f} GB to factor and solve; this machine has "
                        f"{free / 1e9:.1f} GB free: choose a larger maximum area")


def crop_box(contour: np.ndarray, size: tuple[int, int], margin: int
             ) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the pixels of a ``size`` = (W, H) image within ``margin`` px of a
    contour's bounding box."""
    w, h = size
    lo = np.floor(contour.min(axis=0)).astype(int) - margin
    hi = np.ceil(contour.max(axis=0)).astype(int) + margin
    return max(int(lo[0]), 0), max(int(lo[1]), 0), min(int(hi[0]), w), min(int(hi[1]), h)


def mesh_saliency(image: np.ndarray, mesh: TriMesh, enabled: bool = True) -> np.ndarray:
    """Per-triangle lambda: the mean over the triangle of the gradient magnitude
    normalised over the shape's region.

    Computed on the contour's bounding box and the filter's margin, which gives the
    whole image's values there (the normalisation is over the region anyway; over
    that box for a sliver that holds no pixel centre).
    """
    if not enabled:
        return np.zeros(len(mesh.triangles))
    h, w = image.shape[:2]
    x0, y0, x1, y1 = crop_box(mesh.contour, (w, h), FILTER_MARGIN)
    region = region_mask(mesh.contour, mesh.holes, (w, h))[y0:y1, x0:x1]
    lam = saliency_map(image[y0:y1, x0:x1], region if region.any() else None)
    return triangle_means(lam, mesh.points - (x0, y0), mesh.triangles)


def image_saliency(rgba: np.ndarray, protect: np.ndarray | None = None) -> np.ndarray:
    """Per-pixel lambda of an image (float32), raised towards 1 by the ``protect`` weights
    (``lam + w (1 - lam)``: 1 where fully protected)."""
    lam = saliency_map(rgba)
    if protect is not None:
        lam += np.asarray(protect, np.float32) * (np.float32(1.0) - lam)
    return lam


def inpaint_vacated(image: np.ndarray, regions: list[Outline], fill: str = defaults.FILL
                    ) -> np.ndarray:
    """The image with the objects' original regions filled in (:func:`inpaint_patch`), as
    transparent as the image around them (:func:`transparent_vacated`)."""
    return transparent_vacated(image, regions, inpaint_patch(image, regions, fill)
                               ).applied_to(image)


def transparent_vacated(image: np.ndarray, regions: list[Outline], patch: Patch) -> Patch:
    """``patch``, a fill of the objects' vacated ``regions``, with the vacated pixels' alpha
    taken from the nearest pixel of the image outside them: a cut-out's vacated area stays
    transparent, an opaque picture's opaque, and only the colours come from the fill."""
    if image.ndim < 3 or image.shape[2] < 4:
        return patch  # no alpha: nothing to keep
    h, w = image.shape[:2]
    (px, py), (ph, pw) = patch.origin, patch.pixels.shape[:2]
    x0, y0 = max(px - 2, 0), max(py - 2, 0)
    x1, y1 = min(px + pw + 2, w), min(py + ph + 2, h)
    (bx0, by0, bx1, by1), grown = _region(regions, (w, h), 0)  # what the fill replaced
    mask = np.zeros((y1 - y0, x1 - x0), bool)
    ox0, oy0, ox1, oy1 = max(bx0, x0), max(by0, y0), min(bx1, x1), min(by1, y1)
    mask[oy0 - y0:oy1 - y0, ox0 - x0:ox1 - x0] = grown[oy0 - by0:oy1 - by0,
                                                       ox0 - bx0:ox1 - bx0] > 0
    if not mask.any() or mask.all():
        return patch
    alpha = image[y0:y1, x0:x1, 3]
    _, (iy, ix) = ndimage.distance_transform_edt(mask, return_indices=True)
    inside = mask[py - y0:py - y0 + ph, px - x0:px - x0 + pw]
    nearest = alpha[iy, ix][py - y0:py - y0 + ph, px - x0:px - x0 + pw]
    pixels = patch.pixels.copy()
    pixels[..., 3] = np.where(inside, nearest, pixels[..., 3])
    return Patch(pixels, patch.origin)


def inpaint_patch(image: np.ndarray, regions: list[Outline], fill: str = defaults.FILL
                  ) -> Patch:
    """The objects' original regions, less their holes (which show the background and
    are not vacated), filled in together by ``fill`` (one of :data:`FILLS`), as a patch
    of the image: only the regions' bounding box and the pixels the fill reads around it
    are changed or read. Each region is grown by its :func:`fill_margin` first and the
    grown area is filled whole, so no pixel of an object or of its rim is a source."""
    if fill not in FILLS:
        raise UserError(f"unknown fill {fill!r} (choose from {', '.join(FILLS)})")
    if fill == "telea":
        return _telea_patch(image, regions)
    return _exemplar_patch(image, regions, fill)


def fill_margin(region: Outline) -> int:
    """The margin (px) a vacated region is grown by: ``FILL_MARGIN_PX`` plus
    ``FILL_MARGIN_FRACTION`` of the square root of its area."""
    area = max(float(region.polygon().area), 0.0)
    return FILL_MARGIN_PX + int(np.ceil(FILL_MARGIN_FRACTION * np.sqrt(area)))


def fill_mask(regions: list[Outline], size: tuple[int, int]) -> np.ndarray:
    """The pixels (bool (H, W), of an image of ``size`` = (W, H)) that a fill of
    ``regions`` replaces and never reads: each region, less its holes, grown by its
    :func:`fill_margin`."""
    (x0, y0, x1, y1), mask = _region(regions, size, 0)
    out = np.zeros((size[1], size[0]), bool)
    out[y0:y1, x0:x1] = mask > 0
    return out


def _outline_points(regions: list[Outline]) -> np.ndarray:
    """The regions' outer contour points, together (N, 2)."""
    return np.concatenate([np.asarray(r.contour, float).reshape(-1, 2) for r in regions])


def _region(regions: list[Outline], size: tuple[int, int], margin: int
            ) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The box of the regions grown by their fill margins and ``margin`` px, and the
    area to fill in it (uint8, 255 inside the regions, less their holes, each grown by
    its :func:`fill_margin`)."""
    import cv2

    w, h = size
    grow = max(fill_margin(r) for r in regions)
    box = x0, y0, x1, y1 = crop_box(_outline_points(regions), (w, h), grow + margin)
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    for r in regions:
        own = region_mask(r.contour - (x0, y0), [g - (x0, y0) for g in r.holes],
                          (x1 - x0, y1 - y0)).astype(np.uint8) * 255
        k = 2 * fill_margin(r) + 1
        mask |= cv2.dilate(own, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    return box, mask


def _reduction(pixels: int, cap: int) -> int:
    """The smallest power of two that, as a scale's divisor, brings ``pixels`` under ``cap``."""
    scale = 1
    while pixels > cap * scale * scale:
        scale *= 2
    return scale


def _reduced_mask(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``mask`` at ``size``: a reduced pixel is to be filled if any of its pixels is, so
    none of the object's colours reaches the reduced image."""
    import cv2

    small = cv2.resize(mask, size, interpolation=cv2.INTER_AREA)
    small[small > 0] = 255
    return small


def _telea_patch(image: np.ndarray, regions: list[Outline], radius: int = INPAINT_RADIUS
                 ) -> Patch:
    """OpenCV's Telea inpainting of the region. A region of more than
    ``MAX_INPAINT_PIXELS`` is first filled at a reduced scale (the smallest power of two
    that brings it under the cap), then inpainted again at full resolution in a band of
    ``INPAINT_BAND`` px along its edge, from the image outside and the scaled fill inside."""
    import cv2

    h, w = image.shape[:2]
    (x0, y0, x1, y1), mask = _region(regions, (w, h), radius + 2)
    rgb = image[y0:y1, x0:x1, :3].copy()  # C-contiguous, and never the caller's
    scale = _reduction(int(np.count_nonzero(mask)), MAX_INPAINT_PIXELS)
    if scale > 1:
        size = (max(1, rgb.shape[1] // scale), max(1, rgb.shape[0] // scale))
        small = cv2.inpaint(cv2.resize(rgb, size, interpolation=cv2.INTER_AREA),
                            _reduced_mask(mask, size), radius, cv2.INPAINT_TELEA)
        fill = cv2.resize(small, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)
        cv2.copyTo(fill, mask, rgb)
        core = cv2.erode(mask, np.ones((2 * INPAINT_BAND + 1,) * 2, np.uint8))
        mask = cv2.subtract(mask, core)
    pixels = image[y0:y1, x0:x1].copy()
    pixels[..., :3] = cv2.inpaint(rgb, mask, radius, cv2.INPAINT_TELEA)
    return Patch(pixels, (x0, y0))


def _exemplar_patch(image: np.ndarray, regions: list[Outline], fill: str) -> Patch:
    """xphoto's shift-map or FSR (fast) fill of the region, from the image around it (the
    box grown by ``FILL_CONTEXT`` px or half its larger side). A box of more than
    ``MAX_FILL_PIXELS`` is filled at a reduced scale (a power of two) and enlarged.
    Pixels shift-map leaves unset (it can copy from outside the box: Lab (0, 0, 0), no
    colour of an 8-bit image) are filled by Telea's method."""
    import cv2

    pts = _outline_points(regions)
    side = float((pts.max(axis=0) - pts.min(axis=0)).max())
    h, w = image.shape[:2]
    (x0, y0, x1, y1), mask = _region(regions, (w, h), max(FILL_CONTEXT, int(side / 2)))
    if not mask.any():  # no pixel centre inside (xphoto crashes on an empty area)
        return Patch(image[y0:y1, x0:x1].copy(), (x0, y0))
    rgb = image[y0:y1, x0:x1, :3].copy()  # C-contiguous, and never the caller's
    scale = _reduction(rgb.shape[0] * rgb.shape[1], MAX_FILL_PIXELS)
    work, work_mask = rgb, mask
    if scale > 1:
        size = (max(1, rgb.shape[1] // scale), max(1, rgb.shape[0] // scale))
        work = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        work_mask = _reduced_mask(mask, size)
    known = cv2.bitwise_not(work_mask)  # xphoto's masks mark the pixels to keep
    if fill == "shiftmap":  # it compares colours as Lab
        lab = cv2.cvtColor(work, cv2.COLOR_RGB2Lab)
        out = np.zeros_like(lab)
        cv2.xphoto.inpaint(lab, known, out, cv2.xphoto.INPAINT_SHIFTMAP)
        unset = ((out == 0).all(axis=2) & (work_mask > 0)).astype(np.uint8) * 255
        filled = cv2.cvtColor(out, cv2.COLOR_Lab2RGB)
        if unset.any():
            filled = cv2.inpaint(filled, unset, INPAINT_RADIUS, cv2.INPAINT_TELEA)
    else:  # FSR takes OpenCV's BGR order (given RGB, its blocks turn green)
        bgr = np.ascontiguousarray(work[..., ::-1])
        out = np.zeros_like(bgr)
        cv2.xphoto.inpaint(bgr, known, out, cv2.xphoto.INPAINT_FSR_FAST)
        filled = np.ascontiguousarray(out[..., ::-1])
    if scale > 1:
        filled = cv2.resize(filled, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_LINEAR)
    cv2.copyTo(filled, mask, rgb)
    # the patch is the region's own box: the image around it was only read
    bx0, by0, bx1, by1 = crop_box(pts, (w, h), max(fill_margin(r) for r in regions) + 1)
    pixels = image[by0:by1, bx0:bx1].copy()
    pixels[..., :3] = rgb[by0 - y0:by1 - y0, bx0 - x0:bx1 - x0]
    return Patch(pixels, (bx0, by0))
