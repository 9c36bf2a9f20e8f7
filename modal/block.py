"""Block shift-invert Krylov eigen-solver, warm-started from a coarser level's modes.

SLEPc's Krylov–Schur applies (K − σM)⁻¹ to one vector at a time: with a 370k-DOF factor each
triangular solve streams the whole factor from memory. Solving for a block of right-hand sides
at once (PETSc ``MatMatSolve``, supported by CHOLMOD and MUMPS) reads the factor once per block,
several times faster per vector. This solver is built around that:

1. start from a block X (the coarser level's modes prolonged onto this mesh, plus a few extra
   vectors), in the mass-scaled coordinates ψ = M^½ φ where the problem is a standard one;
2. build the block Krylov space [X, S X, S² X, ...] of S = M^½ (K − σM)⁻¹ M^½ (one block solve
   per depth), orthonormalized by two passes of block Gram–Schmidt with QR;
3. Rayleigh–Ritz with S on that space (its matrix comes from the block products already made);
4. accept when every wanted pair passes the residual check, else restart from the Ritz block.

A good start (prolonged modes) needs one or two restarts. The factorization stays PETSc's.

Measured (2× phantom LOD, 52,665 free DOF, 50 modes, this 2-core machine): one restart and 600
block solves warm, 10.5 s against 7.2 s for SLEPc Krylov–Schur; the dense orthogonalization of
the 600-column space costs more than the block solves save at this size, and its memory
(two n × 600 arrays) is too much at 1×. Kept as an option and for the measurements.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from fem import VoxmodalError
from fem.petsc import cholesky_solver, petsc_modules

from .checks import residuals, rigid_mask

DEPTH = 10     # block Krylov depth per restart: 2× LOD, 50 warm modes converge in 1 restart
EXTRA = 0.2    # extra block columns, as a fraction of the wanted modes
MEMORY_LIMIT_GB = 6.0


class BlockSolver:
    """(K − σM)⁻¹ applied to blocks of columns through one PETSc Cholesky factor."""

    def __init__(self, K: sp.spmatrix, M: sp.spmatrix, shift: float):
        self.ksp, self.factor_type = cholesky_solver((K - shift * M).tocsr(), prefix="modal_")
        self.F = self.ksp.getPC().getFactorMatrix()
        self.n = K.shape[0]
        self.n_solves = 0

    def solve(self, B: np.ndarray) -> np.ndarray:
        PETSc, _ = petsc_modules()
        b = B.shape[1]
        rhs = PETSc.Mat().createDense((self.n, b), array=np.asfortranarray(B).ravel(order="F"),
                                      comm=PETSc.COMM_SELF)
        out = PETSc.Mat().createDense((self.n, b), comm=PETSc.COMM_SELF)
        out.setUp()
        rhs.assemble()
        out.assemble()
        self.F.matSolve(rhs, out)
        X = out.getDenseArray().copy()
        rhs.destroy()
        out.destroy()
        self.n_solves += b
        return X

    def close(self) -> None:
        self.ksp.getOperators()[0].destroy()
        self.ksp.destroy()


def _orthonormalize(W: np.ndarray, Q: np.ndarray | None) -> np.ndarray:
    """Columns of W made orthonormal and orthogonal to Q: two passes of block Gram–Schmidt,
    each followed by Cholesky QR (two matrix products, much faster than Householder QR on a
    tall block); Householder QR only if the Gram matrix is numerically singular."""
    for _ in range(2):
        if Q is not None and Q.shape[1]:
            W = W - Q @ (Q.T @ W)
        try:
            R = la.cholesky(W.T @ W, lower=False)
            W = la.solve_triangular(R, W.T, trans="T", lower=False).T
        except la.LinAlgError:
            W, _ = np.linalg.qr(W)
    return W


def block_krylov_modes(K: sp.spmatrix, M: sp.spmatrix, k: int, X0: np.ndarray | None,
                       shift: float, check_tol: float, depth: int = DEPTH,
                       extra: int | None = None,
                       max_restarts: int = 30, seed: int = 0):
    """The k lowest eigenpairs of (K, M) (M diagonal): ``(λ, X, meta)``; X is M-orthonormal."""
    n = K.shape[0]
    m = M.diagonal()
    if not (sp.isspmatrix_dia(M) or abs(M - sp.diags(m)).max() == 0):
        raise VoxmodalError("the block solver needs a diagonal (lumped) mass matrix")
    root = np.sqrt(m)
    b = k + (extra if extra is not None else max(8, int(EXTRA * k)))
    need_gb = 4 * n * b * depth * 8 / 1024**3  # Krylov basis, its image, and their copies
    if need_gb > MEMORY_LIMIT_GB:
        raise VoxmodalError(f"block solver would need about {need_gb:.1f} GB for a {n}-DOF "
                            f"space of {b}×{depth} vectors; use method='krylovschur'")
    rng = np.random.default_rng(seed)
    start = rng.standard_normal((n, b))
    if X0 is not None:
        j = min(X0.shape[1], b)
        start[:, :j] = root[:, None] * X0[:, :j]
    solver = BlockSolver(K, M, shift)
    try:
        Y = _orthonormalize(start, None)
        for restart in range(1, max_restarts + 1):
            blocks, images = [Y], []
            for level in range(depth):
                W = root[:, None] * solver.solve(root[:, None] * blocks[-1])
                images.append(W)
                if level < depth - 1:
                    blocks.append(_orthonormalize(W, np.hstack(blocks)))
            Q, SW = np.hstack(blocks), np.hstack(images[:len(blocks)])
            T = Q.T @ SW
            mu, Z = la.eigh(0.5 * (T + T.T))
            order = np.argsort(mu)[::-1][:b]   # largest μ = 1/(λ − σ): the lowest λ
            lam = shift + 1.0 / mu[order]
            Y = Q @ Z[:, order]
            X = Y[:, :k] / root[:, None]
            res = residuals(K, M, lam[:k], X, rigid_mask(K, M, lam[:k]))
            if np.all(res <= check_tol):
                meta = {"restarts": restart, "block": b, "depth": depth,
                        "n_solves": solver.n_solves, "factor": solver.factor_type,
                        "n_converged": int(k)}
                return lam[:k], X, meta
    finally:
        solver.close()
    raise VoxmodalError(f"block Krylov solver: {int(np.sum(res <= check_tol))} of {k} modes "
                        f"converged after {max_restarts} restarts (max residual {res.max():.2e})")
