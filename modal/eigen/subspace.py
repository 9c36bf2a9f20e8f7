"""M-orthonormal blocks for LOBPCG: the mass's inner products, SVQB, Gram–Schmidt against
bases, and in-place block transforms (LOBPCG's peak memory is the sum of its blocks).

The Rayleigh–Ritz basis is kept M-orthonormal explicitly — SVQB with dependent directions
dropped (Duersch, Shao, Yang & Gu, SISC 2018) — so each projected problem is a standard
symmetric one that cannot break down.

>>> import numpy as np, scipy.sparse as sp
>>> rng = np.random.default_rng(0)
>>> M = MassSpace(sp.diags(rng.uniform(1.0, 2.0, 3000), format="csr"))
>>> X = svqb(M, rng.standard_normal((3000, 4)))
>>> W = orthonormal_to(M, rng.standard_normal((3000, 3)), [X])
>>> bool(np.allclose(M.gram(X, X), np.eye(4))), bool(np.abs(M.gram(X, W)).max() < 1e-12)
(True, True)
>>> bool(np.allclose(M.gram(W, W), np.eye(3)))
True
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.sparse.linalg import norm as sparse_norm

from .block import Rows
from .checks import diagonal_entries, row_chunks
from .dense import column_squares, inner, put_columns, scale_columns, take_columns, update

DROP = 1e-12  # relative eigenvalue of the Gram matrix below which a direction is dependent
LEFT_OVER = 1e-12  # the component along X and P one Gram–Schmidt pass may leave in W


class MassSpace:
    """The rows LOBPCG's blocks hold and their inner products: all rows serially; under MPI
    this rank's (:class:`modal.eigen.block.Rows`), every product summed over the ranks so
    that all take the same decisions on the same numbers.

    M·X: a lumped (diagonal) mass as a row scaling — no sparse product, no index reads —
    any other as the sparse matrix; ``gram(A, B)`` = AᵀMB, for a lumped mass by row chunks
    (no (n, m) temporary: LOBPCG's peak memory is the sum of its blocks)."""

    def __init__(self, M: sp.csr_matrix, rows: Rows | None = None):
        d = diagonal_entries(M)
        self.d = None if d is None else d[:, None]
        self.M = M
        self.rows = Rows(M.shape[0]) if rows is None else rows
        self.reduce = self.rows.reduce

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        return self.M @ X if self.d is None else self.d * X

    def gram(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        return self.reduce(A.T @ (self.M @ B) if self.d is None else inner(A, B, self.d))

    def inner(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        return self.reduce(inner(A, B))

    def norms(self, A: np.ndarray) -> np.ndarray:
        """Column 2-norms without an (n, m) temporary, in one threaded pass."""
        return np.sqrt(self.reduce(column_squares(A)))

    def mass_norm(self) -> float:
        """‖M‖₁ over all rows."""
        return self.rows.maximum(float(sparse_norm(self.M, 1)) if self.M.shape[0] else 0.0)


def unit_columns(S: MassSpace, W: np.ndarray) -> np.ndarray:
    """W with each column scaled to unit length, in place (a zero column stays zero)."""
    norms = S.norms(W)
    return scale_columns(W, np.divide(1.0, norms, out=np.zeros_like(norms), where=norms > 0))


def transform(A: np.ndarray, T: np.ndarray | None = None,
               keep: np.ndarray | None = None) -> np.ndarray:
    """A T (or A's ``keep`` columns) in A's own memory — A is LOBPCG's own block, its
    contents spent: the (n, a') result, a' ≤ A's columns, is C-contiguous on A's buffer. A
    square T: row chunks on both cores (:func:`modal.eigen.dense.update`, each chunk read
    whole before it is written). Else by row chunks in order: each chunk of the result lands
    on rows already read (row i of it starts at i·a' ≤ i·a)."""
    columns = T.shape[1] if T is not None else int(np.count_nonzero(keep))
    if not A.flags.c_contiguous or columns > A.shape[1]:
        return A @ T if T is not None else A[:, keep]
    if T is not None and T.shape == (A.shape[1], A.shape[1]):
        return update(A, A, T)
    out = A.reshape(-1)[:len(A) * columns].reshape(len(A), columns)
    for rows in row_chunks(len(A)):
        out[rows] = A[rows] @ T if T is not None else A[rows][:, keep]
    return out


def subtract(U: np.ndarray, B: np.ndarray, c: np.ndarray) -> None:
    """U −= B c in place (no (n, m) temporary)."""
    update(U, B, c, -1.0, 1.0)


def svqb_matrix(G: np.ndarray, conditioning: bool = False):
    """T with Tᵀ G T = I for the Gram matrix G of a block, dependent directions dropped; with
    ``conditioning`` also the largest factor by which T stretches a direction of the block
    relative to its column norms (1/√θ_min of the scaled Gram matrix)."""
    g = np.diag(G)
    live = g > DROP * max(g.max(), 1e-300)   # a column that is (numerically) zero goes first
    d = 1.0 / np.sqrt(g[live])
    theta, V = la.eigh(d[:, None] * G[np.ix_(live, live)] * d[None, :])
    keep = theta > DROP * max(theta.max(), 1e-300)
    T = np.zeros((len(G), int(keep.sum())))
    T[live] = (d[:, None] * V[:, keep]) / np.sqrt(theta[keep])
    if conditioning:
        return T, 1.0 / np.sqrt(theta[keep].min()) if keep.any() else 1.0
    return T


def svqb(M, U: np.ndarray) -> np.ndarray:
    """U made M-orthonormal, in U's memory; dependent columns dropped."""
    return transform(U, svqb_matrix(M.gram(U, U)))


def project_out(M, U: np.ndarray, bases: list[np.ndarray]) -> np.ndarray:
    """One classical Gram–Schmidt pass: U −= Σ B (BᵀMU) in place; the squared M-norms it
    removed from each column."""
    coefficients = [M.gram(B, U) for B in bases]
    for B, c in zip(bases, coefficients):
        subtract(U, B, c)
    return sum(np.einsum("ij,ij->j", c, c) for c in coefficients)


def orthonormal_to(M, U: np.ndarray, bases: list[np.ndarray]) -> np.ndarray:
    """U made M-orthonormal and M-orthogonal to the M-orthonormal ``bases``, in U's memory.

    One Gram–Schmidt pass, and a second only for the columns the first could have left with
    more than LEFT_OVER along the bases. One pass leaves about ε·(before/after) of a column's
    M-norm there (the norm it had over the norm it kept), and the SVQB that follows can
    stretch that by 1/√θ_min of the block's scaled Gram matrix; both are known without a
    further pass — what was taken is the coefficients' norm, what is left the Gram matrix
    the SVQB needs anyway. The second pass reads every basis block twice more per column it
    takes: at 1x (50 modes) it was due in 6 of 22 iterations, for 1–18 of up to 60 columns
    (those whose preconditioned residual lies almost along X)."""
    removed = project_out(M, U, bases)
    G = M.gram(U, U)
    T, stretch = svqb_matrix(G, conditioning=True)
    kept = np.maximum(np.diag(G), 1e-300)
    left = np.finfo(float).eps * np.sqrt((kept + removed) / kept) * stretch
    again = np.flatnonzero(left > LEFT_OVER)
    if len(again) == U.shape[1]:
        project_out(M, U, bases)
    elif len(again):
        part = take_columns(U, again)
        project_out(M, part, bases)
        put_columns(U, again, part)
    if len(again):
        T = svqb_matrix(M.gram(U, U))
    return transform(U, T)


def combine(parts: list[np.ndarray], Z: np.ndarray) -> np.ndarray:
    """[parts] @ Z without stacking the parts (no temporary block)."""
    out = np.empty((len(parts[0]), Z.shape[1]))
    bounds = np.cumsum([0] + [part.shape[1] for part in parts])
    for i, part in enumerate(parts):
        update(out, part, Z[bounds[i]:bounds[i + 1]], 1.0, float(i > 0))
    return out
