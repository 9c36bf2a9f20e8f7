"""The reduced active muscle on a turning joint: u = u_J(δ) + U q.

The joint (:mod:`fem.joint`) carries the insertion rigidly, u = (R(δ) − I)(x − c) there, and
the origin stays held. The lift u_J moves the insertion so and fades to zero at the origin,

    u_J,i = χᵢ (R(δ) − I)(xᵢ − c),   χ the harmonic potential (0 at the origin, 1 at the
                                       insertion, :func:`fem.fibres.harmonic_fibres`),

so that u_J = Σ_jk (R(δ) − I)_jk V_jk with nine fixed fields V_jk (at node i: e_j χᵢ (xᵢ − c)_k),
and the basis U (zero at both attachments) spans what the muscle does beyond it. The reduced
active model (:class:`~modal.nonlinear.cubature.ReducedActive`) then runs on the augmented
basis [U | V] with its last nine coordinates held at vec(R(δ) − I): the same compiled cubature,
fitted on the augmented coordinates of the training equilibria, no new kernel; its equations
are the first r rows. Statics only so far: the segment's inertia and the lift's in dynamics are
not built.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from voxmodal import fem
from voxmodal.fem.continuum import points_per_brick
from voxmodal.fem.hyperelastic import has_bubbles, solve_nonlinear
from voxmodal.fem.joint import Joint, JointStopped, joint_sides, rotation, turn_joint
from voxmodal.fem.muscle import ActiveMuscle

from .basis import exact_pca
from .cubature import TANGENT_PROBES, ReducedActive, candidate_points, training_forces
from .nnls import CUBATURE_RTOL, nnls_cubature
from .solve import solve_reduced_static


def lift_fields(mesh: fem.VoxelMesh, joint: Joint, potential: np.ndarray) -> np.ndarray:
    """(n_dofs, 9): the fields V_jk (column 3j + k) whose combination Σ (R − I)_jk V_jk is the
    lift u_J(δ); ``potential`` χ per node, 1 on the joint's nodes.

    >>> import numpy as np
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
    >>> tip = np.flatnonzero(np.isclose(mesh.nodes[:, 0], 0.02))
    >>> j = Joint(np.zeros(3), np.array([0.0, 0.0, 1.0]), tip, 0.0)
    >>> V = lift_fields(mesh, j, mesh.nodes[:, 0] / 0.02)
    >>> R = rotation(j.axis, 0.3) - np.eye(3)
    >>> bool(np.allclose((V @ R.ravel()).reshape(-1, 3)[tip], j.displacement(mesh, 0.3)))
    True
    """
    arm = potential[:, None] * (mesh.nodes - joint.centre)              # χᵢ (xᵢ − c)
    V = np.zeros((mesh.n_nodes, 3, 3, 3))                               # node, u_j, (j, k)
    for j in range(3):
        V[:, j, j, :] = arm
    return V.reshape(mesh.n_dofs, 9)


@dataclass(frozen=True, eq=False)
class ReducedJoint:
    """The reduced active muscle with its insertion on ``joint`` turned by ``turn`` (rad):
    ``model`` on the augmented basis [U | V] (:func:`lift_fields`), r = its size − 9; the
    interface of :class:`ReducedActive` (``size``, ``force``, ``tangent``,
    ``with_activation``), plus :meth:`with_turn` and :meth:`displacement`."""

    model: ReducedActive
    joint: Joint
    turn: float = 0.0

    @property
    def size(self) -> int:
        return self.model.size - 9

    @property
    def basis(self) -> np.ndarray:
        return self.model.basis[:, :self.size]

    def with_activation(self, activation: float) -> ReducedJoint:
        return replace(self, model=self.model.with_activation(activation))

    def with_turn(self, turn: float) -> ReducedJoint:
        return replace(self, turn=float(turn))

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """The augmented coordinates [q, vec(R(turn) − I)]."""
        return np.concatenate([q, (rotation(self.joint.axis, self.turn) - np.eye(3)).ravel()])

    def force(self, q: np.ndarray) -> np.ndarray:
        return self.model.force(self.coordinates(q))[:self.size]

    def tangent(self, q: np.ndarray) -> np.ndarray:
        return self.model.tangent(self.coordinates(q))[:self.size, :self.size]

    def displacement(self, q: np.ndarray) -> np.ndarray:
        """(n_nodes, 3): U q + u_J(turn)."""
        return (self.model.basis @ self.coordinates(q)).reshape(-1, 3)

    def moment(self, q: np.ndarray) -> float:
        """The moment (N·m) the muscle exerts on the segment at the reduced equilibrium ``q``,
        positive opening: −dW/dδ = −f̃_V · vec(dR/dδ), f̃_V the augmented force's last nine
        rows (at an equilibrium Uᵀ f = 0, so only the lift's share of the motion does work)."""
        n = self.joint.axis
        skew = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
        rate = (skew @ rotation(n, self.turn)).ravel()
        return float(-self.model.force(self.coordinates(q))[self.size:] @ rate)

    def solve(self, activation: float, turn: float, steps: int = 8):
        """The reduced equilibrium at ``activation`` with the joint turned by ``turn`` (rad),
        along the full reference's path: activated at the rest angle, then turned
        (:func:`~modal.nonlinear.solve_reduced_static` over :class:`TurnPath`)."""
        return solve_reduced_static(TurnPath(self, float(activation), float(turn)),
                                    np.zeros(self.size), steps=steps)


@dataclass(frozen=True, eq=False)
class TurnPath:
    """A continuation path for :func:`~modal.nonlinear.solve_reduced_static`: at its factor s
    the model is activated to ``activation`` · min(1, 2s) at the rest angle and then turned by
    ``turn`` · max(0, 2s − 1); at s = 1 it is ``joint`` at both."""

    joint: ReducedJoint
    target: float
    turn: float
    activation: float = 1.0

    @property
    def size(self) -> int:
        return self.joint.size

    def with_activation(self, s: float) -> ReducedJoint:
        return self.joint.with_activation(self.target * min(1.0, 2 * s)).with_turn(
            self.turn * max(0.0, 2 * s - 1))

    def force(self, q: np.ndarray) -> np.ndarray:
        return self.with_activation(1.0).force(q)

    def tangent(self, q: np.ndarray) -> np.ndarray:
        return self.with_activation(1.0).tangent(q)


def joint_equilibria(mesh, material, bc, muscle, joint, activations, angles_deg):
    """The full reference's equilibria with the insertion on ``joint`` (``bc`` holding the
    origin and the joint's nodes): isometric at each of ``activations``, then at each turned
    to every angle of ``angles_deg`` (both ways from the rest angle, constant activation).
    Returns [(activation, turn δ, u (n_nodes, 3))]."""
    top = max(activations)
    iso = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(top), steps=4,
                          stops=[a / top for a in activations if a < top])
    found = []
    for a in activations:
        start = iso.displacement_at(a / top)
        found.append((a, 0.0, start))
        for side in joint_sides(joint, angles_deg):
            try:
                shapes = turn_joint(mesh, material, bc, muscle, joint, a, side, start)
            except JointStopped as exc:
                raise fem.VoxmodalError(f"train_joint: {exc}") from None
            found += [(a, float(np.radians(x) - joint.rest_angle), u)
                      for x, u in zip(side, shapes)]
    return found


def train_joint(mesh: fem.VoxelMesh, material: fem.Material, bc: fem.BoundaryConditions,
                muscle: ActiveMuscle, joint: Joint, potential: np.ndarray, modes: np.ndarray,
                activations=(0.25, 0.5, 1.0), angles_deg=(60, 80, 100, 120, 140),
                size: int = 40, rtol: float = CUBATURE_RTOL,
                probes: int = TANGENT_PROBES) -> ReducedJoint:
    """Train the reduced active muscle on a joint over the activation and angle range.

    1. The full reference's equilibria (:func:`joint_equilibria`; ``bc`` holds the origin and
       the joint's nodes).
    2. The basis: each equilibrium less its lift, spanned exactly, then the ``modes``
       (n_dofs, k; of K with both attachments held) mass-PCA'd, to ``size`` columns.
    3. The cubature on the augmented basis [U | V], fitted at the equilibria and halfway
       between neighbours (:func:`~modal.nonlinear.cubature.training_forces`).

    Raises in one line where the reference does not reach a training state, and for the
    incompatible brick (its bubbles are not lifted).
    """
    if has_bubbles(material):
        raise fem.VoxmodalError("train_joint: the incompatible brick's bubbles are not lifted "
                                "yet: use 'q1' or 'q1-sri'")
    chi = np.asarray(potential, float)
    others = np.setdiff1d(np.flatnonzero(bc.fixed.any(axis=1)), joint.nodes)
    if chi.shape != (mesh.n_nodes,) or not np.isfinite(chi).all() or not (
            np.allclose(chi[joint.nodes], 1.0) and np.allclose(chi[others], 0.0)):
        raise fem.VoxmodalError(f"train_joint: the potential must be {mesh.n_nodes} finite "
                                "values, 1 on the joint's nodes and 0 on the other held ones "
                                "(the lift must meet both attachments)")
    if modes.ndim != 2 or modes.shape[0] != mesh.n_dofs:
        raise fem.VoxmodalError(f"train_joint: modes of shape {modes.shape}: need "
                                f"({mesh.n_dofs}, k)")
    seconds = {}
    t0 = time.perf_counter()
    states = joint_equilibria(mesh, material, bc, muscle, joint, activations, angles_deg)
    seconds["reference"] = time.perf_counter() - t0
    V = lift_fields(mesh, joint, potential)
    lifts = [V @ (rotation(joint.axis, d) - np.eye(3)).ravel() for _, d, _ in states]
    beyond = np.column_stack([u.ravel() - lift for (_, _, u), lift in zip(states, lifts)])
    m = fem.lumped_mass_vector(mesh, material)
    candidates = np.column_stack([beyond, modes])
    candidates[bc.fixed_dofs] = 0.0
    moved = [i for i in range(beyond.shape[1]) if np.abs(beyond[:, i]).max() > 0]
    U = candidates @ exact_pca(candidates, m, moved, size)
    full = np.column_stack([U, V])
    turns = np.array([(rotation(joint.axis, d) - np.eye(3)).ravel() for _, d, _ in states]).T
    q = np.vstack([U.T @ (m[:, None] * beyond), turns])
    q = np.column_stack([q, 0.5 * (q[:, 1:] + q[:, :-1])])
    t0 = time.perf_counter()
    nq = points_per_brick(material)
    top = muscle.with_activation(max(activations))
    pick = candidate_points(mesh.n_elements * nq, 2 * (1 + probes) * full.shape[1] * q.shape[1])
    G, b = training_forces(mesh, material, top, full, None, q, pick, probes)
    chosen, weights, error = nnls_cubature(G, b, rtol)
    seconds["cubature"] = time.perf_counter() - t0
    model = ReducedActive.from_cubature(mesh, material, top, full, pick[chosen], weights,
                                        fit_error=error, seconds=seconds)
    return ReducedJoint(model, joint)

