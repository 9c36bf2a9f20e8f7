"""The incompatible brick's bubbles in a reduced basis: each column carries the bubble
amplitudes its own displacement has, so the reduced model evaluates the enriched brick with no
bubble Newton per step (:class:`modal.nonlinear.ReducedActive`)."""

from __future__ import annotations

import numpy as np

from voxmodal import fem
from voxmodal.fem.hyperelastic import BrickKernel
from voxmodal.fem.incompatible import bubble_newton
from voxmodal.fem.muscle import ActiveMuscle


def bubble_basis(mesh: fem.VoxelMesh, material: fem.Material, muscle: ActiveMuscle,
                 linear: np.ndarray, snapshots=(), activations=()) -> np.ndarray:
    """(n_e, 9, c) the incompatible brick's bubble amplitudes of each column: of the
    ``linear`` ones (n_dofs, l) by the bricks' linear condensation α = −Kαα⁻¹ Kαu uₑ at rest,
    of each of ``snapshots`` (n_dofs, s) at its brick equilibrium under its activation."""
    kernel = BrickKernel.of(mesh, material, muscle.with_activation(0.0))
    dofs = (3 * kernel.elements[:, :, None] + np.arange(3)).reshape(-1, 24)
    zero = np.zeros((mesh.n_elements, 3, 3))
    _, K = kernel.terms(np.zeros((mesh.n_nodes, 3)), True, bubbles=zero)
    condense = -np.linalg.solve(K[:, 24:, 24:], K[:, 24:, :24])           # (n_e, 9, 24)
    out = [np.einsum("eij,ejc->eic", condense, np.asarray(linear)[dofs])]
    for u, a in zip(np.asarray(snapshots).T, activations):
        alpha, _, _ = bubble_newton(kernel.elements, u.reshape(-1, 3), kernel.G,
                                    kernel.weights, kernel.mix, kernel.props,
                                    muscle.with_activation(a).params(), kernel.number)
        out.append(alpha.reshape(-1, 9, 1))
    return np.concatenate(out, axis=2)


def basis_bubbles(mesh, material, muscle, nb, m, snapshots, activations):
    """The basis columns' bubble amplitudes (n_e, 9, r): each column is Σ C[c, j] v_c over
    the candidates; the linear ones' bubbles are the condensation of the column itself, the
    snapshots' (the last s candidates, at unit mass norm) their equilibrium amplitudes."""
    scale = np.sqrt(np.einsum("ds,d,ds->s", snapshots, m, snapshots))
    weighted = snapshots / scale
    C = nb.coefficients[-snapshots.shape[1]:]                             # (s, r)
    fields = bubble_basis(mesh, material, muscle, np.column_stack([nb.vectors, weighted]),
                          weighted * scale, activations)
    r, s = nb.size, snapshots.shape[1]
    own, lin_snap, snap = fields[..., :r], fields[..., r:r + s], fields[..., r + s:]
    return own + (snap / scale - lin_snap) @ C
