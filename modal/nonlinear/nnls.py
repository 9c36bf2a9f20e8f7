"""Sparse non-negative least squares for cubature: Lawson & Hanson's active set, stopped as
soon as the fit is good enough, on a QR factorization that grows and shrinks a column at a
time.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> G = rng.random((40, 200))                       # 200 candidate points
>>> b = G[:, [3, 50, 120]] @ [2.0, 0.5, 1.0]       # a sum of three of them
>>> columns, weights, error = nnls_cubature(G, b, rtol=1e-8)
>>> sorted(columns[np.argsort(weights)[-3:]].tolist()), bool(error <= 1e-8)
([3, 50, 120], True)
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import qr_delete, solve_triangular

from voxmodal import fem

#: relative error of the training forces the cubature stops at (Farhat et al. use 1e-2 … 1e-3)
CUBATURE_RTOL = 2e-3


def nnls_cubature(G: np.ndarray, b: np.ndarray, rtol: float = CUBATURE_RTOL,
                  max_columns: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Sparse w ≥ 0 with ‖G w − b‖ ≤ ``rtol`` ‖b‖: Lawson & Hanson's active-set NNLS stopped
    early. Each pass adds the column most aligned with the residual, then solves least squares
    on the chosen ones, stepping back (and dropping columns) where a weight would turn negative.
    The least squares keep a QR factorization of the chosen columns that each added column
    extends (Gram–Schmidt, twice), so k columns cost O(m k²) in all, not O(m k³).

    Parameters
    ----------
    G : (m, n) the candidates' contributions (one column per candidate point, rows the
        training forces)
    b : (m,) the sum to match
    rtol : relative residual to stop at
    max_columns : most columns kept (default: min(m, n))

    Returns
    -------
    columns : (k,) the chosen columns
    weights : (k,) their weights, > 0
    error : the relative residual reached; raises if it stays above ``rtol``
    """
    G, b = np.asarray(G, float), np.asarray(b, float)
    m, n = G.shape
    limit = min(m, n) if max_columns is None else int(max_columns)
    scale = float(np.linalg.norm(b))
    if scale == 0 or not np.isfinite(G).all() or not np.isfinite(b).all():
        raise fem.VoxmodalError("cubature: the training forces are zero or not finite")
    w = np.zeros(n)
    chosen: list[int] = []
    banned = np.zeros(n, bool)            # chosen, or in the span of the chosen
    qr = _GrowingQR(G, b, limit)
    residual = b.copy()
    while np.linalg.norm(residual) > rtol * scale and len(chosen) < limit:
        gradient = G.T @ residual
        gradient[banned] = -np.inf
        j = int(np.argmax(gradient))
        if gradient[j] <= 0:
            break                          # the NNLS optimum: no column lowers the residual
        banned[j] = True
        if not qr.append(j):
            continue                       # dependent on the chosen: it adds nothing
        chosen.append(j)
        while True:
            z = qr.solve()
            if np.all(z > 0):
                w[chosen] = z
                break
            old = w[chosen]
            neg = z <= 0
            step = np.min(old[neg] / (old[neg] - z[neg]))
            w[chosen] = old + step * (z - old)
            small = w[chosen] <= 1e-14 * max(w.max(), 1e-300)
            banned[np.asarray(chosen)[small]] = False
            qr.remove(np.flatnonzero(small))
            chosen = [c for c, drop in zip(chosen, small) if not drop]
            w[np.setdiff1d(np.arange(n), chosen)] = 0.0
            if not chosen:
                break
        residual = b - G[:, chosen] @ w[chosen]
    error = float(np.linalg.norm(residual) / scale)
    if error > rtol:
        raise fem.VoxmodalError(f"cubature: {len(chosen)} points match the training forces "
                                f"to {error:.1e} only (rtol {rtol:g}): give more points or a "
                                "larger rtol")
    columns = np.array(chosen, np.int64)
    return columns, w[columns], error


class _GrowingQR:
    """G[:, chosen] = Q R, Q (m, k) orthonormal, grown a column at a time; ``solve`` the
    least-squares weights R⁻¹ Qᵀ b of the chosen columns."""

    def __init__(self, G, b, limit):
        self.G, self.b = G, b
        self.Q = np.empty((G.shape[0], min(limit, G.shape[0])))
        self.R = np.zeros((self.Q.shape[1], self.Q.shape[1]))
        self.Qb = np.empty(self.Q.shape[1])
        self.k = 0

    def append(self, j) -> bool:
        k, g = self.k, self.G[:, j]
        if k == self.Q.shape[1]:
            return False
        Q = self.Q[:, :k]
        r = Q.T @ g
        v = g - Q @ r
        again = Q.T @ v                   # twice is enough (Giraud et al. 2005)
        v -= Q @ again
        norm = float(np.linalg.norm(v))
        if not norm > 1e-10 * float(np.linalg.norm(g)):
            return False
        self.Q[:, k], self.R[:k, k], self.R[k, k] = v / norm, r + again, norm
        self.Qb[k] = self.Q[:, k] @ self.b
        self.k += 1
        return True

    def remove(self, positions) -> None:
        """Drop the chosen columns at ``positions`` (Givens rotations: O(m k) each)."""
        Q, R = self.Q[:, :self.k], self.R[:self.k, :self.k]
        for i in sorted(positions, reverse=True):
            Q, R = qr_delete(Q, R, int(i), which="col")
        self.k = k = R.shape[0]
        self.Q[:, :k], self.R[:k, :k] = Q[:, :k], R[:k, :k]
        self.R[:, k:] = 0.0
        self.Qb[:k] = self.Q[:, :k].T @ self.b

    def solve(self) -> np.ndarray:
        k = self.k
        return solve_triangular(self.R[:k, :k], self.Qb[:k], check_finite=False)
