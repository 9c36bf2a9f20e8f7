"""Verification of eigenpairs: residuals, M-orthonormality, Rayleigh–Ritz clean-up."""

from __future__ import annotations

import numba
import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.sparse.linalg import norm as sparse_norm

from voxmodal.fem import VoxmodalError
from voxmodal.fem.kernels import compiled
from voxmodal.fem.sparse import abs_product

#: a mode is rigid-body when λ ≤ RIGID_TOL · ‖K‖/‖M‖, the round-off level of the λ scale
RIGID_TOL = 1e-11
#: largest |ΦᵀMΦ − I| accepted
ORTHO_TOL = 1e-10


def diagonal_entries(M: sp.spmatrix) -> np.ndarray | None:
    """M's diagonal when every stored entry lies on it (a lumped mass), else None."""
    M = sp.csr_matrix(M)
    if np.any(M.indices != np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))):
        return None
    return M.diagonal()


def rayleigh_ritz(K: sp.spmatrix, M: sp.spmatrix, X: np.ndarray):
    """Best eigenpairs of (K, M) in span(X): sorted λ and M-orthonormal vectors.

    Makes near-degenerate pairs (e.g. two equal bending frequencies) exactly M-orthogonal.
    """
    H = X.T @ (K @ X)   # one product block alive at a time
    G = X.T @ (M @ X)
    lam, Y = la.eigh(0.5 * (H + H.T), 0.5 * (G + G.T))
    return lam, X @ Y


def row_chunks(n: int, size: int = 16384):
    """Slices of ``size`` rows covering ``n``: blocks updated chunk by chunk need no (n, m)
    temporary (the eigen-solvers' peak memory is the sum of their blocks)."""
    return (slice(i, min(i + size, n)) for i in range(0, n, size))


def one_norm(K) -> float:
    """‖K‖₁ of a sparse K; of a matrix-free one (:class:`fem.ElasticOperator`) its bound
    :meth:`~fem.ElasticOperator.one_norm` (within 2× above on the phantom)."""
    return float(sparse_norm(K, 1)) if sp.issparse(K) else K.one_norm()


def _scale(K, lam, X, MX, rigid) -> np.ndarray:
    """Per-mode normalization: |λ|‖Mφ‖, or ‖K‖‖φ‖ for rigid-body modes (λ ≈ 0)."""
    return np.where(rigid, one_norm(K) * np.linalg.norm(X, axis=0),
                    np.abs(lam) * np.linalg.norm(MX, axis=0))


def residuals(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray, X: np.ndarray,
              rigid: np.ndarray) -> np.ndarray:
    """Relative residual per mode (see :class:`modal.ModalBasis`)."""
    MX = M @ X
    return np.linalg.norm(K @ X - MX * lam, axis=0) / _scale(K, lam, X, MX, rigid)


def rigid_mask(K: sp.spmatrix, M: sp.spmatrix, lam: np.ndarray) -> np.ndarray:
    scale = one_norm(K) / sparse_norm(M, 1)
    return np.abs(lam) <= RIGID_TOL * scale


def roundoff_floor(K, M, lam, X, rigid) -> np.ndarray:
    """The residual that round-off alone leaves, per mode: 64 ε ‖|K||φ|‖ on the same scale.

    The lowest modes of a fine, soft mesh have λ many orders below ‖K‖/‖M‖. Rounding the exact
    eigenvector to double precision alone (δφ ~ ε|φ|) already leaves a residual of order
    ε‖|K||φ|‖ — as does forming Kφ in double — so no double-precision vector can do better,
    whichever solver made it; 64 is the allowance above that level.
    """
    return roundoff_level(K, X) / _scale(K, lam, X, M @ X, rigid)


def roundoff_level(K, X, factor: float = 64.0, columns: int = 16,
                   which: np.ndarray | None = None, norms=None) -> np.ndarray:
    """``factor`` · ε ‖|K||x|‖ per column: the residual round-off alone leaves (unscaled).

    Formed ``columns`` at a time (only the norms are kept: at 2.8 M DOF a full |K||X| block
    would be 1.3 GB); ``which`` (column indices) limits it to those columns of X, in that
    order, without copying the others. A matrix-free K uses its entrywise bound
    :meth:`~fem.ElasticOperator.absolute` — a floor up to 2× higher than the assembled K's.
    ``norms(block)`` gives the column norms (default the 2-norms of the rows given; under MPI
    summed over the ranks' rows).
    """
    X = np.asarray(X, dtype=float)
    block = X.reshape(len(X), -1)
    which = np.arange(block.shape[1]) if which is None else np.asarray(which, np.int64)
    if norms is None and sp.isspmatrix_bsr(K) and K.blocksize == (3, 3):
        # node blocks (the multigrid's assembled K): every column in one pass, only the sums
        # of squares kept — no copies of X's columns, no |K||X| block (1x, 50 modes: the
        # floors took 5.3 s of an 87 s solve as 16-column products)
        chosen = np.abs(block[:, which]) if len(which) < block.shape[1] else np.abs(block)
        out = np.sqrt(_abs_node_norms(K.indptr, K.indices, K.data, chosen))
        out = out if X.ndim > 1 else out[0]
        return factor * np.finfo(float).eps * out
    bound = None if sp.issparse(K) else K.absolute()
    column_norms = norms or (lambda A: np.linalg.norm(A, axis=0))
    out = np.empty(len(which))
    for j in range(0, len(which), columns):
        part = block[:, which[j:j + columns]]   # a copy: made absolute in its own memory
        product = abs_product(K, part) if bound is None else bound @ np.abs(part, out=part)
        out[j:j + columns] = column_norms(product.reshape(len(X), -1))
    out = out if X.ndim > 1 else out[0]
    return factor * np.finfo(float).eps * out


@compiled(parallel=True)
def _abs_node_norms(indptr, indices, data, X):  # pragma: no cover - compiled
    """The squared column norms of |K| X (X ≥ 0), K in 3×3 node blocks: row chunks on
    numba's threads, each node's three rows accumulated, squared and summed in its chunk."""
    n_blocks, m = len(indptr) - 1, X.shape[1]
    n_chunks = max(1, min(n_blocks, 256))
    partial = np.zeros((n_chunks, m))
    for c in numba.prange(n_chunks):
        rows = np.empty((3, m))
        for b in range(c * n_blocks // n_chunks, (c + 1) * n_blocks // n_chunks):
            rows[:] = 0.0
            for p in range(indptr[b], indptr[b + 1]):
                col = 3 * indices[p]
                for a in range(3):
                    d0, d1, d2 = abs(data[p, a, 0]), abs(data[p, a, 1]), abs(data[p, a, 2])
                    for j in range(m):
                        rows[a, j] += d0 * X[col, j] + d1 * X[col + 1, j] + d2 * X[col + 2, j]
            for a in range(3):
                for j in range(m):
                    partial[c, j] += rows[a, j] * rows[a, j]
    return partial.sum(axis=0)


def verify(K, M, lam, X, tol: float, ortho_tol: float = ORTHO_TOL):
    """Check every pair; return (residuals, rigid mask, floors) or raise naming the failures.

    A pair passes when its residual is below ``tol`` or, where round-off makes ``tol``
    unreachable, below its :func:`roundoff_floor`.
    """
    rigid = rigid_mask(K, M, lam)
    MX = M @ X  # formed once for the residuals, their floors and the Gram matrix
    scale = _scale(K, lam, X, MX, rigid)
    R = K @ X
    for rows in row_chunks(len(X)):   # R − MXΛ in place (no further block)
        R[rows] -= MX[rows] * lam
    res = np.linalg.norm(R, axis=0) / scale
    del R
    floor = roundoff_level(K, X) / scale
    accept(res, floor, tol)
    check_orthonormal(X.T @ MX, ortho_tol)
    return res, rigid, floor


def accept(res: np.ndarray, floor: np.ndarray, tol: float) -> None:
    """The acceptance rule every eigen path shares (serial and distributed): each residual
    below ``tol`` or below its round-off floor; raises naming the modes that fail."""
    bad = np.flatnonzero(~(res <= np.maximum(tol, floor)))
    if bad.size:
        raise VoxmodalError(f"{bad.size} eigenpair(s) fail the residual check (tol {tol:g}): "
                            f"modes {bad[:10].tolist()} with residuals {res[bad[:10]].tolist()}")


def check_orthonormal(gram: np.ndarray, tol: float = ORTHO_TOL) -> None:
    """Raise unless the Gram matrix ΦᵀMΦ is the identity to ``tol``."""
    ortho = np.abs(gram - np.eye(len(gram))).max() if len(gram) else 0.0
    if ortho > tol:
        raise VoxmodalError(f"modes are not M-orthonormal: max |ΦᵀMΦ − I| = {ortho:.2e}")
