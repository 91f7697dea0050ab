"""Quad grids that cover an image exactly."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import defaults
from .limits import MAX_GRID_VERTICES


class GridError(ValueError):
    """A cell size that gives no usable grid on an image; the message names the numbers."""


def cell_count(length: int, cell: float) -> int:
    """The number of cells :func:`grid_lines` puts along ``length`` px, without building them."""
    if not (length > 0 and cell > 0):
        raise GridError("grid length and cell size must be positive")
    n = max(1, int(min(length // cell, 2.0 ** 62)))  # a subnormal cell gives infinity
    if length - n * cell >= cell / 2:
        n += 1
    return n


def check_grid(width: int, height: int, cell: float) -> tuple[int, int]:
    """(columns, rows) of the grid of ``cell`` px over a ``width`` x ``height`` image, or a
    GridError when it has fewer than 2 cells a side (nothing left to solve for) or more
    than ``MAX_GRID_VERTICES`` vertices."""
    cols, rows = cell_count(width, cell), cell_count(height, cell)
    if min(cols, rows) < 2:
        raise GridError(f"a cell of {cell:g} px gives {cols}x{rows} cells on the {width}x{height} "
                        f"image; at least 2x2 are needed (a cell of at most "
                        f"{min(width, height) / 2:g} px gives them)")
    vertices = (cols + 1.0) * (rows + 1.0)  # a float: a 1e-300 px cell gives 1e605
    if vertices > MAX_GRID_VERTICES:
        raise GridError(f"a cell of {cell:g} px gives {cols:.4g}x{rows:.4g} cells "
                        f"({vertices:.4g} vertices) on the {width}x{height} image; at most "
                        f"{MAX_GRID_VERTICES} vertices are allowed: choose a larger cell")
    return cols, rows


def grid_lines(length: int, cell: float) -> np.ndarray:
    """Positions of grid lines from 0 to ``length`` with spacing ``cell``.

    Cells are square except the last one, which is adjusted so that the grid
    ends exactly on the border: a remainder under half a cell is merged into
    the previous cell, a larger one becomes a cell of its own. Never empty.
    """
    n = cell_count(length, cell)
    lines = np.arange(n + 1, dtype=np.float64) * cell
    lines[-1] = float(length)
    return lines


@dataclass(frozen=True)
class QuadGrid:
    """A grid of axis-aligned quads over a ``width`` x ``height`` image.

    ``rest`` holds the vertex positions (N, 2) in pixels, ``quads`` the
    vertex indices of each quad (Q, 4) in cyclic order (top-left, top-right,
    bottom-right, bottom-left; with y down this is clockwise on screen).
    """

    width: int
    height: int
    xs: np.ndarray
    ys: np.ndarray
    rest: np.ndarray
    quads: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of quads."""
        return len(self.ys) - 1, len(self.xs) - 1

    def vertex_index(self, row: int | np.ndarray, col: int | np.ndarray) -> np.ndarray:
        """Index of the vertex at grid line ``row`` (y) and ``col`` (x)."""
        return np.asarray(row) * len(self.xs) + np.asarray(col)

    def border_vertices(self) -> dict[str, np.ndarray]:
        """Vertex indices on each border: ``left``, ``right``, ``top``, ``bottom``."""
        nr, nc = len(self.ys), len(self.xs)
        rows, cols = np.arange(nr), np.arange(nc)
        return {
            "left": self.vertex_index(rows, 0),
            "right": self.vertex_index(rows, nc - 1),
            "top": self.vertex_index(0, cols),
            "bottom": self.vertex_index(nr - 1, cols),
        }

    def triangles(self) -> np.ndarray:
        """Two triangles per quad, for rendering (2Q, 3)."""
        q = self.quads
        return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=0)


def make_grid(width: int, height: int, cell: float = defaults.CELL) -> QuadGrid:
    """Build the quad grid covering a ``width`` x ``height`` image (see :func:`check_grid`)."""
    check_grid(width, height, cell)
    xs = grid_lines(width, cell)
    ys = grid_lines(height, cell)
    gx, gy = np.meshgrid(xs, ys)
    rest = np.stack([gx.ravel(), gy.ravel()], axis=1)
    nc = len(xs)
    r, c = np.meshgrid(np.arange(len(ys) - 1), np.arange(nc - 1), indexing="ij")
    tl = (r * nc + c).ravel()
    quads = np.stack([tl, tl + 1, tl + nc + 1, tl + nc], axis=1)
    return QuadGrid(width, height, xs, ys, rest, quads)
