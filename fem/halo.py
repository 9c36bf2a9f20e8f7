"""Distributed sparse products on blocks of vectors with voxmodal's own kernels, and the
block V-cycle built on them under MPI.

PETSc multiplies a distributed matrix one vector at a time inside ``PCMG`` (its
``PCMatApply`` smooths column by column): on the 2× phantom one V-cycle on 60 columns took
2.5 s, against 0.20 s for :class:`fem.multigrid.Multigrid`'s block cycle on one thread — the
block kernels read each matrix row once for all columns. :class:`HaloOperator` keeps that:
this rank's rows of a distributed AIJ split into the columns it owns (3×3 node blocks, the
fast kernel of :func:`fem.sparse.block_product`) and its *ghost* columns (owned elsewhere:
along a slab partition, the nodes beside the slab faces), whose rows of X a PETSc scatter
fetches before the product. :func:`block_multigrid` then runs the serial cycle's own code
(:class:`fem.multigrid.Multigrid`) on such levels: Chebyshev–block-Jacobi smoothing on this
rank's nodes, the transfers as halo products, the coarsest level by MUMPS on all ranks.

>>> import numpy as np
>>> from voxmodal import fem
>>> from voxmodal.fem.pcmg import DistributedMultigrid
>>> h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
>>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
>>> levels = DistributedMultigrid(h, fem.Material(), held)     # one rank here
>>> mg = block_multigrid(levels)
>>> b = np.random.default_rng(0).standard_normal((mg.n, 2))
>>> x, history = mg.solve(b, rtol=1e-8)
>>> bool(np.linalg.norm(b - mg.operator @ x) <= 1e-8 * np.linalg.norm(b)), len(history) < 40
(True, True)
>>> levels.close()
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .multigrid import Level, Multigrid, nodal
from .nodeblocks import apply_blocks, jacobi_blocks
from .parallel import allreduce_max, allreduce_sum, mumps_cholesky
from .petsc import dense_apply, petsc_modules
from .sparse import abs_product, block_product


class HaloOperator:
    """This rank's rows of a distributed PETSc AIJ ``A``, multiplying this rank's rows of a
    block X (A's column layout): ``A @ X`` = A_own X + A_ghost X_ghost. The ghost rows come
    from their owners through a small distributed vector of only the rows some other rank
    needs (the slab faces), one PETSc scatter per block width, made at first use (every rank
    multiplies in step: the scatter is collective); with none needed anywhere (one rank),
    nothing is sent. ``.T`` is Aᵀ so; :meth:`single` the same in float32."""

    def __init__(self, A, transpose: bool = True):
        indptr, indices, data = A.getValuesCSR()
        (r0, r1), (c0, c1) = A.getOwnershipRange(), A.getOwnershipRangeColumn()
        self.comm = A.getComm()
        rows = np.repeat(np.arange(r1 - r0), np.diff(indptr))
        own = (indices >= c0) & (indices < c1)
        self.ghosts = np.unique(indices[~own])
        shape = (r1 - r0, c1 - c0)
        owned = sp.csr_matrix((data[own], (rows[own], indices[own] - c0)), shape=shape)
        self.own = nodal(owned) if shape[0] % 3 == 0 and shape[1] % 3 == 0 else owned
        self.ghost = sp.csr_matrix((data[~own], (rows[~own], np.searchsorted(
            self.ghosts, indices[~own]))), shape=(r1 - r0, len(self.ghosts)))
        del indptr, indices, data, rows, own, owned
        # which rows anyone needs, over all ranks (once): a row's place among them is its
        # place in the exchange vector, whose part on each rank is that rank's needed rows
        wanted = np.zeros(A.getSize()[1])
        wanted[self.ghosts] = 1.0
        needed = allreduce_sum(self.comm, wanted) > 0
        self.send = np.flatnonzero(needed[c0:c1])
        self.n_exchanged = int(needed.sum())
        self.ghost_slots = (np.cumsum(needed) - 1)[self.ghosts]
        del wanted, needed
        self._exchange: dict[int, tuple] = {}
        self._transpose = None
        if transpose:
            At = A.transpose(type(A)())   # a new matrix: with no argument PETSc
            #                                 transposes A itself in place (A was destroyed)
            self._transpose = HaloOperator(At, transpose=False)
            At.destroy()

    @property
    def shape(self) -> tuple[int, int]:
        return self.own.shape

    @property
    def T(self) -> HaloOperator:
        return self._transpose

    @property
    def dtype(self) -> np.dtype:
        return self.own.dtype

    def astype(self, dtype, copy: bool = False) -> HaloOperator:
        """The operator in ``dtype`` (the exchange plan shared; itself if it is already)."""
        if np.dtype(dtype) == self.dtype and not copy:
            return self
        out = object.__new__(HaloOperator)
        out.__dict__.update(self.__dict__)
        out.own, out.ghost = self.own.astype(dtype), self.ghost.astype(dtype)
        if self._transpose is not None:
            out._transpose = self._transpose.astype(dtype)
        return out

    def single(self) -> HaloOperator:
        return self.astype(np.float32)

    def _ghost_rows(self, X: np.ndarray) -> np.ndarray:
        if not self.n_exchanged:
            return np.zeros((0, X.shape[1]), X.dtype)
        PETSc, _ = petsc_modules()
        b = X.shape[1]
        if b not in self._exchange:
            source = PETSc.Vec().createMPI((len(self.send) * b, self.n_exchanged * b),
                                           comm=self.comm)
            target = PETSc.Vec().createSeq(len(self.ghosts) * b, comm=PETSc.COMM_SELF)
            index = (self.ghost_slots[:, None] * b + np.arange(b)).ravel()
            wanted = PETSc.IS().createGeneral(index.astype(PETSc.IntType),
                                              comm=PETSc.COMM_SELF)
            self._exchange[b] = (source, target, PETSc.Scatter().create(source, wanted,
                                                                        target, None))
            wanted.destroy()
        source, target, scatter = self._exchange[b]
        source.array[:] = X[self.send].ravel()
        scatter.scatter(source, target, PETSc.InsertMode.INSERT_VALUES,
                        PETSc.ScatterMode.FORWARD)
        return target.array.reshape(-1, b).astype(X.dtype)

    def product_into(self, X: np.ndarray, out: np.ndarray, alpha: float = 1.0,
                     beta: float = 0.0) -> np.ndarray:
        """out = beta · out + alpha · A X (this rank's rows), in place."""
        X = np.ascontiguousarray(X.reshape(len(X), -1), dtype=self.dtype)
        G = self._ghost_rows(X)
        block_product(self.own, X, out, alpha, beta)
        return block_product(self.ghost, G, out, alpha, 1.0) if len(self.ghosts) else out

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        one = X.ndim == 1
        X = X.reshape(len(X), -1)
        out = self.product_into(X, np.empty((self.shape[0], X.shape[1]), self.dtype))
        return out[:, 0] if one else out

    def one_norm(self) -> float:
        """‖A‖₁ of the whole matrix (A symmetric: its largest absolute row sum, over all
        ranks)."""
        sums = np.asarray(abs(self.own).sum(axis=1) + abs(self.ghost).sum(axis=1)).ravel()
        return allreduce_max(self.comm, float(sums.max()) if len(sums) else 0.0)

    def absolute(self) -> _AbsoluteHalo:
        """|A| as an operator on blocks X ≥ 0 (the round-off floors' |K||x|), from A's own
        values: no copy of them."""
        return _AbsoluteHalo(self)

    def subtract_product(self, X: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out −= A X in place (the smoother's residual update)."""
        return self.product_into(X, out, -1.0, 1.0)

    def close(self) -> None:
        """Free the exchange's PETSc objects (this operator's and its copies' alike)."""
        for objects in self._exchange.values():
            for obj in objects:
                obj.destroy()
        self._exchange.clear()
        if self._transpose is not None:
            self._transpose.close()


class _AbsoluteHalo:
    """|A| X for a :class:`HaloOperator` A and a block X (its ghost rows exchanged alike)."""

    def __init__(self, halo: HaloOperator):
        self.halo = halo

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        X = np.ascontiguousarray(np.abs(X).reshape(len(X), -1), dtype=float)
        out = abs_product(self.halo.own, X)
        if len(self.halo.ghosts):
            out += abs_product(self.halo.ghost, self.halo._ghost_rows(X))
        return out


def distributed_bound(A: HaloOperator, inverse_blocks: np.ndarray, comm,
                      iterations: int = 12, seed: int = 0) -> float:
    """The largest eigenvalue of D⁻¹A by power iteration on this rank's rows (norms summed
    over the ranks), as :func:`fem.multigrid.spectral_bound` serially."""
    rank = comm.getRank()
    x = np.random.default_rng([seed, rank]).standard_normal(A.shape[0])

    def norm(v):
        return float(np.sqrt(allreduce_sum(comm, np.array([v @ v]))[0]))

    lam = 1.0
    for _ in range(iterations):
        y = apply_blocks(inverse_blocks, A @ x)
        lam = norm(y) / norm(x)
        x = y / norm(y)
    return lam


def block_multigrid(levels, smoother: str = "block-jacobi", single: bool = False) -> Multigrid:
    """:class:`fem.multigrid.Multigrid` on the distributed levels of ``levels`` (a
    :class:`fem.pcmg.DistributedMultigrid`): its operators and transfers as
    :class:`HaloOperator`, D⁻¹ from each rank's own node blocks, the coarsest level factored
    by MUMPS on all ranks; with ``single`` the cycle in float32 (as serially: the coarsest
    solve in double). ``mg(R)`` takes this rank's rows of a block; ``levels.close()``
    frees the PETSc objects, the scatters and the coarse factor made here included."""
    comm = levels.system.comm
    built = []
    for i, A in enumerate(levels.levels[:-1]):
        op = HaloOperator(A, transpose=False)
        inv = jacobi_blocks(op.own, smoother)   # the owned columns: its diagonal blocks
        P = HaloOperator(levels.transfers[i])
        built.append(Level(levels.sizes[i], op, inv, distributed_bound(op, inv, comm), P))
        levels.closing.extend([op.close, P.close])
    coarsest = levels.levels[-1]
    ksp = mumps_cholesky(coarsest, "mg_coarse_mpi_")
    factor = ksp.getPC().getFactorMatrix()
    n = coarsest.getSize()[0]

    def coarse_solve(B: np.ndarray) -> np.ndarray:
        F = np.asfortranarray(B.reshape(len(B), -1), dtype=float)
        out = dense_apply(factor.matSolve, F, np.empty_like(F, order="F"), comm, n)
        return np.ascontiguousarray(out).reshape(B.shape)

    levels.closing.append(ksp.destroy)
    built.append(Level(levels.sizes[-1], coarsest, np.zeros((0, 3, 3)), 1.0))  # solved
    return Multigrid(built, coarse_solve, levels.free, smoother=smoother, single=single)
