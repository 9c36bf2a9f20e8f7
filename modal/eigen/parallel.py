"""The eigen-solve under MPI, on the distributed K and M of :mod:`fem.parallel`.

Two methods on one MUMPS factor (the parallel direct solver): block Lanczos
(:mod:`modal.eigen.block`, each rank iterating its own rows of the basis, every inner product
summed over the ranks; the default; its factor by :func:`fem.parallel.mumps_cholesky`, METIS
ordering) and SLEPc's Krylov–Schur (the serial SLEPc set-up, :mod:`modal.eigen.slepc`) —
:func:`distributed_eigenmodes`; and one with no factor of the fine level,
:func:`distributed_gmg_eigenmodes`: LOBPCG (:mod:`modal.eigen.lobpcg`, on each rank's rows)
with the hierarchy's multigrid distributed (:mod:`fem.halo`). Every way the vectors end as
this rank's rows of a block, which is Rayleigh–Ritz-cleaned and residual-checked with
distributed products by the serial path's rule (:func:`modal.eigen.checks.accept`), the same
decision on every rank; then gathered on rank 0 only (for files and pictures).

Measured (1× phantom, 372,756 free DOF, 50 modes, this 2-core machine, one run of
``benchmarks/bench_mpi.py``): block Lanczos 62.3 s on 1 rank, 41.1 s on 2 — serial block
Lanczos on CHOLMOD took 45.4 s in the same run —, Krylov–Schur 142.4 / 80.5 s, LOBPCG + GMG
143.7 / 82.9 s (24 iterations either way).

Run as ``mpirun -n 2 voxmodal modes ...`` (as root, OpenMPI also needs
OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from voxmodal import fem
from voxmodal.fem.halo import block_multigrid
from voxmodal.fem.parallel import (
    DistributedOperator,
    DistributedSystem,
    dense_product,
    mumps_cholesky,
)
from voxmodal.fem.pcmg import DistributedMultigrid
from voxmodal.fem.petsc import destroy

from ..basis import ModalBasis
from . import slepc
from .block import BlockSolver, Rows, block_sizes, lanczos
from .checks import RIGID_TOL, accept, check_orthonormal
from .modes import CHECK_TOL, DEFAULT_TOL
from .warmstart import lumped_galerkin_mass

#: the distributed eigen methods; the first is the default
METHODS = ("block", "krylovschur")


def distributed_eigenmodes(mesh: fem.VoxelMesh, material: fem.Material, fixed_dofs,
                           n_modes: int, tol: float = DEFAULT_TOL, check_tol: float = CHECK_TOL,
                           options: dict | None = None, method: str = METHODS[0]) -> ModalBasis:
    """The ``n_modes`` lowest modes on all ranks of PETSc.COMM_WORLD; vectors on rank 0 only.

    Parameters
    ----------
    mesh, material : the level and its material (every rank holds the mesh)
    fixed_dofs : DOFs held at zero (eliminated)
    n_modes : how many modes
    tol, check_tol, options : as for :func:`modal.eigenmodes` (``-modal_*`` PETSc options;
        the MUMPS factor reads ``-modal_mpi_mat_mumps_*``)
    method : one of :data:`METHODS`

    Returns
    -------
    ModalBasis
        On rank 0 with ``vectors`` (n_dofs, n_modes); elsewhere with an empty ``vectors``.

    Examples
    --------
    >>> import numpy as np
    >>> from voxmodal import fem, modal
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((8, 3, 3), bool), spacing=0.01)
    >>> fixed = fem.BoundaryConditions.empty(mesh).fix(
    ...     fem.select_nodes(mesh, plane_axis=0, at=0.0)).fixed_dofs
    >>> b = distributed_eigenmodes(mesh, fem.Material(), fixed, 4)   # one rank here
    >>> K, M = fem.assemble(mesh, fem.Material())
    >>> ref = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
    >>> bool(np.allclose(b.omega, ref.omega, rtol=1e-9)), b.meta["method"]
    (True, 'block')
    """
    if method not in METHODS:
        raise fem.VoxmodalError(f"distributed eigen method {method!r}: allowed {METHODS}")
    PETSc, _ = slepc.slepc_modules()
    t0 = time.perf_counter()
    system = DistributedSystem(mesh, material, fixed_dofs)
    A, B = system.A, system.B
    norm_k, norm_m = A.norm(PETSc.NormType.NORM_1), B.norm(PETSc.NormType.NORM_1)
    # as in the serial path: a free body gets a shift just below zero (its rigid modes at 0)
    shift = 0.0 if len(fixed_dofs) else -1e-7 * norm_k / norm_m
    rows = Rows(system.n_global, system.first, system.n_local, system.comm)
    try:
        with slepc.temporary_options(options):
            solve = _block if method == "block" else _krylov_schur
            Y, meta = solve(system, rows, n_modes, shift, tol, options)
        meta.update(method=method, shift=shift)
        return _finished(system, rows, Y, meta, mesh.n_dofs, check_tol, t0)
    finally:
        system.destroy()


def distributed_gmg_eigenmodes(h: fem.Hierarchy, material: fem.Material, fixed_nodes,
                               n_modes: int, sizes=None, tol: float = DEFAULT_TOL,
                               check_tol: float = CHECK_TOL, single: bool = True) -> ModalBasis:
    """The ``n_modes`` lowest modes of the finest of ``sizes`` under MPI, with no factor of
    it: voxmodal's LOBPCG on this rank's rows (every inner product summed over the ranks),
    preconditioned by V-cycles (:data:`~modal.eigen.gmg.GMG_CYCLES` a column) of the
    distributed Galerkin multigrid (the levels of :class:`fem.pcmg.DistributedMultigrid`,
    cycled on blocks by :func:`fem.halo.block_multigrid`), started from
    the next coarser level's modes (its Galerkin K with the lumped Galerkin mass, by block
    Lanczos on MUMPS, to :data:`~modal.eigen.gmg.WARM_TOL`, interpolated — above
    :data:`~modal.eigen.gmg.NESTED_FROM` coarse DOF nested, as serially). Checked as
    :func:`distributed_eigenmodes`' pairs are; vectors on rank 0 only.

    Parameters
    ----------
    h, material : the hierarchy and the finest level's material (the coarser levels are
        Galerkin: the material enters once)
    fixed_nodes : voxel size → the held nodes of that level (the same region on each;
        every node held whole)
    n_modes : how many modes
    sizes : the multigrid's levels (default all of ``h``'s), the finest solved
    tol, check_tol : as for :func:`modal.eigenmodes`
    single : the V-cycle in float32 (the products K·X and the coarsest solve stay double)

    Returns
    -------
    ModalBasis
        On rank 0 with ``vectors`` (n_dofs, n_modes); elsewhere with an empty ``vectors``.

    Examples
    --------
    >>> import numpy as np
    >>> from voxmodal import fem, modal
    >>> h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
    >>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    >>> b = distributed_gmg_eigenmodes(h, fem.Material(), held, 4)   # one rank here
    >>> K, M = fem.assemble(h[1], fem.Material())
    >>> ref = modal.eigenmodes(K, M, 4, fixed_dofs=3 * held[1][:, None] + np.arange(3))
    >>> bool(np.allclose(b.omega, ref.omega, rtol=1e-8)), b.meta["method"]
    (True, 'lobpcg-gmg')
    """
    from . import gmg
    from .lobpcg import guard_columns, lobpcg_modes

    sizes = _gmg_sizes(h, fixed_nodes, n_modes, sizes)
    t0 = time.perf_counter()
    mg = DistributedMultigrid(h, material, fixed_nodes, sizes)
    system = mg.system
    rows = Rows(system.n_global, system.first, system.n_local, system.comm)
    try:
        t1 = time.perf_counter()
        cycle = gmg.GmgLobpcg(block_multigrid(mg, single=single))   # GMG_CYCLES a column
        n_coarse = mg.levels[1].getSize()[0]
        m = min(n_modes + guard_columns(n_modes), n_coarse - 1)
        if n_coarse > gmg.NESTED_FROM and len(mg.sizes) > 2:   # as serially
            Xc, warm = _nested_start(mg, cycle, m)
        else:
            Xc = _coarse_start(mg, m, gmg.WARM_TOL, 1, system.m_local)
            warm = {"warm_start_method": "block"}
        start = [mg.prolong(Xc)]   # handed over: lobpcg_modes frees it once copied
        del Xc
        warm.update(warm_start_level=mg.sizes[1], warm_start_seconds=time.perf_counter() - t1)
        K = cycle.multigrid.operator   # the fine level's halo operator, in double: no |K| copy
        M = sp.diags(system.m_local, format="csr")
        _, Y, meta = lobpcg_modes(K, M, n_modes, start.pop(), cycle, tol, rows=rows)
        meta.update(warm, method="lobpcg-gmg", preconditioner="gmg", levels=mg.sizes,
                    cycles=cycle.cycles, shift=0.0, single=single,
                    n_preconditioner_columns=cycle.multigrid.n_applied)
        del cycle   # the cycle's float32 levels: the check needs only K (at 2.8 M DOF on 2
        #             ranks, the check's blocks came on top of a 21 GB peak)
        return _finished(system, rows, Y, meta, h[mg.sizes[0]].n_dofs, check_tol, t0, K)
    finally:
        mg.close()


def _coarse_mass(mg: DistributedMultigrid, level: int, finer_mass: np.ndarray) -> np.ndarray:
    """This rank's rows of level ``level``'s lumped Galerkin mass
    (:func:`~modal.eigen.warmstart.lumped_galerkin_mass`) from this rank's rows of the next
    finer level's."""
    A, P = mg.levels[level], mg.transfers[level - 1]
    indptr, indices, values = P.getValuesCSR()   # this rank's fine rows, global coarse columns
    local_P = sp.csr_matrix((values, indices, indptr), shape=(len(indptr) - 1, P.getSize()[1]))
    share = lumped_galerkin_mass(local_P, finer_mass)
    first, last = A.getOwnershipRange()
    return fem.parallel.allreduce_sum(mg.system.comm, share)[first:last]


def _level_rows(mg: DistributedMultigrid, level: int) -> Rows:
    A = mg.levels[level]
    first, last = A.getOwnershipRange()
    return Rows(A.getSize()[0], first, last - first, A.getComm())


def _coarse_start(mg: DistributedMultigrid, k: int, tol: float, level: int,
                  finer_mass: np.ndarray) -> np.ndarray:
    """This rank's rows of the ``k`` lowest modes of level ``level``'s pencil — its Galerkin
    K and lumped Galerkin mass (:func:`_coarse_mass`, from ``finer_mass``) — by block Lanczos
    on a MUMPS factor (as :meth:`modal.eigen.gmg.GmgLobpcg.coarse_start` serially)."""
    mass, rows = _coarse_mass(mg, level, finer_mass), _level_rows(mg, level)
    b, max_dim = block_sizes(rows.n, k, None, None, None)
    _, Y, _ = lanczos(lambda: BlockSolver(mumps_cholesky(mg.levels[level], "modal_mpi_warm_"),
                                          rows), mass, k, 0.0, tol, b, max_dim, rows)
    return Y


def _nested_start(mg: DistributedMultigrid, cycle, k: int) -> tuple[np.ndarray, dict]:
    """(this rank's rows of the ``k`` lowest modes of the next coarser level, meta) by LOBPCG
    on the cycle from that level down, started from the level below by block Lanczos, to
    :data:`~modal.eigen.gmg.NESTED_TOL` — the serial nested start
    (:meth:`modal.eigen.gmg.GmgLobpcg.coarse_start`) on this rank's rows."""
    from .gmg import NESTED_TOL, WARM_TOL, GmgLobpcg
    from .lobpcg import guard_columns, lobpcg_modes

    mass = _coarse_mass(mg, 1, mg.system.m_local)
    below = min(k + guard_columns(k), mg.levels[2].getSize()[0] - 1)
    start = [dense_product(mg.transfers[1], _coarse_start(mg, below, WARM_TOL, 2, mass))]
    coarser = GmgLobpcg(cycle.multigrid.coarser(), cycles=cycle.cycles)
    _, Y, meta = lobpcg_modes(coarser.multigrid.operator, sp.diags(mass, format="csr"), k,
                              start.pop(), coarser, NESTED_TOL, rows=_level_rows(mg, 1))
    return Y, {"warm_start_method": "lobpcg-gmg", "warm_start_iterations": meta["iterations"],
               "warm_start_below": [mg.sizes[2], "block"]}


def auto_method(n: int, gmg: bool, available: float | None = None) -> tuple[str, str]:
    """(method, reason): what ``auto`` runs under MPI for ``n`` free DOF — block Lanczos on
    MUMPS while a factor fits (the serial rule, :meth:`modal.eigen.solvers.Auto.choose`,
    against the memory the ranks share: this machine's, rank 0's figure on every rank), else
    LOBPCG + GMG when the multigrid applies (``gmg``: a coarser level and held nodes), else
    block Lanczos all the same (a free body has no factor-free distributed path).

    >>> auto_method(372_756, True, available=16e9)[0], auto_method(3_000_000, True, 16e9)[0]
    ('block', 'lobpcg-gmg')
    >>> print(auto_method(3_000_000, False, available=16e9)[1])   # doctest: +NORMALIZE_WHITESPACE
    a factor would need ~76.6 GB of 16.0 GB available; no multigrid
    (no coarser level or nothing held)
    """
    from .solvers import Auto

    if available is None:   # the same bits on every rank, so the same choice
        from voxmodal.fem.io import available_memory

        comm = fem.parallel.world()
        mine = np.zeros(comm.getSize())
        mine[0] = available_memory() if comm.getRank() == 0 else 0.0
        available = float(fem.parallel.allreduce_sum(comm, mine)[0])
    solver, reason = Auto().choose(n, available)
    if solver.name == "lobpcg":
        if gmg:
            return "lobpcg-gmg", reason
        return "block", reason + "; no multigrid (no coarser level or nothing held)"
    if solver.name == "krylovschur":   # small: the distributed default all the same
        return "block", reason + ": the distributed default"
    return "block", reason


def _gmg_sizes(h: fem.Hierarchy, fixed_nodes, n_modes, sizes) -> list[int]:
    """The multigrid's levels, fine to coarse, once the arguments are checked (before any
    work, the same refusal on every rank)."""
    whole = isinstance(n_modes, int | np.integer) and not isinstance(n_modes, bool)
    if not (whole and n_modes >= 1):
        raise fem.VoxmodalError(f"n_modes = {n_modes!r}: expected a whole number ≥ 1")
    sizes = sorted(h.sizes if sizes is None else sizes)
    unknown = [s for s in sizes if s not in h.sizes]
    if unknown or len(sizes) < 2:
        raise fem.VoxmodalError(f"sizes = {sizes}: expected two or more of the hierarchy's "
                                f"levels {list(h.sizes)}")
    missing = [s for s in sizes if s not in fixed_nodes]
    if missing:
        raise fem.VoxmodalError(f"fixed_nodes has no held nodes for level(s) {missing}: give "
                                "them for every level of the multigrid")
    if not len(fixed_nodes[sizes[0]]):
        raise fem.VoxmodalError("lobpcg-gmg needs held nodes (a free body's K is singular): "
                                "use distributed_eigenmodes for a free body")
    n_free = 3 * (h[sizes[0]].n_nodes - len(np.unique(fixed_nodes[sizes[0]])))
    if 3 * n_modes > n_free:
        raise fem.VoxmodalError(f"n_modes = {n_modes}: level {sizes[0]} has {n_free} free DOF, "
                                f"so at most {n_free // 3} modes")
    return sizes


def _finished(system, rows: Rows, Y: np.ndarray, meta: dict, n_dofs: int, check_tol: float,
              t0: float, K=None) -> ModalBasis:
    """The checked basis of span(Y) (:func:`_checked`; ``K`` multiplies this rank's rows,
    default the system's K), gathered on rank 0."""
    PETSc, _ = slepc.slepc_modules()
    norm_k = system.A.norm(PETSc.NormType.NORM_1)
    norm_m = system.B.norm(PETSc.NormType.NORM_1)
    K = DistributedOperator(system.A, system.absA) if K is None else K
    lam, X, res = _checked(K, system.m_local, rows, Y, norm_k / norm_m, norm_k, check_tol)
    meta.update(ranks=system.size, n_free_dofs=system.n_global,
                assemble_seconds=system.assemble_seconds)
    full = np.zeros((n_dofs if system.rank == 0 else 0, Y.shape[1]))
    for j, x in enumerate(X.T):   # into place one at a time: no list or stack of them
        vector = _gathered(system, x)
        if system.rank == 0:
            full[system.free, j] = vector
    rigid = lam <= RIGID_TOL * norm_k / norm_m
    omega = np.sqrt(np.where(rigid, 0.0, np.maximum(lam, 0.0)))
    meta["total_seconds"] = time.perf_counter() - t0
    return ModalBasis(omega, full, res, int(rigid.sum()), meta)


def _block(system, rows: Rows, k: int, shift: float, tol: float, options):
    """Block Lanczos on this rank's rows: (Y local rows, meta)."""
    PETSc, _ = slepc.slepc_modules()

    def factor() -> BlockSolver:
        A = system.A   # the solver's close() drops only its own reference
        if shift:
            A = A.copy()
            A.axpy(-shift, system.B, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        return BlockSolver(mumps_cholesky(A, "modal_mpi_"), rows)

    b, max_dim = block_sizes(system.n_global, k, None, None, None)
    _, Y, meta = lanczos(factor, system.m_local, k, shift, tol, b, max_dim, rows)
    return Y, meta


def _krylov_schur(system, rows: Rows, k: int, shift: float, tol: float, options):
    """SLEPc Krylov–Schur, shift-and-invert on MUMPS: (Y local rows, meta)."""
    return krylov_schur_pencil(system.A, system.B, rows, k, shift, tol, options)


def krylov_schur_pencil(A, B, rows: Rows, k: int, shift: float, tol: float,
                        options=None) -> tuple[np.ndarray, dict]:
    """The ``k`` lowest pairs of the distributed pencil (A, B) by SLEPc's Krylov–Schur,
    shift-and-invert about ``shift`` on MUMPS: (this rank's rows of the vectors, meta)."""
    PETSc, _ = slepc.slepc_modules()
    d = B.getDiagonal()
    scale = d.sum() / d.getSize()   # as in the serial solver: SLEPc's test then matches ours
    d.destroy()
    A.scale(1.0 / scale)
    B.scale(1.0 / scale)
    eps = slepc.create_eps(A, B, k, tol, comm=A.getComm())
    x = None
    try:
        slepc.factor_with(slepc.shift_invert(eps, shift), "mumps")
        slepc.solve_with_options(eps, None)
        its = slepc.require_converged(eps, k, "krylovschur (MPI)")
        x, _ = A.createVecs()
        Y = np.empty((x.getLocalSize(), k))
        for i in range(k):
            eps.getEigenpair(i, x)
            Y[:, i] = x.getArray()
        meta = {**slepc.describe(eps, options), "iterations": its}
    finally:
        destroy(x, eps)
        A.scale(scale)
        B.scale(scale)
    return Y, meta


def _checked(K, m_local: np.ndarray, rows: Rows, Y: np.ndarray, lam_scale: float,
             norm_k: float, check_tol: float):
    """(λ, X, residuals): the Rayleigh–Ritz pairs of span(Y), M-orthonormal, each residual
    checked as in the serial path (:func:`modal.eigen.checks.verify`) — on every rank alike.
    ``K`` multiplies this rank's rows (``@``, ``absolute()``); M is ``m_local``."""
    m = m_local[:, None]
    KY = K @ Y
    H, G = rows.dot(Y, KY), rows.dot(Y, m * Y)
    lam, Z = la.eigh(0.5 * (H + H.T), 0.5 * (G + G.T))
    X, R = Y @ Z, KY @ Z
    del KY   # one block at a time beside X (at 2.8 M DOF a block is 0.56 GB a rank)
    MX = m * X
    rigid = np.abs(lam) <= RIGID_TOL * lam_scale
    scale = np.where(rigid, norm_k * rows.norms(X), np.abs(lam) * rows.norms(MX))
    for j in range(len(lam)):   # R = KX − MXΛ in KX's memory
        R[:, j] -= lam[j] * MX[:, j]
    res = rows.norms(R) / scale
    del R
    floor = 64 * np.finfo(float).eps * rows.norms(K.absolute() @ np.abs(X)) / scale
    accept(res, floor, check_tol)
    check_orthonormal(rows.dot(X, MX), 1e-8)
    return lam, X, res


def _gathered(system, x: np.ndarray) -> np.ndarray | None:
    vec, _ = system.A.createVecs()
    vec.setArray(x)
    full = system.gather(vec)
    vec.destroy()
    return full
