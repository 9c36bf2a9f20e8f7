"""Cubic and quartic polynomials in r variables stored by their unique monomials, with their
value, gradient and Hessian in one pass over the coefficients.

A cubic Σ_{a≤b≤c} c3 q_a q_b q_c keeps C(r+2, 3) coefficients and a quartic Σ_{a≤b≤c≤d}
c4 q_a q_b q_c q_d keeps C(r+3, 4) — at r = 48, 19,600 and 249,900, a megabyte in float32,
against the 5.5 MB of the same quartic as a symmetric form on the pair products (and 21 MB as
a 4-index table). Both are in lexicographic order, so with the pairs z = (q_i q_j)_{i≤j} also
in lexicographic order the cubic is Σ_a q_a (C z)_a and the quartic zᵀ K z, where row a of C
and row p = (a, b) of K are contiguous runs of coefficients against the suffix of z from the
pair (a, a), resp. (b, b): staircase matrices. Each row is one contiguous dot product and one
contiguous update, which vectorize — the gradient costs two multiply-adds per coefficient.
"""

from __future__ import annotations

from functools import lru_cache

import numba
import numpy as np


def sizes(r: int) -> tuple[int, int]:
    """The numbers of cubic and quartic monomials in ``r`` variables.

    >>> sizes(48)
    (19600, 249900)
    """
    return r * (r + 1) * (r + 2) // 6, r * (r + 1) * (r + 2) * (r + 3) // 24


@lru_cache(maxsize=16)
def pair_index(r: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i, j, start): the pairs i ≤ j in lexicographic order, and ``start[b]`` the index of
    the pair (b, b) — where the pairs of indices ≥ b begin (``start[r]`` = their number).

    >>> i, j, start = pair_index(3)
    >>> i.tolist(), j.tolist(), start.tolist()
    ([0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2], [0, 3, 5, 6])
    """
    i, j = np.triu_indices(r)
    start = np.concatenate([[0], np.cumsum(np.arange(r, 0, -1))])
    out = i.astype(np.int64), j.astype(np.int64), start.astype(np.int64)
    for a in out:                       # shared by every call (cached): read-only
        a.setflags(write=False)
    return out


def from_pair_forms(linear_pairs: np.ndarray, pair_form: np.ndarray) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """The unique-monomial coefficients (c3, c4) of qᵀ A z + ½ zᵀ B z, with z the pairs of
    :func:`pair_index`, A (r, P) and B (P, P) symmetric.

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> r, P = 3, 6
    >>> A, B = rng.normal(size=(r, P)), rng.normal(size=(P, P))
    >>> B = B + B.T
    >>> q = rng.normal(size=r)
    >>> i, j, _ = pair_index(r)
    >>> z = q[i] * q[j]
    >>> c3, c4 = from_pair_forms(A, B)
    >>> bool(np.isclose(energy(c3, c4, q), q @ A @ z + 0.5 * z @ B @ z))
    True
    """
    r = linear_pairs.shape[0]
    i, j, start = pair_index(r)
    if linear_pairs.shape != (r, i.size) or pair_form.shape != (i.size, i.size):
        raise ValueError(f"shapes {linear_pairs.shape}, {pair_form.shape}: need ({r}, {i.size}) "
                         f"and ({i.size}, {i.size})")
    return _from_pair_forms(np.asarray(linear_pairs, float), np.asarray(pair_form, float),
                            i, j, start, *sizes(r))


@numba.njit(cache=True)
def _sort3(a, b, c):  # pragma: no cover - compiled
    if a > b:
        a, b = b, a
    if b > c:
        b, c = c, b
    if a > b:
        a, b = b, a
    return a, b, c


@numba.njit(cache=True)
def _from_pair_forms(A, B, iu, ju, start, n3, n4):  # pragma: no cover - compiled
    r, P = A.shape
    # rank of (a ≤ b ≤ c ≤ d): the rows of the pairs before (a, b), then (c, d)'s place in
    # the suffix from (b, b); rows of a cubic's leading index a likewise
    before4 = np.zeros(P + 1, np.int64)
    for p in range(P):
        before4[p + 1] = before4[p] + P - start[ju[p]]
    c3, c4 = np.zeros(n3), np.zeros(n4)
    row3 = np.zeros(r + 1, np.int64)
    for a in range(r):
        row3[a + 1] = row3[a] + P - start[a]
    for k in range(r):
        for p in range(P):
            a, b, c = _sort3(k, iu[p], ju[p])
            c3[row3[a] + start[b] + c - b - start[a]] += A[k, p]
    for p in range(P):
        for s in range(p, P):
            w = B[p, s] if s > p else 0.5 * B[p, p]
            x = np.sort(np.array([iu[p], ju[p], iu[s], ju[s]]))
            lead = start[x[0]] + x[1] - x[0]               # the pair (a, b)
            c4[before4[lead] + start[x[2]] + x[3] - x[2] - start[x[1]]] += w
    return c3, c4


@numba.njit(fastmath=True, inline="always")
def _dot_update(row, x, y, alpha):  # pragma: no cover - compiled
    """Σ row·x, and y += alpha·row, in one pass (vectorized: all slices start at index 0)."""
    s = alpha - alpha
    for t in range(row.size):
        k = row[t]
        s += k * x[t]
        y[t] += k * alpha
    return s


@numba.njit(cache=True, fastmath=True)
def _pair_gradient(c3, c4, q, iu, ju, start):  # pragma: no cover - compiled
    """z, the cubic's direct part (C z)_a, and g = ∂(value)/∂z at fixed direct q_a."""
    r, P = q.size, iu.size
    z = np.empty(P, q.dtype)
    for p in range(P):
        z[p] = q[iu[p]] * q[ju[p]]
    g = np.zeros(P, q.dtype)
    direct = np.zeros(r, q.dtype)
    idx = 0
    for a in range(r):
        n = P - start[a]
        direct[a] = _dot_update(c3[idx:idx + n], z[start[a]:], g[start[a]:], q[a])
        idx += n
    idx = 0
    for p in range(P):
        st = start[ju[p]]
        n = P - st
        s = _dot_update(c4[idx:idx + n], z[st:], g[st:], z[p])
        g[p] += s            # after the pass: the row reaches g[p] itself when a = b
        idx += n
    return z, direct, g


@numba.njit(cache=True, fastmath=True)
def _gradient(c3, c4, q, iu, ju, start):  # pragma: no cover - compiled
    _, f, g = _pair_gradient(c3, c4, q, iu, ju, start)
    for p in range(iu.size):                 # f = direct + Jᵀ g
        f[iu[p]] += g[p] * q[ju[p]]
        f[ju[p]] += g[p] * q[iu[p]]
    return f


@numba.njit(cache=True, fastmath=True)
def _row_jacobian(row, b, q, w):  # pragma: no cover - compiled
    """w += row · ∂z/∂q for a staircase row over the pairs from (b, b): (r,)."""
    r = q.size
    idx = 0
    for c in range(b, r):
        n = r - c
        s = _dot_update(row[idx:idx + n], q[c:], w[c:], q[c])
        w[c] += s
        idx += n


@numba.njit(cache=True, fastmath=True)
def _hessian(c3, c4, q, iu, ju, start):  # pragma: no cover - compiled
    r, P = q.size, iu.size
    _, _, g = _pair_gradient(c3, c4, q, iu, ju, start)
    X = np.zeros((r, r), q.dtype)         # C J + Jᵀ K J; the Hessian is X + Xᵀ + Σ g ∂²z
    w = np.zeros(r, q.dtype)
    idx = 0
    for a in range(r):
        n = P - start[a]
        w[:] = 0
        _row_jacobian(c3[idx:idx + n], a, q, w)
        X[a] += w
        idx += n
    idx = 0
    for p in range(P):
        a, b = iu[p], ju[p]
        n = P - start[b]
        w[:] = 0
        _row_jacobian(c4[idx:idx + n], b, q, w)
        X[a] += q[b] * w                  # row p of J has q_b at a and q_a at b (2q_a if a = b)
        X[b] += q[a] * w
        idx += n
    H = X + X.T
    for p in range(P):
        H[iu[p], ju[p]] += g[p]
        H[ju[p], iu[p]] += g[p]
    return H


def _tables(c3, c4, q):
    q = np.asarray(q)
    n3, n4 = sizes(q.size)
    if c3.shape != (n3,) or c4.shape != (n4,) or c3.dtype != c4.dtype:
        raise ValueError(f"coefficients {c3.shape} {c3.dtype}, {c4.shape} {c4.dtype}: need "
                         f"({n3},) and ({n4},) of one dtype for r = {q.size}")
    return (q.astype(c3.dtype),) + pair_index(q.size)


def energy(c3: np.ndarray, c4: np.ndarray, q: np.ndarray) -> float:
    """The value Σ c3 q_a q_b q_c + Σ c4 q_a q_b q_c q_d.

    >>> import numpy as np
    >>> c3, c4 = np.zeros(sizes(2)[0]), np.zeros(sizes(2)[1])
    >>> c3[1], c4[-1] = 2.0, 3.0            # 2 q₀ q₀ q₁ + 3 q₁⁴
    >>> energy(c3, c4, np.array([1.0, 2.0]))
    52.0
    """
    q, iu, ju, start = _tables(c3, c4, q)
    z, direct, g = _pair_gradient(c3, c4, q, iu, ju, start)
    # Σ_a q_a (C z)_a, and zᵀ K z from g = Cᵀq + (K + Kᵀ) z: ½ zᵀ(g − Cᵀq)
    cubic = float(np.dot(q.astype(float), direct))
    return cubic + 0.5 * (float(np.dot(z.astype(float), g)) - cubic)


def gradient(c3: np.ndarray, c4: np.ndarray, q: np.ndarray) -> np.ndarray:
    """∂/∂q of :func:`energy`, (r,) float64 (computed in the coefficients' precision).

    >>> import numpy as np
    >>> c3, c4 = np.zeros(sizes(2)[0]), np.zeros(sizes(2)[1])
    >>> c3[1], c4[-1] = 2.0, 3.0            # 2 q₀² q₁ + 3 q₁⁴
    >>> gradient(c3, c4, np.array([1.0, 2.0])).tolist()     # (4 q₀ q₁, 2 q₀² + 12 q₁³)
    [8.0, 98.0]
    """
    return _gradient(c3, c4, *_tables(c3, c4, q)).astype(float)


def hessian(c3: np.ndarray, c4: np.ndarray, q: np.ndarray) -> np.ndarray:
    """∂²/∂q² of :func:`energy`, (r, r) symmetric, float64.

    >>> import numpy as np
    >>> c3, c4 = np.zeros(sizes(2)[0]), np.zeros(sizes(2)[1])
    >>> c3[1], c4[-1] = 2.0, 3.0            # 2 q₀² q₁ + 3 q₁⁴
    >>> hessian(c3, c4, np.array([1.0, 2.0])).tolist()     # [[4q₁, 4q₀], [4q₀, 36q₁²]]
    [[8.0, 4.0], [4.0, 144.0]]
    """
    return _hessian(c3, c4, *_tables(c3, c4, q)).astype(float)
