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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from voxmodal.fem import VoxmodalError
from voxmodal.fem.petsc import GamgPreconditioner, destroy, set_rigid_near_nullspace, to_petsc

from . import slepc
from .block import BLOCK, block_lanczos_modes
from .lobpcg import lobpcg_modes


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
            from voxmodal.fem.io import available_memory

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
