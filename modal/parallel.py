"""voxmodal under MPI: distributed assembly, eigen-solve and static solve with PETSc/SLEPc.

Partition: contiguous node ranges, one per rank. Nodes are numbered along the lattice with x
slowest, so a node range is a slab of the volume. Every rank builds the (cheap) voxel mesh,
then assembles only its own rows of K (fem.stiffness with ``node_range``: each node gathers
its bricks' blocks, so no entry is sent anywhere) straight into a distributed PETSc AIJ matrix
with the fixed DOFs eliminated. Shift-invert uses MUMPS, the parallel direct solver; every
eigenpair is residual-checked with distributed products; eigenvectors are gathered on rank 0
only (for writing files and pictures).

Run as ``mpirun -n 2 voxmodal modes ...`` (as root, OpenMPI also needs
OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1).
"""

from __future__ import annotations

import time

import numpy as np

import fem
from fem import VoxmodalError
from fem.petsc import petsc_modules

from .basis import ModalBasis
from .checks import RIGID_TOL
from .eigen import solve_with_options


def world():
    PETSc, _ = petsc_modules()
    return PETSc.COMM_WORLD


def node_range(n_nodes: int, size: int, rank: int) -> tuple[int, int]:
    """Contiguous, balanced node range owned by ``rank`` of ``size``."""
    bounds = np.linspace(0, n_nodes, size + 1).round().astype(int)
    return int(bounds[rank]), int(bounds[rank + 1])


class DistributedSystem:
    """This rank's rows of K and M (free DOFs only) as distributed PETSc matrices."""

    def __init__(self, mesh: fem.VoxelMesh, material: fem.Material, fixed_dofs):
        PETSc, _ = petsc_modules()
        comm = PETSc.COMM_WORLD
        self.comm, self.rank, self.size = comm, comm.getRank(), comm.getSize()
        self.mesh = mesh
        fixed = np.zeros(mesh.n_dofs, bool)
        fixed[np.asarray(fixed_dofs, np.int64)] = True
        self.free = np.flatnonzero(~fixed)
        reduced = np.cumsum(~fixed) - 1
        reduced[fixed] = -1
        self.reduced = reduced
        n0, n1 = node_range(mesh.n_nodes, self.size, self.rank)
        t0 = time.perf_counter()
        rows = fem.stiffness(mesh, material, (n0, n1))
        local_dofs = np.arange(3 * n0, 3 * n1)
        keep_rows = ~fixed[local_dofs]
        rows = rows[np.flatnonzero(keep_rows)]
        cols = reduced[rows.indices]
        keep = cols >= 0
        counts = np.add.reduceat(keep, rows.indptr[:-1]) if rows.nnz else np.zeros(0, int)
        counts[np.diff(rows.indptr) == 0] = 0
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(PETSc.IntType)
        indices = cols[keep].astype(PETSc.IntType)
        data = rows.data[keep]
        self.n_local = int(keep_rows.sum())
        self.n_global = int(len(self.free))
        self.first = int(reduced[local_dofs][keep_rows][0]) if self.n_local else 0
        size = ((self.n_local, self.n_global), (self.n_local, self.n_global))
        self.A = PETSc.Mat().createAIJ(size=size, csr=(indptr, indices, data), comm=comm)
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A.assemble()
        self.absA = PETSc.Mat().createAIJ(size=size, csr=(indptr, indices, np.abs(data)),
                                          comm=comm)
        self.absA.assemble()
        _, _, rho = material.per_voxel(mesh.n_elements)
        share = np.repeat(rho * mesh.voxel_volume / 8.0, 8)
        nodal = np.bincount(mesh.elements.ravel(), weights=share, minlength=mesh.n_nodes)
        m_local = np.repeat(nodal, 3)[local_dofs][keep_rows]
        diag = np.arange(self.n_local + 1, dtype=PETSc.IntType)
        self.B = PETSc.Mat().createAIJ(size=size, csr=(diag, (self.first + diag[:-1]).astype(
            PETSc.IntType), m_local), comm=comm)
        self.B.assemble()
        self.m_local = m_local
        self.assemble_seconds = time.perf_counter() - t0

    def destroy(self) -> None:
        for mat in (self.A, self.absA, self.B):
            mat.destroy()

    def gather(self, vec) -> np.ndarray | None:
        """The full (free-DOF) array on rank 0, None elsewhere."""
        PETSc, _ = petsc_modules()
        scatter, out = PETSc.Scatter.toZero(vec)
        scatter.scatter(vec, out, False, PETSc.Scatter.Mode.FORWARD)
        full = out.getArray().copy() if self.rank == 0 else None
        scatter.destroy()
        out.destroy()
        return full


def distributed_eigenmodes(mesh: fem.VoxelMesh, material: fem.Material, fixed_dofs,
                           n_modes: int, tol: float = 1e-10, check_tol: float = 1e-8,
                           options: dict | None = None) -> ModalBasis:
    """The lowest modes on all ranks of PETSc.COMM_WORLD; vectors only on rank 0."""
    PETSc, SLEPc = petsc_modules()
    if SLEPc is None:
        raise VoxmodalError("slepc4py is not installed")
    t0 = time.perf_counter()
    system = DistributedSystem(mesh, material, fixed_dofs)
    A, B, comm = system.A, system.B, system.comm
    scale = _mean_diag(B)  # as in the serial solver: SLEPc's test then matches our check
    A.scale(1.0 / scale)
    B.scale(1.0 / scale)
    eps = SLEPc.EPS().create(comm)
    eps.setOperators(A, B)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(nev=n_modes)
    eps.setTolerances(tol=tol, max_it=1000)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setTarget(0.0)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    ksp = st.getKSP()
    ksp.setType("preonly")
    ksp.getPC().setType("cholesky")
    ksp.getPC().setFactorSolverType("mumps")
    solve_with_options(eps, options)
    nconv, its = eps.getConverged(), eps.getIterationNumber()
    if nconv < n_modes:
        raise VoxmodalError(f"SLEPc converged {nconv} of {n_modes} requested modes")
    A.scale(scale)
    B.scale(scale)
    x, y = A.createVecs()
    z, w = A.createVecs()
    lam = np.empty(n_modes)
    res = np.empty(n_modes)
    floor = np.empty(n_modes)
    vectors = []
    norm_k = A.norm(PETSc.NormType.NORM_1)
    norm_m = B.norm(PETSc.NormType.NORM_1)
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
    bad = np.flatnonzero(res > np.maximum(check_tol, floor))
    if bad.size:
        raise VoxmodalError(f"{bad.size} eigenpair(s) fail the residual check: modes "
                            f"{bad[:10].tolist()} residuals {res[bad[:10]].tolist()}")
    order = np.argsort(lam)
    meta = {"backend": "slepc-mpi", "ranks": system.size, "iterations": int(its),
            "n_converged": int(nconv), "factor": "mumps", "n_free_dofs": system.n_global,
            "assemble_seconds": system.assemble_seconds,
            "total_seconds": time.perf_counter() - t0, "method": "krylovschur",
            "eps_type": eps.getType(), "st_type": st.getType(), "options": options or {}}
    full = None
    if system.rank == 0:
        full = np.zeros((mesh.n_dofs, n_modes))
        full[system.free] = np.stack([vectors[i] for i in order], axis=1)
        gram = full.T @ (fem.lumped_mass_vector(mesh, material)[:, None] * full)
        if np.abs(gram - np.eye(n_modes)).max() > 1e-8:
            raise VoxmodalError("distributed modes are not M-orthonormal")
    for obj in (x, y, z, w, eps):
        obj.destroy()
    system.destroy()
    rigid = lam[order] <= RIGID_TOL * norm_k / norm_m
    omega = np.sqrt(np.where(rigid, 0.0, np.maximum(lam[order], 0.0)))
    return ModalBasis(omega, full if full is not None else np.zeros((0, n_modes)),
                      res[order], int(rigid.sum()), meta)


def distributed_static(mesh: fem.VoxelMesh, material: fem.Material,
                       bc: fem.BoundaryConditions) -> tuple[np.ndarray | None, float]:
    """K u = f on all ranks (MUMPS Cholesky); (N, 3) displacement on rank 0, and residual."""
    PETSc, _ = petsc_modules()
    if np.any(bc.values):
        raise VoxmodalError("the distributed static solve supports zero prescribed values only")
    system = DistributedSystem(mesh, material, bc.fixed_dofs)
    b, x = system.A.createVecs()
    f = bc.forces.ravel()[system.free]
    lo, hi = b.getOwnershipRange()
    b.setArray(f[lo:hi])
    ksp = PETSc.KSP().create(system.comm)
    ksp.setOperators(system.A)
    ksp.setType("preonly")
    ksp.getPC().setType("cholesky")
    ksp.getPC().setFactorSolverType("mumps")
    ksp.setOptionsPrefix("static_")
    ksp.setFromOptions()
    ksp.solve(b, x)
    r = b.duplicate()
    system.A.mult(x, r)
    r.axpy(-1.0, b)
    residual = r.norm() / max(b.norm(), 1e-300)
    full = system.gather(x)
    for obj in (b, x, r, ksp):
        obj.destroy()
    system.destroy()
    if full is None:
        return None, residual
    u = np.zeros(mesh.n_dofs)
    u[system.free] = full
    return u.reshape(-1, 3), residual


def _mean_diag(B) -> float:
    d = B.getDiagonal()
    value = d.sum() / d.getSize()
    d.destroy()
    return value
