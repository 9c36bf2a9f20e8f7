"""Nodal 3×3 blocks: the block-diagonal D⁻¹ of the multigrid's Chebyshev–Jacobi smoother.

Each node's three displacements are coupled (strongly so in a thin sheet), so the smoother's D
is each node's 3×3 diagonal block of the operator, stored as an (n/3, 3, 3) array of inverses
and applied to blocks of vectors by a numba kernel.

>>> import numpy as np, scipy.sparse as sp
>>> A = sp.block_diag([np.array([[4.0, 1, 0], [1, 3, 0], [0, 0, 2]])] * 2, format="csr")
>>> inv = jacobi_blocks(A, "block-jacobi")
>>> x = np.arange(6.0)
>>> bool(np.allclose(A @ apply_blocks(inv, x), x))
True
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from .kernels import compiled


def _blocks_kernel(inv, R, out):  # pragma: no cover - compiled
    for b in numba.prange(inv.shape[0]):
        for a in range(3):
            for j in range(R.shape[1]):
                out[3 * b + a, j] = (inv[b, a, 0] * R[3 * b, j] + inv[b, a, 1] * R[3 * b + 1, j]
                                     + inv[b, a, 2] * R[3 * b + 2, j])
    return out


# one vector: serially — a parallel region entered from inside a PETSc callback (the PCMG
# smoother's python PC) cost ~6 ms a call against PETSc's threads (2x static: 7.7 s vs 3.9 s)
_apply_blocks_serial = compiled()(_blocks_kernel)
_apply_blocks_parallel = compiled(parallel=True)(_blocks_kernel)


@compiled(parallel=True)
def _chebyshev_kernel(inv, R, step, x, a, b, fresh):  # pragma: no cover - compiled
    for n in numba.prange(inv.shape[0]):
        for i in range(3):
            r = 3 * n + i
            for j in range(R.shape[1]):
                s = b * (inv[n, i, 0] * R[3 * n, j] + inv[n, i, 1] * R[3 * n + 1, j]
                         + inv[n, i, 2] * R[3 * n + 2, j])
                if a != 0:   # a = 0 never reads step, ``fresh`` never reads x
                    s += a * step[r, j]
                step[r, j] = s
                if fresh:
                    x[r, j] = s
                else:
                    x[r, j] += s
    return x


def chebyshev_step(inv: np.ndarray, R: np.ndarray, step: np.ndarray, x: np.ndarray,
                   a: float, b: float, fresh: bool = False) -> None:
    """One Chebyshev–Jacobi update in place: ``step = a·step + b·inv R``, then ``x += step``
    (``fresh``: ``x = step``) — for (n, m) blocks of one dtype one parallel pass (numpy's
    three are serial). With a = 0 the old step is not read, with ``fresh`` not x (either may
    hold anything, NaN included): the first step of a smoothing writes both."""
    blocks = (R, step, x)
    if R.ndim == 2 and R.shape[1] > 1 and all(
            B.dtype == R.dtype and B.flags.c_contiguous for B in blocks):
        t = R.dtype.type
        _chebyshev_kernel(inv, R, step, x, t(a), t(b), fresh)
        return
    new = b * apply_blocks(inv, R)
    step[...] = new + a * step if a != 0 else new
    if fresh:
        x[...] = step
    else:
        x += step


def apply_blocks(inv: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The block-diagonal product: ``inv`` (n/3, 3, 3) on R (n,) or (n, m)."""
    block = np.ascontiguousarray(R.reshape(len(R), -1))
    kernel = _apply_blocks_serial if block.shape[1] == 1 else _apply_blocks_parallel
    return kernel(inv, block, np.empty_like(block)).reshape(R.shape)


@compiled(parallel=True)
def _inverses(blocks):  # pragma: no cover - compiled
    # each 3×3 block's inverse by its adjugate over the determinant (SPD node blocks)
    out = np.empty_like(blocks)
    for n in numba.prange(blocks.shape[0]):
        a, b, c = blocks[n, 0, 0], blocks[n, 0, 1], blocks[n, 0, 2]
        d, e, f = blocks[n, 1, 0], blocks[n, 1, 1], blocks[n, 1, 2]
        g, h, k = blocks[n, 2, 0], blocks[n, 2, 1], blocks[n, 2, 2]
        c00, c01, c02 = e * k - f * h, c * h - b * k, b * f - c * e
        c10, c11, c12 = f * g - d * k, a * k - c * g, c * d - a * f
        c20, c21, c22 = d * h - e * g, b * g - a * h, a * e - b * d
        s = 1.0 / (a * c00 + b * c10 + c * c20)
        out[n, 0, 0], out[n, 0, 1], out[n, 0, 2] = c00 * s, c01 * s, c02 * s
        out[n, 1, 0], out[n, 1, 1], out[n, 1, 2] = c10 * s, c11 * s, c12 * s
        out[n, 2, 0], out[n, 2, 1], out[n, 2, 2] = c20 * s, c21 * s, c22 * s
    return out


def jacobi_blocks(A, smoother: str) -> np.ndarray:
    """D⁻¹ as one 3×3 block per node: the inverse node blocks of A ("block-jacobi") or its
    inverse diagonal in that shape ("jacobi")."""
    if smoother == "jacobi":
        d = A.diagonal().reshape(-1, 3)
        return np.einsum("bi,ij->bij", 1.0 / d, np.eye(3))
    if sp.issparse(A):
        C = sp.coo_matrix(A)
        same = C.row // 3 == C.col // 3
        blocks = np.zeros((A.shape[0] // 3, 3, 3))
        np.add.at(blocks, (C.row[same] // 3, C.row[same] % 3, C.col[same] % 3), C.data[same])
    else:
        blocks = A.node_blocks()
    # in parallel by the adjugate: numpy's batched LU took 2.3 s over the 2.8 M-DOF cycle's levels
    return _inverses(np.ascontiguousarray(blocks, dtype=float))
