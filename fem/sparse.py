"""CSR helpers: the free-DOF block K_ff without scipy's two passes, and products with blocks
of vectors on both cores.

``A[free][:, free]`` in scipy copies the rows, then rebuilds the column index: 1.5 s for the
1× phantom's K. One numba pass over the kept rows, with an old → new column map, does both,
the rows on all threads (2.8 M DOF, 2.1e8 entries: 0.6 s against 1.0 s on one thread and
5.4 s for scipy's).
scipy's CSR × block product runs on one core; :func:`block_product` runs the rows in
parallel and accumulates into a given block (the multigrid's coarse levels and transfers:
2.3–3× scipy's at 1×, 60 float32 columns). On 3×3 node blocks (BSR, what the multigrid's
cycle levels are) one column index serves 9 values and each row of X is read once for a
node's three output rows: at 1×, 60 columns, 44 ms in float32 and 80 ms in double, against
the CSR's 111 and 191 ms (the matrix-free operator: 72 and 104 ms). A block's entries are
read by their three indices: a view ``data[p]`` per block took a reference count (atomic)
each time, 20% of the float32 product (58 → 44 ms).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from .kernels import compiled


@compiled(parallel=True)
def _count(indptr, indices, rows, new_index):
    counts = np.zeros(len(rows) + 1, dtype=np.int64)
    for i in numba.prange(len(rows)):   # each row its own count: the rows on all threads
        r = rows[i]
        c = 0
        for p in range(indptr[r], indptr[r + 1]):
            if new_index[indices[p]] >= 0:
                c += 1
        counts[i + 1] = c
    return np.cumsum(counts)


@compiled(parallel=True)
def _fill(indptr, indices, data, rows, new_index, out_indptr, out_indices, out_data):
    for i in numba.prange(len(rows)):   # each row fills its own slots out_indptr[i]:[i + 1]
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


@compiled(parallel=True, fastmath=True)
def _block_product(indptr, indices, data, X, C, out, alpha,
                   beta):  # pragma: no cover - compiled
    m = X.shape[1]
    for i in numba.prange(len(indptr) - 1):
        for j in range(m):   # beta = 0 never reads C (as BLAS: it may hold NaN)
            out[i, j] = 0 if beta == 0 else beta * C[i, j]
        for p in range(indptr[i], indptr[i + 1]):
            a = alpha * data[p]
            c = indices[p]
            for j in range(m):
                out[i, j] += a * X[c, j]
    return out


@compiled(parallel=True, fastmath=True)
def _node_block_product(indptr, indices, data, X, C, out, alpha,
                        beta):  # pragma: no cover - compiled
    m = X.shape[1]
    for b in numba.prange(len(indptr) - 1):
        r = 3 * b
        for a in range(3):
            for j in range(m):
                out[r + a, j] = 0 if beta == 0 else beta * C[r + a, j]
        for p in range(indptr[b], indptr[b + 1]):
            # entries by three indices: a view data[p] costs a reference count (module doc)
            c = 3 * indices[p]
            d00, d01, d02 = alpha * data[p, 0, 0], alpha * data[p, 0, 1], alpha * data[p, 0, 2]
            d10, d11, d12 = alpha * data[p, 1, 0], alpha * data[p, 1, 1], alpha * data[p, 1, 2]
            d20, d21, d22 = alpha * data[p, 2, 0], alpha * data[p, 2, 1], alpha * data[p, 2, 2]
            for j in range(m):   # each of X's three rows read once for three output rows
                x0, x1, x2 = X[c, j], X[c + 1, j], X[c + 2, j]
                out[r, j] += d00 * x0 + d01 * x1 + d02 * x2
                out[r + 1, j] += d10 * x0 + d11 * x1 + d12 * x2
                out[r + 2, j] += d20 * x0 + d21 * x1 + d22 * x2
    return out


def block_product(A: sp.spmatrix, X: np.ndarray, out: np.ndarray | None = None,
                  alpha: float = 1.0, beta: float = 0.0,
                  c: np.ndarray | None = None) -> np.ndarray:
    """``beta · c + alpha · A X`` (``c`` by default ``out``) for a CSR ``A`` (or 3×3 node
    blocks, BSR) and a block ``X`` (n, m), in ``out``'s memory when given (a new block
    otherwise), the rows on all of numba's threads — so a residual b − A x is one pass
    (``alpha=-1, beta=1, c=b``). Anything else (a vector, another format, mixed precisions)
    goes through scipy, same result.

    >>> import numpy as np, scipy.sparse as sp
    >>> A = sp.csr_matrix(np.array([[2.0, 0.0], [1.0, 3.0]]))
    >>> X = np.array([[1.0, 2.0], [3.0, 4.0]])
    >>> block_product(A, X)
    array([[ 2.,  4.],
           [10., 14.]])
    >>> out = np.ones((2, 2))
    >>> block_product(A, X, out, alpha=-1.0, beta=1.0) is out, out
    (True, array([[ -1.,  -3.],
           [ -9., -13.]]))
    >>> block_product(A, X, alpha=-1.0, beta=1.0, c=np.ones((2, 2)))   # 1 − A X
    array([[ -1.,  -3.],
           [ -9., -13.]])
    """
    shape = (A.shape[0],) + X.shape[1:]
    if out is not None and out.shape != shape:
        raise ValueError(f"out has shape {out.shape}, the product {shape}")
    if c is None:
        c, beta = (out, beta) if out is not None else (None, 0.0)
    nodal = sp.isspmatrix_bsr(A) and A.blocksize == (3, 3)
    fast = ((sp.isspmatrix_csr(A) or nodal) and X.ndim == 2 and X.shape[1] > 1
            and A.dtype == X.dtype
            and all(B is None or (B.dtype == X.dtype and B.flags.c_contiguous)
                    for B in (X, out, c)))
    if not fast:
        product = alpha * (A @ X) if alpha != 1.0 else A @ X
        if beta:
            product = product + beta * c
        if out is None:
            return product
        out[...] = product
        return out
    if out is None:
        out = np.empty(shape, X.dtype)
    t = X.dtype.type
    kernel = _node_block_product if nodal else _block_product
    return kernel(A.indptr, A.indices, A.data, X, out if c is None else c, out, t(alpha),
                  t(beta))


@compiled(parallel=True)
def _copy(X, out):  # pragma: no cover - compiled
    for i in numba.prange(X.shape[0]):
        for j in range(X.shape[1]):
            out[i, j] = X[i, j]
    return out


def copy_block(X: np.ndarray, dtype=None) -> np.ndarray:
    """A copy of the block X in ``dtype`` (default X's), the rows on all threads (numpy's
    copy and ``astype`` run on one core: at 2.8 M DOF, 60 columns, float32 → double 171
    against 78 ms). Anything but a C-ordered (n, m) block goes through numpy.

    >>> import numpy as np
    >>> copy_block(np.arange(6.0, dtype=np.float32).reshape(3, 2), np.float64)
    array([[0., 1.],
           [2., 3.],
           [4., 5.]])
    """
    dtype = X.dtype if dtype is None else np.dtype(dtype)
    if X.ndim != 2 or not X.flags.c_contiguous or dtype not in (np.float32, np.float64):
        return np.array(X, dtype=dtype)
    return _copy(X, np.empty(X.shape, dtype))


def product(A, X: np.ndarray) -> np.ndarray:
    """``A X``: a sparse A by :func:`block_product` (on both cores; scipy's is serial), any
    other operator (e.g. :class:`fem.ElasticOperator`) by its own ``@``.

    >>> import numpy as np, scipy.sparse as sp
    >>> product(sp.identity(2, format="csr"), np.array([[1.0, 2.0], [3.0, 4.0]]))
    array([[1., 2.],
           [3., 4.]])
    """
    return block_product(A, X) if sp.issparse(A) else A @ X


@compiled(parallel=True)
def _abs_product(indptr, indices, data, X):
    out = np.zeros((len(indptr) - 1, X.shape[1]))
    for i in numba.prange(len(indptr) - 1):
        for p in range(indptr[i], indptr[i + 1]):
            a = abs(data[p])
            for j in range(X.shape[1]):
                out[i, j] += a * abs(X[indices[p], j])
    return out


@compiled(parallel=True)
def _abs_node_product(indptr, indices, data, X):
    out = np.zeros((3 * (len(indptr) - 1), X.shape[1]))
    for b in numba.prange(len(indptr) - 1):
        for p in range(indptr[b], indptr[b + 1]):
            c = 3 * indices[p]
            for a in range(3):
                d0, d1, d2 = abs(data[p, a, 0]), abs(data[p, a, 1]), abs(data[p, a, 2])
                for j in range(X.shape[1]):
                    out[3 * b + a, j] += (d0 * abs(X[c, j]) + d1 * abs(X[c + 1, j])
                                          + d2 * abs(X[c + 2, j]))
    return out


def abs_product(K: sp.spmatrix, X: np.ndarray) -> np.ndarray:
    """|K| |X| entrywise, without forming |K| (a copy of K's values at 3 M DOF is 2 GB); K
    in CSR, or in 3×3 node blocks (BSR, the multigrid's assembled operator) as it is."""
    nodal = sp.isspmatrix_bsr(K) and K.blocksize == (3, 3)
    K = K if nodal else sp.csr_matrix(K)
    X = np.asarray(X, dtype=float)
    kernel = _abs_node_product if nodal else _abs_product
    out = kernel(K.indptr, K.indices, K.data, np.ascontiguousarray(X.reshape(len(X), -1)))
    return out.reshape((K.shape[0],) + X.shape[1:])
