"""Conversions between scipy.sparse and PETSc (imported lazily; fem works without PETSc)."""

from __future__ import annotations

import ctypes
import ctypes.util
from contextlib import contextmanager
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from .errors import VoxmodalError


def petsc_modules():
    """Return ``(PETSc, SLEPc or None)``, with a clear error when petsc4py is missing.

    PETSc starts without its signal handler: it would turn a SIGPIPE (a browser tab of the live
    page closing mid-write) or a Ctrl-C into an abort of the whole process; Python's own
    handlers answer those instead."""
    try:
        import petsc4py

        if not getattr(petsc4py, "_voxmodal_init", False) and "PETSc" not in dir(petsc4py):
            petsc4py.init(["-no_signal_handler"])
            petsc4py._voxmodal_init = True
        from petsc4py import PETSc
    except ImportError as exc:
        raise VoxmodalError("petsc4py is not installed: run `make test` / `make demo` to set "
                            "up .venv, or see the README for conda-forge") from exc
    try:
        from slepc4py import SLEPc
    except ImportError:
        SLEPc = None
    return PETSc, SLEPc


def to_petsc(A: sp.spmatrix, block_size: int = 3, symmetric: bool = True, comm=None):
    """A PETSc AIJ ``Mat`` with the same entries as ``A`` (CSR arrays passed straight in)."""
    PETSc, _ = petsc_modules()
    A = sp.csr_matrix(A)
    A.sort_indices()
    n, m = A.shape
    bs = block_size if n % block_size == 0 and m % block_size == 0 else 1
    it = PETSc.IntType
    mat = PETSc.Mat().createAIJ(size=(n, m), bsize=bs, comm=comm or PETSc.COMM_SELF,
                                csr=(A.indptr.astype(it), A.indices.astype(it), A.data))
    if symmetric:
        mat.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    mat.assemble()
    return mat


@lru_cache(maxsize=1)
def _malloc_trim():
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):   # not glibc: nothing to call
        return None


def release_heap() -> bool:
    """Hand the heap memory that freed objects left behind back to the system (glibc's
    ``malloc_trim``); True when it ran.

    A destroyed factor's many small allocations stay in the process's heap otherwise, where
    numpy's large blocks — mapped separately — cannot reuse them: after 50 modes of the 2×
    phantom by Krylov–Schur 0.39 GB stayed resident, 0.33 GB of it came back here; after the
    2.8 M-DOF run's coarse start, ~1.7 GB — which LOBPCG's blocks, mapped apart, did not reuse.
    """
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def destroy(*objects) -> None:
    """Destroy PETSc objects (None skipped), then :func:`release_heap`."""
    for obj in objects:
        if obj is not None:
            obj.destroy()
    release_heap()


def dense_apply(apply, B: np.ndarray, out: np.ndarray, comm=None,
                n_global: int | None = None) -> np.ndarray:
    """``apply(b, o)`` on PETSc dense matrices viewing the Fortran-ordered (rows, k) arrays
    ``B`` and ``out`` (no copies; e.g. ``factor.matSolve``, ``pc.matApply``); with
    ``n_global`` they are this process's rows of a distributed block on ``comm``. Returns
    ``out``.

    >>> import numpy as np
    >>> B = np.asfortranarray(np.arange(6.0).reshape(3, 2))
    >>> dense_apply(lambda b, o: b.copy(o), B, np.zeros_like(B, order="F")).tolist()
    [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]
    """
    PETSc, _ = petsc_modules()
    comm = comm or PETSc.COMM_SELF
    size = B.shape if n_global is None else ((B.shape[0], n_global), (PETSc.DECIDE, B.shape[1]))
    mats = [PETSc.Mat().createDense(size, array=a.ravel(order="F"), comm=comm) for a in (B, out)]
    for mat in mats:
        mat.assemble()
    apply(*mats)
    for mat in mats:   # not destroy(): a heap trim per block would cost more than the solve
        mat.destroy()
    return out


def from_petsc(mat) -> sp.csr_matrix:
    """The scipy CSR copy of a sequential PETSc AIJ matrix."""
    indptr, indices, data = mat.getValuesCSR()
    return sp.csr_matrix((data, indices, indptr), shape=mat.getSize())


def cholesky_solver(A: sp.spmatrix, prefix: str = "static_", solver_types=None):
    """A factored KSP (preonly + Cholesky) for SPD ``A``; returns ``(ksp, solver_type)``.

    Tries CHOLMOD, then MUMPS, then PETSc's own Cholesky; ``-<prefix>pc_*`` options override.
    """
    PETSc, _ = petsc_modules()
    mat = to_petsc(A)
    last = None
    for solver in solver_types or ("cholmod", "mumps", "petsc"):
        ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        ksp.setOptionsPrefix(prefix)
        ksp.setOperators(mat)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("cholesky")
        pc.setFactorSolverType(solver)
        ksp.setFromOptions()
        try:
            ksp.setUp()
        except PETSc.Error as exc:
            last = exc
            ksp.destroy()
            continue
        return ksp, pc.getFactorSolverType()
    mat.destroy()
    raise VoxmodalError(f"sparse Cholesky failed with every solver ({last}); the matrix may be "
                        "singular (a part not held by any fixed node?)")


@contextmanager
def temporary_options(options: dict | None, prefix: str = "", require_used: bool = True):
    """PETSc ``options`` (keys without ``prefix`` and the dash) set for one block only: the
    options database is global, and none may leak into the next solve.

    With ``require_used``, an option that no PETSc object read in the block (a misspelled or
    inapplicable name) is an error naming it, not silently ignored.
    """
    PETSc, _ = petsc_modules()
    opts = PETSc.Options()
    keys = [prefix + key.lstrip("-") for key in (options or {})]
    for key, value in zip(keys, (options or {}).values()):
        opts.setValue(key, value)
    try:
        yield
        unused = [key for key in keys if not option_used(key)] if require_used else []
        if unused:
            raise VoxmodalError(f"PETSc option(s) {['-' + k for k in unused]} were not read by "
                                "any solver: misspelled, or not for this method")
    finally:
        for key in keys:
            opts.delValue(key)


@contextmanager
def option_defaults(defaults: dict, prefix: str):
    """Code defaults under ``prefix`` for one set-up block, each only where the command line
    (the options database) does not already give it — so ``setFromOptions()`` in the block
    reads the user's value first, then the default."""
    PETSc, _ = petsc_modules()
    given = PETSc.Options()
    unset = {k: v for k, v in defaults.items() if not given.hasName(prefix + k)}
    with temporary_options(unset, prefix, require_used=False):
        yield


def option_used(name: str) -> bool:
    """Whether PETSc read option ``name`` (PetscOptionsUsed on the global database)."""
    import ctypes

    used = ctypes.c_int(0)  # PetscBool; the name goes without its leading dash here
    err = _libpetsc().PetscOptionsUsed(None, name.lstrip("-").encode(), ctypes.byref(used))
    return err != 0 or bool(used.value)  # if PETSc cannot tell, do not accuse the option


@lru_cache(maxsize=1)
def _libpetsc():
    """The loaded PETSc library (opened once), for the calls petsc4py does not wrap."""
    import ctypes

    PETSc, _ = petsc_modules()
    return ctypes.CDLL(PETSc.__file__, mode=ctypes.RTLD_GLOBAL)


def set_rigid_near_nullspace(mat, node_coordinates: np.ndarray | None) -> None:
    """Give GAMG the six rigid-body modes of these nodes (one row per node, 3 DOFs each)."""
    PETSc, _ = petsc_modules()
    if node_coordinates is None or mat.getSize()[0] != 3 * len(node_coordinates):
        return  # per-component constraints break the 3-DOF blocks: plain GAMG then
    coords = PETSc.Vec().createWithArray(
        np.ascontiguousarray(node_coordinates, float).ravel().copy(), bsize=3,
        comm=PETSc.COMM_SELF)
    if mat.getBlockSize() != 3:
        mat.setBlockSize(3)
    mat.setNearNullSpace(PETSc.NullSpace().createRigidBody(coords))
    coords.destroy()


def cg_gamg_solver(A: sp.spmatrix, coordinates: np.ndarray | None = None,
                   prefix: str = "static_", rtol: float = 1e-10):
    """An iterative KSP for SPD ``A``: CG preconditioned by GAMG, with the rigid-body modes of
    ``coordinates`` (one row per node, all 3 DOFs of each free) as near-null space.

    For systems whose Cholesky factor does not fit in memory. Returns ``(ksp, "cg+gamg")``.
    """
    PETSc, _ = petsc_modules()
    mat = to_petsc(A)
    set_rigid_near_nullspace(mat, coordinates)
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(mat)
    ksp.setType("cg")
    ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)  # rtol on the true residual
    ksp.getPC().setType("gamg")
    ksp.setTolerances(rtol=rtol, max_it=10000)
    ksp.setFromOptions()
    ksp.setUp()
    return ksp, "cg+gamg"


class GamgPreconditioner:
    """One GAMG V-cycle applied to blocks of columns (``PCMatApply``): ``pc(R) ≈ A⁻¹R``."""

    #: defaults under the prefix, each overridable from the command line: 4 Chebyshev
    #: smoothing steps per level (1× phantom sheet: LOBPCG at 4× needs 50 iterations for 20
    #: modes with 4, 38 with 8 but 40% slower, none converged within 150 with PETSc's 2)
    DEFAULTS = {"mg_levels_ksp_max_it": "4"}

    def __init__(self, A: sp.spmatrix, node_coordinates: np.ndarray | None = None,
                 prefix: str = "precond_"):
        PETSc, _ = petsc_modules()
        self.mat = to_petsc(A)
        set_rigid_near_nullspace(self.mat, node_coordinates)
        self.pc = PETSc.PC().create(PETSc.COMM_SELF)
        self.pc.setOptionsPrefix(prefix)
        self.pc.setOperators(self.mat)
        self.pc.setType("gamg")
        with option_defaults(self.DEFAULTS, prefix):  # the level smoothers read them in set-up
            self.pc.setFromOptions()
            self.pc.setUp()
        self.n_applied = 0

    def __call__(self, R: np.ndarray) -> np.ndarray:
        R = np.asfortranarray(R, dtype=float)
        Y = dense_apply(self.pc.matApply, R, np.empty_like(R, order="F"))
        self.n_applied += R.shape[1]
        return Y

    def close(self) -> None:
        self.pc.destroy()
        self.mat.destroy()


def solve_with(ksp, rhs: np.ndarray) -> np.ndarray:
    """Solve with a set-up KSP for one or several right-hand sides (columns). A factored
    KSP (preonly + Cholesky/LU) solves a block in one ``MatMatSolve``: the multigrid's
    coarsest level (8,274 DOF, CHOLMOD), 60 columns in 0.028 s against 0.155 s one by one."""
    PETSc, _ = petsc_modules()
    rhs = np.asarray(rhs, dtype=float)
    cols = rhs.reshape(len(rhs), -1)
    if (cols.shape[1] > 1 and ksp.getType() == "preonly"
            and ksp.getPC().getType() in ("cholesky", "lu")):
        B = np.asfortranarray(cols)
        out = dense_apply(ksp.getPC().getFactorMatrix().matSolve, B,
                          np.empty_like(B, order="F"))
        return out.reshape(rhs.shape)
    b, x = ksp.getOperators()[0].createVecs()
    out = np.empty_like(cols)
    for j in range(cols.shape[1]):
        b.array[:] = cols[:, j]
        ksp.solve(b, x)
        if ksp.getConvergedReason() < 0:
            raise VoxmodalError(f"linear solve failed (PETSc reason {ksp.getConvergedReason()})")
        out[:, j] = x.array
    b.destroy()
    x.destroy()
    return out.reshape(rhs.shape)
