"""fem under MPI: this rank's rows of K and M, and the distributed static solve.

Partition: contiguous node ranges, one per rank. Nodes are numbered along the lattice with x
slowest, so a node range is a slab of the volume. Every rank builds the (cheap) voxel mesh,
then assembles only its own rows of K (:func:`fem.assemble.stiffness` with ``node_range``: each node
gathers its bricks' blocks, so no entry is sent anywhere) straight into a distributed PETSc AIJ
matrix with the fixed DOFs eliminated. Results are gathered on rank 0 only.

Run under ``mpirun -n P`` (as root, OpenMPI also needs OMPI_ALLOW_RUN_AS_ROOT=1
OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1). The distributed eigen-solve is :mod:`modal.eigen.parallel`.
"""

from __future__ import annotations

import time

import numpy as np

from .assemble import stiffness
from .bc import BoundaryConditions
from .errors import VoxmodalError
from .material import Material
from .mesh import VoxelMesh
from .petsc import option_defaults, petsc_modules
from .static import RESIDUAL_TOL, unsolvable

#: MUMPS defaults for every distributed factor (any ``-<prefix>mat_mumps_*`` overrides):
#: METIS ordering — 1× phantom on 2 ranks, factor 22.7 → 20.5 s and a 16-column block solve
#: 1.26 → 1.00 s against MUMPS's automatic choice
MUMPS_DEFAULTS = {"mat_mumps_icntl_7": "5"}


def world():
    PETSc, _ = petsc_modules()
    return PETSc.COMM_WORLD


def allreduce_sum(comm, a: np.ndarray) -> np.ndarray:
    """The sum of ``a`` over all ranks of ``comm``, on every rank (PETSc scatters: no mpi4py).

    Every rank gets the same bits (the sum is formed once, then broadcast), so decisions taken
    on reduced values agree across ranks.

    >>> import numpy as np
    >>> allreduce_sum(world(), np.arange(3.0)).tolist()   # one rank: the array itself
    [0.0, 1.0, 2.0]
    """
    PETSc, _ = petsc_modules()
    a = np.asarray(a, dtype=float)
    if comm.getSize() == 1:
        return a.copy()
    total = PETSc.Vec().createMPI(a.size, comm=comm)
    mine = PETSc.Vec().createSeq(a.size, comm=PETSc.COMM_SELF)
    mine.setArray(np.ascontiguousarray(a).ravel())
    scatter, _ = PETSc.Scatter.toAll(total)
    total.set(0.0)
    # reverse toAll with ADD: every rank's copy summed into the distributed vector
    scatter.scatter(mine, total, PETSc.InsertMode.ADD_VALUES, PETSc.ScatterMode.REVERSE)
    scatter.scatter(total, mine, PETSc.InsertMode.INSERT_VALUES, PETSc.ScatterMode.FORWARD)
    out = mine.getArray().copy().reshape(a.shape)
    for obj in (total, mine, scatter, _):
        obj.destroy()
    return out


def allreduce_max(comm, value: float) -> float:
    """The largest of every rank's ``value``, on every rank (each rank's own slot of a summed
    vector).

    >>> allreduce_max(world(), 2.5)   # one rank: the value itself
    2.5
    """
    slots = np.zeros(comm.getSize())
    slots[comm.getRank()] = value
    return float(allreduce_sum(comm, slots).max())


def mumps_cholesky(A, prefix: str):
    """A factored KSP (preonly + MUMPS Cholesky) for the distributed SPD ``A``: the
    :data:`MUMPS_DEFAULTS` in code, ``setFromOptions()`` last (``-<prefix>mat_mumps_*``)."""
    PETSc, _ = petsc_modules()
    ksp = PETSc.KSP().create(A.getComm())
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("cholesky")
    ksp.getPC().setFactorSolverType("mumps")
    ksp.setOptionsPrefix(prefix)
    with option_defaults(MUMPS_DEFAULTS, prefix):
        ksp.setFromOptions()
        ksp.setUp()
    return ksp


def node_range(n_nodes: int, size: int, rank: int) -> tuple[int, int]:
    """Contiguous, balanced node range owned by ``rank`` of ``size``."""
    bounds = np.linspace(0, n_nodes, size + 1).round().astype(int)
    return int(bounds[rank]), int(bounds[rank + 1])


class DistributedSystem:
    """This rank's rows of K and M (free DOFs only) as distributed PETSc matrices."""

    def __init__(self, mesh: VoxelMesh, material: Material, fixed_dofs):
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
        rows = stiffness(mesh, material, (n0, n1))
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
        # 3×3 node blocks where every node is held whole or not at all (the same on all
        # ranks: each holds all of ``fixed``): what PCMG's point-block Jacobi smoother needs
        nodes = fixed.reshape(-1, 3)
        self.block_size = 3 if np.array_equal(nodes.all(axis=1), nodes.any(axis=1)) else 1
        self.A = PETSc.Mat().createAIJ(size=size, bsize=self.block_size,
                                       csr=(indptr, indices, data), comm=comm)
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A.assemble()
        self._absA = None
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

    @property
    def absA(self):
        """|K| entrywise (the round-off floors' bound), made at first use: a copy of K's
        values (1.4 GB a rank at 2.8 M DOF on 2 ranks) that the multigrid path does without."""
        if self._absA is None:
            PETSc, _ = petsc_modules()
            indptr, indices, data = self.A.getValuesCSR()
            self._absA = PETSc.Mat().createAIJ(size=self.A.getSizes(), comm=self.comm,
                                               csr=(indptr, indices, np.abs(data)))
            self._absA.assemble()
        return self._absA

    def mean_mass(self) -> float:
        """The mean diagonal entry of the distributed M (a scale for the eigen-solve)."""
        d = self.B.getDiagonal()
        value = d.sum() / d.getSize()
        d.destroy()
        return float(value)

    def destroy(self) -> None:
        for mat in (self.A, self._absA, self.B):
            if mat is not None:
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


def dense_product(A, X: np.ndarray) -> np.ndarray:
    """A X for a distributed PETSc matrix ``A`` and this rank's rows X of a block (its
    column layout): this rank's rows of the product."""
    PETSc, _ = petsc_modules()
    (n_local, n), (m_local, m) = A.getSizes()
    X = np.asfortranarray(X, dtype=float)
    dense = PETSc.Mat().createDense(((m_local, m), (PETSc.DECIDE, X.shape[1])),
                                    array=X.ravel(order="F"), comm=A.getComm())
    dense.assemble()
    out = A.matMult(dense)
    result = out.getDenseArray().copy()
    dense.destroy()
    out.destroy()
    return result


class DistributedOperator:
    """A distributed PETSc matrix and its entrywise |A| as an operator on this rank's rows of
    a block: ``A @ X`` and ``absolute()`` — what the distributed check takes."""

    def __init__(self, A, absolute):
        self.A, self._absolute = A, absolute

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        return dense_product(self.A, X)

    def absolute(self) -> DistributedOperator:
        return DistributedOperator(self._absolute, self._absolute)   # |(|A|)| = |A|


def distributed_static(mesh: VoxelMesh, material: Material,
                       bc: BoundaryConditions) -> tuple[np.ndarray | None, float]:
    """K u = f on all ranks (MUMPS Cholesky); (N, 3) displacement on rank 0, and residual."""
    PETSc, _ = petsc_modules()
    if np.any(bc.values):
        raise VoxmodalError("the distributed static solve supports zero prescribed values only")
    system = DistributedSystem(mesh, material, bc.fixed_dofs)
    b, x = system.A.createVecs()
    f = bc.forces.ravel()[system.free]
    lo, hi = b.getOwnershipRange()
    b.setArray(f[lo:hi])
    ksp = mumps_cholesky(system.A, "static_")
    ksp.solve(b, x)
    r = b.duplicate()
    system.A.mult(x, r)
    r.axpy(-1.0, b)
    residual = r.norm() / max(b.norm(), 1e-300)
    full = system.gather(x)
    for obj in (b, x, r, ksp):
        obj.destroy()
    system.destroy()
    if not residual <= RESIDUAL_TOL:
        raise VoxmodalError(unsolvable(mesh, residual))
    if full is None:
        return None, residual
    u = np.zeros(mesh.n_dofs)
    u[system.free] = full
    return u.reshape(-1, 3), residual
