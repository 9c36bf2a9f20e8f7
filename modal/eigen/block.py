"""Block shift-invert Lanczos on PETSc's Cholesky factor: the fast path for fine levels.

SLEPc's Krylov–Schur applies (K − σM)⁻¹ to one vector at a time, and at the 1× phantom each
triangular solve streams the whole 2.4 GB factor from memory (0.29 s). Solving for a block of
right-hand sides at once (PETSc ``MatMatSolve``; CHOLMOD and MUMPS do it natively) reads the
factor once per block: 0.045 s per column for 64 columns, 6.4× less. This solver is built on that.

With D = M^½ (lumped, diagonal M) and ψ = D φ the pencil becomes the standard symmetric problem
S ψ = θ ψ, S = D (K − σM)⁻¹ D, θ = 1/(λ − σ): the lowest λ are the largest θ. Block Lanczos with
full reorthogonalization (two Gram–Schmidt passes + Cholesky QR) builds an orthonormal basis Q of
[Q₀, S Q₀, S² Q₀, …], one block solve per step, and the projection T = QᵀSQ from the
orthogonalization coefficients (no extra products). Because S Q = Q T + Q₊ R Eᵀ, a Ritz pair
(θ, y = Q z) has residual Q₊ R z_last: its norm is known for free, and the purified vector
y + Q₊ R z_last / θ (one more S-application, also free) has relative residual
‖Kφ − λMφ‖ / (λ‖Mφ‖) ≈ ‖R z_last‖ / θ in the original pencil. Iteration stops when every wanted
pair is below ``tol`` by that estimate; :func:`modal.eigenmodes` then checks the true residuals.
When the basis reaches its memory budget, it restarts thick: the best Ritz vectors are kept
with their coupling to Q₊ (an arrowhead T) and Lanczos goes on from Q₊.

Under MPI (:mod:`modal.eigen.parallel`) the same iteration (:func:`lanczos`) runs on each
rank's rows of the basis (:class:`Rows`: inner products summed over the ranks) with a MUMPS
factor.

The orthogonalization's products run on the OpenBLAS the factor solves with, on both cores
(:func:`fem.threads.solver_gemm`): numpy's, on one thread so that its spinning workers leave
the solves alone, took twice as long.

Measured (1× phantom, 372,756 free DOF, 50 modes, this 2-core machine): 18 blocks of 16, 49.6 s
(factor 24.9 s, block solves 20.0 s, orthogonalization 3.7 s; 7.2 s on numpy's one thread in
the run before), against 87 s for SLEPc Krylov–Schur on the same factor in an earlier run (186
single solves, 55 s). Seeding the first block with the
coarser level's modes saves about one block of 18 (2×: 5.2 against 5.9 s).
"""

from __future__ import annotations

import time
from contextlib import contextmanager

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from voxmodal.fem import VoxmodalError
from voxmodal.fem.parallel import allreduce_max, allreduce_sum
from voxmodal.fem.petsc import cholesky_solver, dense_apply, destroy
from voxmodal.fem.threads import blas_threads, solver_gemm

from .checks import diagonal_entries

BLOCK = 16             # columns per block solve: 1× phantom, 50 modes: 12 → 49 s, 16 → 47 s,
                       # 20 → 52 s, 32 → 67 s (more columns in all outweigh cheaper ones)
MEMORY_LIMIT_GB = 2.5  # budget for the Lanczos basis (the factor and matrices come on top)


class Rows:
    """The rows of the Lanczos vectors this process holds: all of them serially; under MPI a
    contiguous range, with every inner product summed over the ranks (so all ranks take the
    same decisions on the same numbers)."""

    def __init__(self, n: int, first: int = 0, n_local: int | None = None, comm=None):
        self.n, self.first = n, first
        self.n_local = n if n_local is None else n_local
        self.comm = comm if comm is not None and comm.getSize() > 1 else None

    def reduce(self, a: np.ndarray) -> np.ndarray:
        return a if self.comm is None else allreduce_sum(self.comm, a)

    def dot(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Aᵀ B over all rows."""
        return self.reduce(A.T @ B)

    def norms(self, W: np.ndarray) -> np.ndarray:
        return np.sqrt(self.reduce(np.einsum("ij,ij->j", W, W)))

    def maximum(self, value: float) -> float:
        """The largest of each process's ``value``."""
        return float(value) if self.comm is None else allreduce_max(self.comm, value)

    def local(self, full: np.ndarray) -> np.ndarray:
        """This process's rows of a full (n, ·) array."""
        return full[self.first:self.first + self.n_local]

    def gather(self, W: np.ndarray) -> np.ndarray:
        """The full (n, ·) array on every process (only for the rare Householder fallback)."""
        if self.comm is None:
            return W
        full = np.zeros((self.n, W.shape[1]))
        self.local(full)[:] = W
        return self.reduce(full)


class BlockSolver:
    """(K − σM)⁻¹ applied to blocks of columns through one factored PETSc KSP (Cholesky):
    this process's rows of each block, serially all of them."""

    def __init__(self, ksp, rows: Rows):
        self.ksp, self.rows = ksp, rows
        self.factor_type = str(ksp.getPC().getFactorSolverType())
        self.F = ksp.getPC().getFactorMatrix()
        self.n_solves = 0

    @classmethod
    def cholesky(cls, K: sp.spmatrix, M: sp.spmatrix, shift: float) -> BlockSolver:
        """The serial solver: CHOLMOD (else MUMPS, PETSc) on K − σM, prefix ``-modal_``."""
        A = K if shift == 0.0 else K - shift * M
        return cls(cholesky_solver(A.tocsr(), prefix="modal_")[0], Rows(K.shape[0]))

    def solve_into(self, B: np.ndarray, out: np.ndarray) -> None:
        """out[:] = (K − σM)⁻¹ B for Fortran-ordered (rows, b) arrays, without copies."""
        # the factor's communicator: COMM_SELF serially
        dense_apply(self.F.matSolve, B, out, self.ksp.getComm(), self.rows.n)
        self.n_solves += B.shape[1]

    def close(self) -> None:
        # the factor too (this object's reference kept it alive), then its heap goes back
        destroy(self.F, self.ksp.getOperators()[0], self.ksp)


def _orthonormalize(W: np.ndarray, Q: np.ndarray, rng, rows: Rows, local: int = 0):
    """Make W (in place) orthonormal and orthogonal to Q; return ``(C, R)`` with
    W_before = Q C + W_after R.

    W's large components lie along the last ``local`` columns of Q (the Lanczos recurrence),
    so it is projected against those first (cheap), then once against all of Q; that full
    pass is repeated only when it removed much of W (the DGKS test): each pass streams the
    whole basis from memory. Then Cholesky QR twice. A direction that vanishes (the Krylov
    space became invariant) is replaced by a random one, with its R row zero.
    """
    C = np.zeros((Q.shape[1], W.shape[1]))
    R = np.eye(W.shape[1])
    size = float(rows.norms(W).max())  # what "vanished" is measured against

    def project(part: slice) -> None:
        c = np.empty((part.stop - part.start, W.shape[1]), order="F")
        c = rows.reduce(solver_gemm(Q[:, part], W, c, transpose_a=True))
        solver_gemm(Q[:, part], np.asfortranarray(c), W, alpha=-1.0, beta=1.0)
        C[part] += c @ R

    if Q.shape[1]:
        if local:
            project(slice(max(0, Q.shape[1] - local), Q.shape[1]))
        for _ in range(3):
            before = rows.norms(W)
            project(slice(0, Q.shape[1]))
            if np.all(rows.norms(W) > 0.7 * before):
                break
    for _ in range(2):
        R = _qr_in_place(W, Q, rng, size, rows) @ R
        size = 1.0
    return C, R


def _qr_in_place(W: np.ndarray, Q: np.ndarray, rng, size: float, rows: Rows) -> np.ndarray:
    """W = W' r with W' orthonormal (Cholesky QR; Householder when W is near rank-deficient).

    Columns smaller than 1e-10 · ``size`` are lost and replaced by random directions."""
    try:
        r = la.cholesky(rows.dot(W, W), lower=False)
        if np.min(np.abs(np.diag(r))) < 1e-6 * max(np.max(np.abs(np.diag(r))), size):
            raise la.LinAlgError("near rank-deficient block")
        out = la.blas.dtrsm(1.0, r, W, side=1, lower=0, overwrite_b=1)  # W r⁻¹, in place
        if not np.shares_memory(out, W):
            W[:] = out
        return r
    except la.LinAlgError:
        q, r = np.linalg.qr(rows.gather(W))
        q = rows.local(q)
    lost = np.abs(np.diag(r)) < 1e-10 * max(np.abs(np.diag(r)).max(), size, 1e-300)
    if lost.any():
        q[:, lost] = rows.local(rng.standard_normal((rows.n, int(lost.sum()))))
        r[lost] = 0.0
        for _ in range(2):  # fresh directions, orthogonal to everything so far
            if Q.shape[1]:
                q[:, lost] -= Q @ rows.dot(Q, q[:, lost])
            q[:, lost] -= q[:, ~lost] @ rows.dot(q[:, ~lost], q[:, lost])
            q[:, lost] /= rows.norms(q[:, lost])
    W[:] = q
    return r


class _Clock:
    """Accumulated wall time per phase: ``with clock("solves"): ...``."""

    def __init__(self):
        self.totals: dict[str, float] = {}

    @contextmanager
    def __call__(self, phase: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.totals[phase] = self.totals.get(phase, 0.0) + time.perf_counter() - t0


def block_lanczos_modes(K: sp.spmatrix, M: sp.spmatrix, k: int, X0: np.ndarray | None,
                        shift: float, tol: float, block: int | None = None,
                        max_dim: int | None = None, max_restarts: int = 20, seed: int = 0,
                        progress=None):
    """The k lowest eigenpairs of (K, M), M diagonal: ``(λ, X, meta)``.

    X are the purified Ritz vectors (not yet M-orthonormalized: :func:`modal.eigenmodes`
    does a final Rayleigh–Ritz). ``X0`` (n, j) seeds the first block (e.g. coarse modes
    prolonged), and then sets the block width to j when that is wider than ``block``;
    ``progress`` is called after each block with the number of pairs below ``tol``.
    """
    M = sp.csr_matrix(M)
    if (mass := diagonal_entries(M)) is None:
        raise VoxmodalError("the block solver needs a diagonal (lumped) mass matrix")
    b, max_dim = block_sizes(K.shape[0], k, block, X0, max_dim)
    return lanczos(lambda: BlockSolver.cholesky(K, M, shift), mass, k, shift, tol, b, max_dim,
                   Rows(K.shape[0]), X0, max_restarts, seed, progress)


def lanczos(make_solver, mass: np.ndarray, k: int, shift: float, tol: float, b: int,
            max_dim: int, rows: Rows, X0: np.ndarray | None = None, max_restarts: int = 20,
            seed: int = 0, progress=None):
    """Block Lanczos on ``make_solver()`` (a :class:`BlockSolver`, built and timed here) for
    this process's ``rows``, ``mass`` their lumped mass: ``(λ, X, meta)`` as
    :func:`block_lanczos_modes` (which is this on all rows). Under MPI every rank runs it on
    its rows: the random start is drawn for all rows alike, so the result does not depend on
    the number of ranks beyond round-off."""
    D = np.sqrt(mass)[:, None]
    rng = np.random.default_rng(seed)
    Q = np.empty((rows.n_local, max_dim + b), order="F")
    T = np.zeros((max_dim + b, max_dim + b))
    rhs = np.empty((rows.n_local, b), order="F")
    Q[:, :b] = rows.local(rng.standard_normal((rows.n, b)))
    if X0 is not None:
        Q[:, :X0.shape[1]] = D * X0
    _orthonormalize(Q[:, :b], Q[:, :0], rng, rows)
    clock = _Clock()
    with clock("factor"):
        solver = make_solver()
    start, steps, restarts = 0, 0, 0  # `start`: first column of the newest block
    # numpy's own OpenBLAS on one thread between the solves: its workers spin for a while
    # after each orthogonalization and took the cores from the factor's solves (PETSc's, the
    # system OpenBLAS): 2x phantom 6.3 -> 4.5 s (solves 3.3 -> 2.0 s), 1x 51 -> 48 s
    with blas_threads(1, wheels_only=True):
        try:
            while True:
                cur, nxt = slice(start, start + b), slice(start + b, start + 2 * b)
                with clock("solves"):
                    np.multiply(D, Q[:, cur], out=rhs)
                    solver.solve_into(rhs, Q[:, nxt])
                    Q[:, nxt] *= D
                with clock("orthogonalization"):
                    C, R = _orthonormalize(Q[:, nxt], Q[:, :start + b], rng, rows, local=2 * b)
                T[:start + b, cur] = C
                T[cur, :start + b] = C.T
                steps += 1
                m = start + b
                with clock("ritz"):
                    theta, Z = la.eigh(T[:m, :m])
                # largest θ = lowest λ first; copies, as BLAS cannot take the reversed view
                theta, Z = theta[::-1].copy(), np.asfortranarray(Z[:, ::-1])
                coupling = R @ Z[cur, :]               # S y − θ y = Q₊ (R z_last)
                est = np.linalg.norm(coupling[:, :k], axis=0) / np.abs(theta[:k])
                if progress is not None:
                    progress(int(np.sum(est <= tol)))
                if m >= k and np.all(est <= tol):
                    with clock("ritz"):
                        Y = Q[:, :m] @ Z[:, :k] + Q[:, nxt] @ (coupling[:, :k] / theta[:k])
                    lam = shift + 1.0 / theta[:k]
                    meta = {"iterations": steps, "restarts": restarts, "block": b,
                            "basis": m, "n_solves": solver.n_solves, "factor": solver.factor_type,
                            "n_converged": int(k), "lanczos_estimate_max": float(est.max()),
                            "seconds": clock.totals}
                    return lam, Y / D, meta
                if m + 2 * b <= max_dim + b:
                    T[nxt, cur] = R
                    T[cur, nxt] = R.T
                    start += b
                    continue
                if restarts == max_restarts:
                    break
                restarts += 1
                start = _thick_restart(Q, T, Z, theta, coupling, m, b, k, max_dim)
        finally:
            solver.close()
    raise VoxmodalError(f"block Lanczos: {int(np.sum(est <= tol))} of {k} modes converged "
                        f"after {max_restarts} restarts (largest estimate {est.max():.2e})")


def block_sizes(n: int, k: int, block: int | None, X0,
                max_dim: int | None) -> tuple[int, int]:
    """Block width and largest basis for k pairs of an n-DOF problem, within the budget."""
    b = max(block or BLOCK, 0 if X0 is None else X0.shape[1])
    b = min(b, max(1, (n - k) // 3))
    budget = int(MEMORY_LIMIT_GB * 1024**3 / (8 * n))
    max_dim = min(max_dim or budget, n - b)
    if max_dim < k + 2 * b:
        raise VoxmodalError(f"block Lanczos needs a basis of at least {k + 2 * b} vectors of "
                            f"{n} DOF ({8 * n * (k + 2 * b) / 1024**3:.1f} GB); raise "
                            "modal.eigen.block.MEMORY_LIMIT_GB or use method='krylovschur'")
    return b, max_dim


def _thick_restart(Q, T, Z, theta, coupling, m: int, b: int, k: int, max_dim: int) -> int:
    """Keep the best Ritz vectors with their coupling to the newest block (an arrowhead T);
    returns the first column of that block, where Lanczos goes on."""
    p = min(m - b, k + max(b, (max_dim - k) // 2))
    Q[:, :p] = Q[:, :m] @ Z[:, :p]
    Q[:, p:p + b] = Q[:, m:m + b]
    T[:] = 0.0
    T[:p, :p] = np.diag(theta[:p])
    T[p:p + b, :p] = coupling[:, :p]
    T[:p, p:p + b] = coupling[:, :p].T
    return p
