"""The eigen-solve under MPI: SLEPc on the distributed K and M of :mod:`fem.parallel`.

The SLEPc set-up is the serial one (:mod:`modal.eigen.slepc`) with MUMPS, the parallel direct
solver, for the shift-invert; every pair is residual-checked with distributed products and
accepted by the same rule as the serial path (:func:`modal.eigen.checks.accept`); the
eigenvectors are gathered on rank 0 only (for files and pictures), where their
M-orthonormality is checked as in the serial path.

Run as ``mpirun -n 2 voxmodal modes ...`` (as root, OpenMPI also needs
OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1).
"""

from __future__ import annotations

import time

import numpy as np

import fem
from fem.parallel import DistributedSystem

from ..basis import ModalBasis
from . import slepc
from .checks import RIGID_TOL, accept, check_orthonormal
from .modes import CHECK_TOL, DEFAULT_TOL


def distributed_eigenmodes(mesh: fem.VoxelMesh, material: fem.Material, fixed_dofs,
                           n_modes: int, tol: float = DEFAULT_TOL, check_tol: float = CHECK_TOL,
                           options: dict | None = None) -> ModalBasis:
    """The ``n_modes`` lowest modes on all ranks of PETSc.COMM_WORLD; vectors on rank 0 only.

    Parameters
    ----------
    mesh, material : the level and its material (every rank holds the mesh)
    fixed_dofs : DOFs held at zero (eliminated)
    n_modes : how many modes
    tol, check_tol, options : as for :func:`modal.eigenmodes`

    Returns
    -------
    ModalBasis
        On rank 0 with ``vectors`` (n_dofs, n_modes); elsewhere with an empty ``vectors``.
    """
    PETSc, _ = slepc.slepc_modules()
    t0 = time.perf_counter()
    system = DistributedSystem(mesh, material, fixed_dofs)
    A, B = system.A, system.B
    scale = system.mean_mass()  # as in the serial solver: SLEPc's test then matches our check
    A.scale(1.0 / scale)
    B.scale(1.0 / scale)
    eps = slepc.create_eps(A, B, n_modes, tol, comm=system.comm)
    vecs = []
    # as in the serial path: a free body gets a shift just below zero (its rigid modes at 0)
    shift = 0.0 if len(fixed_dofs) else -1e-7 * A.norm(PETSc.NormType.NORM_1) / B.norm(
        PETSc.NormType.NORM_1)
    try:
        slepc.factor_with(slepc.shift_invert(eps, shift), "mumps")
        slepc.solve_with_options(eps, options)
        slepc.require_converged(eps, n_modes, "krylovschur (MPI)")
        A.scale(scale)
        B.scale(scale)
        x, y = A.createVecs()
        z, w = A.createVecs()
        vecs = [x, y, z, w]
        norm_k, norm_m = A.norm(PETSc.NormType.NORM_1), B.norm(PETSc.NormType.NORM_1)
        lam, res, floor, vectors = (np.empty(n_modes), np.empty(n_modes), np.empty(n_modes),
                                    [])
        for i in range(n_modes):
            lam[i] = eps.getEigenpair(i, x).real
            B.mult(x, z)
            x.scale(1.0 / np.sqrt(x.dot(z)))        # M-normalize
            A.mult(x, y)
            B.mult(x, z)
            rigid = abs(lam[i]) <= RIGID_TOL * norm_k / norm_m
            denom = norm_k * x.norm() if rigid else abs(lam[i]) * z.norm()
            y.axpy(-lam[i], z)
            res[i] = y.norm() / denom
            xa = x.copy()
            xa.abs()
            system.absA.mult(xa, w)
            floor[i] = 64 * np.finfo(float).eps * w.norm() / denom
            xa.destroy()
            vectors.append(system.gather(x))
        accept(res, floor, check_tol)
        meta = {"method": "krylovschur", "ranks": system.size, "shift": shift,
                "n_free_dofs": system.n_global, "assemble_seconds": system.assemble_seconds,
                **slepc.describe(eps, options)}
    finally:
        slepc.destroy(*vecs, eps)
        system.destroy()
    order = np.argsort(lam)
    full = np.zeros((0, n_modes))
    if system.rank == 0:
        full = np.zeros((mesh.n_dofs, n_modes))
        full[system.free] = np.stack([vectors[i] for i in order], axis=1)
        check_orthonormal(full.T @ (fem.lumped_mass_vector(mesh, material)[:, None] * full),
                          1e-8)
    rigid = lam[order] <= RIGID_TOL * norm_k / norm_m
    omega = np.sqrt(np.where(rigid, 0.0, np.maximum(lam[order], 0.0)))
    meta["total_seconds"] = time.perf_counter() - t0
    return ModalBasis(omega, full, res[order], int(rigid.sum()), meta)
