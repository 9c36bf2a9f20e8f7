"""The lowest eigenmodes of K φ = ω² M φ: SLEPc (default) or scipy, one interface.

SLEPc defaults, set in code before ``setFromOptions()`` so that any ``-modal_eps_*`` /
``-modal_st_*`` option overrides them: generalized Hermitian problem, Krylov–Schur,
shift-and-invert about a target just below zero (so K − σM is nonsingular even for a free body,
whose rigid-body modes then come out with ω ≈ 0), sparse Cholesky by CHOLMOD (else MUMPS).
Fixed DOFs are eliminated, not penalized. ``method="block"`` runs block shift-invert Lanczos
on the same factor (:mod:`modal.block`): the same modes, about 2× faster at the 1× level.
``method="lobpcg"`` selects LOBPCG preconditioned by GAMG with the rigid-body near-null space,
for levels whose factor would not fit in memory.
"""

from __future__ import annotations

import os
import time
from functools import lru_cache
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import norm as sparse_norm

from fem import VoxmodalError
from fem.petsc import GamgPreconditioner, petsc_modules, set_rigid_near_nullspace, to_petsc
from fem.petsc import temporary_options as petsc_temporary_options
from fem.sparse import submatrix

from .basis import ModalBasis
from .block import block_lanczos_modes
from .cache import cache_key, load, save
from .checks import rayleigh_ritz, verify
from .lobpcg import lobpcg_modes

DEFAULT_TOL = 1e-10
CHECK_TOL = 1e-8
PREFIX = "modal_"


def eigenmodes(K: sp.spmatrix, M: sp.spmatrix, n_modes: int | None = None, *,
               fixed_dofs=None, max_freq_hz: float | None = None, backend: str = "slepc",
               method: str = "krylovschur", tol: float = DEFAULT_TOL,
               check_tol: float = CHECK_TOL, shift: float | None = None,
               options: dict | None = None, initial_space: np.ndarray | None = None,
               coordinates: np.ndarray | None = None,
               cache_dir: str | os.PathLike | None = None, progress=None) -> ModalBasis:
    """The ``n_modes`` lowest modes, or all modes below ``max_freq_hz``.

    Parameters
    ----------
    K, M : sparse stiffness and mass (full DOF size)
    fixed_dofs : DOFs held at zero (eliminated)
    backend : ``"slepc"`` or ``"scipy"`` (``eigsh`` shift-invert, the baseline)
    method : SLEPc ``"krylovschur"`` (shift-invert + Cholesky), ``"sinvert-gamg"``
        (shift-invert with CG + GAMG inner solves: no factor), ``"lobpcg"`` (voxmodal's
        LOBPCG + GAMG, :mod:`modal.lobpcg`), ``"slepc-lobpcg"`` (SLEPc's EPSLOBPCG), or
        ``"block"``: block shift-invert Lanczos on the same PETSc factor (:mod:`modal.block`),
        solving for 16 right-hand sides at a time: the fastest path at fine levels
    tol : solver convergence tolerance; every pair must then pass ``check_tol``
    options : extra PETSc options without prefix, e.g. ``{"eps_ncv": 80}`` → ``-modal_eps_ncv``
    initial_space : (n_dofs, j) vectors to start from (e.g. coarse modes prolonged)
    coordinates : (n_nodes, 3) node positions, for the GAMG rigid-body near-null space
    progress : called with the number of converged pairs as SLEPc iterates (a monitor)
    cache_dir : directory of cached bases; a hit (same matrices, constraints, request and
        settings) is loaded instead of solved, and ``meta["cache"]`` says which happened

    Raises ``VoxmodalError`` naming how many modes converged when fewer than asked did.
    """
    if (n_modes is None) == (max_freq_hz is None):
        raise VoxmodalError("give exactly one of n_modes or max_freq_hz")
    if cache_dir is not None:
        settings = dict(n_modes=n_modes, max_freq_hz=max_freq_hz, backend=backend,
                        method=method, tol=tol, check_tol=check_tol, shift=shift,
                        options=options or {})
        key = cache_key(K, M, fixed_dofs, settings)
        path = Path(cache_dir) / f"modes-{key}.npz"
        cached = load(path, key)
        if cached is not None:
            cached.meta["cache"] = "hit"
            return cached
        basis = eigenmodes(K, M, n_modes, fixed_dofs=fixed_dofs, max_freq_hz=max_freq_hz,
                           backend=backend, method=method, tol=tol, check_tol=check_tol,
                           shift=shift, options=options, initial_space=initial_space,
                           coordinates=coordinates, progress=progress)
        basis.meta["cache"] = "miss"
        save(basis, path, key)
        return basis
    n = K.shape[0]
    fixed = np.zeros(n, bool)
    if fixed_dofs is not None:
        fixed[np.asarray(fixed_dofs, dtype=np.int64)] = True
    free = np.flatnonzero(~fixed)
    K = sp.csr_matrix(K)
    M = sp.csr_matrix(M)
    Kff, Mff = submatrix(K, free), submatrix(M, free)
    if shift is None:
        # A tiny negative shift keeps K − σM positive definite for free bodies, too.
        shift = -1e-7 * sparse_norm(Kff, 1) / sparse_norm(Mff, 1) if fixed.sum() == 0 else 0.0
    X0 = None if initial_space is None else np.asarray(initial_space)[free]
    t0 = time.perf_counter()
    lam_max = None if max_freq_hz is None else (2 * np.pi * max_freq_hz) ** 2
    want = n_modes if n_modes is not None else 12
    while True:
        want = min(want, len(free) - 1)
        if backend == "slepc" and method == "lobpcg":
            lam, X, meta = _lobpcg(Kff, Mff, want, X0, shift, tol, options, coordinates, fixed,
                                   progress)
        elif backend == "slepc" and method == "block":
            with temporary_options(options):  # e.g. -modal_pc_factor_mat_solver_type mumps
                lam, X, meta = block_lanczos_modes(Kff, Mff, want, X0, shift, tol,
                                                   progress=progress)
        elif backend == "slepc":
            lam, X, meta = _slepc(Kff, Mff, want, tol, shift, method, options, X0, coordinates,
                                  fixed, progress)
        elif backend == "scipy":
            lam, X, meta = _scipy(Kff, Mff, want, tol, shift, X0)
        else:
            raise VoxmodalError(f"unknown eigen backend {backend!r} (use 'slepc' or 'scipy')")
        if lam_max is None or lam.max() > lam_max or want >= len(free) - 1:
            break
        want, X0 = 2 * want, X  # the band is not covered yet: ask for more, warm-started
    solve_s = time.perf_counter() - t0
    lam, X = rayleigh_ritz(Kff, Mff, X)
    keep = slice(0, n_modes) if lam_max is None else lam <= lam_max
    lam, X = lam[keep], X[:, keep]
    res, rigid, floor = verify(Kff, Mff, lam, X, check_tol)
    vectors = np.zeros((n, len(lam)))
    vectors[free] = X
    omega = np.sqrt(np.where(rigid, 0.0, np.maximum(lam, 0.0)))
    meta.update(backend=backend, method=method, tol=tol, check_tol=check_tol, shift=shift,
                n_requested=n_modes, max_freq_hz=max_freq_hz, n_free_dofs=int(len(free)),
                solve_seconds=solve_s, total_seconds=time.perf_counter() - t0,
                warm_start=initial_space is not None,
                residual_floor_max=float(floor.max()) if len(floor) else 0.0,
                n_at_roundoff_floor=int(np.sum(res > check_tol)))
    return ModalBasis(omega, vectors, res, int(rigid.sum()), meta)


def _scipy(Kff, Mff, k, tol, shift, X0):
    from scipy.sparse.linalg import eigsh

    v0 = None if X0 is None else X0.sum(axis=1)
    lam, X = eigsh(Kff.tocsc(), k=k, M=Mff.tocsc(), sigma=shift, which="LM", tol=tol, v0=v0)
    order = np.argsort(lam)
    return lam[order], X[:, order], {"n_converged": int(k)}


def _slepc(Kff, Mff, k, tol, shift, method, options, X0, coordinates, fixed, progress=None):
    PETSc, SLEPc = petsc_modules()
    if SLEPc is None:
        raise VoxmodalError("slepc4py is not installed: SLEPc is voxmodal's eigen-solver (use "
                            "backend='scipy' only as a baseline); see the README's set-up")
    # Scale both matrices by the mean nodal mass: the eigenvalues stay, and SLEPc's relative
    # convergence test (‖r‖ / |λ|‖x‖) then measures what our check does (‖r‖ / |λ|‖Mx‖).
    mass_scale = float(Mff.diagonal().mean())
    A, B = to_petsc(Kff / mass_scale), to_petsc(Mff / mass_scale)
    eps = SLEPc.EPS().create(PETSc.COMM_SELF)
    eps.setOperators(A, B)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(nev=k)
    eps.setTolerances(tol=tol, max_it=1000)
    st = eps.getST()
    ksp = st.getKSP()
    pc = ksp.getPC()
    if method in ("krylovschur", "sinvert-gamg"):  # Krylov–Schur, shift-and-invert about σ
        eps.setType(SLEPc.EPS.Type.KRYLOVSCHUR)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
        eps.setTarget(shift)
        st.setType(SLEPc.ST.Type.SINVERT)
        st.setShift(shift)
    if method == "krylovschur":
        ksp.setType(PETSc.KSP.Type.PREONLY)
        pc.setType(PETSc.PC.Type.CHOLESKY)
        pc.setFactorSolverType(_cholesky_type(PETSc))
    elif method == "sinvert-gamg":
        # an iterative inner solve: no factor to store, for levels whose Cholesky factor does
        # not fit; CG to a tight tolerance so the outer Krylov iteration stays exact
        ksp.setType(PETSc.KSP.Type.CG)
        ksp.setTolerances(rtol=min(1e-3 * tol, 1e-11), max_it=5000)
        pc.setType(PETSc.PC.Type.GAMG)
        set_rigid_near_nullspace(A, _free_node_coordinates(coordinates, fixed))
    elif method == "slepc-lobpcg":
        eps.setType(SLEPc.EPS.Type.LOBPCG)
        eps.setWhichEigenpairs(SLEPc.EPS.Which.SMALLEST_REAL)
        st.setType(SLEPc.ST.Type.PRECOND)
        ksp.setType(PETSc.KSP.Type.PREONLY)
        pc.setType(PETSc.PC.Type.GAMG)
        set_rigid_near_nullspace(A, _free_node_coordinates(coordinates, fixed))
    else:
        raise VoxmodalError(f"unknown eigen method {method!r} (use 'krylovschur', 'block', "
                            "'lobpcg', 'sinvert-gamg' or 'slepc-lobpcg')")
    if X0 is not None:
        eps.setInitialSpace([_vec(PETSc, A, x) for x in X0.T])
    if progress is not None:
        eps.setMonitor(lambda _eps, _its, nconv, *_: progress(min(nconv, k)))
    try:
        solve_with_options(eps, options)
    except PETSc.Error as exc:
        for obj in (eps, A, B):
            obj.destroy()
        hint = ("; SLEPc's LOBPCG breaks down on thin sheets: use method='lobpcg' or 'block'"
                if method == "slepc-lobpcg" else "")
        raise VoxmodalError(f"SLEPc {method} failed inside EPSSolve ({exc}){hint}") from exc
    nconv = eps.getConverged()
    its = eps.getIterationNumber()
    if nconv < k:
        for obj in (eps, A, B):
            obj.destroy()
        raise VoxmodalError(f"SLEPc converged {nconv} of {k} requested modes in {its} "
                            "iterations; loosen tol or raise -modal_eps_max_it / -modal_eps_ncv")
    vr, _ = A.createVecs()
    lam = np.empty(k)
    X = np.empty((Kff.shape[0], k))
    errors = np.empty(k)
    for i in range(k):
        lam[i] = eps.getEigenpair(i, vr).real
        X[:, i] = vr.array
        errors[i] = eps.computeError(i, SLEPc.EPS.ErrorType.BACKWARD)
    order = np.argsort(lam)
    meta = {"n_converged": int(nconv), "iterations": int(its), "eps_type": eps.getType(),
            "st_type": st.getType(), "pc_type": st.getKSP().getPC().getType(),
            "factor": _factor_name(st), "ncv": int(eps.getDimensions()[1]),
            "slepc_backward_error_max": float(errors.max()),
            "options": {PREFIX + k: v for k, v in (options or {}).items()}}
    for obj in (vr, eps, A, B):
        obj.destroy()
    return lam[order], X[:, order], meta


@lru_cache(maxsize=1)
def _cholesky_type(PETSc) -> str:
    """CHOLMOD (fastest here), else MUMPS, else PETSc's own: the first that factors a 1×1."""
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


def temporary_options(options: dict | None):
    """``options`` under the ``-modal_`` prefix, for one solve only."""
    return petsc_temporary_options(options, PREFIX)


def solve_with_options(eps, options: dict | None) -> None:
    """``eps.solve()`` after ``setFromOptions()`` under the ``-modal_`` prefix, with the extra
    ``options`` set for this solve only."""
    with temporary_options(options):
        eps.setOptionsPrefix(PREFIX)
        eps.setFromOptions()
        eps.solve()


def _factor_name(st) -> str:
    pc = st.getKSP().getPC()
    if pc.getType() not in ("cholesky", "lu"):
        return "none"  # an iterative inner solve
    return str(pc.getFactorSolverType())


def _vec(PETSc, A, x):
    v, _ = A.createVecs()
    v.array[:] = x
    return v


def _free_node_coordinates(coordinates, fixed) -> np.ndarray | None:
    """Positions of the free nodes, for GAMG's rigid-body near-null space; None when some
    node is only partly fixed (the 3-DOF blocks then break) or no coordinates are given."""
    if coordinates is None:
        return None
    node_fixed = fixed.reshape(-1, 3)
    if not np.all(node_fixed.all(axis=1) | ~node_fixed.any(axis=1)):
        return None
    return np.asarray(coordinates, dtype=float)[~node_fixed.any(axis=1)]


def _lobpcg(Kff, Mff, k, X0, shift, tol, options, coordinates, fixed, progress):
    """voxmodal's LOBPCG (:mod:`modal.lobpcg`) with one GAMG V-cycle on K − σM per column;
    ``-modal_lobpcg_pc_*`` options tune GAMG."""
    with temporary_options(options):
        precondition = GamgPreconditioner(Kff - shift * Mff if shift else Kff,
                                          _free_node_coordinates(coordinates, fixed),
                                          prefix=PREFIX + "lobpcg_")
    try:
        lam, X, meta = lobpcg_modes(Kff, Mff, k, X0, precondition, tol, progress=progress)
    finally:
        precondition.close()
    meta.update(preconditioner="gamg", n_preconditioner_columns=precondition.n_applied)
    return lam, X, meta
