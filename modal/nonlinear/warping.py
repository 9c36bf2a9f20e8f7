"""Modal warping (Choi & Ko 2005): the linear modal response with each node's displacement
turned by the rotation its linearized rotation field implies.

A mode's infinitesimal rotation at a node is ω = ½ ∇ × φ (averaged over the node's bricks, at
their centres), so the modal displacement Φq carries the rotation vector Wq. Integrating the
rotated increments along the straight path q(s) = s q gives u = R̄(ω) Φq with

    R̄(ω) = ∫₀¹ R(sω) ds = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²,   θ = |ω|,

which is I + O(θ) for small motion (the linear model) and bends a straight beam's modal
deflection into an arc. It does nothing for stretch: a body stiffening in tension (the
phantom's pull) is as wrong as linear.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from voxmodal import fem
from voxmodal.fem.element import shape_gradients
from voxmodal.fem.kernels import compiled


def rotation_basis(mesh: fem.VoxelMesh, vectors: np.ndarray) -> np.ndarray:
    """(n_nodes, 3, k): the nodal linearized rotation ½∇×φ of each column of ``vectors``.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((2, 2, 2), bool), 0.01)
    >>> x, y, _ = (mesh.nodes - mesh.nodes.mean(0)).T
    >>> spin = np.column_stack([-y, x, 0 * x]).ravel()[:, None] * 1e-3   # 1e-3 rad about z
    >>> bool(np.allclose(rotation_basis(mesh, spin)[:, :, 0], [0, 0, 1e-3]))
    True
    """
    V = np.asarray(vectors, float)
    k = V.shape[1]
    g = shape_gradients(np.zeros(3), mesh.h) @ np.asarray(mesh.direction, float).T   # (8, 3)
    H = np.einsum("eaic,aj->ecij", V.reshape(mesh.n_nodes, 3, k)[mesh.elements], g)
    curl = 0.5 * np.stack([H[..., 2, 1] - H[..., 1, 2], H[..., 0, 2] - H[..., 2, 0],
                           H[..., 1, 0] - H[..., 0, 1]], axis=-1)               # (e, k, 3)
    count = np.bincount(mesh.elements.ravel(), minlength=mesh.n_nodes).astype(float)
    out = np.zeros((mesh.n_nodes, k, 3))
    np.add.at(out, mesh.elements.ravel(), np.repeat(curl, 8, axis=0))
    return np.ascontiguousarray((out / np.maximum(count, 1)[:, None, None]).transpose(0, 2, 1))


@compiled(parallel=True)
def warp(u: np.ndarray, omega: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """R̄(ωₙ) uₙ at every node n of (n, 3) displacements ``u`` and rotation vectors ``omega``."""
    out = np.empty_like(u)
    for n in numba.prange(u.shape[0]):
        w0, w1, w2 = omega[n, 0], omega[n, 1], omega[n, 2]
        t2 = w0 * w0 + w1 * w1 + w2 * w2
        if t2 < 1e-8:                      # series: no 0/0, error below round-off
            a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
        else:
            t = np.sqrt(t2)
            a, b = (1.0 - np.cos(t)) / t2, (t - np.sin(t)) / (t2 * t)
        x0, x1, x2 = u[n, 0], u[n, 1], u[n, 2]
        c0, c1, c2 = w1 * x2 - w2 * x1, w2 * x0 - w0 * x2, w0 * x1 - w1 * x0     # ω × u
        d0, d1, d2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0     # ω × (ω × u)
        out[n, 0] = x0 + a * c0 + b * d0
        out[n, 1] = x1 + a * c1 + b * d1
        out[n, 2] = x2 + a * c2 + b * d2
    return out


@dataclass(frozen=True, eq=False)
class ModalWarping:
    """Warped reconstruction u(q) = R̄(W q) Φ q of modal coordinates q.

    Examples
    --------
    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((4, 1, 1), bool), 0.01)
    >>> phi = np.random.default_rng(0).normal(size=(mesh.n_dofs, 2))
    >>> w = ModalWarping.of(mesh, phi)
    >>> q = np.array([1e-6, -2e-6])            # tiny motion: the linear displacement
    >>> bool(np.allclose(w.displacement(q), (phi @ q).reshape(-1, 3), rtol=1e-4))
    True
    """

    modes: np.ndarray          # (n_dofs, k)
    rotations: np.ndarray      # (n_nodes, 3, k)

    @classmethod
    def of(cls, mesh: fem.VoxelMesh, modes: np.ndarray) -> ModalWarping:
        return cls(np.asarray(modes, float), rotation_basis(mesh, modes))

    def displacement(self, q: np.ndarray) -> np.ndarray:
        """(n_nodes, 3) warped displacement."""
        q = np.asarray(q, float)
        u = (self.modes @ q).reshape(-1, 3)
        return warp(np.ascontiguousarray(u), np.ascontiguousarray(self.rotations @ q))
