"""LOBPCG on the voxel hierarchy's geometric multigrid: the factor-free eigen-path for
levels whose Cholesky factor does not fit (:class:`GmgLobpcg`), started from the next
coarser level's modes, and how it should hold its finest level (:func:`gmg_storage`).

The coarse start is itself a solve on the coarse level: by the factor path (block Lanczos
or Krylov–Schur) where that level is small, and above :data:`NESTED_FROM` free DOF by the
same LOBPCG on the cycle from that level down (:meth:`fem.Multigrid.coarser`), started from
the level below it in turn and stopped at :data:`NESTED_TOL` — nested iteration, as full
multigrid does for a linear solve. A start needs few digits: what the fine solve starts
from is set by how far the prolonged coarse modes are from fine ones, not by the coarse
residual.

>>> import numpy as np
>>> from voxmodal import fem, modal
>>> h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
>>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
>>> K, M = fem.assemble(h[1], fem.Material())
>>> mg = fem.Multigrid.of(h, fem.Material(), held)
>>> fixed = np.setdiff1d(np.arange(h[1].n_dofs), mg.free[0])
>>> gmg = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method=GmgLobpcg(mg))
>>> ref = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
>>> bool(np.allclose(gmg.eigenvalues, ref.eigenvalues, rtol=1e-8))
True
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from voxmodal.fem import VoxmodalError
from voxmodal.fem.threads import blas_threads

from .lobpcg import guard_columns, lobpcg_modes
from .solvers import SOLVERS, Auto, Problem
from .warmstart import lumped_galerkin_mass


@dataclass(frozen=True, eq=False)
class GmgLobpcg:
    """voxmodal's LOBPCG with one geometric-multigrid V-cycle per column
    (:class:`fem.multigrid.Multigrid`, built on the voxel hierarchy with the problem's held
    nodes and shift): no factor of the fine level, and with a matrix-free multigrid no
    assembled fine K in the products either (the example is the module's).
    """

    multigrid: object
    #: with no start given, start from the modes of the cycle's next coarser level (its
    #: operator and the Galerkin mass PᵀMP, solved to WARM_TOL), interpolated by P
    warm_start: bool = True
    #: V-cycles per preconditioned column (:data:`GMG_CYCLES`)
    cycles: int | None = None
    name = "lobpcg-gmg"
    matrix_free = True   # takes a matrix-free K (fem.ElasticOperator): no fine K assembled

    def __post_init__(self):
        if self.cycles is None:
            object.__setattr__(self, "cycles", GMG_CYCLES)
        if isinstance(self.cycles, bool) or not (isinstance(self.cycles, int | np.integer)
                                                 and self.cycles >= 1):
            raise VoxmodalError(f"cycles = {self.cycles!r}: expected a whole number ≥ 1")

    @property
    def dtype(self) -> np.dtype:
        """The precision of the cycle (LOBPCG hands its columns over in it)."""
        return self.multigrid.dtype

    def __call__(self, R: np.ndarray) -> np.ndarray:
        """The preconditioner LOBPCG applies: :attr:`cycles` V-cycles on each column."""
        return self.multigrid(R, cycles=self.cycles)

    def solve(self, p: Problem, k: int, X0: np.ndarray | None):
        mg = self.multigrid
        if mg.n != p.K.shape[0] or mg.shift != p.shift:
            raise VoxmodalError(f"the multigrid has {mg.n} free DOF and shift {mg.shift:g}, "
                                f"the problem {p.K.shape[0]} and {p.shift:g}: build it with "
                                "the same held nodes and shift")
        operator = mg.operator   # matrix-free, or the assembled K as node blocks
        warm = {}
        if X0 is None and self.warm_start and len(mg.levels) > 1:
            X0, warm = self.coarse_start(p, k)
        start, X0 = [X0], None   # handed over: lobpcg_modes frees it once copied
        # numpy's and scipy's OpenBLAS on one thread: their workers spin for a while after
        # each block product and took the cores from the numba kernels that follow (2x, 50
        # modes: 35.7 / 36.4 s → 30.4 s with the same iterations, in one sitting)
        with blas_threads(1, wheels_only=True):
            lam, X, meta = lobpcg_modes(p.K, p.M, k, start.pop(), self, p.tol,
                                        progress=p.progress, operator=operator)
        meta.update(preconditioner="gmg", n_preconditioner_columns=mg.n_applied,
                    cycles=self.cycles,
                    matrix_free=not sp.issparse(operator), assembled_cycle=mg.assembled_cycle,
                    levels=[lv.size for lv in mg.levels],
                    **warm)
        return lam, X, meta

    def coarse_start(self, p: Problem, k: int) -> tuple[np.ndarray, dict]:
        """(X0, meta): the lowest modes of the next coarser level's pencil (A_c + σM_c, M_c),
        M_c the Galerkin mass PᵀMP lumped (:func:`~modal.eigen.warmstart.lumped_galerkin_mass`),
        prolonged — the hierarchy's own start for the fine solve. Lumped, the pencil suits
        block Lanczos, which :class:`~modal.eigen.solvers.Auto` picks on a large coarse
        level (1x from 2x: 4.9 s instead of Krylov–Schur's 11.0 s on the consistent PᵀMP;
        23 fine iterations, 24 from that start). Above :data:`NESTED_FROM` coarse DOF, and
        with a level below it, the coarse pencil is solved by this class on the coarser
        cycle instead, to :data:`NESTED_TOL` (the module's docstring)."""
        t0 = time.perf_counter()
        mg = self.multigrid
        fine, coarse = mg.levels[0], mg.levels[1]
        P = fine.P
        Mc = sp.diags(lumped_galerkin_mass(P, p.M.diagonal()), format="csr")
        Kc = coarse.A + p.shift * Mc if p.shift else coarse.A
        m = min(k + guard_columns(k), Kc.shape[0] - 1)   # as many as LOBPCG's block holds
        if Kc.shape[0] > NESTED_FROM and len(mg.levels) > 2:
            solver, tol = GmgLobpcg(mg.coarser(), cycles=self.cycles), NESTED_TOL
        else:
            solver, tol = Auto().choose(Kc.shape[0])[0], WARM_TOL
            if solver.name not in ("krylovschur", "block"):   # past a factor: as before
                solver = SOLVERS["krylovschur"]
        _, Xc, meta = solver.solve(Problem(sp.csr_matrix(Kc), Mc, p.shift, tol, {}, None),
                                   m, None)
        nested = {} if solver.name != self.name else {
            "warm_start_iterations": meta["iterations"],
            "warm_start_below": [meta.get("warm_start_level"), meta.get("warm_start_method")]}
        return P @ Xc, {"warm_start_level": coarse.size, "warm_start_method": solver.name,
                        "warm_start_seconds": time.perf_counter() - t0, **nested}


#: GmgLobpcg's coarse start by the factor path: its modes need only be a start
WARM_TOL = 1e-6
#: above this many coarse free DOF the coarse start is nested (LOBPCG on the coarser cycle),
#: to NESTED_TOL. 1x, whose coarse level has 52,665: the factor path 3.8 s, nested 6.0 s;
#: 2.8 M DOF, 372,756: 53 s by the factor, 19.6 s nested (7 iterations; 25 fine ones either way)
NESTED_FROM = 150_000
#: the nested coarse start's tolerance. The fine start's largest residual (1,800 at 1x) is
#: the prolongation's, not the coarse solve's: 1x nested, 24 fine iterations from 1e-1 and
#: from 1e-2; 2.8 M DOF, 25 from 1e-1 (19.6 s), from 1e-2 (32.3 s) and from the factor's 1e-6
NESTED_TOL = 1e-1
#: GmgLobpcg's V-cycles per column: 2x level, 50 modes, one run — 1: 34 iterations, 34.9 s;
#: 2: 25, 32.0 s; 3: 21, 32.5 s (the lowest, thin-sheet bending modes are what a single
#: cycle resolves worst)
GMG_CYCLES = 2
#: bytes per free DOF: LOBPCG + GMG's blocks per column of LOBPCG's block (1x, 60 columns:
#: 1.40 GB peak), and the fine K as float32 node blocks for the cycle (122 MB at 1x)
GMG_BYTES_PER_COLUMN, NODAL_SINGLE_BYTES = 63, 327


def gmg_storage(n: int, k: int, available: float | None = None) -> dict:
    """How :class:`fem.Multigrid` should hold the fine level for ``k`` modes of ``n`` free
    DOF, as its keyword arguments: the assembled K as float32 node blocks for the cycle where
    LOBPCG's blocks and they need under 70% of ``available`` bytes (default: now), else
    matrix-free. LOBPCG's own products are matrix-free either way: since they go node by node
    (:class:`fem.ElasticOperator`), an assembled K there saves no time (1x, 50 modes, one run:
    74.3 s against 73.6 s) for 0.27 GB more.

    >>> gmg_storage(372_756, 50, available=2.4e9)
    {'matrix_free': True, 'assembled_cycle': True}
    >>> gmg_storage(372_756, 50, available=1.0e9)
    {'matrix_free': True, 'assembled_cycle': False}
    """
    if available is None:
        from voxmodal.fem.io import available_memory

        available = available_memory()
    blocks = n * GMG_BYTES_PER_COLUMN * (k + guard_columns(k))
    fits = blocks + n * NODAL_SINGLE_BYTES < 0.7 * available
    return {"matrix_free": True, "assembled_cycle": bool(fits)}


