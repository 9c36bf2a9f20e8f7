"""LOBPCG preconditioned by GAMG: the lowest modes without any factorization.

For levels whose Cholesky factor does not fit in memory. Why not SLEPc's EPSLOBPCG: on the
phantom (a thin curved sheet) with a GAMG preconditioner it stops with "sygvd: info=81" at
every block size, restart and locking setting tried (4×, 50 modes): its projected mass matrix
of [X, W, P] loses definiteness once W and P become nearly dependent on X. Here the
Rayleigh–Ritz basis is kept M-orthonormal explicitly (SVQB with dependent directions dropped,
as in Duersch, Shao, Yang & Gu, SISC 2018), so each projected problem is a standard symmetric
one that cannot break down. Only unconverged columns are iterated (soft locking); a column
counts as converged at ``tol``, at the round-off level of its residual, or when it has stalled
within the round-off allowance of :func:`modal.eigen.checks.verify`. The block carries a few guard
vectors beyond the wanted ``k`` (faster convergence of the last wanted modes).

Two details decide how fast it converges on the soft, thin phantom (50 modes, GMG cycle):

- Each preconditioned residual is scaled to unit length before it is orthogonalized. The
  residuals of the lowest (softest) modes are many orders smaller than those of the highest
  ones, and SVQB's "numerically zero" test is relative to the largest column: unscaled, the
  lowest mode's direction was dropped three iterations in four and its residual fell in steps
  (2× level: 46 → 23 iterations, 40 → 28 s).
- K·X and K·W are formed afresh each iteration (K·X by a Rayleigh–Ritz on X's span), never
  carried through the three-term updates: a carried K·P drifted by ε‖K‖ per iteration, which
  against the lowest λ (many orders below ‖K‖/‖M‖) stalled the lowest mode near 1e-7 and,
  with an assembled K at 4×, kept it oscillating for 369 iterations (43 with fresh products).
  P's own projection PᵀKP comes from the small space instead (below): it is rebuilt from each
  iteration's fresh products, so it does not drift (the same case: 42 iterations).

Each iteration reads the n-row blocks as few times as it can, since at 1× its dense passes
took more time than the multigrid cycle. The search directions P are built M-orthogonal to
the new Ritz vectors in the small space (Duersch et al.'s construction: P = S C with C the
Ritz coefficients' W, P part made orthogonal to them), so P needs no Gram–Schmidt and no
K·P product — PᵀKP = CᵀHC of the last projection; W is orthogonalized against X and P once,
and again only where a bound on what the first pass left says so; the residuals and their
norms come from one pass. At 1× (50 modes, 2 V-cycles a column, the same 24 iterations)
that took the solve from 83 to 70 s.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from scipy.sparse.linalg import norm as sparse_norm

from fem import VoxmodalError
from fem.sparse import product

from .block import Rows
from .checks import RIGID_TOL, diagonal_entries, one_norm, roundoff_level, row_chunks
from .dense import inner, residual_in_place, take_columns, update

DROP = 1e-12  # relative eigenvalue of the Gram matrix below which a direction is dependent
STALL = 4     # iterations without halving its residual after which a column at round-off stops
#               (8 before: at 2x the same residuals, 48 → 44 iterations, 47 → 44 s)
NEAR_FLOOR = 1e3   # residual / round-off level below which the level is formed afresh
#                   (acceptance needs it at 64×; it drifted ≤ 1.3× from start to end at 2x)
LEFT_OVER = 1e-12  # the component along X and P one Gram–Schmidt pass may leave in W
RESTART = 10  # growth of the largest wanted residual over its lowest that drops P


def guard_columns(k: int) -> int:
    """The guard vectors LOBPCG's block carries beyond the ``k`` wanted ones."""
    return max(4, k // 5)


class _Space:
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
        """Column 2-norms without an (n, m) temporary."""
        return np.sqrt(self.reduce(np.einsum("ij,ij->j", A, A)))

    def mass_norm(self) -> float:
        """‖M‖₁ over all rows."""
        return self.rows.maximum(float(sparse_norm(self.M, 1)) if self.M.shape[0] else 0.0)


def _unit_columns(S: _Space, W: np.ndarray) -> np.ndarray:
    """W with each column scaled to unit length, in place (a zero column stays zero)."""
    norms = S.norms(W)
    W *= np.divide(1.0, norms, out=np.zeros_like(norms), where=norms > 0)
    return W


def _transform(A: np.ndarray, T: np.ndarray | None = None,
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


def _subtract(U: np.ndarray, B: np.ndarray, c: np.ndarray) -> None:
    """U −= B c in place (no (n, m) temporary)."""
    update(U, B, c, -1.0, 1.0)


def _svqb_matrix(G: np.ndarray, conditioning: bool = False):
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


def _svqb(M, U: np.ndarray) -> np.ndarray:
    """U made M-orthonormal, in U's memory; dependent columns dropped."""
    return _transform(U, _svqb_matrix(M.gram(U, U)))


def _project_out(M, U: np.ndarray, bases: list[np.ndarray]) -> np.ndarray:
    """One classical Gram–Schmidt pass: U −= Σ B (BᵀMU) in place; the squared M-norms it
    removed from each column."""
    coefficients = [M.gram(B, U) for B in bases]
    for B, c in zip(bases, coefficients):
        _subtract(U, B, c)
    return sum(np.einsum("ij,ij->j", c, c) for c in coefficients)


def _orthonormal_to(M, U: np.ndarray, bases: list[np.ndarray]) -> np.ndarray:
    """U made M-orthonormal and M-orthogonal to the M-orthonormal ``bases``, in U's memory.

    One Gram–Schmidt pass, and a second only where the first could have left more than
    LEFT_OVER of a column along the bases. One pass leaves about ε·(before/after) of each
    column's M-norm there (the norm it had over the norm it kept), and the SVQB that follows
    can stretch that by 1/√θ_min of the block's scaled Gram matrix; both are known without a
    further pass — what was taken is the coefficients' norm, what is left the Gram matrix
    the SVQB needs anyway. The second pass reads every basis block twice more."""
    removed = _project_out(M, U, bases)
    G = M.gram(U, U)
    T, stretch = _svqb_matrix(G, conditioning=True)
    kept = np.maximum(np.diag(G), 1e-300)
    if np.finfo(float).eps * np.sqrt((kept + removed) / kept).max() * stretch > LEFT_OVER:
        _project_out(M, U, bases)
        T = _svqb_matrix(M.gram(U, U))
    return _transform(U, T)


def _projected(S: _Space, lam: np.ndarray, residual_part: list[np.ndarray],
               blocks: list[np.ndarray], K, last: np.ndarray | None = None) -> np.ndarray:
    """Sᵀ K S for S = [X, blocks] — X the Ritz vectors of its span (values ``lam``, residuals
    R = KX − MXΛ), each block B M-orthogonal to X, ``residual_part`` the RᵀB — with one K
    product alive at a time: XᵀKX = Λ and XᵀKB = (R + MXΛ)ᵀB = RᵀB, so neither K X nor R is
    needed here, and each K B only while the blocks after it are multiplied (upper blocks
    only: H is symmetric). ``last``, if given, is the last block's own BᵀKB, known without a
    product (the search directions' from the previous projection)."""
    sizes = np.cumsum([0, len(lam)] + [B.shape[1] for B in blocks])
    H = np.zeros((sizes[-1], sizes[-1]))
    H[:len(lam), :len(lam)] = np.diag(lam)
    for i, Bi in enumerate(blocks):
        own = slice(sizes[i + 1], sizes[i + 2])
        H[:len(lam), own] = residual_part[i]
        H[own, :len(lam)] = H[:len(lam), own].T
        if last is not None and i == len(blocks) - 1:
            H[own, own] = 0.5 * (last + last.T)
            continue
        KB = product(K, Bi)
        for j in range(i, len(blocks)):
            other = slice(sizes[j + 1], sizes[j + 2])
            block = S.inner(blocks[j], KB)
            if i == j:
                block = 0.5 * (block + block.T)
            H[other, own] = block
            H[own, other] = block.T
        del KB
    return H


def _search_directions(M: _Space, P: np.ndarray, active: np.ndarray,
                       carried: tuple[np.ndarray, np.ndarray]):
    """(P', P'ᵀKP'): the active columns of P made M-orthonormal (SVQB, in P's memory), and
    their projected K from the last projection — P = S C for that projection's M-orthonormal
    basis S and ``carried`` = (C, SᵀKS), so P'ᵀKP' = T'ᵀ (CᵀHC) T' needs no K product."""
    C, H = carried
    P = _transform(P, keep=active) if not active.all() else P
    C = C[:, active]
    T = _svqb_matrix(M.gram(P, P))
    CT = C @ T
    return _transform(P, T), CT.T @ H @ CT


def _combine(parts: list[np.ndarray], Z: np.ndarray) -> np.ndarray:
    """[parts] @ Z without stacking the parts (no temporary block)."""
    out = np.empty((len(parts[0]), Z.shape[1]))
    bounds = np.cumsum([0] + [part.shape[1] for part in parts])
    for i, part in enumerate(parts):
        update(out, part, Z[bounds[i]:bounds[i + 1]], 1.0, float(i > 0))
    return out


def _step(M: _Space, X: np.ndarray, blocks: list[np.ndarray], H: np.ndarray, m: int):
    """(X', P', (C, H)): the m lowest Ritz vectors X' = S Y of S = [X, blocks] (X's memory)
    and the new search directions P' = S C, C = (I − YYᵀ)[0; Y_b], the blocks' part of Y with
    the Ritz vectors' own components removed — so P' is M-orthogonal to X' by construction
    and needs no Gram–Schmidt against it (Duersch, Shao, Yang & Gu, SISC 2018), and P'ᵀKP' =
    CᵀHC is known without a product."""
    _, Z = la.eigh(H)
    Y = Z[:, :m]
    coupling = Y[m:].T @ Y[m:]
    C = -Y @ coupling
    C[m:] += Y[m:]
    P = _combine(blocks, Y[m:])    # the blocks' part of S Y (standard LOBPCG's P)
    X = _transform(X, Y[:m])       # in place: S Y = X Y_x + P
    X += P
    _subtract(P, X, coupling)      # P − S Y (Y_bᵀ Y_b) = S C
    return X, P, (C, H)


def _residuals(M: _Space, X: np.ndarray, KX: np.ndarray, lam: np.ndarray, k_norm: float,
               rigid_level: float):
    """(R, relative residuals, scale) of the Ritz block X (values ``lam``, M-orthonormal):
    R = KX − MXΛ formed in KX's memory — with a lumped M in one pass over X and KX that also
    sums the squares of MX, R and X (memory: LOBPCG's blocks are its peak)."""
    if M.d is not None:
        square_mx, square_r, square_x = M.reduce(residual_in_place(X, KX, M.d, lam))
    else:
        MX = M @ X
        square_mx = M.reduce(np.einsum("ij,ij->j", MX, MX))
        KX -= MX * lam
        del MX
        square_r, square_x = M.reduce(np.einsum("ij,ij->j", KX, KX)), M.norms(X) ** 2
    rigid = np.abs(lam) <= rigid_level
    scale = np.where(rigid, k_norm * np.sqrt(square_x), np.abs(lam) * np.sqrt(square_mx))
    return KX, np.sqrt(square_r) / scale, scale


def _columns(A: np.ndarray, active: np.ndarray, dtype=None) -> np.ndarray:
    """A's active columns in ``dtype`` (default A's): A itself when all are and the type is
    A's (no copy); a float32 cycle gets float32 columns straight away (no double copy beside
    R: at 2.8 M DOF that copy put the peak 1.3 GB higher), in one threaded pass."""
    dtype = A.dtype if dtype is None else np.dtype(dtype)
    if active.all() and dtype == A.dtype:
        return A
    return take_columns(A, np.flatnonzero(active), dtype)


def _rayleigh_ritz(K, M, X: np.ndarray):
    """(X, K X, λ): X rotated (in place) to the Ritz vectors of its span, exactly
    M-orthonormal, with K X formed afresh — the residuals must not inherit the drift of the
    three-term recurrences — and the Ritz values."""
    KX = product(K, X)
    G = M.gram(X, X)
    H = M.inner(X, KX)
    lam, Z = la.eigh(0.5 * (H + H.T), 0.5 * (G + G.T))
    return _transform(X, Z), _transform(KX, Z), lam


def _roundoff_levels(K, X: np.ndarray, residual: np.ndarray, level: np.ndarray | None,
                     norms) -> np.ndarray:
    """Each column's round-off level ε‖|K||x|‖: all of them the first time (``level`` None),
    then only where the floor can decide — an unscaled ``residual`` within NEAR_FLOOR of the
    last level. ‖|K||x|‖ of an M-unit x barely moves as x converges (it is |x| against |K|'s
    rows, not x's smoothness), and forming it every iteration cost 11% of the solve (2x
    level, 50 modes)."""
    if level is None:
        return roundoff_level(K, X, factor=1.0, norms=norms)
    near = np.flatnonzero(residual <= NEAR_FLOOR * level)
    if len(near):
        level = level.copy()
        level[near] = roundoff_level(K, X, factor=1.0, which=near, norms=norms)
    return level


def _restart_guard(lowest: float, worst: float) -> tuple[float, bool]:
    """(new lowest, restart?): drop the search directions P when the largest wanted residual
    grew RESTART-fold over its lowest — the three-term basis went ill-conditioned near
    round-off (seen with a strong multigrid preconditioner at tol 1e-10)."""
    if worst > RESTART * lowest:
        return worst, True
    return min(lowest, worst), False


def lobpcg_modes(K: sp.spmatrix, M: sp.spmatrix, k: int, X0: np.ndarray | None,
                 precondition, tol: float, max_it: int = 2000, extra: int | None = None,
                 seed: int = 0, progress=None, history: list | None = None, operator=None,
                 rows: Rows | None = None):
    """The k lowest eigenpairs of (K, M): ``(λ, X, meta)``, X M-orthonormal.

    ``precondition(R)`` approximates K⁻¹R for a block R (e.g. one GAMG V-cycle per column);
    its ``dtype`` attribute, if any, is the precision it works in (R's columns are handed over
    in it).
    ``K`` is sparse or matrix-free (:class:`fem.ElasticOperator`, whose entrywise bound then
    serves the norms of the convergence test). ``operator``, if given, forms the products K·X
    instead of ``K`` (e.g. the multigrid's finest level); ``K`` then serves the norms only.
    ``history``, if given, gets ``(iteration, n_converged, largest wanted residual)`` rows.
    ``rows`` (:class:`modal.eigen.block.Rows`), under MPI: the blocks, ``M``, ``X0`` and the
    products are this rank's rows (``K`` and ``operator`` multiply them so, and give the
    global ``one_norm()``; see :mod:`modal.eigen.parallel`), every inner product summed.
    """
    K, M_sparse = sp.csr_matrix(K) if sp.issparse(K) else K, sp.csr_matrix(M)
    M = _Space(M_sparse, rows)
    Kx = K if operator is None else operator
    # the floors' |K||x| from the assembled K where there is one (node blocks: 3× faster
    # than the matrix-free bound at 1x, and that bound's floor is up to 2× higher)
    K_bound = Kx if sp.issparse(Kx) else K
    n = M_sparse.shape[0]     # this rank's rows (all serially)
    m = min(k + (extra if extra is not None else guard_columns(k)), M.rows.n // 3)
    if m < k:
        raise VoxmodalError(f"LOBPCG needs n ≥ 3k: {M.rows.n} DOF is too few for {k} modes")
    k_norm = one_norm(K)
    rigid_level = RIGID_TOL * k_norm / M.mass_norm()
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, m))
    if X0 is not None:
        X[:, :min(m, X0.shape[1])] = X0[:, :m]
    del X0   # the caller may hand over its only reference: one block less at the peak
    X = _svqb(M, X)
    X, KX, lam = _rayleigh_ritz(Kx, M, X)
    P, carried = None, None   # search directions, and their (C, H) in the last projection
    best, stalled = np.full(m, np.inf), np.zeros(m, dtype=int)
    lowest = np.inf   # the smallest largest-wanted-residual so far (restart guard)
    level = None      # each column's round-off level ε‖|K||x|‖ (see _roundoff_levels)
    for it in range(1, max_it + 1):
        R, res, scale = _residuals(M, X, KX, lam, k_norm, rigid_level)
        del KX                         # R took its memory
        # converged: below tol, below the round-off level ε‖|K||x|‖, or stalled for STALL
        # iterations within verify's round-off allowance (64 times that level)
        level = _roundoff_levels(K_bound, X, res * scale, level, M.norms)
        floor = level / scale
        improved = res < 0.5 * best
        best = np.where(improved, res, best)
        stalled = np.where(improved, 0, stalled + 1)
        done = (res <= np.maximum(tol, floor)) | ((res <= 64 * floor) & (stalled >= STALL))
        if history is not None:
            history.append((it, int(done[:k].sum()), float(res[:k].max())))
        if progress is not None:
            progress(int(done[:k].sum()))
        if done[:k].all():
            return lam[:k], X[:, :k], {"iterations": it, "block": m, "n_converged": int(k),
                                       "residual_max": float(res[:k].max())}
        active = ~done
        lowest, restart = _restart_guard(lowest, float(res[:k].max()))
        if restart:
            P = None
        W = _unit_columns(M, precondition(_columns(R, active, getattr(precondition, "dtype",
                                                                   None))))
        bases, known = [X], None
        if P is not None:   # P is spent here (compacted, made orthonormal in its memory)
            P, known = _search_directions(M, P, active, carried)
            bases.append(P)
        blocks = [_orthonormal_to(M, W, bases), *bases[1:]]   # [W, P]: M-orthogonal to X
        del W, P, bases
        residual_part = [M.inner(R, B) for B in blocks]   # XᵀK B = RᵀB: R is spent after this
        del R                          # peak: X, W, P and one K product (or the cycle's)
        H = _projected(M, lam, residual_part, blocks, Kx, known)
        X, P, carried = _step(M, X, blocks, H, m)
        del blocks
        X, KX, lam = _rayleigh_ritz(Kx, M, X)
    raise VoxmodalError(f"LOBPCG: {int(done[:k].sum())} of {k} modes converged in {max_it} "
                        f"iterations (largest residual {res[:k].max():.2e})")
