"""LOBPCG preconditioned by GAMG: the lowest modes without any factorization.

For levels whose Cholesky factor does not fit in memory. Why not SLEPc's EPSLOBPCG: on the
phantom (a thin curved sheet) with a GAMG preconditioner it stops with "sygvd: info=81" at
every block size, restart and locking setting tried (4×, 50 modes): its projected mass matrix
of [X, W, P] loses definiteness once W and P become nearly dependent on X. Here the
Rayleigh–Ritz basis is kept M-orthonormal explicitly (SVQB with dependent directions dropped,
as in Duersch, Shao, Yang & Gu, SISC 2018), so each projected problem is a standard symmetric
one that cannot break down (:mod:`modal.eigen.subspace`). A column counts as converged at
``tol``, at the round-off level of its residual, or when it has stalled within the round-off
allowance of :func:`modal.eigen.checks.verify`; converged columns are locked (hard locking):
they leave the block — no more products, Rayleigh–Ritz or updates — and the active columns'
new directions are kept M-orthogonal to them. (Soft locking, which only stopped
preconditioning them, kept the whole block in every product and projection: at 2.8 M DOF the
last seven iterations, with 11–25 of 60 columns active, took 127 s, locked 85 s.)
The block carries a few guard vectors beyond the wanted ``k`` (faster convergence of the last
wanted modes).

Two details decide how fast it converges on the soft, thin phantom (50 modes, GMG cycle):

- Each preconditioned residual is scaled to unit length before it is orthogonalized. The
  residuals of the lowest (softest) modes are many orders smaller than those of the highest
  ones, and SVQB's "numerically zero" test is relative to the largest column: unscaled, the
  lowest mode's direction was dropped three iterations in four and its residual fell in steps
  (2× level: 46 → 23 iterations, 40 → 28 s).
- K·X and K·W are formed afresh each iteration (and XᵀKX from the fresh K·X), never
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

from voxmodal.fem import VoxmodalError
from voxmodal.fem.sparse import product

from .block import Rows
from .checks import RIGID_TOL, one_norm, roundoff_level
from .dense import residual_in_place, scale_columns, take_columns
from .subspace import (
    MassSpace,
    combine,
    orthonormal_to,
    subtract,
    svqb,
    svqb_matrix,
    transform,
    unit_columns,
)

STALL = 4     # iterations without halving its residual after which a column at round-off stops
#               (8 before: at 2x the same residuals, 48 → 44 iterations, 47 → 44 s)
NEAR_FLOOR = 1e3   # residual / round-off level below which the level is formed afresh
#                   (acceptance needs it at 64×; it drifted ≤ 1.3× from start to end at 2x)
RESTART = 10  # growth of the largest wanted residual over its lowest that drops P
ORTHONORMAL = 1e-12   # |XᵀMX − I| beyond which the Ritz block is made M-orthonormal again


def guard_columns(k: int) -> int:
    """The guard vectors LOBPCG's block carries beyond the ``k`` wanted ones."""
    return max(4, k // 5)


def _projected(S: MassSpace, xx: np.ndarray, residual_part: list[np.ndarray],
               blocks: list[np.ndarray], K, last: np.ndarray | None = None) -> np.ndarray:
    """Sᵀ K S for S = [X, blocks] — X M-orthonormal with XᵀKX = ``xx`` (residuals
    R = KX − MXΛ, Λ its diagonal), each block B M-orthogonal to X, ``residual_part`` the
    RᵀB — with one K product alive at a time: XᵀKB = (R + MXΛ)ᵀB = RᵀB, so neither K X nor
    R is needed here, and each K B only while the blocks after it are multiplied (upper
    blocks only: H is symmetric). ``last``, if given, is the last block's own BᵀKB, known
    without a product (the search directions' from the previous projection)."""
    m = len(xx)
    sizes = np.cumsum([0, m] + [B.shape[1] for B in blocks])
    H = np.zeros((sizes[-1], sizes[-1]))
    H[:m, :m] = 0.5 * (xx + xx.T)
    for i, Bi in enumerate(blocks):
        own = slice(sizes[i + 1], sizes[i + 2])
        H[:m, own] = residual_part[i]
        H[own, :m] = H[:m, own].T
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


def _search_directions(M: MassSpace, P: np.ndarray, active: np.ndarray,
                       carried: tuple[np.ndarray, np.ndarray]):
    """(P', P'ᵀKP'): the active columns of P made M-orthonormal (SVQB, in P's memory), and
    their projected K from the last projection — P = S C for that projection's M-orthonormal
    basis S and ``carried`` = (C, SᵀKS), so P'ᵀKP' = T'ᵀ (CᵀHC) T' needs no K product."""
    C, H = carried
    P = transform(P, keep=active) if not active.all() else P
    C = C[:, active]
    T = svqb_matrix(M.gram(P, P))
    CT = C @ T
    return transform(P, T), CT.T @ H @ CT


def _step(M: MassSpace, X: np.ndarray, blocks: list[np.ndarray], H: np.ndarray, m: int):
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
    P = combine(blocks, Y[m:])    # the blocks' part of S Y (standard LOBPCG's P)
    X = scale_columns(transform(X, Y[:m]), np.ones(m), add=P)   # in place: S Y = X Y_x + P
    subtract(P, X, coupling)      # P − S Y (Y_bᵀ Y_b) = S C
    return X, P, (C, H)


def _residuals(M: MassSpace, X: np.ndarray, KX: np.ndarray, lam: np.ndarray, k_norm: float,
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
    M-orthonormal, with K X formed afresh, and the Ritz values — for the start block."""
    X, KX, _, lam, _ = _fresh_projection(K, M, X, rotate=True)
    return X, KX, lam


def _fresh_projection(K, M, X: np.ndarray, rotate: bool = False):
    """(X, K X, XᵀKX, its diagonal, rotated?) for the Ritz vectors X of the last projection,
    K X formed afresh — the residuals must not inherit the drift of the three-term
    recurrences. X = S Y is M-orthonormal up to S's rounding, and XᵀKX diagonal up to the
    last projection's errors (its carried PᵀKP's ε‖K‖ among them). Where XᵀMX is within
    ORTHONORMAL of I, X is kept and XᵀKX taken whole into the next projection, the residuals
    R = KX − MXΛ with Λ its diagonal (XᵀKB = RᵀB still holds for B M-orthogonal to X): a
    Rayleigh–Ritz would rotate X and K X, two more passes over n-row blocks. Else — P's
    columns of tiny coefficients, normalized, can carry ε/‖C‖ along X (a free body's rigid
    modes: 5e-9) — it is one: X exactly M-orthonormal again (always with ``rotate``)."""
    KX = product(K, X)
    G = M.gram(X, X)
    xx = M.inner(X, KX)
    xx, G = 0.5 * (xx + xx.T), 0.5 * (G + G.T)
    if not rotate and np.abs(G - np.eye(len(G))).max() <= ORTHONORMAL:
        return X, KX, xx, np.diag(xx).copy(), False
    lam, Z = la.eigh(xx, G)
    return transform(X, Z), transform(KX, Z), np.diag(lam), lam, True


def _roundoff_levels(K, X: np.ndarray, residual: np.ndarray, level: np.ndarray | None,
                     refreshed: np.ndarray | None, norms):
    """(levels, refreshed): each column's round-off level ε‖|K||x|‖ — all of them the first
    time (``level`` None), then once more for each column, when its unscaled ``residual``
    first comes within NEAR_FLOOR of its level (``refreshed`` marks those). ‖|K||x|‖ of an
    M-unit x barely moves as x converges (it is |x| against |K|'s rows, not x's smoothness:
    ≤ 1.3× from start to end at 2x), and forming it each iteration for every column near its
    floor took 9% of the solve at 2.8 M DOF."""
    if level is None:
        return roundoff_level(K, X, factor=1.0, norms=norms), np.zeros(X.shape[1], bool)
    near = np.flatnonzero((residual <= NEAR_FLOOR * level) & ~refreshed)
    if len(near):
        level, refreshed = level.copy(), refreshed.copy()
        level[near] = roundoff_level(K, X, factor=1.0, which=near, norms=norms)
        refreshed[near] = True
    return level, refreshed


class _Locked:
    """The columns LOBPCG has set aside as converged (hard locking): their block (one, grown
    as columns lock), values and residuals. Locked columns leave the iteration: no product,
    no Rayleigh–Ritz, no update — the active block is kept M-orthogonal to them instead."""

    def __init__(self, n: int):
        self.X, self.values, self.residuals = np.empty((n, 0)), np.empty(0), np.empty(0)

    @property
    def bases(self) -> list[np.ndarray]:
        return [self.X] if self.X.shape[1] else []

    def add(self, X: np.ndarray, R: np.ndarray, lam: np.ndarray, res: np.ndarray,
            done: np.ndarray):
        """Lock the ``done`` columns of the block X (residuals R, values ``lam``, relative
        residuals ``res``): (X, R, λ) of the columns left, X and R compacted in their memory."""
        self.X = np.concatenate([self.X, take_columns(X, np.flatnonzero(done))], axis=1)
        self.values = np.concatenate([self.values, lam[done]])
        self.residuals = np.concatenate([self.residuals, res[done]])
        return transform(X, keep=~done), transform(R, keep=~done), lam[~done]

    def wanted(self, lam: np.ndarray, res: np.ndarray, done: np.ndarray, k: int):
        """(order, converged, residuals) of the k lowest pairs over locked and active
        columns: indices into [locked, active], whether each is converged, its residual."""
        values = np.concatenate([self.values, lam])
        order = np.argsort(values, kind="stable")[:k]
        converged = np.concatenate([np.ones(len(self.values), bool), done])[order]
        return order, converged, np.concatenate([self.residuals, res])[order]

    def result(self, X: np.ndarray, lam: np.ndarray, order: np.ndarray):
        """(λ, X) of the pairs ``order`` picks from [locked, active], in that order."""
        values = np.concatenate([self.values, lam])[order]
        out = np.empty((len(X), len(order)))
        here = order < self.X.shape[1]
        out[:, np.flatnonzero(here)] = self.X[:, order[here]]
        out[:, np.flatnonzero(~here)] = X[:, order[~here] - self.X.shape[1]]
        return values, out


class _Convergence:
    """The active columns' convergence test and what it keeps per column: a column has
    converged below ``tol``, below its round-off level ε‖|K||x|‖ (:func:`_roundoff_levels`),
    or when it stalled — STALL iterations without halving its residual — within verify's
    round-off allowance (64 times that level)."""

    def __init__(self, K_bound, tol: float, norms, m: int):
        self.K, self.tol, self.norms = K_bound, tol, norms
        self.best, self.stalled = np.full(m, np.inf), np.zeros(m, dtype=int)
        self.level, self.refreshed = None, None

    def converged(self, X: np.ndarray, res: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """Which columns of X (relative residuals ``res``, their ``scale``) have converged."""
        self.level, self.refreshed = _roundoff_levels(self.K, X, res * scale, self.level,
                                                      self.refreshed, self.norms)
        floor = self.level / scale
        improved = res < 0.5 * self.best
        self.best = np.where(improved, res, self.best)
        self.stalled = np.where(improved, 0, self.stalled + 1)
        return (res <= np.maximum(self.tol, floor)) | ((res <= 64 * floor)
                                                      & (self.stalled >= STALL))

    def keep(self, active: np.ndarray) -> None:
        """Keep the ``active`` columns' state only (the others were locked)."""
        self.best, self.stalled = self.best[active], self.stalled[active]
        self.level, self.refreshed = self.level[active], self.refreshed[active]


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
    M = MassSpace(M_sparse, rows)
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
    X = svqb(M, X)
    X, KX, lam = _rayleigh_ritz(Kx, M, X)
    xx = np.diag(lam)
    locked, test = _Locked(n), _Convergence(K_bound, tol, M.norms, m)
    P, carried = None, None   # search directions, and their (C, H) in the last projection
    lowest = np.inf   # the smallest largest-wanted-residual so far (restart guard)
    n_rotated = 0     # iterations whose Ritz block was made M-orthonormal again
    for it in range(1, max_it + 1):
        R, res, scale = _residuals(M, X, KX, lam, k_norm, rigid_level)
        del KX                         # R took its memory
        done = test.converged(X, res, scale)
        order, converged, wanted_res = locked.wanted(lam, res, done, k)
        if history is not None:
            history.append((it, int(converged.sum()), float(wanted_res.max())))
        if progress is not None:
            progress(int(converged.sum()))
        if converged.all():
            lam, X = locked.result(X, lam, order)
            return lam, X, {"iterations": it, "block": m, "n_converged": int(k),
                            "n_locked": int(len(locked.values)), "n_rotated": n_rotated,
                            "residual_max": float(wanted_res.max())}
        lowest, restart = _restart_guard(lowest, float(wanted_res.max()))
        P = None if restart else P
        active = ~done
        if done.any():   # hard locking: they leave the block
            X, R, lam = locked.add(X, R, lam, res, done)
            xx = xx[np.ix_(active, active)]
            test.keep(active)
        W = unit_columns(M, precondition(_columns(R, np.ones(len(lam), bool),
                                                  getattr(precondition, "dtype", None))))
        bases, known = [*locked.bases, X], None
        if P is not None:   # P is spent here (compacted, made orthonormal in its memory)
            P, known = _search_directions(M, P, active, carried)
            bases.append(P)
        blocks = [orthonormal_to(M, W, bases), *bases[len(locked.bases) + 1:]]
        del W, P, bases
        residual_part = [M.inner(R, B) for B in blocks]   # XᵀK B = RᵀB: R is spent after this
        del R                          # peak: X, W, P and one K product (or the cycle's)
        H = _projected(M, xx, residual_part, blocks, Kx, known)
        X, P, carried = _step(M, X, blocks, H, len(lam))
        del blocks
        X, KX, xx, lam, rotated = _fresh_projection(Kx, M, X)
        n_rotated += rotated
    raise VoxmodalError(f"LOBPCG: {int(converged.sum())} of {k} modes converged in {max_it} "
                        f"iterations (largest residual {wanted_res.max():.2e})")
