"""Sparse assembly: the sparsity pattern is found once, then only values are filled.

Element matrices (nel, nen·dim, nen·dim) are scattered into a CSR ``data`` array through
a precomputed index map, and the constraint rows Aᵀu = b are appended as a constant
border, giving the saddle-point matrix [[K, A], [Aᵀ, 0]] the Newton solver factorises.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .kernels import scatter_add


def element_dofs(conn: np.ndarray, dim: int) -> np.ndarray:
    """Global dof numbers (nel, nen·dim), node-major: node n, axis i → n·dim + i."""
    return (conn[:, :, None] * dim + np.arange(dim)).reshape(conn.shape[0], -1)


class Pattern:
    """CSR pattern of K (ndof × ndof) bordered by a constant constraint block.

    ``fill(Ke)`` returns the bordered matrix as CSC, ready for a sparse LU. ``edofs``
    may hold −1 for dofs eliminated by a prescribed value; their rows and columns are
    left out of the pattern and skipped when filling.
    """

    def __init__(self, edofs: np.ndarray, n_dofs: int, A: sp.spmatrix | None = None):
        nel, m = edofs.shape
        rows_all = np.repeat(edofs, m, axis=1).ravel()
        cols_all = np.tile(edofs, (1, m)).ravel()
        keep = (rows_all >= 0) & (cols_all >= 0)
        rows, cols = rows_all[keep], cols_all[keep]
        self.n_dofs = n_dofs
        n_con = 0 if A is None else A.shape[1]
        self.n_total = n_dofs + n_con
        extra_r = extra_c = extra_v = np.zeros(0)
        if n_con:
            A = sp.coo_matrix(A)
            extra_r = np.concatenate([A.row, A.col + n_dofs])
            extra_c = np.concatenate([A.col + n_dofs, A.row])
            extra_v = np.concatenate([A.data, A.data])
        all_r = np.concatenate([rows, extra_r]).astype(np.int64)
        all_c = np.concatenate([cols, extra_c]).astype(np.int64)
        key = all_c * self.n_total + all_r          # column-major → CSC order
        unique, inverse = np.unique(key, return_inverse=True)
        self.nnz = unique.size
        self._keys = unique
        self.indices = (unique % self.n_total).astype(np.int32)
        col_of = unique // self.n_total
        self.indptr = np.searchsorted(col_of, np.arange(self.n_total + 1)).astype(np.int32)
        n_el = rows.size
        self.element_index = np.full(rows_all.size, -1, dtype=np.int64)
        self.element_index[keep] = inverse[:n_el]
        self.border = np.zeros(self.nnz)
        np.add.at(self.border, inverse[n_el:], extra_v)
        self._data = np.zeros(self.nnz)

    def fill(self, Ke: np.ndarray, extra: tuple[np.ndarray, np.ndarray] | None = None
             ) -> sp.csc_matrix:
        """Bordered matrix from element blocks; ``extra`` = (index, values) adds e.g. a
        mass contribution already mapped to this pattern."""
        scatter_add(Ke, self.element_index, self._data)
        data = self._data + self.border
        if extra is not None:
            np.add.at(data, extra[0], extra[1])
        return sp.csc_matrix((data, self.indices, self.indptr),
                             shape=(self.n_total, self.n_total))

    def map_matrix(self, M: sp.spmatrix) -> tuple[np.ndarray, np.ndarray]:
        """Positions and values of a matrix whose pattern lies inside K's (e.g. the mass)."""
        M = sp.coo_matrix(M)
        key = M.col.astype(np.int64) * self.n_total + M.row
        pos = np.searchsorted(self._keys, key)
        if M.nnz and not np.array_equal(self._keys[np.minimum(pos, self.nnz - 1)], key):
            raise ValueError("matrix pattern is not contained in the stiffness pattern")
        return pos, M.data.copy()


def assemble_matrix(blocks: np.ndarray, edofs: np.ndarray, n_dofs: int) -> sp.csr_matrix:
    """Plain COO assembly for matrices built once (mass): clarity over speed."""
    m = edofs.shape[1]
    rows = np.repeat(edofs, m, axis=1).ravel()
    cols = np.tile(edofs, (1, m)).ravel()
    return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(n_dofs, n_dofs))
