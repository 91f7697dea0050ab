"""The temporal term's matrix, ``w_t M``: the grid's lumped vertex mass ``M``, and a
global step's system with it added (docs/temporal.md; used by
:meth:`ebd.solver.resize.ResizeSolver.with_temporal`)."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .grid import QuadGrid
from .linear import KroneckerSystem, ReducedSystem


def vertex_mass(grid: QuadGrid) -> np.ndarray:
    """The number of quads at each vertex of ``grid`` (1, 2 or 4 on a full grid)."""
    return np.bincount(grid.quads.ravel(), minlength=len(grid.rest)).astype(np.float64)


def temporal_system(system: KroneckerSystem | ReducedSystem, mass: np.ndarray, weight: float
                    ) -> KroneckerSystem | ReducedSystem:
    """``system`` with ``weight * diag(mass)`` added to its matrix (the same fixed
    unknowns; ``L_fc`` is unchanged, the added matrix being diagonal).

    A Kronecker system is shifted in its eigenvectors' basis, which needs ``mass`` on
    the free unknowns to be its ``kron(R1, C2)`` (on a quad grid it is); any other
    system is factored again, once."""
    if isinstance(system, KroneckerSystem):
        if not np.array_equal(mass[system.free], system.mass):
            raise ValueError("the mass is not the Kronecker system's own diagonal")
        return system.shifted(weight)
    return ReducedSystem(system.L + sp.diags(weight * mass), system.fixed)
