"""The hierarchy's multigrid inside PETSc: the matrix-free operator as a ``MATSHELL`` (a
python-context Mat: ``mult`` and ``getDiagonal``), and ``PCMG`` over the same levels,
transfers and coarse operators as :class:`fem.multigrid.Multigrid` — so any PETSc Krylov
method, and any ``-gmg_*`` option, works with it (e.g. ``-gmg_mg_levels_ksp_max_it 2``).

Defaults as our own cycle: Chebyshev smoothing of degree 3 on the interval [0.1, 1.1] ×
PETSc's estimate of D⁻¹A's largest eigenvalue, D the nodal 3×3 blocks (``pbjacobi`` on the
assembled levels; on a matrix-free finest level a python PC applying the cycle's own blocks,
as PETSc's pbjacobi needs an assembled matrix — its options prefix names that level:
``-gmg_mg_levels_<L>_pc_type``) or, for a cycle built with ``smoother="jacobi"``, the
diagonal; the coarsest level factored (CHOLMOD when PETSc has it). ``setFromOptions()`` is
called last.

Under MPI, :class:`DistributedMultigrid` holds each rank's rows of the same Galerkin levels
(PETSc's distributed ``MatPtAP``) in a ``PCMG``, the coarsest level by MUMPS. PETSc applies
it one vector at a time (its ``PCMatApply`` smooths column by column: 2.5 s for one V-cycle
on 60 columns of the 2× level, against 0.20 s for the block cycle on one thread), so the
distributed eigen-solve cycles the same levels on blocks instead (:mod:`fem.halo`).

>>> import numpy as np
>>> from voxmodal import fem
>>> from voxmodal.fem.multigrid import Multigrid
>>> h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
>>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
>>> mg = Multigrid.of(h, fem.Material(), held)
>>> ksp = pcmg_solver(mg)
>>> b = np.random.default_rng(0).standard_normal(mg.n)
>>> x = fem.petsc.solve_with(ksp, b)
>>> bool(np.linalg.norm(mg.operator @ x - b) <= 1e-9 * np.linalg.norm(b))
True
>>> ksp.getIterationNumber() < 30
True
>>> _ = ksp.destroy()
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .errors import VoxmodalError
from .levels import level_transfers
from .multigrid import CHEBYSHEV_DEGREE, CHEBYSHEV_INTERVAL, Multigrid
from .nodeblocks import apply_blocks
from .parallel import DistributedSystem, dense_product, node_range
from .petsc import option_defaults, petsc_modules, to_petsc


class ShellContext:
    """The python context of a ``MATSHELL``: y = A x for any operator with ``@`` and
    ``diagonal()`` (e.g. :class:`fem.ElasticOperator`)."""

    def __init__(self, op):
        self.op = op
        self._diagonal = None

    def mult(self, mat, x, y) -> None:
        y.array[:] = self.op @ x.array_r

    def multTranspose(self, mat, x, y) -> None:   # symmetric
        self.mult(mat, x, y)

    def getDiagonal(self, mat, d) -> None:
        if self._diagonal is None:
            self._diagonal = np.asarray(self.op.diagonal(), float)
        d.array[:] = self._diagonal


class BlockJacobiContext:
    """The python context of a ``PCPYTHON``: y = D⁻¹ x with one inverse 3×3 block per node."""

    def __init__(self, inverse_blocks: np.ndarray):
        self.inverse_blocks = inverse_blocks

    def apply(self, pc, x, y) -> None:
        y.array[:] = apply_blocks(self.inverse_blocks, x.array_r)


def as_petsc_shell(op):
    """A PETSc ``MATSHELL`` (python type) applying ``op``; the caller destroys it.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
    >>> op = fem.ElasticOperator.of(mesh, fem.Material())
    >>> A = as_petsc_shell(op)
    >>> x, y = A.createVecs()
    >>> x.array[:] = 1.0
    >>> A.mult(x, y)
    >>> bool(np.allclose(y.array, op @ np.ones(op.n_dofs)))
    True
    >>> for obj in (x, y, A): _ = obj.destroy()
    """
    PETSc, _ = petsc_modules()
    n = op.shape[0]
    mat = PETSc.Mat().createPython([n, n], context=ShellContext(op), comm=PETSc.COMM_SELF)
    mat.setUp()
    return mat


def _operator(A):
    return to_petsc(sp.csr_matrix(A)) if sp.issparse(A) else as_petsc_shell(A)


#: the cycle's defaults under the prefix, each overridable from the command line (set in
#: code, read by the one ``setFromOptions()`` at the end)
DEFAULTS = {"mg_levels_ksp_type": "chebyshev",
            "mg_levels_ksp_chebyshev_esteig": f"0,{CHEBYSHEV_INTERVAL[0]},0,"
                                              f"{CHEBYSHEV_INTERVAL[1]}",
            "mg_levels_ksp_max_it": str(CHEBYSHEV_DEGREE),
            "mg_levels_pc_type": "pbjacobi",
            "mg_coarse_ksp_type": "preonly",
            "mg_coarse_pc_type": "cholesky",
            "mg_coarse_pc_factor_mat_solver_type": "cholmod"}


def configure_mg(pc, mats: list, transfers: list) -> None:
    """Make ``pc`` a multiplicative V-cycle PCMG on ``mats`` (PETSc matrices, coarsest
    first), ``transfers[i]`` interpolating from level i to level i + 1; the smoothers' and the
    coarse solve's options are the caller's (set before its ``setFromOptions()``)."""
    PETSc, _ = petsc_modules()
    pc.setType("mg")
    pc.setMGLevels(len(mats))
    pc.setMGType(PETSc.PC.MGType.MULTIPLICATIVE)
    pc.setMGCycleType(PETSc.PC.MGCycleType.V)
    for i, A in enumerate(mats):
        if i > 0:
            pc.setMGInterpolation(i, transfers[i - 1])
        (pc.getMGSmoother(i) if i > 0 else pc.getMGCoarseSolve()).setOperators(A)


def pcmg_solver(mg: Multigrid, prefix: str = "gmg_", rtol: float = 1e-10, ksp_type: str = "cg"):
    """A KSP (CG by default, rtol on the true residual) preconditioned by PETSc's ``PCMG`` on
    ``mg``'s levels: the finest operator as given (a shell when matrix-free), the coarser ones
    assembled, interpolation = ``mg``'s prolongations. The caller destroys it (PETSc keeps the
    level matrices alive as long as the solver)."""
    PETSc, _ = petsc_modules()
    levels = mg.levels[::-1]                     # PETSc counts from the coarsest
    mats = [_operator(lv.A) for lv in levels]
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(mats[-1])
    ksp.setType(ksp_type)
    ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
    ksp.setTolerances(rtol=rtol, max_it=2000)
    pc = ksp.getPC()
    transfers = [to_petsc(lv.P, symmetric=False) for lv in levels[1:]]
    configure_mg(pc, mats, transfers)
    defaults = dict(DEFAULTS)
    if mg.smoother == "jacobi":
        defaults["mg_levels_pc_type"] = "jacobi"
    elif len(levels) > 1 and not sp.issparse(levels[-1].A):   # pbjacobi needs it assembled
        fine = len(levels) - 1
        defaults[f"mg_levels_{fine}_pc_type"] = "python"
        fine_pc = pc.getMGSmoother(fine).getPC()
        fine_pc.setType(PETSc.PC.Type.PYTHON)
        fine_pc.setPythonContext(BlockJacobiContext(levels[-1].jacobi))
    with option_defaults(defaults, prefix):
        ksp.setFromOptions()
        ksp.setUp()
    for obj in mats + transfers:     # the solver holds its own references
        obj.destroy()
    return ksp


def owned_span(free: np.ndarray, n_nodes: int, size: int, rank: int) -> tuple[int, int]:
    """[lo, hi): the positions in a level's (sorted) free DOFs that ``rank`` of ``size``
    owns — those of its node range (:func:`fem.parallel.node_range`), so a rank's fine rows
    and the coarse columns they interpolate from lie in about the same slab."""
    n0, n1 = node_range(n_nodes, size, rank)
    return int(np.searchsorted(free, 3 * n0)), int(np.searchsorted(free, 3 * n1))


class DistributedMultigrid:
    """The hierarchy's Galerkin multigrid under MPI, on every rank of PETSc.COMM_WORLD: this
    rank's rows of each level, inside PETSc's ``PCMG``.

    The finest level is :class:`fem.parallel.DistributedSystem`'s K (each rank assembles its
    own rows); the transfers are :func:`fem.levels.level_transfers`' prolongations, each
    rank's own rows (every rank builds them: they are cheap, as is the mesh); each coarser
    operator is PETSc's distributed Pᵀ A P (``MatPtAP``) — the same Galerkin levels as
    :class:`fem.multigrid.Multigrid`'s. Smoothing and options as :func:`pcmg_solver`'s
    (:data:`DEFAULTS`, prefix ``gmg_``), the coarsest level factored by MUMPS (distributed).
    :attr:`pc` is that PCMG (made at first use; PETSc applies it one vector at a time — the
    eigen-solve cycles these levels on blocks instead, :func:`fem.halo.block_multigrid`); the
    caller closes it.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
    >>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    >>> mg = DistributedMultigrid(h, fem.Material(), held)      # one rank here
    >>> serial = fem.Multigrid.of(h, fem.Material(), held, matrix_free=False)
    >>> coarsest = mg.levels[-1].convert("dense").getDenseArray()
    >>> bool(np.allclose(coarsest, serial.levels[-1].A.toarray(), rtol=1e-12, atol=0))
    True
    >>> mg.close()
    """

    def __init__(self, h, material, fixed_nodes, sizes=None, prefix: str = "gmg_"):
        sizes = sorted(h.sizes if sizes is None else sizes)
        if len(sizes) < 2:
            raise VoxmodalError(f"a multigrid needs two levels or more, got sizes {sizes}")
        free, transfers = level_transfers(h, sizes, fixed_nodes)
        fine = h[sizes[0]]
        held = np.setdiff1d(np.arange(fine.n_dofs), free[0])
        self.system = system = DistributedSystem(fine, material, held)
        self.sizes, self.free = sizes, free
        spans = [owned_span(f, h[s].n_nodes, system.size, system.rank)
                 for f, s in zip(free, sizes)]
        self.transfers = [_distributed_rows(P, spans[i], spans[i + 1], system.comm)
                          for i, P in enumerate(transfers)]
        del transfers
        self.levels = [system.A]                      # fine to coarse
        for P in self.transfers:
            self.levels.append(self.levels[-1].PtAP(P))
        self.prefix, self._pc = prefix, None
        self.closing: list = []   # what a solver built on these levels frees with them

    @property
    def pc(self):
        """The PCMG over the levels, set up at first use (the block cycle of
        :func:`fem.halo.block_multigrid` needs none of it)."""
        if self._pc is None:
            PETSc, _ = petsc_modules()
            self._pc = PETSc.PC().create(self.system.comm)
            self._pc.setOptionsPrefix(self.prefix)
            self._pc.setOperators(self.system.A)
            configure_mg(self._pc, self.levels[::-1], self.transfers[::-1])
            defaults = {**DEFAULTS, "mg_coarse_pc_factor_mat_solver_type": "mumps"}
            with option_defaults(defaults, self.prefix):
                self._pc.setFromOptions()
                self._pc.setUp()
        return self._pc

    def prolong(self, X: np.ndarray, level: int = 1) -> np.ndarray:
        """This rank's rows of the finest level's block interpolated from ``level``'s rows."""
        for P in self.transfers[:level][::-1]:
            X = dense_product(P, X)
        return X

    def close(self) -> None:
        """Free the PETSc objects (the system's K and M included)."""
        for close in self.closing:
            close()
        for obj in [self._pc, *self.levels[1:], *self.transfers]:
            if obj is not None:
                obj.destroy()
        self.system.destroy()


def _distributed_rows(P: sp.csr_matrix, rows: tuple[int, int], columns: tuple[int, int], comm):
    """A distributed AIJ of the prolongation ``P``: this rank's ``rows`` (global columns),
    owning the coarse ``columns`` span; 3×3 blocks (free DOFs come in whole nodes)."""
    PETSc, _ = petsc_modules()
    local = P[rows[0]:rows[1]]
    local.sort_indices()
    it = PETSc.IntType
    size = ((rows[1] - rows[0], P.shape[0]), (columns[1] - columns[0], P.shape[1]))
    mat = PETSc.Mat().createAIJ(size=size, bsize=3, comm=comm, csr=(
        local.indptr.astype(it), local.indices.astype(it), local.data))
    mat.assemble()
    return mat

