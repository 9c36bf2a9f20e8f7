"""Matrix-free stiffness: K·X applied from the bricks, never assembled.

Every brick of a level is the same box, so K·X = Σₑ Pₑᵀ (Σₜ wₑₜ Mₜ) Pₑ X with the level's few
fixed 24×24 matrices (:func:`fem.assemble.level_terms`; two, A and B weighted by (λ, μ), for the
paper's brick) and their weights per brick. A block of
vectors goes node by node, in parallel: each node forms the ≤ 27 3×3 blocks of its three rows
from the ≤ 8 bricks at its corners (Σₜ wₑₜ Mₜ: a fixed cost per node, whatever the width) and
multiplies them into all the columns at once, as an assembled node-block product would — 81
multiply-adds per row and column against 192 for a brick-by-brick loop (24×24 per brick, about
one brick per node), each output row written once, so there are no write conflicts and the sums
are repeatable. With one material for all bricks the blocks depend only on which of the node's
8 corners hold a brick, so they are looked up in a table of the 256 masks instead of formed.
At 1x (64 columns) that is 192 ms in double and 103 ms in float32 against 181 / 96 ms for the
assembled node blocks (:func:`fem.sparse.block_product`) in the same run; brick by brick it was
343 / 243 ms (an earlier run). One vector goes by
colour instead (the parity of a brick's lattice position: two bricks of one colour share no
node): per colour the element vectors of all its bricks are gathered, multiplied by the stacked
matrices [M₁; M₂; …] in one BLAS-3 product, weighted per brick and added back. Restricted to
the free DOFs (``free=``), a held DOF is simply absent from the bricks' DOF map, so the
submatrix K_ff costs nothing extra. Memory: the (n_e, 24) DOF map and each node's (8,) bricks
(int32),
(a few weights per brick) against ~81 stored entries per DOF of the assembled K.

>>> import numpy as np
>>> from voxmodal.fem import Material, VoxelMesh, assemble
>>> mesh = VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
>>> K, _ = assemble(mesh, Material())
>>> op = ElasticOperator.of(mesh, Material())
>>> X = np.random.default_rng(0).standard_normal((mesh.n_dofs, 4))
>>> bool(np.allclose(op @ X, K @ X, rtol=0, atol=1e-12 * abs(K @ X).max()))
True
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numba
import numpy as np

from .assemble import NEIGHBOUR_SLOT, level_terms
from .errors import VoxmodalError
from .kernels import compiled
from .material import Material
from .mesh import VoxelMesh

#: nodes per task of the node-gathering kernel (its scratch blocks are made once per task)
NODE_CHUNK = 64


@compiled(fastmath=True)
def _gather_node(i, corners, slot_of, dofs, weights, mats, table, scratch, cols,
                 rows):  # pragma: no cover - compiled
    # node i's three rows (``rows``), its neighbours' DOFs per slot (``cols``, -1: absent or
    # held) and its (27, 9) blocks: the table's for its corner mask, or formed in ``scratch``
    rows[:] = -1
    cols[:] = -1
    uniform = table.shape[0] > 0
    if not uniform:
        scratch[:] = 0
    mask = 0
    for a in range(8):
        e = corners[i, a]
        if e < 0:
            continue
        mask += 1 << a
        for r in range(3):
            rows[r] = dofs[e, 3 * a + r]
        for b in range(8):
            s = slot_of[a, b]
            for c in range(3):
                cols[s, c] = dofs[e, 3 * b + c]
            if not uniform:
                for t in range(mats.shape[0]):
                    w = weights[e, t]
                    for q in range(9):
                        scratch[s, q] += w * mats[t, a, b, q]
    return table[mask] if uniform else scratch


@compiled(fastmath=True)
def _node_rows(blocks, cols, X, acc):  # pragma: no cover - compiled
    # acc = the node's three rows of K X: each slot's 3×3 block times its neighbour's rows
    acc[:] = 0
    for s in range(27):
        c0, c1, c2 = cols[s, 0], cols[s, 1], cols[s, 2]
        if c0 >= 0 and c1 >= 0 and c2 >= 0:   # a whole free neighbour: 3×3 at once
            d00, d01, d02 = blocks[s, 0], blocks[s, 1], blocks[s, 2]
            d10, d11, d12 = blocks[s, 3], blocks[s, 4], blocks[s, 5]
            d20, d21, d22 = blocks[s, 6], blocks[s, 7], blocks[s, 8]
            for j in range(X.shape[1]):
                x0, x1, x2 = X[c0, j], X[c1, j], X[c2, j]
                acc[0, j] += d00 * x0 + d01 * x1 + d02 * x2
                acc[1, j] += d10 * x0 + d11 * x1 + d12 * x2
                acc[2, j] += d20 * x0 + d21 * x1 + d22 * x2
            continue
        for c in range(3):   # absent (all -1) or partly held
            col = cols[s, c]
            if col < 0:
                continue
            for r in range(3):
                v = blocks[s, 3 * r + c]
                for j in range(X.shape[1]):
                    acc[r, j] += v * X[col, j]


@compiled(parallel=True, fastmath=True)
def _apply_by_node(corners, slot_of, dofs, weights, mats, table, X, out, alpha,
                   beta):  # pragma: no cover - compiled
    # out = beta·out + alpha·K X, node by node (the module docstring says why); each task's
    # scratch is made once. A held DOF (-1) is neither read nor written; beta = 0 never reads
    # ``out``. ``table``: the blocks of the 256 corner masks for one set of weights, else empty.
    n_nodes, m = corners.shape[0], X.shape[1]
    for task in numba.prange((n_nodes + NODE_CHUNK - 1) // NODE_CHUNK):
        scratch = np.empty((27, 9), mats.dtype)
        cols = np.empty((27, 3), np.int64)
        rows = np.empty(3, np.int64)
        acc = np.empty((3, m), X.dtype)
        for i in range(task * NODE_CHUNK, min((task + 1) * NODE_CHUNK, n_nodes)):
            blocks = _gather_node(i, corners, slot_of, dofs, weights, mats, table, scratch,
                                  cols, rows)
            if rows[0] < 0 and rows[1] < 0 and rows[2] < 0:
                continue
            _node_rows(blocks, cols, X, acc)
            for r in range(3):
                row = rows[r]
                if row < 0:
                    continue
                for j in range(m):
                    old = beta * out[row, j] if beta != 0 else 0.0
                    out[row, j] = old + alpha * acc[r, j]
    return out


@compiled()
def _diagonal(dofs, weights, mats, n_dofs):  # pragma: no cover - compiled
    d = np.zeros(n_dofs)
    for e in range(dofs.shape[0]):
        for i in range(24):
            if dofs[e, i] >= 0:
                for t in range(mats.shape[0]):
                    d[dofs[e, i]] += weights[e, t] * mats[t, i, i]
    return d


@compiled()
def _node_blocks(dofs, weights, mats, n_dofs):  # pragma: no cover - compiled
    # each brick adds its 3×3 node-diagonal blocks to the node's block; the three DOFs of a
    # free node are numbered 3k, 3k+1, 3k+2 (checked by the caller)
    out = np.zeros((n_dofs // 3, 3, 3))
    for e in range(dofs.shape[0]):
        for a in range(8):
            d = dofs[e, 3 * a]
            if d < 0:
                continue
            for i in range(3):
                for j in range(3):
                    r, c = 3 * a + i, 3 * a + j
                    for t in range(mats.shape[0]):
                        out[d // 3, i, j] += weights[e, t] * mats[t, r, c]
    return out


@dataclass(frozen=True, eq=False)
class ElasticOperator:
    """K of a voxel level as an operator: ``op @ X`` for a vector or a block (n_dofs, m) —
    or, built with ``free``, the submatrix K_ff on those DOFs only (held DOFs are never
    stored, gathered or scattered).

    Bricks are stored sorted by colour (``colour_start`` bounds each of the eight).
    """

    dofs: np.ndarray            # (n_e, 24) int32: each brick's DOFs (-1: held), by colour
    colour_start: np.ndarray    # (9,)
    weights: np.ndarray         # (n_e, k): each brick's weight of each matrix
    matrices: np.ndarray        # (k, 24, 24): Ke = Σₜ weights[e, t] matrices[t]
    n_dofs: int
    corners: np.ndarray         # (n_nodes, 8) int32: each node's brick at each corner (-1: none)

    @classmethod
    def of(cls, mesh: VoxelMesh, material: Material, free=None) -> ElasticOperator:
        """The operator of ``mesh`` with ``material`` (scalar or per voxel); with ``free``
        (DOF indices), K restricted to them, numbered as in ``free``."""
        weights, matrices = level_terms(mesh, material)
        corner = mesh.lattice[mesh.elements[:, 0]]
        colour = (corner[:, 0] % 2) * 4 + (corner[:, 1] % 2) * 2 + corner[:, 2] % 2
        order = np.argsort(colour, kind="stable")
        start = np.searchsorted(colour[order], np.arange(9))
        dofs = (3 * mesh.elements[order, :, None] + np.arange(3)).reshape(-1, 24)
        corners = np.full((mesh.n_nodes, 8), -1, np.int32)
        corners[mesh.elements[order], np.arange(8)] = np.arange(len(order))[:, None]
        op = cls(np.ascontiguousarray(dofs, np.int32), start.astype(np.int64),
                 np.ascontiguousarray(weights[order]), matrices, int(mesh.n_dofs), corners)
        return op if free is None else op.restricted(free)

    def restricted(self, free) -> ElasticOperator:
        """This operator on the DOFs ``free`` only (K_ff), numbered as in ``free``: the
        others become held (-1) in the bricks' DOF map.

        >>> import numpy as np
        >>> from voxmodal.fem import Material, VoxelMesh, assemble
        >>> mesh = VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
        >>> K, _ = assemble(mesh, Material())
        >>> free = np.arange(3, mesh.n_dofs)
        >>> op = ElasticOperator.of(mesh, Material()).restricted(free)
        >>> X = np.ones((len(free), 2))
        >>> bool(np.allclose(op @ X, K[free][:, free] @ X))
        True
        """
        free = np.asarray(free, np.int64)
        if free.ndim != 1 or np.any((free < 0) | (free >= self.n_dofs)) or \
                len(np.unique(free)) != len(free):
            raise VoxmodalError(f"free DOFs: expected distinct indices in [0, {self.n_dofs})")
        number = np.full(self.n_dofs + 1, -1, np.int64)   # the last slot maps held to held
        number[free] = np.arange(len(free))
        dofs = number[np.where(self.dofs < 0, self.n_dofs, self.dofs)]
        return replace(self, dofs=np.ascontiguousarray(dofs, np.int32), n_dofs=len(free))

    def absolute(self) -> ElasticOperator:
        """The entrywise bound of |K|: Σₑ Pₑᵀ (Σₜ |wₑₜ||Mₜ|) Pₑ ≥ |K| entry by entry (no
        assembled K to take |·| of). It bounds the round-off level ε‖|K||x|‖ and ‖K‖₁ from
        above — on the phantom by 1.8–2× (tested against the assembled K)."""
        return replace(self, weights=np.abs(self.weights), matrices=np.abs(self.matrices))

    def one_norm(self) -> float:
        """An upper bound of ‖K‖₁ (the largest row sum of :meth:`absolute`; K is symmetric)."""
        return float(np.max(self.absolute() @ np.ones((self.n_dofs, 2)), initial=0.0))

    @property
    def shape(self) -> tuple[int, int]:
        return self.n_dofs, self.n_dofs

    def single(self) -> ElasticOperator:
        """This operator in float32 (products in float32: for a preconditioner's smoothing)."""
        f32 = np.float32
        return replace(self, weights=self.weights.astype(f32),
                       matrices=self.matrices.astype(f32))

    def subtract_product(self, X: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out −= K X`` in place for a block (n_dofs, m) of the operator's precision — no
        temporary block (a multigrid smoother's residual update); else ``out -= self @ X``."""
        if (X.ndim == 2 and X.shape[1] > 1 and out.dtype == self.matrices.dtype == X.dtype
                and out.flags.c_contiguous and out.shape == X.shape):
            return self._by_node(np.ascontiguousarray(X), out, -1.0, 1.0)
        out -= self @ X
        return out

    @cached_property
    def _kernel_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """(matrices, table) for the node-by-node kernel: the matrices as (k, 8, 8, 9) — corner
        pair (a, b) → its 3×3 block, flat — and, with the same weights for all bricks, each of
        the 256 corner masks' (27, 9) blocks (else an empty table). Made once per operator."""
        k = len(self.matrices)
        mats = np.ascontiguousarray(self.matrices.reshape(k, 8, 3, 8, 3).transpose(0, 1, 3, 2, 4)
                                    .reshape(k, 8, 8, 9))
        table = np.zeros((0, 27, 9), mats.dtype)
        if len(self.weights) and np.all(self.weights == self.weights[0]):
            # each corner a's blocks at its 8 slots; a mask's blocks are the sum over its bits
            brick = np.einsum("t,tabq->abq", self.weights[0], mats)
            corner = np.zeros((8, 27, 9), mats.dtype)
            for a in range(8):
                corner[a, NEIGHBOUR_SLOT[a]] = brick[a]
            bits = (np.arange(256)[:, None] >> np.arange(8)) & 1
            table = (bits.astype(mats.dtype) @ corner.reshape(8, -1)).reshape(256, 27, 9)
        return mats, table

    def _by_node(self, X: np.ndarray, out: np.ndarray, alpha: float, beta: float):
        """``out = beta·out + alpha·K X`` for a C-ordered block, node by node."""
        t = X.dtype.type
        mats, table = self._kernel_tables
        return _apply_by_node(self.corners, NEIGHBOUR_SLOT, self.dofs, self.weights, mats,
                              table, X, out, t(alpha), t(beta))

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, self.matrices.dtype)   # the operator's precision
        block = X.reshape(self.n_dofs, -1)
        m = block.shape[1]
        if m > 1:   # node by node: each row's ≤ 27 blocks from the bricks at its corners
            block = np.ascontiguousarray(block)
            return self._by_node(block, np.empty_like(block), 1.0, 0.0).reshape(X.shape)
        # one vector: per colour, all its bricks in one BLAS-3 product; a held DOF reads and
        # writes the zero slot appended at n_dofs
        padded = np.zeros(self.n_dofs + 1, X.dtype)
        padded[:-1] = block[:, 0]
        Y = np.zeros(self.n_dofs + 1, X.dtype)
        k = len(self.matrices)
        stacked = self.matrices.reshape(24 * k, 24)           # (24k, 24)
        for c in range(8):
            s0, s1 = self.colour_start[c], self.colour_start[c + 1]
            if s1 == s0:
                continue
            dofs = np.where(self.dofs[s0:s1] < 0, self.n_dofs, self.dofs[s0:s1])
            T = (stacked @ padded[dofs].T).reshape(k, 24, s1 - s0)   # every matrix and brick
            # a colour's bricks share no DOF: no index repeats but the (discarded) zero slot
            Y[dofs] += (T * self.weights[s0:s1].T[:, None, :]).sum(axis=0).T
        return Y[:-1].reshape(X.shape)

    def diagonal(self) -> np.ndarray:
        """diag(K), for Jacobi smoothing."""
        return _diagonal(self.dofs, self.weights, self.matrices, self.n_dofs)

    def node_blocks(self) -> np.ndarray:
        """The 3×3 diagonal blocks of K, one per node, ``(n_dofs // 3, 3, 3)``: for nodal
        block-Jacobi smoothing. Needs each free node's three DOFs numbered together."""
        first = self.dofs[:, 0::3]
        held = first < 0
        grouped = (np.all(self.dofs[:, 1::3] == np.where(held, -1, first + 1))
                   and np.all(self.dofs[:, 2::3] == np.where(held, -1, first + 2))
                   and np.all(first[~held] % 3 == 0))
        if not grouped or self.n_dofs % 3:
            raise VoxmodalError("node blocks need whole free nodes numbered 3k, 3k+1, 3k+2")
        return _node_blocks(self.dofs, self.weights, self.matrices, self.n_dofs)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.dofs, self.weights, self.matrices, self.corners))
