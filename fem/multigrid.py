"""Geometric multigrid on the voxel hierarchy: V-cycles for K (or K − σM) on blocks of vectors.

The levels are the hierarchy's own meshes, fine to coarse; the transfer between two is the
octree's exact trilinear interpolation (:func:`fem.prolongation_matrix`), restricted to the free
DOFs of both levels (a fine node that interpolates from a held coarse node takes nothing from
it), and restriction is its transpose. Coarse operators are either *rediscretized* (each
level's own K, assembled: it is 8× smaller per level) or *Galerkin* (Pᵀ A P from the next finer
level's; the default — see :meth:`Multigrid.of`). The finest operator may be matrix-free
(:class:`fem.operator.ElasticOperator`), so the fine K need never be stored. Each level
smooths with Chebyshev–Jacobi, D being each node's 3×3 diagonal block of the level's operator
by default (nodal block Jacobi: the three displacements of a node are coupled, strongly so in
a thin sheet) or its diagonal; the eigenvalue bound of D⁻¹A from a few power iterations, the
interval [0.1, 1.1] × that bound, as PETSc's default; the coarsest level is solved with a
sparse Cholesky factor.

>>> import numpy as np
>>> from voxmodal import fem
>>> h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
>>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
>>> mg = Multigrid.of(h, fem.Material(), held)
>>> b = np.random.default_rng(0).standard_normal((mg.n, 2))
>>> x, history = mg.solve(b, rtol=1e-8)
>>> bool(np.linalg.norm(b - mg.operator @ x) <= 1e-8 * np.linalg.norm(b)), len(history) < 40
(True, True)
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from .assemble import assemble, lumped_mass_vector
from .errors import VoxmodalError
from .hierarchy import Hierarchy
from .levels import level_transfers
from .material import Material
from .nodeblocks import apply_blocks, chebyshev_step, jacobi_blocks
from .operator import ElasticOperator
from .sparse import block_product, copy_block, submatrix

#: Chebyshev smoothing: degree, and the interval of D⁻¹A's spectrum it damps (× its bound).
#: 3, not 4, with the block smoother: at 1x static CG 40 iterations in 17.4 s against 36 in
#: 20.3 s; LOBPCG + GMG at 2x 47 iterations either way, 10% less time
CHEBYSHEV_DEGREE = 3
CHEBYSHEV_INTERVAL = (0.1, 1.1)
#: what the Chebyshev smoother's D may be (the first is the default)
SMOOTHERS = ("block-jacobi", "jacobi")


def spectral_bound(A, jacobi, n: int, iterations: int = 12, seed: int = 0) -> float:
    """An estimate of the largest eigenvalue of D⁻¹A, ``jacobi`` applying D⁻¹ (power
    iteration, 10% margin left to the caller's interval)."""
    x = np.random.default_rng(seed).standard_normal(n)
    lam = 1.0
    for _ in range(iterations):
        y = jacobi(A @ x)
        lam = float(np.linalg.norm(y) / np.linalg.norm(x))
        x = y / np.linalg.norm(y)
    return lam


@dataclass(eq=False)
class Level:
    """One level of the cycle: its operator on free DOFs, D⁻¹, the spectral bound, and the
    prolongation from the next coarser level (None on the coarsest)."""

    size: int
    A: object                       # sparse matrix or matrix-free operator (supports @)
    jacobi: np.ndarray              # D⁻¹: (n/3, 3, 3), one block per node
    bound: float
    P: sp.csr_matrix | None = None  # (n_free here, n_free coarser)

    @cached_property
    def PT(self) -> sp.csr_matrix | None:
        """Restriction as a CSR, made at first use (by the levels the cycle runs): its rows
        run in parallel in block_product; scipy runs Pᵀ (a CSC) on one core."""
        if self.P is None:
            return None
        return sp.csr_matrix(self.P.T) if sp.issparse(self.P) else self.P.T   # distributed

    def for_cycle(self, single: bool) -> Level:
        """The cycle's copy of this level: a sparse operator as 3×3 node blocks (BSR: one
        column index per 9 values, and each row of X read once for a node's three rows —
        1.9× the CSR product at 1x, 60 float32 columns), and with ``single`` all in
        float32. The coarsest level is solved, not multiplied: it stays as it is."""
        if self.P is None:
            return self
        dtype = np.float32 if single else self.jacobi.dtype
        if sp.issparse(self.A):
            A = nodal(self.A, dtype)
        else:
            A = self.A.single() if single else self.A
        return Level(self.size, A, self.jacobi.astype(dtype, copy=False), self.bound,
                     self.P.astype(dtype, copy=False))

    def subtract_from(self, c: np.ndarray, X: np.ndarray, in_place: bool) -> np.ndarray:
        """c − A X: in c's memory (``in_place``) or as a new block, in one pass on a sparse
        level (a residual written where it lands; at 2.8 M DOF each serial numpy pass over a
        float32 block took 66–96 ms)."""
        if sp.issparse(self.A):
            return block_product(self.A, X, c if in_place else None, -1.0, 1.0, c=c)
        out = c if in_place else copy_block(c)
        if hasattr(self.A, "subtract_product"):  # matrix-free or distributed
            return self.A.subtract_product(X, out)
        out -= self.A @ X
        return out

    def smooth(self, b: np.ndarray, x: np.ndarray | None) -> np.ndarray:
        """Chebyshev–Jacobi iterations on A x = b from ``x`` (None: zero; else updated in
        place). Each block is formed in place: at 1x the cycle's blocks are 60 columns of
        372,756 rows, and LOBPCG's peak memory is the sum of such blocks. From zero the first
        residual is b itself, read until the first product writes r = b − A·step."""
        lo, hi = CHEBYSHEV_INTERVAL[0] * self.bound, CHEBYSHEV_INTERVAL[1] * self.bound
        theta, delta = 0.5 * (hi + lo), 0.5 * (hi - lo)
        sigma = theta / delta
        fresh = x is None
        r = b if fresh else self.subtract_from(b, x, in_place=False)
        if fresh:
            x = np.empty_like(b)
        rho = 1.0 / sigma
        step = np.empty_like(r)
        chebyshev_step(self.jacobi, r, step, x, 0.0, 1.0 / theta, fresh=fresh)
        for _ in range(CHEBYSHEV_DEGREE - 1):
            r = self.subtract_from(r, step, in_place=r is not b)   # b itself stays
            rho_next = 1.0 / (2.0 * sigma - rho)
            chebyshev_step(self.jacobi, r, step, x, rho_next * rho, 2.0 * rho_next / delta)
            rho = rho_next
        return x


class Multigrid:
    """A V-cycle preconditioner for the finest level's K (− σM) on its free DOFs.

    Build it with :meth:`of`; ``mg(R)`` applies one V-cycle to a block R (what LOBPCG's
    ``precondition`` takes); :meth:`solve` iterates V-cycles to a tolerance (the convergence
    factor per cycle is what the tests measure).
    """

    def __init__(self, levels: list[Level], coarse_solve, free: list[np.ndarray],
                 shift: float = 0.0, single: bool = False, smoother: str = SMOOTHERS[0],
                 cycle_fine=None):
        self.levels, self._coarse_solve, self.free, self.shift = levels, coarse_solve, free, shift
        self.single, self.smoother = single, smoother
        self.assembled_cycle = cycle_fine is not None
        cycle = list(levels)
        if cycle_fine is not None:   # the cycle's own fine operator (an assembled K)
            fine = levels[0]
            cycle[0] = Level(fine.size, cycle_fine, fine.jacobi, fine.bound, fine.P)
        # the cycle's own copies: float32 ones halve its memory traffic and double the SIMD
        # lanes; a preconditioner needs no more digits (the products K·X stay in double)
        self._cycle_levels = [lv.for_cycle(single) for lv in cycle]
        del cycle, cycle_fine   # a double assembled K given for a float32 cycle: dropped
        self.n_applied = 0

    def cache_parts(self) -> tuple:
        """What a result computed with this cycle depends on (:func:`fem.cache.digest`): the
        levels' operators, transfers and smoother data, the free DOFs and the settings — not
        the object's address, nor its count of applications."""
        return (self.levels, self.free, self.shift, self.single, self.smoother,
                self.assembled_cycle, CHEBYSHEV_DEGREE, CHEBYSHEV_INTERVAL)

    @classmethod
    def of(cls, h: Hierarchy, material: Material | Mapping[int, Material],
           fixed_nodes: Mapping[int, np.ndarray], sizes=None, coarse: str = "galerkin",
           matrix_free: bool = True, shift: float = 0.0, single: bool = False,
           smoother: str = SMOOTHERS[0], assembled_cycle: bool = False) -> Multigrid:
        """The cycle over levels ``sizes`` (default every level of ``h``, fine to coarse).

        Parameters
        ----------
        h : the hierarchy
        material : one Material, or one per voxel size (per-voxel values differ per level)
        fixed_nodes : voxel size → the held nodes of that level (the same region on each)
        coarse : "galerkin" (Pᵀ A P, the default) or "rediscretized" (each level's own K).
            Block-occupancy levels are not nested (a coarse brick covers empty fine voxels,
            an empty one misses full ones), so a rediscretized coarse K is not the fine
            operator's coarse part: on the phantom's thin sheet its V-cycle diverges, while on
            a full box the two coincide. Galerkin is consistent by construction.
        matrix_free : the finest operator matrix-free (:class:`fem.ElasticOperator`, no
            assembled fine K kept); else the assembled K as 3×3 node blocks (:func:`nodal`):
            1.2–1.7× faster products at 1x, for ~620 bytes per free DOF
        assembled_cycle : with ``matrix_free``, the cycle's finest level on the assembled K
            (node blocks, the cycle's precision: ~330 bytes per free DOF in float32), the
            products K·X still matrix-free; without, the cycle uses the operator itself
        shift : σ, for K − σ M (lumped M)
        single : run the cycle in float32 (the coarsest solve stays double); :attr:`operator`
            stays double
        smoother : the Chebyshev smoother's D: "block-jacobi" (each node's 3×3 block, the
            default: on the phantom 2.8× fewer stationary cycles than the point diagonal) or
            "jacobi" (the diagonal)
        """
        from .petsc import cholesky_solver, solve_with

        if coarse not in ("rediscretized", "galerkin"):
            raise VoxmodalError(f"coarse = {coarse!r}: allowed 'rediscretized', 'galerkin'")
        if smoother not in SMOOTHERS:
            raise VoxmodalError(f"smoother = {smoother!r}: allowed {', '.join(SMOOTHERS)}")
        sizes = sorted(h.sizes if sizes is None else sizes)
        mat = (lambda s: material[s]) if isinstance(material, Mapping) else (lambda s: material)
        free, transfers = level_transfers(h, sizes, fixed_nodes)
        levels, A_prev, cycle_fine = [], None, None
        for i, s in enumerate(sizes):
            if i == 0:   # Galerkin from a matrix-free level needs its assembled K once
                A, A_prev = _finest(h[s], mat(s), free[0], shift, matrix_free, assembled=(
                    assembled_cycle or (coarse == "galerkin" and len(sizes) > 1)))
                cycle_fine = A_prev if assembled_cycle and matrix_free else None
            elif coarse == "galerkin":
                P = transfers[i - 1]
                A = A_prev = (P.T @ (A_prev @ P)).tocsr()
            else:
                A = A_prev = _assembled(h[s], mat(s), free[i], shift)
            inv = jacobi_blocks(A, smoother)
            P = transfers[i] if i < len(transfers) else None
            # by the assembled K where it is kept anyway: the bound's 12 single-vector
            # matrix-free products took 6 s of the set-up at 2.8 M DOF
            probe = A_prev if i == 0 and matrix_free and A_prev is not None else A
            bound = spectral_bound(probe, lambda r, inv=inv: apply_blocks(inv, r), A.shape[0])
            levels.append(Level(s, A, inv, bound, P))
        del A_prev, A
        ksp, _ = cholesky_solver(sp.csr_matrix(levels[-1].A), prefix="mg_coarse_")
        return cls(levels, lambda r: solve_with(ksp, r), free, shift, single, smoother,
                   cycle_fine)

    @property
    def n(self) -> int:
        return len(self.free[0])

    @property
    def dtype(self) -> np.dtype:
        """The precision the cycle works in (a caller may hand its blocks over in it)."""
        return np.dtype(np.float32 if self.single else np.float64)

    @property
    def operator(self):
        """The finest level's operator (what the cycle inverts)."""
        return self.levels[0].A

    @property
    def cycle_operator(self):
        """The finest operator the cycle smooths with: :attr:`operator`, or its assembled
        copy (``assembled_cycle``), in the cycle's precision."""
        return self._cycle_levels[0].A

    def __call__(self, R: np.ndarray, cycles: int = 1) -> np.ndarray:
        """``cycles`` V-cycles on A X = R from zero (each after the first on the residual
        left): the preconditioner applied to a vector or a block."""
        self.n_applied += cycles * (1 if R.ndim == 1 else R.shape[1])
        b = np.asarray(R, np.float32) if self.single else R
        x = None
        for _ in range(cycles):   # from x: x + V(b − A x), the cycle's own blocks only
            x = self._cycle(0, b, x)
        return copy_block(x, np.float64) if self.single else x

    def _cycle(self, i: int, b: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        """One V-cycle from level i down on A x = b, from ``x`` (updated in place; None:
        zero). Smoothing is affine in (x, b), so from x it is x + V(b − A x) without a
        residual block beside the cycle's (at 2.8 M DOF one float32 block is 0.67 GB)."""
        lvl = self._cycle_levels[i]
        if lvl.P is None:
            return self._coarse_solve(b).astype(b.dtype, copy=False)
        x = lvl.smooth(b, x)
        r = lvl.subtract_from(b, x, in_place=False)
        coarse = block_product(lvl.PT, r)
        del r
        block_product(lvl.P, self._cycle(i + 1, coarse), x, beta=1.0)   # x += P e
        return lvl.smooth(b, x)

    def coarser(self) -> Multigrid:
        """The same cycle from the next coarser level down — for that level's operator, e.g.
        a nested eigen-solve there — sharing every level's operator, transfers, smoother and
        the coarsest factor with this one (nothing is copied)."""
        if len(self.levels) < 3:
            raise VoxmodalError(f"a cycle over {len(self.levels)} level(s) has no coarser "
                                "cycle of two or more levels")
        sub = copy.copy(self)
        sub.levels, sub.free = self.levels[1:], self.free[1:]
        sub._cycle_levels = self._cycle_levels[1:]
        sub.assembled_cycle, sub.n_applied = False, 0
        return sub

    def solve(self, b: np.ndarray, rtol: float = 1e-8, max_cycles: int = 200):
        """V-cycles as a stationary iteration (no Krylov acceleration): ``(x, history)`` with
        the relative residual after each cycle (so the per-cycle factor shows)."""
        x = np.zeros_like(b)
        norm_b = np.linalg.norm(b)
        history = []
        for _ in range(max_cycles):
            r = b - self.operator @ x
            history.append(float(np.linalg.norm(r) / norm_b))
            if history[-1] <= rtol:
                return x, history
            x += self(r)
        raise VoxmodalError(f"multigrid: {max_cycles} V-cycles left the relative residual at "
                            f"{history[-1]:.1e} (> {rtol:.0e})")


    def cg(self, b: np.ndarray, rtol: float = 1e-8, max_it: int = 500):
        """Conjugate gradients preconditioned by one V-cycle: ``(x, iterations)`` for one
        right-hand side, the relative residual checked at the end."""
        A = self.operator
        x = np.zeros_like(b)
        r = b.copy()
        z = self(r)
        p = z.copy()
        rz = float(r @ z)
        norm_b = float(np.linalg.norm(b))
        for it in range(1, max_it + 1):
            Ap = A @ p
            alpha = rz / float(p @ Ap)
            x += alpha * p
            r -= alpha * Ap
            if np.linalg.norm(r) <= rtol * norm_b:
                true = float(np.linalg.norm(b - A @ x)) / norm_b
                if true <= 2 * rtol:
                    return x, it
                r = b - A @ x   # the recurrence drifted: restart from the true residual
            z = self(r)
            rz, rz_old = float(r @ z), rz
            p = z + (rz / rz_old) * p
        raise VoxmodalError(f"multigrid CG: {max_it} iterations left the relative residual "
                            f"at {np.linalg.norm(b - A @ x) / norm_b:.1e} (> {rtol:.0e})")


@dataclass(frozen=True, eq=False)
class _Shifted:
    """A − diag(s) for a matrix-free A."""

    op: ElasticOperator
    shift_diag: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.op.shape

    def single(self):
        return _Shifted(self.op.single(), self.shift_diag.astype(np.float32))

    def __matmul__(self, X):
        d = self.shift_diag[:, None] if np.ndim(X) == 2 else self.shift_diag
        return self.op @ X - d * X

    def diagonal(self):
        return self.op.diagonal() - self.shift_diag

    def node_blocks(self):
        blocks = self.op.node_blocks()
        blocks[:, range(3), range(3)] -= self.shift_diag.reshape(-1, 3)
        return blocks


def nodal(A: sp.spmatrix, dtype=None) -> sp.bsr_matrix:
    """A sparse operator on 3-DOF nodes as 3×3 blocks (BSR), in ``dtype`` (default A's): what
    :func:`fem.sparse.block_product` multiplies fastest, in ~0.7× the CSR's bytes in double."""
    B = sp.bsr_matrix(A, blocksize=(3, 3))
    return B if dtype is None or B.dtype == dtype else B.astype(dtype)


def _finest(mesh, material, free, shift: float, matrix_free: bool, assembled: bool):
    """(operator, assembled K or None) of the finest level: matrix-free, with its assembled K
    only if ``assembled`` (for the Galerkin product or an assembled cycle), or that K itself
    as node blocks (the products K·X on both cores: 2.7× the matrix-free ones at 1x, 64
    columns)."""
    if not matrix_free:
        K = _assembled(mesh, material, free, shift)
        return nodal(K), K
    op = ElasticOperator.of(mesh, material, free=free)
    if shift:
        op = _Shifted(op, shift * lumped_mass_vector(mesh, material)[free])
    return op, (_assembled(mesh, material, free, shift) if assembled else None)


def _assembled(mesh, material, free: np.ndarray, shift: float) -> sp.csr_matrix:
    K, M = assemble(mesh, material)
    return submatrix(K - shift * M if shift else K, free)
