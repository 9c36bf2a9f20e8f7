"""Tall, skinny block algebra on both cores: Gram matrices AᵀDB and updates of (n, m) blocks.

The eigen-solvers' dense work is on blocks of n rows and tens of columns. One BLAS call on
such a block runs on one core here (the solvers hold OpenBLAS to one thread: its idle workers
spin and take the cores from the numba kernels that follow), and a chunked python loop around
it adds a pass per chunk for the weights. Here the row chunks run on numba's threads — the
same pool as the sparse and multigrid kernels — each chunk one single-thread BLAS gemm, the
weights applied on the way in. At 1x (372,756 rows, 60 columns): an M-weighted Gram matrix in
54–58 ms against 120–138 ms for the chunked loop on one thread and 73 ms for one gemm on two;
an update U −= B C in 48 ms against 80 ms.

Anything not double and C-ordered goes through numpy, with the same result.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> A, B, d = rng.standard_normal((50_000, 6)), rng.standard_normal((50_000, 4)), rng.random(50_000)
>>> bool(np.allclose(inner(A, B, d), A.T @ (d[:, None] * B)))
True
>>> out = rng.standard_normal((50_000, 4)); C = rng.standard_normal((6, 4))
>>> expected = 2.0 * out - A @ C
>>> update(out, A, C, alpha=-1.0, beta=2.0) is out, bool(np.allclose(out, expected))
(True, True)
>>> KX, lam = rng.standard_normal((50_000, 4)), rng.random(4)
>>> R = KX - d[:, None] * A[:, :4] * lam
>>> sums = residual_in_place(A[:, :4].copy(), KX, d, lam)
>>> bool(np.allclose(KX, R)), bool(np.allclose(sums[1], (R * R).sum(axis=0)))
(True, True)
>>> bool(np.allclose(column_squares(A), (A * A).sum(axis=0)))
True
>>> U = A.copy(); scaled = scale_columns(U, np.arange(6.0), add=A)
>>> scaled is U, bool(np.allclose(U, A * np.arange(6.0) + A))
(True, True)
>>> picked = take_columns(A, [2, 0], np.float32)
>>> picked.dtype, bool(np.allclose(picked, A[:, [2, 0]], rtol=1e-6))
(dtype('float32'), True)
>>> back = put_columns(A.copy(), [2, 0], take_columns(A, [2, 0]))
>>> bool(np.array_equal(back, A))
True
"""

from __future__ import annotations

import numba
import numpy as np

from voxmodal.fem.kernels import compiled
from voxmodal.fem.threads import blas_threads

#: rows per chunk of a Gram matrix (~90 chunks at 1x share the two threads; 512–16384 rows
#: within 10%), and of an update: its product block stays in cache until it is combined
#: (1x, 60 columns: 48 ms at 1024 rows against 59 ms at 8192)
CHUNK, UPDATE_CHUNK = 4096, 1024


@compiled(parallel=True)
def _inner(A, B, d, weighted, chunk):  # pragma: no cover - compiled
    n = A.shape[0]
    count = (n + chunk - 1) // chunk
    parts = np.empty((count, A.shape[1], B.shape[1]))
    for c in numba.prange(count):
        lo, hi = c * chunk, min((c + 1) * chunk, n)
        if weighted:
            Bc = np.empty((hi - lo, B.shape[1]))
            for i in range(hi - lo):
                for j in range(B.shape[1]):
                    Bc[i, j] = d[lo + i] * B[lo + i, j]
            parts[c] = np.dot(A[lo:hi].T, Bc)
        else:
            parts[c] = np.dot(A[lo:hi].T, B[lo:hi])
    return parts.sum(axis=0)


@compiled(parallel=True)
def _update(out, A, C, alpha, beta, chunk):  # pragma: no cover - compiled
    n = A.shape[0]
    count = (n + chunk - 1) // chunk
    for c in numba.prange(count):
        lo, hi = c * chunk, min((c + 1) * chunk, n)
        product = np.dot(A[lo:hi], C)
        for i in range(hi - lo):     # beta = 0 never reads out (as BLAS: it may hold NaN)
            for j in range(C.shape[1]):
                old = beta * out[lo + i, j] if beta != 0 else 0.0
                out[lo + i, j] = old + alpha * product[i, j]
    return out


@compiled(parallel=True)
def _residual(X, KX, d, lam, chunk):  # pragma: no cover - compiled
    n, m = X.shape
    count = (n + chunk - 1) // chunk
    parts = np.zeros((count, 3, m))
    for c in numba.prange(count):
        for i in range(c * chunk, min((c + 1) * chunk, n)):
            for j in range(m):
                x = X[i, j]
                mx = d[i] * x
                r = KX[i, j] - mx * lam[j]
                KX[i, j] = r
                parts[c, 0, j] += mx * mx
                parts[c, 1, j] += r * r
                parts[c, 2, j] += x * x
    return parts.sum(axis=0)


@compiled(parallel=True)
def _take(A, columns, out):  # pragma: no cover - compiled
    for i in numba.prange(A.shape[0]):
        for j in range(len(columns)):
            out[i, j] = A[i, columns[j]]
    return out


@compiled(parallel=True)
def _put(A, columns, part):  # pragma: no cover - compiled
    for i in numba.prange(A.shape[0]):
        for j in range(len(columns)):
            A[i, columns[j]] = part[i, j]
    return A


@compiled(parallel=True)
def _squares(A, chunk):  # pragma: no cover - compiled
    n, m = A.shape
    count = (n + chunk - 1) // chunk
    parts = np.zeros((count, m))
    for c in numba.prange(count):
        for i in range(c * chunk, min((c + 1) * chunk, n)):
            for j in range(m):
                parts[c, j] += A[i, j] * A[i, j]
    return parts.sum(axis=0)


@compiled(parallel=True)
def _axpy(A, B, scale):  # pragma: no cover - compiled
    # A = A·diag(scale) + B (B empty: no addend)
    for i in numba.prange(A.shape[0]):
        for j in range(A.shape[1]):
            A[i, j] = A[i, j] * scale[j] + (B[i, j] if B.shape[0] else 0.0)
    return A


def _fast(*blocks) -> bool:
    return all(b.dtype == np.float64 and b.ndim == 2 and b.flags.c_contiguous for b in blocks)


def inner(A: np.ndarray, B: np.ndarray, d: np.ndarray | None = None) -> np.ndarray:
    """Aᵀ diag(d) B (d None: Aᵀ B) for blocks A (n, a) and B (n, b): the (a, b) matrix."""
    weights = np.ones(0) if d is None else np.ascontiguousarray(d, dtype=float).reshape(-1)
    if not _fast(A, B) or len(A) < 2 * CHUNK:
        return A.T @ (B if d is None else weights[:, None] * B)
    with blas_threads(1, wheels_only=True):   # one thread per chunk: numba runs the chunks
        return _inner(A, B, weights, d is not None, CHUNK)


def update(out: np.ndarray, A: np.ndarray, C: np.ndarray, alpha: float = 1.0,
           beta: float = 0.0) -> np.ndarray:
    """``out = beta·out + alpha·A C`` in out's memory. ``out`` may be A itself for a square C
    and beta = 0 (each chunk of A is read whole before its rows are written), else it must
    not share memory with A."""
    C = np.ascontiguousarray(C, dtype=A.dtype)
    if not _fast(out, A, C) or len(A) < 2 * CHUNK:
        product = A @ C
        out[...] = alpha * product + beta * out if beta else alpha * product
        return out
    with blas_threads(1, wheels_only=True):
        return _update(out, A, C, float(alpha), float(beta), UPDATE_CHUNK)


def residual_in_place(X: np.ndarray, KX: np.ndarray, d: np.ndarray,
                      lam: np.ndarray) -> np.ndarray:
    """R = KX − diag(d) X diag(λ) in KX's memory, in one pass over both blocks; returns the
    (3, m) column sums of squares of MX, R and X (this process's rows)."""
    d = np.ascontiguousarray(d, dtype=float).reshape(-1)
    lam = np.ascontiguousarray(lam, dtype=float)
    if _fast(X, KX) and len(X) >= 2 * CHUNK:
        return _residual(X, KX, d, lam, CHUNK)
    MX = d[:, None] * X
    KX -= MX * lam
    return np.stack([np.einsum("ij,ij->j", A, A) for A in (MX, KX, X)])


def column_squares(A: np.ndarray) -> np.ndarray:
    """The sums of squares of A's columns, in one threaded pass (numpy's einsum runs on one
    core: 95 ms for 60 columns at 2.8 M rows)."""
    if _fast(A) and len(A) >= 2 * CHUNK:
        return _squares(A, CHUNK)
    return np.einsum("ij,ij->j", A, A)


def scale_columns(A: np.ndarray, scale: np.ndarray,
                  add: np.ndarray | None = None) -> np.ndarray:
    """A ← A·diag(scale) (+ ``add``) in A's memory, in one threaded pass."""
    scale = np.ascontiguousarray(scale, dtype=float)
    if _fast(A) and (add is None or (_fast(add) and add.shape == A.shape)):
        return _axpy(A, np.empty((0, 0)) if add is None else add, scale)
    A *= scale
    if add is not None:
        A += add
    return A


def take_columns(A: np.ndarray, columns: np.ndarray, dtype=None) -> np.ndarray:
    """A[:, columns] as a new C-ordered block in ``dtype`` (default A's), in one threaded pass
    (no double copy beside a float32 one)."""
    dtype = A.dtype if dtype is None else np.dtype(dtype)
    columns = np.asarray(columns, np.int64)
    out = np.empty((len(A), len(columns)), dtype)
    if _fast(A) and dtype in (np.float32, np.float64):
        return _take(A, columns, out)
    out[...] = A[:, columns]
    return out


def put_columns(A: np.ndarray, columns: np.ndarray, part: np.ndarray) -> np.ndarray:
    """A[:, columns] = part in A's memory, in one threaded pass (the inverse of
    :func:`take_columns`)."""
    columns = np.asarray(columns, np.int64)
    if _fast(A, part) and len(A) == len(part):
        return _put(A, columns, part)
    A[:, columns] = part
    return A
