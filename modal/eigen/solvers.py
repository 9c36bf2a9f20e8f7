"""Eigen-solvers as values: each one takes the same :class:`Problem` and returns
``(λ, X, meta)`` for the ``k`` lowest pairs; :func:`modal.eigenmodes` does the shared set-up
(elimination of fixed DOFs, the shift) and the shared check for all of them.

Pass a name (``method="block"``) or an instance with your own settings
(``method=BlockLanczos(block=32)``), as scikit-fem passes ``solver=``.

>>> sorted(SOLVERS)
['auto', 'block', 'krylovschur', 'lobpcg', 'scipy', 'sinvert-gamg', 'slepc-lobpcg']
>>> solver_for("block").name
'block'
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fem import VoxmodalError
from fem.petsc import GamgPreconditioner, destroy, set_rigid_near_nullspace, to_petsc
from fem.threads import blas_threads

from . import slepc
from .block import BLOCK, block_lanczos_modes
from .lobpcg import guard_columns, lobpcg_modes
from .warmstart import lumped_galerkin_mass


@dataclass(frozen=True, eq=False)
class Problem:
    """The free-DOF pencil and what every solver may use."""

    K: sp.csr_matrix                     # or a matrix-free fem.ElasticOperator (K_ff)
    M: sp.csr_matrix
    shift: float                         # σ: K − σM is positive definite
    tol: float                           # the solver's own stopping tolerance
    options: dict                        # PETSc options without the -modal_ prefix
    coordinates: np.ndarray | None       # free node positions (GAMG near-null space) or None
    progress: Callable[[int], None] | None = None


@dataclass(frozen=True)
class KrylovSchur:
    """SLEPc Krylov–Schur, shift-and-invert with a sparse Cholesky factor (the default)."""

    name = "krylovschur"

    def solve(self, p: Problem, k: int, X0: np.ndarray | None):
        PETSc, SLEPc = slepc.slepc_modules()
        # Scale both matrices by the mean nodal mass: the eigenvalues stay, and SLEPc's
        # relative test (‖r‖ / |λ|‖x‖) then measures what our check does (‖r‖ / |λ|‖Mx‖).
        mass_scale = float(p.M.diagonal().mean())
        A, B = to_petsc(p.K / mass_scale), to_petsc(p.M / mass_scale)
        eps = slepc.create_eps(A, B, k, p.tol)
        vr = None
        try:
            self.configure(eps, A, p)
            if X0 is not None:
                eps.setInitialSpace([_vec(A, x) for x in X0.T])
            if p.progress is not None:
                eps.setMonitor(lambda _eps, _its, nconv, *_: p.progress(min(nconv, k)))
            try:
                slepc.solve_with_options(eps, p.options)
            except PETSc.Error as exc:
                raise VoxmodalError(f"SLEPc {self.name} failed inside EPSSolve ({exc})"
                                    f"{self.hint}") from exc
            slepc.require_converged(eps, k, self.name)
            vr, _ = A.createVecs()
            lam, X = np.empty(k), np.empty((p.K.shape[0], k))
            errors = np.empty(k)
            for i in range(k):
                lam[i] = eps.getEigenpair(i, vr).real
                X[:, i] = vr.array
                errors[i] = eps.computeError(i, SLEPc.EPS.ErrorType.BACKWARD)
            meta = {**slepc.describe(eps, p.options),
                    "slepc_backward_error_max": float(errors.max())}
        finally:
            destroy(vr, eps, A, B)   # and the factor's heap back to the system
        order = np.argsort(lam)
        return lam[order], X[:, order], meta

    hint = ""

    def configure(self, eps, A, p: Problem) -> None:
        slepc.factor_with(slepc.shift_invert(eps, p.shift), slepc.cholesky_type())


@dataclass(frozen=True)
class SinvertGamg(KrylovSchur):
    """Krylov–Schur shift-invert with CG + GAMG inner solves: no factor to store."""

    name = "sinvert-gamg"

    def configure(self, eps, A, p: Problem) -> None:
        ksp = slepc.shift_invert(eps, p.shift)
        # CG to a tight tolerance so that the outer Krylov iteration stays exact
        ksp.setType("cg")
        ksp.setTolerances(rtol=min(1e-3 * p.tol, 1e-11), max_it=5000)
        ksp.getPC().setType("gamg")
        set_rigid_near_nullspace(A, p.coordinates)


@dataclass(frozen=True)
class SlepcLobpcg(KrylovSchur):
    """SLEPc's EPSLOBPCG with GAMG (breaks down on thin sheets: use :class:`Lobpcg`)."""

    name = "slepc-lobpcg"
    hint = "; SLEPc's LOBPCG breaks down on thin sheets: use method='lobpcg' or 'block'"

    def configure(self, eps, A, p: Problem) -> None:
        _, SLEPc = slepc.slepc_modules()
        eps.setType(SLEPc.EPS.Type.LOBPCG)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.SMALLEST_REAL)
        st = eps.getST()
        st.setType(SLEPc.ST.Type.PRECOND)
        st.getKSP().setType("preonly")
        st.getKSP().getPC().setType("gamg")
        set_rigid_near_nullspace(A, p.coordinates)


@dataclass(frozen=True)
class BlockLanczos:
    """Block shift-invert Lanczos on the same PETSc factor (:mod:`modal.eigen.block`):
    ``block`` right-hand sides per ``MatMatSolve``; the fastest path at fine levels."""

    block: int = BLOCK
    name = "block"

    def solve(self, p: Problem, k: int, X0: np.ndarray | None):
        with slepc.temporary_options(p.options):  # e.g. -modal_pc_factor_mat_solver_type
            return block_lanczos_modes(p.K, p.M, k, X0, p.shift, p.tol, block=self.block,
                                       progress=p.progress)


@dataclass(frozen=True)
class Lobpcg:
    """voxmodal's LOBPCG (:mod:`modal.eigen.lobpcg`) with one GAMG V-cycle on K − σM per
    column: no factor at all. ``-modal_lobpcg_pc_*`` options tune GAMG."""

    name = "lobpcg"

    def solve(self, p: Problem, k: int, X0: np.ndarray | None):
        with slepc.temporary_options(p.options):
            precondition = GamgPreconditioner(p.K - p.shift * p.M if p.shift else p.K,
                                              p.coordinates, prefix=slepc.PREFIX + "lobpcg_")
        try:
            lam, X, meta = lobpcg_modes(p.K, p.M, k, X0, precondition, p.tol,
                                        progress=p.progress)
        finally:
            precondition.close()
        meta.update(preconditioner="gamg", n_preconditioner_columns=precondition.n_applied)
        return lam, X, meta


@dataclass(frozen=True, eq=False)
class GmgLobpcg:
    """voxmodal's LOBPCG with one geometric-multigrid V-cycle per column
    (:class:`fem.multigrid.Multigrid`, built on the voxel hierarchy with the problem's held
    nodes and shift): no factor of the fine level, and with a matrix-free multigrid no
    assembled fine K in the products either.

    >>> import numpy as np, fem, modal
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
        block Lanczos, which :class:`Auto` picks on a large coarse level (1x from 2x: 4.9 s
        instead of Krylov–Schur's 11.0 s on the consistent PᵀMP; 23 fine iterations, 24
        from that start)."""
        t0 = time.perf_counter()
        fine, coarse = self.multigrid.levels[0], self.multigrid.levels[1]
        P = fine.P
        Mc = sp.diags(lumped_galerkin_mass(P, p.M.diagonal()), format="csr")
        Kc = coarse.A + p.shift * Mc if p.shift else coarse.A
        m = min(k + guard_columns(k), Kc.shape[0] - 1)   # as many as LOBPCG's block holds
        coarse_p = Problem(sp.csr_matrix(Kc), Mc, p.shift, WARM_TOL, {}, None)
        solver, _ = Auto().choose(Kc.shape[0])
        if solver.name not in ("krylovschur", "block"):   # past a factor there too: as before
            solver = SOLVERS["krylovschur"]
        _, Xc, _ = solver.solve(coarse_p, m, None)
        return P @ Xc, {"warm_start_level": coarse.size, "warm_start_method": solver.name,
                        "warm_start_seconds": time.perf_counter() - t0}


@dataclass(frozen=True)
class ScipyEigsh:
    """scipy ``eigsh`` shift-invert (SuperLU): the baseline the benchmarks compare with."""

    name = "scipy"

    def solve(self, p: Problem, k: int, X0: np.ndarray | None):
        from scipy.sparse.linalg import eigsh

        v0 = None if X0 is None else X0.sum(axis=1)
        lam, X = eigsh(p.K.tocsc(), k=k, M=p.M.tocsc(), sigma=p.shift, which="LM", tol=p.tol,
                       v0=v0)
        order = np.argsort(lam)
        return lam[order], X[:, order], {"n_converged": int(k)}


@dataclass(frozen=True)
class Auto:
    """Pick the solver by the problem's size and the memory there is, and say why.

    Krylov–Schur below :data:`AUTO_SMALL` free DOF (one vector per triangular solve is cheap
    there); block Lanczos while its factor fits in the memory available now, by the CHOLMOD
    peak measured on the phantom (:data:`FACTOR_GB`, :data:`FACTOR_EXPONENT`: 0.31 GB at 52,665
    DOF, 3.54 GB at 372,756, and block Lanczos needs ~1.6× the factor alone); beyond, the
    factor-free path: ``beyond()`` if given (e.g. a :class:`GmgLobpcg` on the problem's
    hierarchy — a scene passes one when it has the levels; built only when chosen), else
    LOBPCG with GAMG.

    >>> Auto().choose(8_000)[0].name, Auto().choose(300_000, available=16e9)[0].name
    ('krylovschur', 'block')
    >>> Auto().choose(3_000_000, available=16e9)[0].name
    'lobpcg'
    """

    name = "auto"

    beyond: Callable[[], object] | None = None   # builds the factor-free branch's solver

    def choose(self, n: int, available: float | None = None):
        """(solver, reason) for ``n`` free DOF with ``available`` bytes (default: now); the
        factor-free branch names LOBPCG + GAMG (``beyond`` is built by :meth:`solve`)."""
        if n < AUTO_SMALL:
            return SOLVERS["krylovschur"], f"{n:,} free DOF < {AUTO_SMALL:,}"
        if available is None:
            from fem.io import available_memory

            available = available_memory()
        need = 1.6 * FACTOR_GB * (n / FACTOR_AT) ** FACTOR_EXPONENT * 1e9
        if need < 0.7 * available:
            return SOLVERS["block"], (f"the factor fits: ~{need / 1e9:.1f} GB of "
                                      f"{available / 1e9:.1f} GB available")
        return SOLVERS["lobpcg"], (f"a factor would need ~{need / 1e9:.1f} GB of "
                                   f"{available / 1e9:.1f} GB available")

    def solve(self, p: Problem, k: int, X0: np.ndarray | None):
        solver, reason = self.choose(p.K.shape[0])
        if solver is SOLVERS["lobpcg"] and self.beyond is not None:
            solver = self.beyond()
        lam, X, meta = solver.solve(p, k, X0)
        meta.update(solver_name=solver.name, auto=reason)
        return lam, X, meta


#: GmgLobpcg's coarse start: its modes need only be a start
WARM_TOL = 1e-6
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
        from fem.io import available_memory

        available = available_memory()
    blocks = n * GMG_BYTES_PER_COLUMN * (k + guard_columns(k))
    fits = blocks + n * NODAL_SINGLE_BYTES < 0.7 * available
    return {"matrix_free": True, "assembled_cycle": bool(fits)}


#: Auto: below this many free DOF, Krylov–Schur
AUTO_SMALL = 20_000
#: Auto's factor-memory model: FACTOR_GB at FACTOR_AT free DOF, growing as n^FACTOR_EXPONENT
FACTOR_GB, FACTOR_AT, FACTOR_EXPONENT = 0.306, 52_665, 1.25

SOLVERS = {s.name: s for s in (KrylovSchur(), BlockLanczos(), Lobpcg(), SinvertGamg(),
                               SlepcLobpcg(), ScipyEigsh())}
SOLVERS["auto"] = Auto()


def solver_for(method) -> object:
    """The solver object for a name in :data:`SOLVERS`, or ``method`` itself if it is one."""
    if hasattr(method, "solve"):
        return method
    try:
        return SOLVERS[method]
    except (KeyError, TypeError):
        raise VoxmodalError(f"unknown eigen method {method!r} (allowed: "
                            f"{sorted(SOLVERS)} or a solver object)") from None


def describe_solver(meta: dict) -> str:
    """One line naming the solver that ran, from a basis's ``meta``."""
    if "auto" in meta:
        return f"auto ({meta['auto']}) → " + describe_solver({k: v for k, v in meta.items()
                                                             if k != "auto"})
    ranks = f" on {meta['ranks']} MPI ranks" if meta.get("ranks", 1) > 1 else ""
    if "eps_type" in meta:
        return f"slepc {meta['eps_type']}/{meta['st_type']}/{meta['factor']}{ranks}"
    if meta.get("method") == "block":
        return f"block Lanczos on {meta['factor']}{ranks}"
    if meta.get("method") == "lobpcg":
        return "voxmodal LOBPCG + GAMG"
    if meta.get("method") == "lobpcg-gmg":
        free = (", matrix-free, assembled cycle" if meta.get("assembled_cycle") else
                ", matrix-free" if meta.get("matrix_free") else ", assembled K")
        cycles = meta.get("cycles", 1)
        per_column = f", {cycles} V-cycle{'s' if cycles != 1 else ''} per column"
        if "ranks" in meta:   # distributed: the assembled levels, cycled on blocks
            free = ", distributed block cycle"
        return (f"voxmodal LOBPCG + GMG over levels {meta.get('levels')}{free}{per_column}"
                f"{ranks}")
    return str(meta.get("method"))


def _vec(A, x):
    v, _ = A.createVecs()
    v.array[:] = x
    return v
