"""Symmetric positive definite systems with fixed (eliminated) unknowns, factored once."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from cholespy import CholeskySolverD, MatrixType


class ReducedSystem:
    """``L u = b`` with the unknowns in ``fixed`` prescribed, factored once by cholespy.

    ``L`` is symmetric positive semi-definite and becomes definite once the
    fixed rows and columns are eliminated. Only right-hand sides and fixed
    values change between solves.
    """

    def __init__(self, L: sp.spmatrix, fixed: np.ndarray):
        L = sp.csr_matrix(L)
        n = L.shape[0]
        self.n = n
        self.fixed = np.asarray(fixed, dtype=np.int64)
        mask = np.ones(n, dtype=bool)
        mask[self.fixed] = False
        self.free = np.flatnonzero(mask)
        if self.free.size == 0:
            raise ValueError("every unknown is fixed")
        L_ff = L[self.free][:, self.free].tocoo()
        self.L_fc = L[self.free][:, self.fixed].tocsr()
        self._factor = CholeskySolverD(
            len(self.free), L_ff.row.astype(np.int32), L_ff.col.astype(np.int32),
            L_ff.data.astype(np.float64), MatrixType.COO)

    def solve_free(self, b_free: np.ndarray) -> np.ndarray:
        """Back-substitution for the free unknowns alone (``b`` of shape (F,) or (F, k))."""
        b = np.ascontiguousarray(b_free, dtype=np.float64)
        x = np.zeros_like(b)
        self._factor.solve(b, x)
        return x

    def solve(self, b: np.ndarray, fixed_values: np.ndarray) -> np.ndarray:
        """Full solution for right-hand side ``b`` (N,) or (N, k) and the fixed values."""
        b = np.asarray(b, dtype=np.float64)
        fixed_values = np.asarray(fixed_values, dtype=np.float64)
        rhs = b[self.free] - self.L_fc @ fixed_values
        out = np.empty_like(b)
        out[self.free] = self.solve_free(rhs)
        out[self.fixed] = fixed_values
        return out
