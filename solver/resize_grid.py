"""The quad grid's side of resizing, shared by the resize solvers (``ebd`` and OSS):
folded quads, the grid's operators and global systems (kept per grid size), and warm
starts along a slider."""
from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp

from .grid import QuadGrid, make_grid
from .linear import KroneckerSystem
from .local_global import extrapolate
from .protocol import History


class QuadCorners:
    """The corners of a quad mesh, with each corner's orientation in a reference shape.

    A corner is flipped when the cross product of its two edges has the sign
    opposite to the reference quad's (zero-area corners are not counted); the
    reference (the rest grid) is computed once, so a count per solve is cheap.
    """

    def __init__(self, quads: np.ndarray, rest: np.ndarray | None = None):
        self.quads = quads
        self.next = quads[:, [1, 2, 3, 0]]
        self.prev = quads[:, [3, 0, 1, 2]]
        if rest is None:
            self.sign, self.tol = 1.0, 1e-9
        else:
            cross = self.cross(rest)
            self.sign, self.tol = np.sign(cross), 1e-9 * float(np.abs(cross).mean())

    def cross(self, points: np.ndarray) -> np.ndarray:
        """Cross products (Q, 4) of each corner's edges to its next and previous corner."""
        x, y = points[:, 0], points[:, 1]
        xc, yc = x[self.quads], y[self.quads]
        return ((x[self.next] - xc) * (y[self.prev] - yc)
                - (y[self.next] - yc) * (x[self.prev] - xc))

    def foldovers(self, points: np.ndarray) -> int:
        """Number of quads with a flipped corner."""
        return int(np.count_nonzero((self.cross(points) * self.sign < -self.tol).any(axis=1)))


def quad_foldovers(points: np.ndarray, quads: np.ndarray, rest: np.ndarray | None = None) -> int:
    """Number of quads with a corner whose orientation differs from the rest grid's
    (see :class:`QuadCorners`)."""
    return QuadCorners(quads, rest).foldovers(points)


class GridOperators:
    """What a resizing solver needs of its grid alone, whatever the image: the edge
    and corner operators, the Laplacian, and for unweighted ``ebd`` the two systems of
    its global step. Shared by every image of one size and cell (:func:`grid_operators`);
    nothing here is written after it is built."""

    def __init__(self, grid: QuadGrid):
        self.grid = grid
        n, quads = len(grid.rest), grid.quads
        self.triangles = grid.triangles()
        self.corners = QuadCorners(quads, grid.rest)
        self.edges = np.stack([quads, np.roll(quads, -1, axis=1)], axis=2).reshape(-1, 2)
        n_e = len(self.edges)
        # edge e = (i, j) is the row -1 at i, +1 at j (assembled in CSR form directly)
        self.B = sp.csr_matrix((np.tile([-1.0, 1.0], n_e), self.edges.ravel(),
                                np.arange(0, 2 * n_e + 1, 2)), shape=(n_e, n))
        self.BT = self.B.T.tocsr()
        self.d_rest = self.B @ grid.rest  # (4Q, 2) rest edge vectors
        d2 = (self.d_rest ** 2).reshape(len(quads), 4, 2).sum(axis=1)
        self.D1, self.D2 = d2[:, 0], d2[:, 1]
        # E^j_q = P_j f^j = sum over the quad's edges of d_j (f_head - f_tail): at corner k,
        # the rest edge arriving minus the one leaving
        d = self.d_rest.reshape(len(quads), 4, 2)
        corner = np.roll(d, 1, axis=1) - d  # (Q, 4, 2)
        starts = np.arange(0, 4 * len(quads) + 1, 4)
        self.Px = sp.csr_matrix((corner[..., 0].ravel(), quads.ravel(), starts),
                                shape=(len(quads), n))
        self.Py = sp.csr_matrix((corner[..., 1].ravel(), quads.ravel(), starts),
                                shape=(len(quads), n))
        self.PxT, self.PyT = self.Px.T.tocsr(), self.Py.T.tocsr()
        borders = grid.border_vertices()
        self.fixed_x = np.concatenate([borders["left"], borders["right"]])
        self.fixed_y = np.concatenate([borders["top"], borders["bottom"]])
        self.left, self.top = borders["left"], borders["top"]
        self.L = (self.BT @ self.B).tocsr()  # the grid's Laplacian: sum |B f|^2 = f'Lf

    @functools.cached_property
    def sys_x(self) -> KroneckerSystem:
        """The x coordinates' global step, its left and right borders fixed."""
        return grid_system(self.grid, self.L, "x", self.fixed_x)

    @functools.cached_property
    def sys_y(self) -> KroneckerSystem:
        """The y coordinates' global step, its top and bottom borders fixed."""
        return grid_system(self.grid, self.L, "y", self.fixed_y)

    @functools.cached_property
    def PxT_free(self) -> sp.csr_matrix:
        """``Px^T``'s rows of the free x coordinates (every quad of weight 1)."""
        return weighted_rows(self.PxT, np.ones(len(self.grid.quads)), self.sys_x.free)

    @functools.cached_property
    def PyT_free(self) -> sp.csr_matrix:
        """``Py^T``'s rows of the free y coordinates (every quad of weight 1)."""
        return weighted_rows(self.PyT, np.ones(len(self.grid.quads)), self.sys_y.free)


#: How many grids' operators a process keeps: a pyramid has up to about 6 levels.
GRID_CACHE_SIZE = 12


@functools.lru_cache(maxsize=GRID_CACHE_SIZE)
def grid_operators(width: int, height: int, cell: float) -> GridOperators:
    """The operators of the ``cell`` px grid over a ``width`` x ``height`` image, kept for
    the last few grids of the process, so that consecutive images of one size (a batch)
    share them. The grid's arrays are made read-only."""
    grid = make_grid(width, height, cell)
    for array in (grid.xs, grid.ys, grid.rest, grid.quads):
        array.setflags(write=False)
    return GridOperators(grid)


def weighted_rows(PT: sp.csr_matrix, weight: np.ndarray, rows: np.ndarray) -> sp.csr_matrix:
    """``PT diag(weight)``'s ``rows``: a global step's right-hand side operator."""
    return (PT @ sp.diags(weight)).tocsr()[rows]


def grid_system(grid: QuadGrid, L: sp.csr_matrix, axis: str, fixed: np.ndarray
                ) -> KroneckerSystem:
    """The grid's Laplacian ``L = B^T B`` with the ``axis`` coordinate's borders fixed
    (left and right columns for x, top and bottom rows for y), as a Kronecker sum.

    An edge along a grid row belongs to the quads above and below it: weight 2, or 1 on
    the top and bottom rows; an edge along a column likewise by its column. So ``L`` is
    ``kron(W_rows, P_cols) + kron(P_rows, W_cols)``, with ``P`` a path's Laplacian and
    ``W`` those weights; fixing columns (rows) keeps their interior part.
    """
    rows, cols = len(grid.ys), len(grid.xs)
    w_rows, w_cols = _edge_weights(rows), _edge_weights(cols)
    p_rows, p_cols = _path_laplacian(rows), _path_laplacian(cols)
    if axis == "x":
        inner = slice(1, cols - 1)
        return KroneckerSystem(L, fixed, w_rows, p_cols[inner, inner], p_rows, w_cols[inner])
    inner = slice(1, rows - 1)
    return KroneckerSystem(L, fixed, w_rows[inner], p_cols, p_rows[inner, inner], w_cols)


def _edge_weights(n: int) -> np.ndarray:
    """How many quads each of ``n`` grid lines' edges belongs to: 1 on the border, else 2."""
    w = np.full(n, 2.0)
    w[[0, -1]] = 1.0
    return w


def _path_laplacian(n: int) -> np.ndarray:
    """The (dense) Laplacian of a path of ``n`` vertices with unit edges."""
    p = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    p[0, 0] = p[-1, -1] = 1.0
    return p


def rescale(positions: np.ndarray, from_size: tuple[float, float],
            to_size: tuple[float, float]) -> np.ndarray:
    """Scale a deformed grid from one output size to another (a warm start)."""
    return positions * (np.asarray(to_size, float) / np.asarray(from_size, float))


def predict_grid(history: History, size: tuple[float, float], max_step: float = 2.0
                 ) -> np.ndarray:
    """A warm start for ``size`` from the last solutions ``[(size, grid), ...]``.

    Along a slider the solution moves smoothly with the size, so the last two
    are extrapolated along the line through their sizes (the new size projected
    onto it; :func:`ebd.solver.local_global.extrapolate`), then scaled onto ``size``
    exactly; with one solution, or when the new size lies far beyond the last
    step (``max_step`` steps), the last one is only rescaled.
    """
    guess = extrapolate(history, size, max_step)
    if guess is not None:
        grid, reached = guess
        return rescale(grid, tuple(reached), size)
    return rescale(history[-1][1], history[-1][0], size)
