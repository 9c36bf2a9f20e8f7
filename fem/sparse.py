"""Principal submatrices of CSR matrices: the free-DOF block K_ff without scipy's two passes.

``A[free][:, free]`` in scipy copies the rows, then rebuilds the column index: 1.5 s for the
1× phantom's K. One numba pass over the kept rows, with an old → new column map, does both.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp


@numba.njit(cache=True)
def _count(indptr, indices, rows, new_index):
    counts = np.zeros(len(rows) + 1, dtype=np.int64)
    for i in range(len(rows)):
        r = rows[i]
        c = 0
        for p in range(indptr[r], indptr[r + 1]):
            if new_index[indices[p]] >= 0:
                c += 1
        counts[i + 1] = c
    return np.cumsum(counts)


@numba.njit(cache=True)
def _fill(indptr, indices, data, rows, new_index, out_indptr, out_indices, out_data):
    for i in range(len(rows)):
        r = rows[i]
        q = out_indptr[i]
        for p in range(indptr[r], indptr[r + 1]):
            j = new_index[indices[p]]
            if j >= 0:
                out_indices[q] = j
                out_data[q] = data[p]
                q += 1


def submatrix(A: sp.spmatrix, keep: np.ndarray) -> sp.csr_matrix:
    """``A[keep][:, keep]`` as CSR, for sorted row/column indices ``keep``.

    >>> import numpy as np, scipy.sparse as sp
    >>> A = sp.csr_matrix(np.arange(16.0).reshape(4, 4))
    >>> submatrix(A, np.array([0, 2])).toarray()
    array([[ 0.,  2.],
           [ 8., 10.]])
    """
    A = sp.csr_matrix(A)
    keep = np.asarray(keep, dtype=np.int64)
    new_index = np.full(A.shape[1], -1, dtype=np.int64)
    new_index[keep] = np.arange(len(keep))
    indptr = _count(A.indptr, A.indices, keep, new_index)
    indices = np.empty(indptr[-1], dtype=np.int32 if len(keep) < 2**31 else np.int64)
    data = np.empty(indptr[-1], dtype=A.dtype)
    _fill(A.indptr, A.indices, A.data, keep, new_index, indptr, indices, data)
    return sp.csr_matrix((data, indices, indptr), shape=(len(keep), len(keep)))
