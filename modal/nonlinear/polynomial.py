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

from voxmodal.fem.kernels import compiled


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


@compiled()
def _sort3(a, b, c):  # pragma: no cover - compiled
    if a > b:
        a, b = b, a
    if b > c:
        b, c = c, b
    if a > b:
        a, b = b, a
    return a, b, c


@compiled()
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


@compiled(fastmath=True)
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


@compiled(fastmath=True)
def _gradient(c3, c4, q, iu, ju, start):  # pragma: no cover - compiled
    _, f, g = _pair_gradient(c3, c4, q, iu, ju, start)
    for p in range(iu.size):                 # f = direct + Jᵀ g
        f[iu[p]] += g[p] * q[ju[p]]
        f[ju[p]] += g[p] * q[iu[p]]
    return f


def squares(c3: np.ndarray, c4: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of :func:`energy`'s staircases as full symmetric squares, for the Hessian: row
    a of the cubic and row p = (a, b) of the quartic, each a triangle over the pairs of
    indices ≥ a (resp. b), become (r−a)² and (r−b)² matrices S with S q[b:] = row · ∂z/∂q; the
    quartic rows sharing b are stacked, so each b is one contiguous ((b+1)(r−b), r−b) matrix.
    About twice the quartic's size (1.9 MB in float32 at r = 48), made once per model.

    >>> import numpy as np
    >>> S3, S4 = squares(np.arange(4.0), np.arange(5.0))     # r = 2
    >>> S3.tolist()      # row 0: [[2·c000, c001], [c001, 2·c011]]; row 1: [2·c111]
    [0.0, 1.0, 1.0, 4.0, 6.0]
    """
    r = _size_of(c3, c4)
    i, j, _ = pair_index(r)
    return _squares(np.asarray(c3), np.asarray(c4), i, j, r)


def _size_of(c3, c4) -> int:
    r = int(round((6 * c3.size) ** (1 / 3)))
    for guess in range(max(r - 2, 1), r + 3):
        if sizes(guess) == (c3.size, c4.size):
            return guess
    raise ValueError(f"{c3.size} cubic and {c4.size} quartic coefficients are no r's")


@compiled()
def _spread(k, c, d, base, n, S):  # pragma: no cover - compiled
    """Coefficient k of z_(c,d) (offsets from the row's first index) into the square S."""
    if c == d:
        S[base + c * n + c] = 2 * k
    else:
        S[base + c * n + d] = k
        S[base + d * n + c] = k


@compiled()
def _squares(c3, c4, iu, ju, r):  # pragma: no cover - compiled
    n3, n4 = 0, 0
    for b in range(r):
        n3 += (r - b) ** 2
        n4 += (b + 1) * (r - b) ** 2
    S3, S4 = np.zeros(n3, c3.dtype), np.zeros(n4, c4.dtype)
    idx, base = 0, 0
    for a in range(r):
        n = r - a
        for c in range(n):
            for d in range(c, n):
                _spread(c3[idx], c, d, base, n, S3)
                idx += 1
        base += n * n
    first = np.zeros(r + 1, np.int64)         # where each b's stack begins
    for b in range(r):
        first[b + 1] = first[b] + (b + 1) * (r - b) ** 2
    idx = 0
    for p in range(iu.size):
        a, b = iu[p], ju[p]
        n = r - b
        for c in range(n):
            for d in range(c, n):
                _spread(c4[idx], c, d, first[b] + a * n * n, n, S4)
                idx += 1
    return S3, S4


@numba.njit(fastmath=True, inline="always")
def _dot(x, y):  # pragma: no cover - compiled
    s = x[0] - x[0]
    for t in range(x.size):
        s += x[t] * y[t]
    return s


@compiled(fastmath=True)
def _hessian(c3, c4, S3, S4, q, iu, ju, start):  # pragma: no cover - compiled
    r, P = q.size, iu.size
    _, _, g = _pair_gradient(c3, c4, q, iu, ju, start)
    X = np.zeros((r, r), q.dtype)         # C J + Jᵀ K J; the Hessian is X + Xᵀ + Σ g ∂²z
    off = 0
    for a in range(r):                    # row a of C J: S_a q[a:]
        n = r - a
        for j in range(n):
            X[a, a + j] += _dot(S3[off:off + n], q[a:])
            off += n
    off = 0
    for b in range(r):                    # rows (a, b) of K J, then Jᵀ: row p of J has q_b
        n = r - b                         # at a and q_a at b (2q_a if a = b)
        for a in range(b + 1):
            for j in range(n):
                w = _dot(S4[off:off + n], q[b:])
                off += n
                X[a, b + j] += q[b] * w
                X[b, b + j] += q[a] * w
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


def hessian(c3: np.ndarray, c4: np.ndarray, q: np.ndarray,
            square_rows: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """∂²/∂q² of :func:`energy`, (r, r) symmetric, float64; ``square_rows`` from
    :func:`squares` (made here when not given: pass them when calling repeatedly).

    >>> import numpy as np
    >>> c3, c4 = np.zeros(sizes(2)[0]), np.zeros(sizes(2)[1])
    >>> c3[1], c4[-1] = 2.0, 3.0            # 2 q₀² q₁ + 3 q₁⁴
    >>> hessian(c3, c4, np.array([1.0, 2.0])).tolist()     # [[4q₁, 4q₀], [4q₀, 36q₁²]]
    [[8.0, 4.0], [4.0, 144.0]]
    """
    q, iu, ju, start = _tables(c3, c4, q)
    S3, S4 = squares(c3, c4) if square_rows is None else square_rows
    if S3.dtype != c3.dtype or S4.dtype != c4.dtype:
        raise ValueError(f"square rows in {S3.dtype}, coefficients in {c3.dtype}: one dtype")
    return _hessian(c3, c4, S3, S4, q, iu, ju, start).astype(float)
