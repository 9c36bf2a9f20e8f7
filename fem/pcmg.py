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
called last. Serial for now: the shell applies all bricks of the level.

>>> import numpy as np, fem
>>> from fem.multigrid import Multigrid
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

from .multigrid import CHEBYSHEV_DEGREE, CHEBYSHEV_INTERVAL, Multigrid
from .nodeblocks import apply_blocks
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

    >>> import numpy as np, fem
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
    pc.setType("mg")
    pc.setMGLevels(len(levels))
    pc.setMGType(PETSc.PC.MGType.MULTIPLICATIVE)
    pc.setMGCycleType(PETSc.PC.MGCycleType.V)
    transfers = []
    for i, lv in enumerate(levels):
        if i > 0:       # from level i − 1 (coarser) to i: the finer level's prolongation
            transfers.append(to_petsc(lv.P, symmetric=False))
            pc.setMGInterpolation(i, transfers[-1])
        (pc.getMGSmoother(i) if i > 0 else pc.getMGCoarseSolve()).setOperators(mats[i])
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
