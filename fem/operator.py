"""Matrix-free stiffness: K·X applied brick by brick, never assembled.

Every brick of a level is the same box, so K·X = Σₑ Pₑᵀ (λₑA + μₑB) Pₑ X with the level's two
fixed 24×24 matrices (:func:`fem.assemble.level_matrices`) and one (λ, μ) per brick. It works on
blocks of vectors — one pass over the mesh serves all the columns: the bricks come in eight
colours (by the parity of their lattice position: two bricks of one colour share no node), and
for one vector, per colour the element vectors of all its bricks are gathered, multiplied by
[A; B] in one BLAS-3 product, scaled by λₑ, μₑ and added back (no index repeats within a
colour); for a block, a numba kernel runs over each colour's bricks in parallel. Memory: the
(n_e, 8) connectivity and two numbers per brick, against ~81 stored entries per DOF of the
assembled K.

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

from dataclasses import dataclass

import numba
import numpy as np

from .assemble import level_matrices
from .material import Material
from .mesh import VoxelMesh


@numba.njit(cache=True, parallel=True, fastmath=True)
def _apply(elements, colour_start, lam, mu, A, B, X, Y):  # pragma: no cover - compiled
    # Plain loops, no BLAS call inside the parallel region: OpenBLAS called from several
    # threads at once returned corrupted products here (LOBPCG then diverged).
    m = X.shape[1]
    for c in range(8):
        for e in numba.prange(colour_start[c], colour_start[c + 1]):
            le, me = lam[e], mu[e]
            xe = np.empty((24, m))
            ye = np.zeros((24, m))
            for a in range(8):
                base = 3 * elements[e, a]
                for r in range(3):
                    for j in range(m):
                        xe[3 * a + r, j] = X[base + r, j]
            for i in range(24):
                for q in range(24):
                    k = le * A[i, q] + me * B[i, q]
                    for j in range(m):
                        ye[i, j] += k * xe[q, j]
            for a in range(8):
                base = 3 * elements[e, a]
                for r in range(3):
                    for j in range(m):
                        Y[base + r, j] += ye[3 * a + r, j]
    return Y


@numba.njit(cache=True)
def _diagonal(elements, lam, mu, A, B, n_dofs):  # pragma: no cover - compiled
    d = np.zeros(n_dofs)
    for e in range(elements.shape[0]):
        for a in range(8):
            for r in range(3):
                i = 3 * a + r
                d[3 * elements[e, a] + r] += lam[e] * A[i, i] + mu[e] * B[i, i]
    return d


@dataclass(frozen=True, eq=False)
class ElasticOperator:
    """K of a voxel level as an operator: ``op @ X`` for a vector or a block (n_dofs, m).

    Bricks are stored sorted by colour (``colour_start`` bounds each of the eight).
    """

    elements: np.ndarray        # (n_e, 8) int64, sorted by colour
    colour_start: np.ndarray    # (9,)
    lam: np.ndarray             # (n_e,)
    mu: np.ndarray              # (n_e,)
    A: np.ndarray               # (24, 24)
    B: np.ndarray               # (24, 24)
    n_dofs: int

    @classmethod
    def of(cls, mesh: VoxelMesh, material: Material) -> ElasticOperator:
        """The operator of ``mesh`` with ``material`` (scalar or per voxel)."""
        lam, mu = material.lame(mesh.n_elements)   # one value per brick
        corner = mesh.lattice[mesh.elements[:, 0]]
        colour = (corner[:, 0] % 2) * 4 + (corner[:, 1] % 2) * 2 + corner[:, 2] % 2
        order = np.argsort(colour, kind="stable")
        start = np.searchsorted(colour[order], np.arange(9))
        A, B = level_matrices(mesh)
        return cls(np.ascontiguousarray(mesh.elements[order], np.int64), start.astype(np.int64),
                   np.ascontiguousarray(lam[order]), np.ascontiguousarray(mu[order]),
                   np.ascontiguousarray(A), np.ascontiguousarray(B), mesh.n_dofs)

    @property
    def shape(self) -> tuple[int, int]:
        return self.n_dofs, self.n_dofs

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, float)
        block = X.reshape(self.n_dofs, -1)
        m = block.shape[1]
        Y = np.zeros_like(block)
        if m > 1:   # per brick: (λA + μB) on its (24, m) block
            block = np.ascontiguousarray(block)
            return _apply(self.elements, self.colour_start, self.lam, self.mu, self.A, self.B,
                          block, Y).reshape(X.shape)
        AB = np.vstack([self.A, self.B])                      # (48, 24)
        for c in range(8):
            s0, s1 = self.colour_start[c], self.colour_start[c + 1]
            if s1 == s0:
                continue
            dofs = (3 * self.elements[s0:s1, :, None] + np.arange(3)).reshape(s1 - s0, 24)
            Xe = block[dofs]                                  # (n_c, 24, m)
            # both brick matrices on every brick of the colour: one BLAS-3 product
            T = (AB @ Xe.transpose(1, 0, 2).reshape(24, -1)).reshape(2, 24, s1 - s0, m)
            Ye = (T[0] * self.lam[s0:s1, None] + T[1] * self.mu[s0:s1, None]).transpose(1, 0, 2)
            Y[dofs] += Ye          # a colour's bricks share no node: no index repeats
        return Y.reshape(X.shape)

    def diagonal(self) -> np.ndarray:
        """diag(K), for Jacobi smoothing."""
        return _diagonal(self.elements, self.lam, self.mu, self.A, self.B, self.n_dofs)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.elements, self.lam, self.mu, self.A, self.B))


class FreeOperator:
    """An operator restricted to the free DOFs: ``x ↦ (K [x on free, 0 on fixed])[free]``."""

    def __init__(self, op: ElasticOperator, free: np.ndarray):
        self.op, self.free = op, np.asarray(free, np.int64)
        self.shape = (len(self.free), len(self.free))

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        full = np.zeros((self.op.n_dofs, *np.shape(X)[1:]))
        full[self.free] = X
        return (self.op @ full)[self.free]

    def diagonal(self) -> np.ndarray:
        return self.op.diagonal()[self.free]
