"""The front door: the lowest eigenmodes of K φ = ω² M φ, by any solver, always checked.

Fixed DOFs are eliminated, not penalized. The shift σ sits at 0 for a held body and just below
zero for a free one (so K − σM stays positive definite and the rigid-body modes come out with
ω ≈ 0). Whatever solver ran (:mod:`modal.eigen.solvers`), the pairs get one Rayleigh–Ritz
clean-up and one residual and M-orthonormality check (:mod:`modal.eigen.checks`).
"""

from __future__ import annotations

import logging
import os
import time
from functools import partial

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import norm as sparse_norm

from voxmodal.fem import ElasticOperator, VoxmodalError
from voxmodal.fem.cache import ArrayCache, NoDigest, digest
from voxmodal.fem.sparse import submatrix

from ..basis import ModalBasis
from .checks import one_norm, rayleigh_ritz, verify
from .solvers import Problem, solver_for

log = logging.getLogger(__name__)

#: the solvers' own stopping tolerance, and the residual every returned pair must pass
DEFAULT_TOL = 1e-10
CHECK_TOL = 1e-8


def eigenmodes(K: sp.spmatrix, M: sp.spmatrix, n_modes: int | None = None, *,
               fixed_dofs=None, max_freq_hz: float | None = None, method="auto",
               tol: float = DEFAULT_TOL, check_tol: float = CHECK_TOL,
               shift: float | None = None, options: dict | None = None,
               initial_space: np.ndarray | None = None, coordinates: np.ndarray | None = None,
               cache_dir: str | os.PathLike | None = None, progress=None) -> ModalBasis:
    """The ``n_modes`` lowest modes, or all modes below ``max_freq_hz``, residual-checked.

    Parameters
    ----------
    K, M : sparse matrices
        Stiffness and (lumped) mass, full DOF size. K may instead be matrix-free
        (:class:`fem.ElasticOperator`): then no fine K is ever assembled; only a solver that
        needs none takes it (:class:`modal.eigen.GmgLobpcg`), and the round-off floors of the
        check use the operator's entrywise bound of |K|.
    n_modes : int, optional
        How many modes; exactly these come back, or an error says why not.
    fixed_dofs : array of int, optional
        DOFs held at zero (eliminated).
    max_freq_hz : float, optional
        Instead of ``n_modes``: every mode below this frequency.
    method : str or solver object
        A name from :data:`modal.eigen.SOLVERS` — ``"auto"`` (the default: Krylov–Schur on
        small problems, block Lanczos while the factor fits in memory, LOBPCG beyond; the
        choice and its reason are in ``meta["auto"]``), ``"krylovschur"`` (SLEPc
        shift-invert with Cholesky), ``"block"`` (block shift-invert Lanczos on the same factor,
        fastest at fine levels), ``"lobpcg"`` (LOBPCG + GAMG, no factor), ``"sinvert-gamg"``,
        ``"slepc-lobpcg"``, ``"scipy"`` (the baseline) — or a solver object such as
        ``modal.eigen.BlockLanczos(block=32)``.
    tol, check_tol : float
        The solver's stopping tolerance; the residual every returned pair must pass.
    shift : float, optional
        σ of the shift-invert; default 0 (held body) or just below 0 (free body).
    options : dict, optional
        PETSc options without prefix, e.g. ``{"eps_ncv": 80}`` → ``-modal_eps_ncv 80``.
    initial_space : (n_dofs, j) array, optional
        Vectors to start from (e.g. coarse modes prolonged, :func:`modal.prolong_modes`).
    coordinates : (n_nodes, 3) array, optional
        Node positions, for the GAMG rigid-body near-null space.
    cache_dir : path, optional
        Directory of the cache (:mod:`fem.cache`); a hit (same matrices, constraints, request
        and settings) is loaded instead of solved, and ``meta["cache"]`` says which happened.
    progress : callable, optional
        Called with the number of converged pairs as the solver iterates.

    Returns
    -------
    ModalBasis
        Mass-normalized modes, ascending, with residuals and ``meta`` (solver, timings).

    Raises
    ------
    VoxmodalError
        On a bad request, or naming how many modes converged when fewer than asked did.

    Examples
    --------
    >>> import numpy as np
    >>> from voxmodal import fem, modal
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((6, 2, 2), bool), spacing=0.01)
    >>> K, M = fem.assemble(mesh, fem.Material(E=1e6, nu=0.3, rho=1000.0))
    >>> held = fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
    >>> basis = modal.eigenmodes(K, M, 4, fixed_dofs=held.fixed_dofs)
    >>> basis.n_modes, bool(basis.residuals.max() < 1e-8)
    (4, True)
    """
    solver = solver_for(method)
    _check_matrices(K, M, solver)
    if (n_modes is None) == (max_freq_hz is None):
        raise VoxmodalError("give exactly one of n_modes or max_freq_hz")
    whole = isinstance(n_modes, int | np.integer) and not isinstance(n_modes, bool)
    if n_modes is not None and not (whole and n_modes >= 1):
        raise VoxmodalError(f"n_modes = {n_modes!r}: expected a whole number ≥ 1")
    if max_freq_hz is not None and not (np.isfinite(max_freq_hz) and max_freq_hz > 0):
        raise VoxmodalError(f"max_freq_hz = {max_freq_hz!r}: expected a finite number > 0")
    solve = partial(_solve, K, M, n_modes, fixed_dofs, max_freq_hz, solver, tol, check_tol,
                    shift, options, initial_space, coordinates, progress)
    if cache_dir is None:
        return solve()
    # the solver by its content (class and settings, a multigrid's operators), never its
    # address: the key must hit again in the next process
    settings = dict(n_modes=n_modes, max_freq_hz=max_freq_hz, method=solver.name,
                    solver=solver, tol=tol, check_tol=check_tol, shift=shift,
                    options=options or {})
    fixed = np.sort(np.asarray(fixed_dofs if fixed_dofs is not None else [], np.int64))
    try:
        key = "modes-" + digest(K, M, fixed, settings)
    except NoDigest as exc:   # e.g. Auto(beyond=a function): solved, and said why not cached
        basis = solve()
        basis.meta["cache"] = f"off ({exc})"
        return basis
    cache = ArrayCache(cache_dir)
    arrays = cache.load(key)
    if arrays is not None:
        basis = ModalBasis.from_arrays(arrays)
        basis.meta["cache"] = "hit"
        return basis
    basis = solve()
    basis.meta["cache"] = "miss"
    cache.save(key, basis.arrays())
    return basis


def _solve(K, M, n_modes, fixed_dofs, max_freq_hz, solver, tol, check_tol, shift, options,
           initial_space, coordinates, progress) -> ModalBasis:
    n = K.shape[0]
    fixed = np.zeros(n, bool)
    if fixed_dofs is not None:
        fixed[np.asarray(fixed_dofs, dtype=np.int64)] = True
    free = np.flatnonzero(~fixed)
    if n_modes is not None and n_modes > len(free) - 1:
        raise VoxmodalError(f"n_modes = {n_modes}: the problem has {len(free)} free DOF, so at "
                            f"most {max(len(free) - 1, 0)} modes can be computed")
    M = sp.csr_matrix(M)
    Kff = submatrix(sp.csr_matrix(K), free) if sp.issparse(K) else K.restricted(free)
    Mff = submatrix(M, free)
    if shift is None:
        # A tiny negative shift keeps K − σM positive definite for free bodies, too.
        shift = -1e-7 * one_norm(Kff) / sparse_norm(Mff, 1) if fixed.sum() == 0 else 0.0
    problem = Problem(Kff, Mff, shift, tol, options or {},
                      free_node_coordinates(coordinates, fixed), progress)
    X0 = None if initial_space is None else np.asarray(initial_space)[free]
    t0 = time.perf_counter()
    lam_max = None if max_freq_hz is None else (2 * np.pi * max_freq_hz) ** 2
    want = n_modes if n_modes is not None else 12
    while True:
        want = min(want, len(free) - 1)
        lam, X, meta = solver.solve(problem, want, X0)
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
    meta.update(method=meta.pop("solver_name", solver.name), tol=tol, check_tol=check_tol,
                shift=shift, n_requested=n_modes, max_freq_hz=max_freq_hz,
                n_free_dofs=int(len(free)),
                solve_seconds=solve_s, total_seconds=time.perf_counter() - t0,
                warm_start=initial_space is not None,
                residual_floor_max=float(floor.max()) if len(floor) else 0.0,
                n_at_roundoff_floor=int(np.sum(res > check_tol)))
    log.info("%s: %d modes of %d free DOF in %.2f s (%s iterations), residuals ≤ %.1e",
             solver.name, len(lam), len(free), meta["total_seconds"],
             meta.get("iterations", "-"), float(res.max()) if len(res) else 0.0)
    return ModalBasis(omega, vectors, res, int(rigid.sum()), meta)


def _check_matrices(K, M, solver) -> None:
    """K sparse or matrix-free (then only for a solver that takes one), M sparse, both square
    and of one size — before any work."""
    if not (sp.issparse(K) or isinstance(K, ElasticOperator)):
        raise VoxmodalError(f"K: expected a sparse matrix or a fem.ElasticOperator, got "
                            f"{type(K).__name__}")
    if not sp.issparse(M):
        raise VoxmodalError(f"M: expected a sparse matrix, got {type(M).__name__}")
    if K.shape[0] != K.shape[1] or M.shape != K.shape:
        raise VoxmodalError(f"K is {K.shape[0]}×{K.shape[1]} and M {M.shape[0]}×{M.shape[1]}: "
                            "expected two square matrices of one size")
    if not sp.issparse(K) and not getattr(solver, "matrix_free", False):
        raise VoxmodalError(f"method {solver.name!r} needs an assembled K (a sparse matrix); "
                            "a matrix-free K (fem.ElasticOperator) works with "
                            "modal.eigen.GmgLobpcg")


def free_node_coordinates(coordinates, fixed: np.ndarray) -> np.ndarray | None:
    """Positions of the free nodes, for GAMG's rigid-body near-null space; None when some
    node is only partly fixed (the 3-DOF blocks then break) or no coordinates are given."""
    if coordinates is None:
        return None
    node_fixed = fixed.reshape(-1, 3)
    if not np.all(node_fixed.all(axis=1) | ~node_fixed.any(axis=1)):
        return None
    return np.asarray(coordinates, dtype=float)[~node_fixed.any(axis=1)]
