"""The one SLEPc set-up shared by the serial and the distributed eigen-solves.

Defaults are set in code, then ``setFromOptions()`` is called last under the ``-modal_``
prefix, so any ``-modal_eps_*`` / ``-modal_st_*`` option overrides them at run time. Every solve
checks ``getConverged()`` and the caller residual-checks every pair (:mod:`modal.eigen.checks`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from voxmodal.fem import VoxmodalError
from voxmodal.fem.petsc import petsc_modules
from voxmodal.fem.petsc import temporary_options as petsc_temporary_options

#: options prefix of every eigen-solve: ``-modal_eps_ncv 80`` reaches SLEPc
PREFIX = "modal_"


def slepc_modules():
    """``(PETSc, SLEPc)``, or a clear error when slepc4py is missing."""
    PETSc, SLEPc = petsc_modules()
    if SLEPc is None:
        raise VoxmodalError("slepc4py is not installed: SLEPc is voxmodal's eigen-solver (use "
                            "method='scipy' only as a baseline); see the README's set-up")
    return PETSc, SLEPc


def temporary_options(options: dict | None):
    """``options`` under the ``-modal_`` prefix, for one solve only."""
    return petsc_temporary_options(options, PREFIX)


def create_eps(A, B, k: int, tol: float, comm=None):
    """A generalized Hermitian EPS for the ``k`` wanted pairs of (A, B)."""
    PETSc, SLEPc = slepc_modules()
    eps = SLEPc.EPS().create(comm or PETSc.COMM_SELF)
    eps.setOperators(A, B)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(nev=k)
    eps.setTolerances(tol=tol, max_it=1000)
    return eps


def shift_invert(eps, shift: float):
    """Krylov–Schur, shift-and-invert about ``shift``; returns the inner KSP to configure."""
    _, SLEPc = slepc_modules()
    eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setTarget(shift)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(shift)
    return st.getKSP()


def factor_with(ksp, solver_type: str) -> None:
    """Direct inner solves: preonly + Cholesky by ``solver_type`` (cholmod, mumps, petsc)."""
    ksp.setType("preonly")
    ksp.getPC().setType("cholesky")
    ksp.getPC().setFactorSolverType(solver_type)


def solve_with_options(eps, options: dict | None) -> None:
    """``eps.solve()`` after ``setFromOptions()`` under the ``-modal_`` prefix, with the extra
    ``options`` set for this solve only."""
    with temporary_options(options):
        eps.setOptionsPrefix(PREFIX)
        eps.setFromOptions()
        eps.solve()


def require_converged(eps, k: int, method: str) -> int:
    """The iteration count; raises naming how many of ``k`` pairs converged when too few."""
    nconv, its = eps.getConverged(), eps.getIterationNumber()
    if nconv < k:
        raise VoxmodalError(f"SLEPc {method} converged {nconv} of {k} requested modes in {its} "
                            "iterations; loosen tol or raise -modal_eps_max_it / -modal_eps_ncv")
    return int(its)


def describe(eps, options: dict | None) -> dict:
    """What ran, for ``ModalBasis.meta``: EPS/ST/PC types, the factor, ncv, the options."""
    st = eps.getST()
    pc = st.getKSP().getPC()
    factor = str(pc.getFactorSolverType()) if pc.getType() in ("cholesky", "lu") else "none"
    return {"n_converged": int(eps.getConverged()), "iterations": int(eps.getIterationNumber()),
            "eps_type": eps.getType(), "st_type": st.getType(), "pc_type": pc.getType(),
            "factor": factor, "ncv": int(eps.getDimensions()[1]),
            "options": {PREFIX + k: v for k, v in (options or {}).items()}}


@lru_cache(maxsize=1)
def cholesky_type() -> str:
    """CHOLMOD (fastest here), else MUMPS, else PETSc's own: the first that factors a 1×1."""
    PETSc, _ = petsc_modules()
    for name in ("cholmod", "mumps"):
        one = PETSc.Mat().createAIJ(size=(1, 1), csr=(np.array([0, 1], dtype=PETSc.IntType),
                                                       np.array([0], dtype=PETSc.IntType),
                                                       np.ones(1)))
        one.assemble()
        pc = PETSc.PC().create(PETSc.COMM_SELF)
        pc.setOperators(one)
        pc.setType("cholesky")
        pc.setFactorSolverType(name)
        try:
            pc.setUp()
            return name
        except PETSc.Error:
            continue
        finally:
            pc.destroy()
            one.destroy()
    return "petsc"


