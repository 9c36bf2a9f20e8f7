"""Matrix-free stiffness: K·X applied brick by brick, never assembled.

Every brick of a level is the same box, so K·X = Σₑ Pₑᵀ (λₑA + μₑB) Pₑ X with the level's two
fixed 24×24 matrices (:func:`fem.assemble.level_matrices`) and one (λ, μ) per brick. It works on
blocks of vectors — one pass over the mesh serves all the columns: the bricks come in eight
colours (by the parity of their lattice position: two bricks of one colour share no node), and
for one vector, per colour the element vectors of all its bricks are gathered, multiplied by
[A; B] in one BLAS-3 product, scaled by λₑ, μₑ and added back (no index repeats within a
colour); for a block, a numba kernel runs over each colour's bricks in parallel. Restricted
to the free DOFs (``free=``), a held DOF is simply absent from the bricks' DOF map, so the
submatrix K_ff costs nothing extra. Memory: the (n_e, 24) DOF map (int32) and two numbers per
brick, against ~81 stored entries per DOF of the assembled K.

>>> import numpy as np
>>> from fem import Material, VoxelMesh, assemble
>>> mesh = VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
>>> K, _ = assemble(mesh, Material())
>>> op = ElasticOperator.of(mesh, Material())
>>> X = np.random.default_rng(0).standard_normal((mesh.n_dofs, 4))
>>> bool(np.allclose(op @ X, K @ X, rtol=0, atol=1e-12 * abs(K @ X).max()))
True
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numba
import numpy as np

from .assemble import level_matrices
from .errors import VoxmodalError
from .material import Material
from .mesh import VoxelMesh


@numba.njit(cache=True, parallel=True, fastmath=True)
def _apply(dofs, colour_start, lam, mu, A, B, X, Y):  # pragma: no cover - compiled
    # Plain loops, no BLAS call inside the parallel region: OpenBLAS called from several
    # threads at once returned corrupted products here (LOBPCG then diverged). A held DOF
    # (index -1) is read as zero and not written. Each output row is one sum over the
    # brick's 24 DOFs per column, added once: the 24-term loop unrolls and the column loop
    # vectorizes with the sums in registers (1.2–1.9× an update of a (24, m) block per term).
    m = X.shape[1]
    for c in range(8):
        for e in numba.prange(colour_start[c], colour_start[c + 1]):
            le, me = lam[e], mu[e]
            xe = np.zeros((24, m), X.dtype)     # float32 blocks stay float32 (twice the lanes)
            k = np.empty(24, X.dtype)
            for i in range(24):
                d = dofs[e, i]
                if d >= 0:
                    for j in range(m):
                        xe[i, j] = X[d, j]
            for i in range(24):
                d = dofs[e, i]
                if d < 0:
                    continue
                for q in range(24):
                    k[q] = le * A[i, q] + me * B[i, q]
                for j in range(m):
                    s = k[0] * xe[0, j]
                    for q in range(1, 24):
                        s += k[q] * xe[q, j]
                    Y[d, j] += s
    return Y


@numba.njit(cache=True)
def _diagonal(dofs, lam, mu, A, B, n_dofs):  # pragma: no cover - compiled
    d = np.zeros(n_dofs)
    for e in range(dofs.shape[0]):
        for i in range(24):
            if dofs[e, i] >= 0:
                d[dofs[e, i]] += lam[e] * A[i, i] + mu[e] * B[i, i]
    return d


@numba.njit(cache=True)
def _node_blocks(dofs, lam, mu, A, B, n_dofs):  # pragma: no cover - compiled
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
                    out[d // 3, i, j] += lam[e] * A[r, c] + mu[e] * B[r, c]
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
    lam: np.ndarray             # (n_e,)
    mu: np.ndarray              # (n_e,)
    A: np.ndarray               # (24, 24)
    B: np.ndarray               # (24, 24)
    n_dofs: int

    @classmethod
    def of(cls, mesh: VoxelMesh, material: Material, free=None) -> ElasticOperator:
        """The operator of ``mesh`` with ``material`` (scalar or per voxel); with ``free``
        (DOF indices), K restricted to them, numbered as in ``free``."""
        lam, mu = material.lame(mesh.n_elements)   # one value per brick
        corner = mesh.lattice[mesh.elements[:, 0]]
        colour = (corner[:, 0] % 2) * 4 + (corner[:, 1] % 2) * 2 + corner[:, 2] % 2
        order = np.argsort(colour, kind="stable")
        start = np.searchsorted(colour[order], np.arange(9))
        A, B = level_matrices(mesh)
        dofs = (3 * mesh.elements[order, :, None] + np.arange(3)).reshape(-1, 24)
        op = cls(np.ascontiguousarray(dofs, np.int32), start.astype(np.int64),
                 np.ascontiguousarray(lam[order]), np.ascontiguousarray(mu[order]),
                 np.ascontiguousarray(A), np.ascontiguousarray(B), int(mesh.n_dofs))
        return op if free is None else op.restricted(free)

    def restricted(self, free) -> ElasticOperator:
        """This operator on the DOFs ``free`` only (K_ff), numbered as in ``free``: the
        others become held (-1) in the bricks' DOF map.

        >>> import numpy as np
        >>> from fem import Material, VoxelMesh, assemble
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
        """The entrywise bound of |K|: Σₑ Pₑᵀ (|λₑ||A| + |μₑ||B|) Pₑ ≥ |K| entry by entry (no
        assembled K to take |·| of). It bounds the round-off level ε‖|K||x|‖ and ‖K‖₁ from
        above — on the phantom by 1.8–2× (tested against the assembled K)."""
        return replace(self, lam=np.abs(self.lam), mu=np.abs(self.mu), A=np.abs(self.A),
                       B=np.abs(self.B))

    def one_norm(self) -> float:
        """An upper bound of ‖K‖₁ (the largest row sum of :meth:`absolute`; K is symmetric)."""
        return float(np.max(self.absolute() @ np.ones((self.n_dofs, 2)), initial=0.0))

    @property
    def shape(self) -> tuple[int, int]:
        return self.n_dofs, self.n_dofs

    def single(self) -> ElasticOperator:
        """This operator in float32 (products in float32: for a preconditioner's smoothing)."""
        f32 = np.float32
        return replace(self, lam=self.lam.astype(f32), mu=self.mu.astype(f32),
                       A=self.A.astype(f32), B=self.B.astype(f32))

    def subtract_product(self, X: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out −= K X`` in place for a block (n_dofs, m) of the operator's precision — no
        temporary block (a multigrid smoother's residual update); else ``out -= self @ X``."""
        if (X.ndim == 2 and X.shape[1] > 1 and out.dtype == self.A.dtype == X.dtype
                and out.flags.c_contiguous and out.shape == X.shape):
            return _apply(self.dofs, self.colour_start, -self.lam, -self.mu, self.A, self.B,
                          np.ascontiguousarray(X), out)
        out -= self @ X
        return out

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, self.A.dtype)          # the operator's precision
        block = X.reshape(self.n_dofs, -1)
        m = block.shape[1]
        if m > 1:   # per brick: (λA + μB) on its (24, m) block
            return _apply(self.dofs, self.colour_start, self.lam, self.mu, self.A, self.B,
                          np.ascontiguousarray(block), np.zeros_like(block)).reshape(X.shape)
        # one vector: per colour, all its bricks in one BLAS-3 product; a held DOF reads and
        # writes the zero slot appended at n_dofs
        padded = np.zeros(self.n_dofs + 1, X.dtype)
        padded[:-1] = block[:, 0]
        Y = np.zeros(self.n_dofs + 1, X.dtype)
        AB = np.vstack([self.A, self.B])                      # (48, 24)
        for c in range(8):
            s0, s1 = self.colour_start[c], self.colour_start[c + 1]
            if s1 == s0:
                continue
            dofs = np.where(self.dofs[s0:s1] < 0, self.n_dofs, self.dofs[s0:s1])
            T = (AB @ padded[dofs].T).reshape(2, 24, s1 - s0)   # both matrices, every brick
            # a colour's bricks share no DOF: no index repeats but the (discarded) zero slot
            Y[dofs] += (T[0] * self.lam[s0:s1] + T[1] * self.mu[s0:s1]).T
        return Y[:-1].reshape(X.shape)

    def diagonal(self) -> np.ndarray:
        """diag(K), for Jacobi smoothing."""
        return _diagonal(self.dofs, self.lam, self.mu, self.A, self.B, self.n_dofs)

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
        return _node_blocks(self.dofs, self.lam, self.mu, self.A, self.B, self.n_dofs)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.dofs, self.lam, self.mu, self.A, self.B))
