"""The one ``prepare()``: saliency, mesh, per-element weights and the solver of a problem,
reusing what an earlier preparation holds.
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

from ebd.errors import UserError
from ebd.model.fill import crop_box, inpaint_patch, transparent_vacated
from ebd.model.outline import Outline, expand, polygon_mask, region_mask
from ebd.model.problems import DeformProblem, ResizeProblem, SceneProblem
from ebd.render.platform import available_memory
from ebd.render.renderer import Patch
from ebd.solver.animation import solve_posed
from ebd.solver.deform import DeformSolver, HandleConflict
from ebd.solver.depth import scene_draw_order
from ebd.solver.grid import GridError, check_grid
from ebd.solver.limits import (
    DEFORM_BYTES_PER_VERTEX,
    MAX_BETA,
    MAX_GAMMA,
    MAX_STEINER_POINTS,
)
from ebd.solver.linear import SingularSystemError
from ebd.solver.protocol import Solver, SolveResult
from ebd.solver.resize import METHODS as GRID_METHODS
from ebd.solver.resize import build_resize_solver
from ebd.solver.saliency import FILTER_MARGIN, saliency_map, triangle_means
from ebd.solver.scene import SceneSolver
from ebd.solver.trimesh import (
    ContourError,
    TriMesh,
    boundary_edges,
    estimate_vertices,
    outline_crosses,
    triangulate,
    validate_contour,
    validate_holes,
)


def overlap_words(objects: list[int], several: bool) -> str:
    """The words "the shape overlaps itself", naming the ``objects`` (their numbers from
    0, as :meth:`Prepared.overlapping` gives them) where the document has ``several``."""
    if not several:
        return "the shape overlaps itself"
    return (f"the shape overlaps itself (object{'s' * (len(objects) > 1)} "
            f"{', '.join(str(i + 1) for i in objects)})")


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

    def solve(self, request, angles: np.ndarray | None = None, **options) -> SolveResult:
        """The solver's solve of ``request`` (its ``options`` passed on), its handles turned
        by ``angles`` where given (a frame of keys that turn pins); a request it cannot
        solve (handles that pull one vertex apart) is a UserError."""
        try:
            return solve_posed(self.solver, request, angles, **options)
        except HandleConflict as exc:
            raise self.refusal(exc) from None
        except SingularSystemError as exc:
            raise UserError(str(exc)) from None

    def check_request(self, request) -> None:
        """A UserError where :meth:`solve` would refuse ``request`` for its handle targets,
        found before any solve."""
        if self.kind == "triangle":
            try:
                self.solver.check_targets(request)
            except HandleConflict as exc:
                raise self.refusal(exc) from None

    def refusal(self, exc: HandleConflict) -> UserError:
        """The UserError of a conflict, naming its object by its number in the document;
        where it is between a handle and a point of a bone (the bone's points come after
        the object's handles), it says so."""
        parts = self.objects
        if exc.part is None and len(parts) != 1:
            return UserError(str(exc))  # not of one of the objects
        index = exc.part or 0
        text = exc.local
        if exc.pair is not None and index < len(parts):
            problem = parts[index].problem
            own = len(problem.rest) - len(problem.inner)
            a, b = sorted(exc.pair)
            if a < own <= b:
                names = problem.inner_bones
                bone = f'bone "{names[b - own]}"' if b - own < len(names) else "a bone"
                text = (f"handle {a + 1} lies on {bone} (nearer one of its points than any "
                        "other mesh vertex), and the two pull it to different places: move "
                        "the handle off the bone, or delete it")
        named = "" if exc.part is None else f"object {self.object_number(index) + 1}: "
        return UserError(named + text)

    def object_number(self, index: int) -> int:
        """The number (from 0) in its document of the object ``index`` of :attr:`objects`."""
        numbers = getattr(self.problem, "numbers", ())
        return numbers[index] if index < len(numbers) else index

    @property
    def objects(self) -> tuple["Prepared", ...]:
        """The prepared objects: a scene's parts, or this deformation alone."""
        return self.parts or ((self,) if self.mesh is not None else ())

    @cached_property
    def outlines(self) -> list[np.ndarray]:
        """Each object's outline edges (:func:`ebd.solver.trimesh.boundary_edges`), in the
        joined mesh's vertex numbers (the objects' vertices in object order)."""
        out, offset = [], 0
        for part in self.objects:
            out.append(boundary_edges(part.mesh.triangles) + offset)
            offset += len(part.mesh.points)
        return out

    def overlapping(self, vertices: np.ndarray) -> list[int]:
        """The objects (their numbers in the document, from 0) drawn partly over themselves
        at the joined ``vertices``: their outlines cross (without a flipped triangle, a map
        is otherwise one-to-one). Objects over one another are not counted: their depths
        order them."""
        return [self.object_number(i) for i, edges in enumerate(self.outlines)
                if outline_crosses(vertices, edges)]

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

    @cached_property
    def drawn_saliency(self) -> np.ndarray:
        """The triangles' (or cells') saliency in :attr:`draw_order`."""
        order = self.draw_order
        return self.solver.saliency if order is None else self.solver.saliency[order]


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
        try:
            parts.append(match if match is not None and _same_handles(match.problem, obj)
                         else prepare(obj, match))
        except UserError as exc:  # named by its object, where the scene has several
            if len(scene.objects) == 1:
                raise
            number = scene.numbers[i] if i < len(scene.numbers) else i
            raise UserError(f"object {number + 1}: {exc}") from None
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
            and np.array_equal(a.contour, b.contour) and np.array_equal(a.inner, b.inner)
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
                      problem.expansion, problem.inner)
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
               expansion: float = 0.0, inner=()) -> TriMesh:
    """Triangulate a contour less its ``holes`` inside a ``image_size`` image, grown by
    ``expansion`` px (:func:`ebd.outline.expand`, clipped to the image), through the
    points ``inner`` (along the bones), and attach its handles, refusing bad geometry
    with a :class:`UserError`."""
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
            return triangulate(pts, rest, max_area, inner=inner)
        shape = expand(Outline(poly, validate_holes(holes, poly)), expansion, (w, h))
        check_factorisable(shape.contour, max_area, shape.holes)
        return triangulate(shape.contour, rest, max_area, holes=shape.holes, inner=inner)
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
