"""Symmetric positive definite systems with fixed (eliminated) unknowns, factored once.

A :class:`ReducedSystem` factors ``L`` with one set of unknowns fixed. A
:class:`RefixedSystem` solves the same ``L`` with another fixed set through that factor
and a small dense Schur complement, so fixing or freeing a few unknowns (adding or
removing a handle) costs a few back-substitutions instead of a new factorisation.
"""
from __future__ import annotations

import copy
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import qdldl
import scipy.linalg
import scipy.sparse as sp

#: Systems with at least this many unknowns solve their right-hand sides on two threads
#: (QDLDL and numpy's products release the GIL); below this size a thread's hand-off
#: costs more than it saves.
PARALLEL_UNKNOWNS = 20_000
_pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="ebd-solve")


class SingularSystemError(ValueError):
    """A linear system that cannot be factored or solved (it is singular)."""


class Factor:
    """QDLDL's ``L D L^T`` factor of the symmetric quasi-definite ``matrix`` (it reads the
    upper triangle), or a :class:`SingularSystemError` naming ``what``.

    It pickles as its matrix and is factored again when unpickled (QDLDL's own object
    does not pickle): the same matrix gives the same factor, so a solver sent to another
    process solves there exactly as here."""

    def __init__(self, matrix: sp.spmatrix, what: str):
        self._matrix, self._what = sp.csc_matrix(matrix), what
        try:
            self._solver = qdldl.Solver(self._matrix)
        except RuntimeError:  # QDLDL's only report of a zero pivot
            raise SingularSystemError(f"{what} is singular and cannot be factored") from None

    def solve(self, b: np.ndarray) -> np.ndarray:
        """The solution for one right-hand side (F,) (the GIL is released meanwhile)."""
        return self._solver.solve(b)

    def __reduce__(self):
        return Factor, (self._matrix, self._what)


def _spread(indices: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """A length-``n`` vector of zeros with ``values`` at ``indices``."""
    out = np.zeros(n)
    out[indices] = values
    return out


def _complement(n: int, fixed: np.ndarray) -> np.ndarray:
    mask = np.ones(n, dtype=bool)
    mask[fixed] = False
    return np.flatnonzero(mask)


class ReducedSystem:
    """``L u = b`` with the unknowns in ``fixed`` prescribed, factored once.

    ``L`` is symmetric positive semi-definite and becomes definite once the
    fixed rows and columns are eliminated. Only right-hand sides and fixed
    values change between solves. The factorisation is QDLDL's ``L D L^T`` with an
    AMD ordering: 1.8-2.8 times faster to factor than CHOLMOD through cholespy on
    deformation meshes, for back-substitutions about twice as slow, which big systems
    run on two threads (benchmarks/bench_factor.py).
    """

    def __init__(self, L: sp.spmatrix, fixed: np.ndarray):
        self.L = sp.csr_matrix(L)
        n = self.L.shape[0]
        self.n = n
        self.fixed = np.asarray(fixed, dtype=np.int64)
        self.free = _complement(n, self.fixed)
        if self.free.size == 0:
            raise ValueError("every unknown is fixed")
        rows = self.L[self.free]
        self.L_fc = rows[:, self.fixed].tocsr()
        self._factor = Factor(rows[:, self.free], "the system with its fixed unknowns")
        #: ``L_ff^-1`` of the last RefixedSystem's columns of ``G`` (inverse_columns)
        self._columns: dict[tuple[str, int], np.ndarray] = {}

    def solve_free(self, b_free: np.ndarray) -> np.ndarray:
        """Back-substitution for the free unknowns alone (``b`` of shape (F,) or (F, k))."""
        b = np.asarray(b_free, dtype=np.float64)
        if b.ndim == 1:
            return self._factor.solve(b)
        columns = [np.ascontiguousarray(column) for column in b.T]
        if len(columns) > 1 and len(self.free) >= PARALLEL_UNKNOWNS:
            return np.stack(list(_pool.map(self._factor.solve, columns)), axis=1)
        return np.stack([self._factor.solve(column) for column in columns], axis=1)

    def solve(self, b: np.ndarray, fixed_values: np.ndarray) -> np.ndarray:
        """Full solution for right-hand side ``b`` (N,) or (N, k) and the fixed values."""
        return _solve(self, b, fixed_values)

    def inverse_columns(self, keys: list[tuple[str, int]], g: np.ndarray) -> np.ndarray:
        """``L_ff^-1 g`` for the columns of ``g`` (F, m), one per key: a column solved
        for an earlier fixed set under the same key is reused (a drag adds or removes one
        handle), and columns the keys no longer name are dropped, so the cache is never
        larger than one Schur complement's."""
        missing = [j for j, key in enumerate(keys) if key not in self._columns]
        if missing:
            solved = self.solve_free(g[:, missing])
            for i, j in enumerate(missing):
                self._columns[keys[j]] = solved[:, i]
        self._columns = {key: self._columns[key] for key in keys}
        if not keys:
            return np.zeros((len(self.free), 0))
        return np.stack([self._columns[key] for key in keys], axis=1)


def schur_size(base: ReducedSystem, fixed: np.ndarray) -> int:
    """Unknowns of the Schur complement a RefixedSystem of ``base`` with ``fixed`` needs:
    those fixed in one set and not the other (counted before anything is solved)."""
    return int(np.setxor1d(base.fixed, fixed).size)


class RefixedSystem:
    """``L u = b`` with another fixed set than a factored :class:`ReducedSystem`'s.

    The base's free unknowns that are now fixed (``added``) are held by Lagrange
    multipliers, and its fixed unknowns that are now free (``removed``) are solved
    as a border of the base's system; both are eliminated by the dense Schur
    complement ``S = H - G^T L_ff^-1 G`` of the bordered system
    ``[[L_ff, G], [G^T, H]]``, with ``G = [L_fr, E_a]`` and ``H = [[L_rr, 0], [0, 0]]``.
    Exact: a solve equals that of a ReducedSystem factored with the new fixed set, up
    to rounding. Offers the same ``free``, ``fixed``, ``L_fc`` and solves.
    """

    def __init__(self, base: ReducedSystem, fixed: np.ndarray):
        self.base, self.n = base, base.n
        self.fixed = np.asarray(fixed, dtype=np.int64)
        self.free = _complement(self.n, self.fixed)
        if self.free.size == 0:
            raise ValueError("every unknown is fixed")
        self.added = np.setdiff1d(self.fixed, base.fixed)
        self.removed = np.setdiff1d(base.fixed, self.fixed)
        L = base.L
        self.L_fc = L[self.free][:, self.fixed].tocsr()
        self._added_at = np.searchsorted(base.free, self.added)  # places in the base's free
        r, a = len(self.removed), len(self.added)
        G_r = L[base.free][:, self.removed].toarray()  # (F, r)
        G = np.zeros((len(base.free), r + a))  # [L_fr, E_a]
        G[:, :r] = G_r
        G[self._added_at, r + np.arange(a)] = 1.0
        self._W = base.inverse_columns([("removed", int(v)) for v in self.removed]
                                       + [("added", int(v)) for v in self.added], G)
        GtW = np.empty((r + a, r + a))
        GtW[:r] = G_r.T @ self._W
        GtW[r:] = self._W[self._added_at]
        H = np.zeros((r + a, r + a))
        H[:r, :r] = L[self.removed][:, self.removed].toarray()
        self._G_r = G_r
        self._schur = _lu(H - GtW) if r + a else None
        # where the new free unknowns sit among the base's free ones and the removed ones
        in_base = np.isin(self.free, base.free)
        self._from_base = np.searchsorted(base.free, self.free[in_base])
        self._in_base = in_base

    @property
    def size(self) -> int:
        """Unknowns of the Schur complement (added plus removed)."""
        return len(self.added) + len(self.removed)

    def solve_free(self, b_free: np.ndarray) -> np.ndarray:
        """Solve for the free unknowns alone (``b`` of shape (F,) or (F, k))."""
        b_free = np.asarray(b_free, dtype=np.float64)
        base = self.base
        d = np.zeros((len(base.free),) + b_free.shape[1:])
        d[self._from_base] = b_free[self._in_base]
        z = base.solve_free(d)  # the added unknowns' rows of d are 0: the multipliers hold them
        x = np.empty_like(b_free)
        if self._schur is None:
            x[self._in_base] = z[self._from_base]
            return x
        r = len(self.removed)
        c = np.zeros((self.size,) + b_free.shape[1:])
        c[:r] = b_free[~self._in_base]
        c[:r] -= self._G_r.T @ z
        c[r:] = -z[self._added_at]
        y = scipy.linalg.lu_solve(self._schur, c)
        x_base = z - self._W @ y
        x[self._in_base] = x_base[self._from_base]
        x[~self._in_base] = y[:r]
        return x

    def solve(self, b: np.ndarray, fixed_values: np.ndarray) -> np.ndarray:
        """Full solution for right-hand side ``b`` (N,) or (N, k) and the fixed values."""
        return _solve(self, b, fixed_values)


def _lu(matrix: np.ndarray):
    """LAPACK's LU of a dense Schur complement, or a SingularSystemError where a pivot is
    zero or not finite (LAPACK only warns)."""
    lu, piv = scipy.linalg.lu_factor(matrix, check_finite=False)
    pivots = np.abs(np.diag(lu))
    if not (np.isfinite(pivots).all() and pivots.min() > 0):
        raise SingularSystemError("the system with the new fixed unknowns is singular")
    return lu, piv


class KroneckerSystem:
    """``L u = b`` where, with the unknowns in ``fixed`` eliminated, the free ones form a
    ``rows x cols`` array (row-major) and ``L_ff = kron(R1, C1) + kron(R2, C2)`` with
    ``R1`` and ``C2`` diagonal and positive (a quad grid's Laplacian, see
    :func:`ebd.solver.resize_grid.grid_system`).

    No factorisation: the generalised eigenvectors ``R2 V = R1 V diag(l)`` and
    ``C1 U = C2 U diag(m)`` turn ``L_ff`` into the diagonal ``l_i + m_j``, so a solve is
    ``V ((V^T B U) / (l_i + m_j)) U^T`` for the right-hand side as an array ``B``: two
    small dense products. Offers ReducedSystem's ``free``, ``fixed``, ``L_fc`` and solves.
    """

    def __init__(self, L: sp.spmatrix, fixed: np.ndarray, r1: np.ndarray, c1: np.ndarray,
                 r2: np.ndarray, c2: np.ndarray):
        self.L = sp.csr_matrix(L)
        self.n = self.L.shape[0]
        self.fixed = np.asarray(fixed, dtype=np.int64)
        self.free = _complement(self.n, self.fixed)
        self.L_fc = self.L[self.free][:, self.fixed].tocsr()
        row_values, self._V = scipy.linalg.eigh(r2, np.diag(r1))
        col_values, self._U = scipy.linalg.eigh(c1, np.diag(c2))
        self._shape = (len(row_values), len(col_values))
        if self._shape[0] * self._shape[1] != len(self.free):
            raise ValueError("the free unknowns do not form the system's rows x cols")
        self._denominator = row_values[:, None] + col_values[None, :]
        #: the diagonal ``kron(R1, C2)`` that the eigenvectors also make the identity
        self.mass = np.outer(r1, c2).ravel()

    def shifted(self, weight: float) -> KroneckerSystem:
        """The system of ``L_ff + weight * diag(mass)`` (the same fixed unknowns): in the
        eigenvectors' basis ``diag(mass)`` is the identity, so the shift adds ``weight``
        to every denominator and nothing is decomposed again."""
        out = copy.copy(self)
        out._denominator = self._denominator + float(weight)
        out.L = (self.L + sp.diags(_spread(self.free, weight * self.mass, self.n))).tocsr()
        return out

    def solve_free(self, b_free: np.ndarray) -> np.ndarray:
        """Solve for the free unknowns alone (``b`` of shape (F,) or (F, k))."""
        b = np.asarray(b_free, dtype=np.float64)
        if b.ndim == 2:
            return np.stack([self.solve_free(column) for column in b.T], axis=1)
        spectral = self._V.T @ b.reshape(self._shape) @ self._U
        return (self._V @ (spectral / self._denominator) @ self._U.T).ravel()

    def solve(self, b: np.ndarray, fixed_values: np.ndarray) -> np.ndarray:
        """Full solution for right-hand side ``b`` (N,) or (N, k) and the fixed values."""
        return _solve(self, b, fixed_values)


def solve_pair(a: ReducedSystem | KroneckerSystem, b_a: np.ndarray,
               b: ReducedSystem | KroneckerSystem, b_b: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """``a.solve_free(b_a)`` and ``b.solve_free(b_b)`` for one right-hand side each (F,),
    on two threads when they are big."""
    if len(a.free) < PARALLEL_UNKNOWNS:
        return a.solve_free(b_a), b.solve_free(b_b)
    first = _pool.submit(a.solve_free, b_a)
    second = b.solve_free(b_b)
    return first.result(), second


def _solve(system: ReducedSystem | RefixedSystem | KroneckerSystem, b: np.ndarray,
           fixed_values: np.ndarray) -> np.ndarray:
    b = np.asarray(b, dtype=np.float64)
    fixed_values = np.asarray(fixed_values, dtype=np.float64)
    rhs = b[system.free] - system.L_fc @ fixed_values
    out = np.empty_like(b)
    out[system.free] = system.solve_free(rhs)
    out[system.fixed] = fixed_values
    return out
