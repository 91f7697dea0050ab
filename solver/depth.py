"""Pin depth: a per-vertex depth interpolated from the handles', and the triangles' draw
order (painter's algorithm: back to front, each drawn over what is there).

A handle's depth is a number, higher nearer the viewer. Within an object the depth is
harmonic over the rest mesh (``L z = 0`` with the handles' vertices at their depths),
solved through the deformation's own factored system. Where an object's handles share
one depth, or where its parts' depths are equal, a tie-break puts in front the part
nearer its frontmost handle (the first of the highest), along the mesh.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from .deform import DeformSolver
from .linear import ReducedSystem
from .protocol import handle_floats

#: The tie-break moves a vertex's depth by less than this, times the larger of 1 and the
#: largest handle depth's magnitude: parts whose interpolated depths differ by more keep
#: their order (:func:`vertex_depth`).
DEPTH_TIE_BREAK = 1e-6


def check_depths(depths, handles: int) -> np.ndarray:
    """Handle depths as an (H,) float array, or a ValueError naming the problem."""
    out = handle_floats(depths, handles, "depths")
    if not np.isfinite(out).all():
        raise ValueError("a handle depth is not a finite number")
    return out


def interpolated_depth(solver: DeformSolver, depths) -> np.ndarray:
    """The harmonic interpolation (N,) of the handles' ``depths`` (H,) over the rest mesh:
    zeros without handles, the one depth exactly where all are equal, else ``L z = 0``
    with the fixed vertices held (an angled handle's turned neighbours at its depth), by
    the solver's factored system; ``mls``, which has none, factors ``L`` once here (the
    mesh is bounded by ``MAX_TRIANGLES`` as for every method). Clipped to the handles'
    range."""
    d = check_depths(depths, len(solver.handles))
    n = len(solver.rest)
    if not len(d):
        return np.zeros(n)
    if (d == d[0]).all():
        return np.full(n, d[0])
    if solver.system is not None:
        held = np.concatenate([solver.merged(d), solver.ring_means(d)])  # solver.fixed's order
        z = solver.system.solve(np.zeros(n), held)
    else:
        z = ReducedSystem(solver.L, solver.handle_vertices).solve(np.zeros(n), solver.merged(d))
    return np.clip(z, d.min(), d.max())


def tie_share(solver: DeformSolver, depths) -> np.ndarray:
    """Each vertex's distance along the rest mesh's edges to the frontmost handle's vertex
    (the first of the highest depth), as a share (N,) of the largest: 0 there, at most 1;
    zeros without handles."""
    d = check_depths(depths, len(solver.handles))
    n = len(solver.rest)
    if not len(d):
        return np.zeros(n)
    tris = solver.triangles
    edges = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]],
                                              tris[:, [2, 0]]]), axis=1), axis=0)
    length = np.linalg.norm(solver.rest[edges[:, 0]] - solver.rest[edges[:, 1]], axis=1)
    graph = sp.csr_matrix((length, (edges[:, 0], edges[:, 1])), shape=(n, n))
    far = dijkstra(graph, directed=False, indices=int(solver.handles[int(np.argmax(d))]))
    far[~np.isfinite(far)] = 0.0  # no vertex is cut off in a mesh of one contour
    top = far.max()
    return far / top if top > 0 else far


def vertex_depth(solver: DeformSolver, depths) -> np.ndarray:
    """Per-vertex depth (N,) of one object: :func:`interpolated_depth` less a tie-break of
    under ``DEPTH_TIE_BREAK * max(1, max |depths|)``, growing along the mesh away from the
    frontmost handle, so that where the object overlaps itself with equal depths the part
    nearer that handle is in front."""
    d = check_depths(depths, len(solver.handles))
    tie = DEPTH_TIE_BREAK * max(1.0, float(np.abs(d).max(initial=0.0)))
    # the share is at most 1, so the tie-break is below tie * 0.5 <= tie
    return interpolated_depth(solver, d) - 0.5 * tie * tie_share(solver, d)


def triangle_depth(triangles: np.ndarray, vertex_depths: np.ndarray) -> np.ndarray:
    """The mean (T,) of each triangle's corners' depths."""
    z = vertex_depths[triangles]
    return (z[:, 0] + z[:, 1] + z[:, 2]) / 3.0


def draw_order(triangles: np.ndarray, vertex_depths: np.ndarray) -> np.ndarray:
    """The triangles' order back to front (T,): by their mean corner depth, ties keeping
    the given order (a stable sort). Drawn in it with alpha blending, higher depth ends
    in front."""
    return np.argsort(triangle_depth(triangles, vertex_depths), kind="stable")


def scene_draw_order(parts: Sequence[DeformSolver], depths: Sequence[np.ndarray]
                     ) -> np.ndarray:
    """The order back to front of several objects' triangles (indices into the parts'
    triangles concatenated in part order), for each part's handle ``depths``.

    Sorted by the interpolated depth first, exactly, so that objects whose handles share a
    depth do not interleave: among equal depths the later object is in front, and within
    one object the part nearer its frontmost handle (:func:`tie_share`); then the given
    order.
    """
    if len(parts) != len(depths):
        raise ValueError(f"{len(depths)} depth lists for {len(parts)} objects")
    z, share, owner = [], [], []
    for k, (part, d) in enumerate(zip(parts, depths)):
        z.append(triangle_depth(part.triangles, interpolated_depth(part, d)))
        share.append(triangle_depth(part.triangles, tie_share(part, d)))
        owner.append(np.full(len(part.triangles), k))
    z_all, share_all, owner_all = (np.concatenate(a) if a else np.zeros(0)
                                   for a in (z, share, owner))
    # lexsort's last key is the first: depth, object, then nearness to the frontmost handle
    return np.lexsort((np.arange(len(z_all)), -share_all, owner_all, z_all))
