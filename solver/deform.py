"""Image-sensitive shape deformation on a triangle mesh (Section 4 of the paper).

Methods:

* ``ebd`` (the default): the paper's energy made well posed. The allowed sets of
  Section 4.1 are chosen by each triangle's saliency rank within the shape, and a
  rigidity term ``mu ||J - R||^2`` (``R`` the nearest rotation) is added, so that
  the minimiser is isolated and detailed parts stay the most rigid
  (docs/deformation.md gives the reasons and the measurements).
* ``ebd-paper``: the paper's exact energy (Section 4.1), local-global from LSCM.
* ``arap``: rigid sets everywhere, iterated to convergence.
* ``arap-imh05``: LSCM, then one rigid local-global iteration [IMH05].
* ``lscm``: as-similar-as-possible, the initialisation.
* ``mls``: rigid moving least squares [SMW06] evaluated at the vertices.

A handle may carry an angle (Puppet Warp's fixed pin rotation): the triangles around its
vertex then turn by it, rigidly (:meth:`DeformSolver.with_angles`). ``lscm`` and ``mls``
have no local step and ignore angles (:attr:`DeformSolver.honours_angles`).
"""
from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from . import defaults
from .conformal_start import ConformalStart, coarse_mesh, distinct
from .deform_local import AllowedSets, entry_hessians, project_entries, saliency_ranks
from .fold_free import (
    PART_UNTANGLE_WORK,
    UNTANGLE_WORK,
    FoldFreeProblem,
    biharmonic_extension,
    biharmonic_matrix,
    continue_from_rest,
    refine,
    swirl,
    untangle,
)
from .limits import MAX_SCHUR_ENTRIES
from .linear import Factor, ReducedSystem, RefixedSystem, schur_size
from .local_global import StopCriterion, extrapolate, iterate
from .mls import mls_rigid
from .pin_angles import check_angles, screen_angle, screen_rotate
from .protocol import History, SolveResult
from .trimesh import TriMesh, flipped_triangles, gradient_operators, triangle_areas

METHODS = ("ebd", "ebd-paper", "arap", "arap-imh05", "lscm", "mls")
#: Other names of the methods: ``ebd-fold-free`` (the fold-free stage's name while it was a
#: method of its own) is ``ebd``.
ALIASES = {"ebd-fold-free": "ebd"}
#: Every name a deformation method may be given by (the command line, project files).
METHOD_NAMES = METHODS + tuple(ALIASES)

#: Where pins turn, the whole mesh's untangling from the folding map gets this many
#: iterations before the swirled start is tried; where that gives nothing, it runs again
#: from the folding map with its whole budget (repeating these first iterations).
TURNED_UNTANGLE_WORK = 100
#: Weight ``mu`` of the rigidity term that ``ebd`` adds to the paper's energy.
EBD_RIGIDITY = 0.1
#: A settled solve's largest last move, in mean rest edge lengths, and its last energy
#: decrease as a share of the whole (see :meth:`DeformSolver.default_stop`).
SETTLED_MOVE = 2e-3
SETTLED_DECREASE = 1e-7
#: The methods whose definition starts from the exact LSCM of the mesh (the others are
#: solved to their isolated minimum, and start from a coarse mesh's LSCM).
EXACT_START_METHODS = ("lscm", "arap-imh05", "ebd-paper")
#: The methods with a local step, which honour handle angles.
ANGLE_METHODS = ("ebd", "ebd-paper", "arap", "arap-imh05")
#: Handles on one vertex are merged where they move it to places at most this far
#: apart (px); farther apart, they are refused (:class:`HandleConflict`).
MERGE_TOLERANCE = 1e-6


class HandleConflict(ValueError):
    """Handles that hold one mesh vertex but ask different things of it: ``local`` names
    them by number (from 1), ``pair`` by index (from 0), in the object ``part`` of a scene
    (None: the solver's own handles), which the message names first."""

    def __init__(self, local: str, pair: tuple[int, int] | None = None,
                 part: int | None = None):
        super().__init__(local if part is None else f"object {part + 1}: {local}")
        self.local, self.pair, self.part = local, pair, part

    def __reduce__(self):  # from a frame worker's process, whole
        return type(self), (self.local, self.pair, self.part)


#: The methods whose settled map is made fold-free where it folds (solver.fold_free).
FOLD_FREE_METHODS = ("ebd",)
#: The rings of vertices around the folded triangles that the fold-free stage moves, the
#: next where the fewer cannot untangle; past the last, the whole mesh.
UNFOLD_RINGS = (8, 32)


def nearest_turn(degrees: float) -> float:
    """``degrees`` less the whole turns that bring it into [-180, 180], its sign kept at
    half turns (540 is 180, -540 is -180)."""
    turns = np.sign(degrees) * np.ceil(abs(degrees) / 360.0 - 0.5)
    return float(degrees - 360.0 * turns)


class DeformSolver:
    """Precomputed deformation problem for one mesh, saliency and method.

    Everything that depends on the mesh alone (the operators, the allowed sets, the
    factored cotangent system and the LSCM start's system) is built once;
    :meth:`with_handles` gives the solver of another handle set on the same mesh
    through small Schur complements (:class:`ebd.solver.linear.RefixedSystem`), and
    :meth:`solve` takes new handle targets (a drag event) and changes only right-hand
    sides.
    """

    def __init__(self, mesh: TriMesh, saliency: np.ndarray | None = None, method: str = "ebd",
                 lambda_s: float = defaults.LAMBDA_S, lambda_r: float = defaults.LAMBDA_R,
                 eta: float = defaults.ETA, angles: np.ndarray | None = None):
        method = ALIASES.get(method, method)
        if method not in METHODS:
            raise ValueError(f"unknown deformation method {method!r} "
                             f"(choose from {', '.join(METHODS)})")
        if not 0 < lambda_s < lambda_r <= 1:
            raise ValueError("need 0 < lambda_s < lambda_r <= 1")
        if not eta > 0:
            raise ValueError("eta must be positive")
        t0 = time.perf_counter()
        self.method = method
        #: Whether handle angles steer the solve (methods with a local step).
        self.honours_angles = method in ANGLE_METHODS
        self.rest, self.triangles = mesh.points, mesh.triangles
        self.lambda_s, self.lambda_r, self.eta = float(lambda_s), float(lambda_r), float(eta)
        n_t = len(mesh.triangles)
        sal = np.zeros(n_t) if saliency is None else np.clip(np.asarray(saliency, float), 0, 1)
        if sal.shape != (n_t,):
            raise ValueError("one saliency value per triangle is required")
        self.saliency = sal
        self.area = mesh.areas()
        # the sets each method uses: rigid is lambda >= lambda_r everywhere; ebd ranks
        # the saliency within the shape and adds a rigidity term
        ranks = saliency_ranks(sal, self.area)
        self.set_lambda = {"ebd": ranks, "ebd-paper": sal}.get(method, np.ones(n_t))
        self.rigidity = EBD_RIGIDITY if method == "ebd" else 0.0
        #: Whether a converged map that folds is made fold-free (solver.fold_free).
        self.unfolds = method in FOLD_FREE_METHODS
        self.Dx, self.Dy = gradient_operators(mesh.points, mesh.triangles)
        self._D = sp.vstack([self.Dx, self.Dy]).tocsr()
        self._DT_A = (self._D.T @ sp.diags(np.concatenate([self.area, self.area]))).tocsr()
        self.L = (self._DT_A @ self._D).tocsr()
        edges = np.linalg.norm(mesh.points[mesh.triangles] -
                               mesh.points[np.roll(mesh.triangles, 1, axis=1)], axis=2)
        self.edge_length = float(edges.mean())
        # the vertices' neighbours (N, N) in the mesh, for the one-rings of angled handles
        incidence = sp.csr_matrix(
            (np.ones(3 * n_t), (mesh.triangles.ravel(), np.repeat(np.arange(n_t), 3))),
            shape=(len(mesh.points), n_t))
        self._neighbours = (incidence @ incidence.T).tocsr()
        self._sets = AllowedSets.from_saliency(self.set_lambda, self.lambda_s, self.lambda_r,
                                               self.eta)
        self._base: ReducedSystem | None = None
        self._start: ConformalStart | None = None
        if method != "mls":
            # the handles eliminated, or (with none) one vertex, so that it is definite
            held = distinct(mesh.handles) if len(mesh.handles) else np.zeros(1, dtype=np.int64)
            self._base = ReducedSystem(self.L, held)
            exact = method in EXACT_START_METHODS
            self._start = ConformalStart(mesh, None if exact else coarse_mesh(mesh))
        self.system: ReducedSystem | RefixedSystem | None = None
        self._attach(mesh)
        self._set_angles(angles)
        #: Whether this solver was factored for its own handles and angles, as the command
        #: line's is (not derived by :meth:`with_handles` or :meth:`with_angles`).
        self.from_state = True
        self._twin: DeformSolver | None = None  # see state_solver
        self.precompute_time = time.perf_counter() - t0

    def with_handles(self, mesh: TriMesh, angles: np.ndarray | None = None) -> DeformSolver:
        """This solver for ``mesh``, the same mesh with another handle set
        (:meth:`ebd.solver.trimesh.TriMesh.with_handles`) and its handles' ``angles``: no
        factorisation, a Schur complement of the handles added and removed since this
        solver's first set."""
        if mesh.points is not self.rest and not np.array_equal(mesh.points, self.rest):
            raise ValueError("with_handles needs the same mesh")
        t0 = time.perf_counter()
        out = copy.copy(self)
        out.from_state, out._twin = False, None
        out._attach(mesh)
        out._set_angles(angles)
        out.precompute_time = time.perf_counter() - t0
        return out

    def with_angles(self, angles: np.ndarray | None) -> DeformSolver:
        """This solver with other handle ``angles`` (:meth:`_set_angles`): new angles for
        the same angled handles change only the fixed values, and keep the system (and
        :attr:`from_state`: the factors are those a solver built for the new angles has);
        angling or freeing a handle changes the system by a small Schur complement, as a
        handle does."""
        t0 = time.perf_counter()
        out = copy.copy(self)
        out._twin = None
        out._set_angles(angles)
        out.from_state = self.from_state and out.system is self.system
        out.precompute_time = time.perf_counter() - t0
        return out

    def state_solver(self) -> DeformSolver:
        """The solver the command line builds for this one's state (mesh, saliency, method,
        parameters, handles and angles): this one where it was built so (:attr:`from_state`),
        else one factored afresh, kept for the next solves. A derived solver's solves
        equal the state's only up to rounding (its Schur complements), which a settled
        solve can turn into 1e-4 px and the fold-free stage into pixels."""
        if self.from_state:
            return self
        if self._twin is None:
            self._twin = DeformSolver(self.mesh, self.saliency, self.method, self.lambda_s,
                                      self.lambda_r, self.eta, self.angles)
        return self._twin

    def _attach(self, mesh: TriMesh) -> None:
        """Set up the handle-dependent parts for ``mesh``'s handles (the system follows
        in :meth:`_set_angles`)."""
        self.mesh = mesh
        #: Each handle's vertex (H,); handles close together may share one.
        self.handles = np.asarray(mesh.handles, dtype=np.int64)
        #: The distinct vertices the handles hold (V,), in the order of their first handles.
        self.handle_vertices = distinct(self.handles)
        # a handle moves its vertex by its own displacement (its rest point is near it)
        self._offset = self.rest[self.handles] - mesh.handle_points
        slot = np.argsort(self.handle_vertices)
        slot = slot[np.searchsorted(self.handle_vertices[slot], self.handles)]
        self._slot = slot
        count = np.bincount(slot, minlength=len(self.handle_vertices))
        # the handles that share a vertex, each group in handle order
        self._shared = [np.flatnonzero(slot == v) for v in np.flatnonzero(count > 1)]
        # the mean over each held vertex's handles (V, H), or None where none share one
        self._merge = None if not self._shared else sp.csr_matrix(
            (1.0 / count[slot], (slot, np.arange(len(self.handles)))),
            shape=(len(self.handle_vertices), len(self.handles)))
        self._handles_lscm = (self._start.with_vertices(self.handle_vertices)
                              if self._start is not None and len(self.handle_vertices) >= 2
                              else None)

    def merged(self, values: np.ndarray) -> np.ndarray:
        """Per-handle ``values`` (H,) or (H, k) as per held vertex (:attr:`handle_vertices`):
        the mean of the handles on each."""
        values = np.asarray(values, dtype=np.float64)
        return values if self._merge is None else self._merge @ values

    def check_targets(self, targets) -> None:
        """A :class:`HandleConflict` where handles on one vertex move it to different
        places for handle ``targets`` (H, 2); handles that move it alike are merged."""
        if self._shared:
            self._check_shared(self.vertex_targets(targets), "pull it to different places")

    def _check_shared(self, values: np.ndarray, what: str) -> None:
        """A :class:`HandleConflict` naming the first two handles on one vertex whose
        ``values`` (H,) or (H, 2) differ by more than ``MERGE_TOLERANCE`` (NaN: none given,
        which agrees with any)."""
        values = values.reshape(len(self.handles), -1)
        for group in self._shared:
            given = group[~np.isnan(values[group]).any(axis=1)]
            apart = np.abs(values[given] - values[given[:1]]).max(axis=1, initial=0.0)
            if len(given) and apart.max() > MERGE_TOLERANCE:
                a, b = int(given[0]), int(given[np.argmax(apart > MERGE_TOLERANCE)])
                raise HandleConflict(f"handles {a + 1} and {b + 1} hold one mesh vertex but "
                                     f"{what}: move them apart, make them agree, or make the "
                                     "mesh finer", (a, b))

    def _set_angles(self, angles: np.ndarray | None) -> None:
        """Turn the one-ring of every angled handle rigidly by its angle, and set up the
        system with those vertices fixed.

        ``angles`` (H,) are degrees counter-clockwise on screen, one per handle, NaN (or
        None for all) for a handle without one. The neighbours of an angled handle's
        vertex are held at ``target + R (rest - rest_handle)``, so the triangles around it
        are turned by exactly ``R``: the limit of an infinite weight on a rotation target
        for them, which needs no new factorisation (they are fixed as handles are, through
        :class:`ebd.solver.linear.RefixedSystem`); a target of finite weight in the local
        step left the one-ring 10 to 35 degrees short of 90 (docs/deformation.md). A
        neighbour of several angled handles takes the mean of their places for it; a
        neighbour that is itself a handle follows its own target. Methods without a local
        step (``lscm``, ``mls``) keep the angles but do not use them. Handles on one vertex
        turn it by the angle those of them with one give (a HandleConflict where they
        differ).
        """
        self.angles = check_angles(angles, len(self.handles))
        if self._shared:
            self._check_shared(self.angles, "turn it by different angles")
        given = ~np.isnan(self.angles)
        vertex_angles = np.full(len(self.handle_vertices), np.nan)
        vertex_angles[self._slot[given]] = self.angles[given]
        #: Each held vertex's angle (V,), NaN where it has none.
        self.vertex_angles = vertex_angles
        # ring_handle below: the angled held vertex (an index into handle_vertices)
        angled = np.flatnonzero(~np.isnan(vertex_angles))
        if not self.honours_angles:
            angled = angled[:0]
        ring_handle, ring_vertex = self._neighbours[self.handle_vertices[angled]].nonzero()
        keep = ~np.isin(ring_vertex, self.handle_vertices)
        ring_handle, ring_vertex = angled[ring_handle[keep]], ring_vertex[keep]
        #: The angled handles' neighbours held with them (E,), after the handles.
        self.ring_vertices, slot = np.unique(ring_vertex, return_inverse=True)
        share = 1.0 / np.bincount(slot, minlength=len(self.ring_vertices))[slot]
        # a neighbour's place: the mean of its handles' vertex targets plus turned offsets
        self._ring_mix = sp.csr_matrix(
            (share, (slot, ring_handle)),
            shape=(len(self.ring_vertices), len(self.handle_vertices)))
        turned = screen_rotate(
            self.rest[ring_vertex] - self.rest[self.handle_vertices[ring_handle]],
            vertex_angles[ring_handle])
        self._ring_offset = np.stack(
            [np.bincount(slot, share * turned[:, i], len(self.ring_vertices))
             for i in (0, 1)], axis=1)
        self.fixed = np.concatenate([self.handle_vertices, self.ring_vertices])
        # the exact LSCM start holds the turned neighbours too (the coarse one does not:
        # many points in one coarse triangle would pull its few vertices every way)
        self._lscm, self._lscm_fixed = self._handles_lscm, self.handle_vertices
        if len(self.ring_vertices) and self._start.coarse is None:
            self._lscm_fixed = self.fixed
            self._lscm = self._start.with_vertices(self.fixed)
        if self.system is not None and np.array_equal(self.system.fixed, self.fixed):
            return  # new angles of the same handles: the same system
        self.system = None
        if len(self.handles) and self._base is not None:
            if schur_size(self._base, self.fixed) * len(self.rest) > MAX_SCHUR_ENTRIES:
                self._base = ReducedSystem(self.L, self.fixed)  # factored afresh
            if np.array_equal(self._base.fixed, self.fixed):
                self.system = self._base
            else:
                self.system = RefixedSystem(self._base, self.fixed)
            self._DT_A_free = self._DT_A[self.system.free]

    def fixed_values(self, targets: np.ndarray) -> np.ndarray:
        """Where the fixed vertices (:attr:`fixed`: the held vertices, then the angled
        handles' neighbours) go for the handles' vertex ``targets`` (:meth:`vertex_targets`)."""
        held = self.merged(targets)
        if not len(self.ring_vertices):
            return held
        return np.concatenate([held, self._ring_mix @ held + self._ring_offset])

    def ring_means(self, values: np.ndarray) -> np.ndarray:
        """For per-handle ``values`` (H,) or (H, k), each of :attr:`ring_vertices`' mean of
        its angled held vertices' values (:meth:`merged`)."""
        return self._ring_mix @ self.merged(values)

    def vertex_targets(self, targets: np.ndarray) -> np.ndarray:
        """Where the handles' vertices go for handle ``targets`` (H, 2)."""
        return np.asarray(targets, dtype=np.float64).reshape(-1, 2) + self._offset

    # --- pieces ---------------------------------------------------------------
    def local(self, f: np.ndarray) -> tuple[tuple[np.ndarray, ...], float]:
        """Local step at vertices ``f``: the global step's per-triangle targets as entries
        ``(a, b, c, d)`` of ``[[a, b], [c, d]]``, and the energy of ``f``."""
        g = self._D @ f  # rows: d f / dx of every triangle, then d f / dy
        n_t = len(self.area)
        gx, gy = g[:n_t], g[n_t:]
        entries, dist2 = project_entries(gx[:, 0], gy[:, 0], gx[:, 1], gy[:, 1], self._sets,
                                         self.rigidity)
        return entries, float(self.area @ dist2)

    def global_step(self, entries: tuple[np.ndarray, ...], targets: np.ndarray) -> np.ndarray:
        """Global step: the vertices minimising ``sum A ||J - G||^2`` for the per-triangle
        targets ``G`` given by their ``entries``, with the handles' vertices at ``targets``
        (:meth:`vertex_targets`) and the angled handles' neighbours turned with them."""
        a, b, c, d = entries
        g = np.stack([np.concatenate([a, b]), np.concatenate([c, d])], axis=1)
        held = self.fixed_values(targets)
        f = np.empty_like(self.rest)
        f[self.system.free] = self.system.solve_free(self._DT_A_free @ g
                                                     - self.system.L_fc @ held)
        f[self.fixed] = held
        return f

    def lscm(self, targets: np.ndarray) -> np.ndarray:
        """Least-squares conformal map with the handles' vertices at ``targets`` (exact,
        or from the coarse mesh: :class:`ConformalStart`); the handles' vertices are put
        at their targets. The exact one also holds the angled handles' turned neighbours.

        With one handle it is that handle's translation (its rotation, exactly, where it
        has an angle and the start is exact), with none the identity.
        """
        rest = self.rest
        if len(self.handles) == 0:
            return rest.copy()
        if self._lscm is None:  # one held vertex
            return rest + (self.merged(targets)[0] - rest[self.handle_vertices[0]])
        held = self.fixed_values(targets)[:len(self._lscm_fixed)]
        f = self._lscm(held)
        f[self._lscm_fixed] = held
        return f

    def predict(self, history: History, targets: np.ndarray) -> np.ndarray | None:
        """A warm start for ``targets`` from the last ``[(targets, vertices), ...]`` of a
        drag: the last two extrapolated along the handles' motion, else the last one
        (None without history)."""
        if not history:
            return None
        guess = extrapolate(history, targets)
        return history[-1][1] if guess is None else guess[0]

    def default_stop(self, targets: np.ndarray | None = None) -> StopCriterion:
        """Scale-independent rule, relative to the mean rest edge length (the same for
        any ``targets``).

        Well-posed energies (``ebd``, ``arap``) are solved to their minimum: moves under
        0.2% of an edge and a last decrease under 1e-7 of the whole, which measured
        within 0.06 px and 9e-7 (relative energy) of 20,000 further plain iterations.
        The paper's energy has flat valleys where no such rule can tell how far the
        minimum is: it stops at moves under 2% and a last decrease under 1e-4.
        """
        if self.method == "ebd-paper":
            return StopCriterion("relative", 2e-2, self.edge_length, 200, 1e-4)
        return StopCriterion("relative", SETTLED_MOVE, self.edge_length, 2000, SETTLED_DECREASE)

    # --- solving ----------------------------------------------------------------
    def solve(self, targets, start: np.ndarray | None = None, *,
              stop: StopCriterion | None = None, max_iterations: int | None = None,
              accelerate: bool = True, interrupt: Callable[[], bool] | None = None,
              measure_last: bool = True) -> SolveResult:
        """Deform with the handles at ``targets`` (H, 2), from ``start`` (LSCM when None):
        each handle moves its vertex by ``target - rest``.

        ``interrupt`` and ``measure_last`` are :func:`ebd.solver.local_global.iterate`'s.
        A solve capped below the settled rule's iterations (:meth:`default_stop`) is a
        preview, which never runs the fold-free stage. A settled solve of a method with
        that stage runs on the state's own solver (:meth:`state_solver`), so that the
        editor's settled picture is bitwise the command line's.
        """
        t0 = time.perf_counter()
        stop = stop or self.default_stop()
        if max_iterations is not None:
            stop = dataclasses.replace(stop, max_iterations=max_iterations)
        settling = self.unfolds and stop.max_iterations >= self.default_stop().max_iterations
        if settling and not self.from_state:
            res = self.state_solver().solve(targets, start, stop=stop, accelerate=accelerate,
                                            interrupt=interrupt, measure_last=measure_last)
            res.solve_time = time.perf_counter() - t0
            return res
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 2)
        if len(targets) != len(self.handles):
            raise ValueError(f"{len(targets)} targets for {len(self.handles)} handles")
        if not np.isfinite(targets).all():
            raise ValueError("handle targets must be finite")
        targets = self.vertex_targets(targets)
        if self._shared:
            self._check_shared(targets, "pull it to different places")
        if self.method == "mls":
            f = mls_rigid(self.rest, self.rest[self.handle_vertices], self.merged(targets))
            res = self._result(f, 0, True, [], float("nan"))
        elif self.method == "lscm" or self.system is None:
            f = self.lscm(targets) if start is None or self.method == "lscm" else start.copy()
            if len(self.handles):
                f[self.handle_vertices] = self.merged(targets)
            _, e = self.local(f)
            res = self._result(f, 0, True, [e], e)
        else:
            res = self._iterate(targets, start, stop, accelerate, interrupt, measure_last,
                                settling)
        res.solve_time = time.perf_counter() - t0
        return res

    def _iterate(self, targets, start, stop, accelerate, interrupt, measure_last,
                 settling: bool) -> SolveResult:
        """Local-global iterations with the handles at ``targets``; when ``settling``, the
        fold-free stage where the converged map folds (``settling`` is only ever True on
        the state's own solver: :meth:`solve`)."""
        if self.method == "arap-imh05":
            stop = StopCriterion("paper", 0.0, 1.0, 1)
            accelerate = False
        cold_stop = stop
        if start is not None and stop.rule == "relative" and stop.reference_energy == -np.inf:
            # measure the decrease from the LSCM start, as for a cold solve
            stop = dataclasses.replace(stop, reference_energy=self.local(self.lscm(targets))[1])
        u0 = (self.lscm(targets) if start is None else np.asarray(start, np.float64))
        free, held = self.system.free, self.fixed_values(targets)

        def vertices(u: np.ndarray) -> np.ndarray:
            f = np.empty_like(self.rest)
            f[free] = u.reshape(-1, 2)
            f[self.fixed] = held
            return f

        it = iterate(lambda u: self.local(vertices(u)),
                     lambda entries: self.global_step(entries, targets)[free].ravel(),
                     u0[free].ravel(), stop, accelerate, interrupt=interrupt,
                     measure_last=measure_last)
        res = self._result(vertices(it.u), it.iterations, it.converged, it.energies,
                           it.initial_energy, it.rejected)
        if not (settling and it.converged):
            return res
        if not res.flipped:
            res.fold_free = True
            return res
        if start is not None:
            # the fold-free stage starts from the cold first stage's map, bitwise the
            # command line's: a warm start may settle in another of its minima, and the
            # untangling can turn any difference into pixels
            return self._iterate(targets, None, cold_stop, accelerate, interrupt,
                                 measure_last, True)
        return self._unfold(res, targets, held, stop, interrupt)

    def _unfold(self, res: SolveResult, targets: np.ndarray, held: np.ndarray,
                stop: StopCriterion, interrupt: Callable[[], bool] | None) -> SolveResult:
        """A converged map that folds made fold-free (:mod:`ebd.solver.fold_free`):
        untangled from it, then refined on the method's energy with a barrier, the fixed
        vertices held. Only the free vertices within ``UNFOLD_RINGS`` rings of the folded
        triangles move, more rings where those cannot untangle, then the whole mesh (where
        pins turn, for ``TURNED_UNTANGLE_WORK`` iterations, then from
        :meth:`_swirled_start`, then again with its whole budget); at last from
        :meth:`_continued_start`. The first that
        untangles is taken (a part's: the rest keeps the first stage's
        map). Where none does, the folding map is kept and ``fold_free`` is False; an
        interrupted stage gives an unconverged result. ``targets`` are the handles' vertex
        targets and ``stop`` the first stage's rule."""
        fired = []  # whether the interrupt was seen (it may say so only once)

        def interrupted() -> bool:
            if fired or (interrupt is not None and interrupt()):
                fired.append(True)
                return True
            return False
        held_only = np.isin(self.triangles, self.fixed).all(axis=1)
        if (triangle_areas(res.vertices, self.triangles[held_only]) < 0).any():
            res.fold_free = False  # a triangle of fixed vertices alone is flipped
            return res
        free = self.system.free
        is_free = np.zeros(len(self.rest), dtype=bool)
        is_free[free] = True
        reach = np.zeros(len(self.rest), dtype=bool)
        reach[self.triangles[triangle_areas(res.vertices, self.triangles) < 0]] = True
        res.extra["untangle_iterations"] = 0
        grown = 0
        for rings in UNFOLD_RINGS:
            while grown < rings:
                reach = (self._neighbours @ reach.astype(np.float64)) > 0
                grown += 1
            region = np.flatnonzero(reach & is_free)
            if len(region) == len(free):
                break  # these rings hold the whole mesh
            out = self._unfold_region(res, region, held, interrupted)
            if out is not None:
                return out
        turns = bool((~np.isnan(self.vertex_angles)).any())
        out = self._unfold_region(res, free, held, interrupted,
                                  work=TURNED_UNTANGLE_WORK if turns else UNTANGLE_WORK)
        starts = [("swirled", lambda: self._swirled_start(targets, held, stop, interrupted))]
        if turns:  # the whole mesh's untangling again, from the folding map, all of it
            starts.append((None, lambda: res.vertices))
        starts.append(("continued", lambda: self._continued_start(targets, held, interrupted)))
        for name, start_of in starts:
            if out is not None or fired:
                break
            start = start_of()
            if start is not None:
                out = self._unfold_region(res, free, held, interrupted, start)
                if out is not None and not fired and name is not None:
                    out.extra[name] = True
        if out is None:
            res.fold_free = False
            if fired:
                res.converged = False  # a start was cut short, not exhausted
            return res
        return out

    def _swirled_start(self, targets: np.ndarray, held: np.ndarray, stop: StopCriterion,
                       interrupt: Callable[[], bool] | None) -> np.ndarray | None:
        """A start for the fold-free stage where pins turn: the first stage's map with no
        handle turned, then each angled handle's surroundings twisted about it by the rest
        of its angle (:func:`ebd.solver.fold_free.swirl`): fully within its one-ring, not
        at all past half the distance to the nearest other handle; the fixed vertices at
        ``held``; an angle's whole turns left out (:func:`nearest_turn`: they hold the
        one-ring where the angle without them does). None where no handle turns, or the
        unturned map folds or is interrupted. Like the first stage, a function of the
        state alone."""
        angled = np.flatnonzero(~np.isnan(self.vertex_angles))
        if not len(angled):
            return None
        unturned = self.with_angles(None)
        out = unturned._iterate(targets, None, stop, True, interrupt, True, False)
        if not out.converged or out.flipped:
            return None
        f, rest, hv = out.vertices, self.rest, self.handle_vertices
        for a in angled:
            v = hv[a]
            ring = self._neighbours[v].indices
            before, after = rest[ring] - rest[v], f[ring] - f[v]
            # the one-ring's turn in the unturned map: its best fit's rotation
            turned = float(screen_angle(*(after.T @ before).ravel()))
            inner = float(np.hypot(*after.T).max())
            others = np.delete(f[hv], a, axis=0) - f[v]
            outer = 0.5 * float(np.hypot(*others.T).min()) if len(others) else np.inf
            if outer > inner:
                f = swirl(f, f[v].copy(), nearest_turn(self.vertex_angles[a]) - turned, inner,
                          outer)
        f[self.fixed] = held
        return f

    def _continued_start(self, targets: np.ndarray, held: np.ndarray,
                         interrupt: Callable[[], bool] | None) -> np.ndarray | None:
        """The last start of the fold-free stage: a fold-free map reached from the rest mesh
        (:func:`ebd.solver.fold_free.continue_from_rest`) as the handles move in straight
        lines from their rest points to their ``targets`` (vertex targets) and the angled
        ones turn by ``t`` times their angle (whole turns left out: :func:`nearest_turn`),
        the free vertices following by the biharmonic extension of the fixed ones' move, or
        by :meth:`_ring_extension`'s, whichever goes farther before a flip.
        None where the path's steps run out or it is interrupted. A function of the state
        alone."""
        rest_targets = self.rest[self.handles]
        turns = np.array([np.nan if np.isnan(a) else nearest_turn(a) for a in self.angles])

        def held_at(t: float) -> np.ndarray:
            if t >= 1.0:
                return held
            solver = self.with_angles(t * turns) if len(self.ring_vertices) else self
            return solver.fixed_values(rest_targets + t * (targets - rest_targets))

        free, fixed = self.system.free, self.fixed
        B = biharmonic_matrix(self.L, self.area, self.triangles)
        extensions = (biharmonic_extension(B, free, fixed), self._ring_extension(B, free, fixed))
        problem = self._whole_problem(held)
        out = continue_from_rest(problem, self.rest, held_at, extensions,
                                 self._energy_derivatives, self._energy_hessians, interrupt)
        if not out.converged:
            return None
        return problem.vertices(out.u)

    def _ring_extension(self, B: sp.csr_matrix, free: np.ndarray, fixed: np.ndarray
                        ) -> Callable[[np.ndarray], np.ndarray]:
        """The free vertices' move (F, 2) for a move (K, 2) of the ``fixed`` ones: each
        handle's one-ring moves with the handle (a free neighbour of several, with the
        nearest at rest), the rest by the biharmonic extension of the matrix ``B``
        (:func:`ebd.solver.fold_free.biharmonic_extension`), which is smooth at a moved
        vertex where the harmonic one is not. A single moved vertex squeezes the triangles
        around it most: on the twisted ellipse the path's step is bound there, and moving
        the one-ring too halved the path's refinement (docs/deformation.md)."""
        hv = self.handle_vertices
        ring = np.setdiff1d(self._neighbours[hv].indices, fixed)
        gaps = np.linalg.norm(self.rest[ring][:, None] - self.rest[hv][None], axis=2)
        position = np.full(len(self.rest), -1)
        position[fixed] = np.arange(len(fixed))
        owner = position[hv[np.argmin(gaps, axis=1)]]  # the fixed vertex each follows
        others = np.setdiff1d(free, ring)
        inner = (biharmonic_extension(B, others, np.concatenate([fixed, ring]))
                 if len(others) else None)
        slot = np.full(len(self.rest), -1)
        slot[free] = np.arange(len(free))
        at_ring, at_others = slot[ring], slot[others]

        def extend(move: np.ndarray) -> np.ndarray:
            out = np.empty((len(free), 2))
            out[at_ring] = move[owner]
            if inner is not None:
                out[at_others] = inner(np.concatenate([move, move[owner]]))
            return out
        return extend

    def _whole_problem(self, held: np.ndarray) -> FoldFreeProblem:
        """The fold-free stage's problem of every free vertex, the fixed ones at ``held``."""
        return FoldFreeProblem(self.Dx, self.Dy, self.area, self.triangles, self.system.free,
                               self.fixed, held, self.system.solve_free, self.edge_length)

    def _unfold_region(self, res: SolveResult, region: np.ndarray, held: np.ndarray,
                       interrupt: Callable[[], bool] | None,
                       start: np.ndarray | None = None, work: int | None = None
                       ) -> SolveResult | None:
        """:meth:`_unfold` moving the free vertices ``region`` alone, untangled from the
        folding map or from ``start``; None where their untangling finds no fold-free map.
        Interrupted, the folding map, unconverged."""
        last = len(region) == len(self.system.free)
        if last:
            problem = self._whole_problem(held)
            sets = self._sets
        else:
            inside = np.zeros(len(self.rest), dtype=bool)
            inside[region] = True
            touching = np.flatnonzero(inside[self.triangles].any(axis=1))
            outside = np.flatnonzero(~inside)
            factor = Factor(self.L[region][:, region], "the folded part's cotangent system")

            def precondition(b: np.ndarray) -> np.ndarray:
                return np.stack([factor.solve(np.ascontiguousarray(c)) for c in b.T], axis=1)
            problem = FoldFreeProblem(self.Dx[touching], self.Dy[touching],
                                      self.area[touching], self.triangles[touching], region,
                                      outside, res.vertices[outside], precondition,
                                      self.edge_length)
            sets = self._sets.take(touching)
        tangle = untangle(problem, (res.vertices if start is None else start)[region],
                          interrupt, work or (UNTANGLE_WORK if last else PART_UNTANGLE_WORK))
        res.extra["untangle_iterations"] += tangle.iterations
        if tangle.interrupted:
            res.converged = res.fold_free = False
            return res
        if not tangle.converged:
            return None
        smooth = refine(problem, tangle.u, lambda J: self._energy_derivatives(J, sets),
                        lambda J: self._energy_hessians(J, sets), interrupt)
        res.extra["refine_iterations"] = smooth.iterations
        res.extra["unfolded_vertices"] = len(region)
        out = self._result(problem.vertices(smooth.u), res.iterations,
                           smooth.converged and not smooth.interrupted, res.energies,
                           res.initial_energy, res.rejected)
        out.extra, out.fold_free = res.extra, out.flipped == 0
        return out

    def _energy_derivatives(self, J: tuple[np.ndarray, ...], sets: AllowedSets | None = None
                            ) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """Per triangle, the energy of the Jacobians of entries ``J`` (of triangles with the
        allowed ``sets``, all the mesh's by default) and its derivatives by them:
        ``2 (1 + mu) (J - T)`` for the local step's target ``T``."""
        entries, dist2 = project_entries(*J, self._sets if sets is None else sets,
                                         self.rigidity)
        k = 2.0 * (1.0 + self.rigidity)
        return dist2, tuple(k * (x - t) for x, t in zip(J, entries))

    def _energy_hessians(self, J: tuple[np.ndarray, ...], sets: AllowedSets | None = None
                         ) -> np.ndarray:
        """Per triangle, the Hessian (T, 4, 4) by the entries ``J`` of
        :meth:`_energy_derivatives`' energy, made positive semi-definite."""
        return entry_hessians(*J, self._sets if sets is None else sets, self.rigidity)

    def _result(self, f: np.ndarray, iterations: int, converged: bool, energies: list[float],
                initial_energy: float, rejected: int = 0) -> SolveResult:
        return SolveResult(f, self.method, iterations, converged, energies, initial_energy,
                           flipped_triangles(f, self.triangles), rejected=rejected)
