"""Sparse assembly: the sparsity pattern is found once, then only values are filled.

Element matrices (nel, nen·dim, nen·dim) are scattered into a CSC ``data`` array through
a precomputed index map, and the constraint rows Aᵀu = b are appended as a constant
border, giving the saddle-point matrix [[K, A], [Aᵀ, 0]] the Newton solver factorises.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .kernels import csc_pattern, csc_positions, scatter_add


def element_dofs(conn: np.ndarray, dim: int) -> np.ndarray:
    """Global dof numbers (nel, nen·dim), node-major: node n, axis i → n·dim + i."""
    return (conn[:, :, None] * dim + np.arange(dim)).reshape(conn.shape[0], -1)


class Pattern:
    """CSC pattern of K (ndof × ndof) bordered by a constant constraint block.

    ``fill(Ke)`` returns the bordered matrix as CSC, ready for a sparse LU. ``edofs``
    may hold −1 for dofs eliminated by a prescribed value; their rows and columns are
    left out of the pattern and skipped when filling. The pattern and the map from
    element-matrix entries to CSC positions are built by one numba kernel
    (:func:`~fourdp.fe.kernels.csc_pattern`) in time proportional to the entries (a
    global sort of the entries took 10 s at 10⁵ unknowns in 3D), with 32-bit indices
    while they fit (half the memory of the map).
    """

    def __init__(self, edofs: np.ndarray, n_dofs: int, A: sp.spmatrix | None = None):
        edofs = np.ascontiguousarray(edofs, dtype=np.int64)
        self.n_dofs = n_dofs
        n_con = 0 if A is None else A.shape[1]
        self.n_total = n_dofs + n_con
        extra_r = extra_c = np.zeros(0, np.int64)
        extra_v = np.zeros(0)
        if n_con:
            A = sp.coo_matrix(A)
            extra_r = np.concatenate([A.row, A.col + n_dofs]).astype(np.int64)
            extra_c = np.concatenate([A.col + n_dofs, A.row]).astype(np.int64)
            extra_v = np.concatenate([A.data, A.data])
        nel, m = edofs.shape
        itype = np.int32 if max(nel * m * m + extra_r.size, self.n_total) < 2**31 else np.int64
        self.element_index = np.empty(nel * m * m, itype)
        extra_index = np.empty(extra_r.size, itype)
        indptr, indices = csc_pattern(edofs, self.n_total, extra_r, extra_c,
                                      self.element_index, extra_index)
        self.nnz = indices.size
        self.indptr, self.indices = indptr.astype(itype), indices.astype(itype)
        self.border = np.zeros(self.nnz)
        scatter_add(extra_v, extra_index, self.border)

    def fill(self, Ke: np.ndarray, extra: tuple[np.ndarray, np.ndarray] | None = None
             ) -> sp.csc_matrix:
        """Bordered matrix from element blocks; ``extra`` = (index, values) adds e.g. a
        mass contribution already mapped to this pattern."""
        data = self.border.copy()
        scatter_add(Ke, self.element_index, data)
        if extra is not None:
            scatter_add(extra[1], extra[0], data)
        K = sp.csc_matrix((data, self.indices, self.indptr),
                          shape=(self.n_total, self.n_total))
        K.has_sorted_indices = True            # by construction: spares a scan per fill
        return K

    def map_matrix(self, M: sp.spmatrix) -> tuple[np.ndarray, np.ndarray]:
        """Positions and values of a matrix whose pattern lies inside K's (e.g. the mass)."""
        M = sp.coo_matrix(M)
        pos = csc_positions(M.row.astype(np.int64), M.col.astype(np.int64), self.indptr,
                            self.indices)
        if np.any(pos < 0):
            raise ValueError("matrix pattern is not contained in the stiffness pattern")
        return pos, M.data.copy()


def assemble_matrix(blocks: np.ndarray, edofs: np.ndarray, n_dofs: int) -> sp.csr_matrix:
    """Plain COO assembly for matrices built once (mass): clarity over speed."""
    m = edofs.shape[1]
    rows = np.repeat(edofs, m, axis=1).ravel()
    cols = np.tile(edofs, (1, m)).ravel()
    return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(n_dofs, n_dofs))
