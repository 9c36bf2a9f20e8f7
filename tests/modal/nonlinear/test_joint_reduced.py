"""The reduced active muscle on a turning joint: the lift meets both attachments, the reduced
equations on every Gauss point reproduce a spanned equilibrium and its moment exactly, and
the trained model predicts untrained angles and activations."""

import numpy as np
import pytest

from voxmodal import fem, modal
from voxmodal.fem.fibres import harmonic_fibres
from voxmodal.fem.hyperelastic import internal_force
from voxmodal.fem.joint import elbow_joint, rotation
from voxmodal.fem.muscle import ActiveMuscle
from voxmodal.modal.nonlinear.cubature import ReducedActive, brick_points
from voxmodal.modal.nonlinear.joint import (
    ReducedJoint,
    joint_equilibria,
    lift_fields,
    train_joint,
)

MAT = fem.Material(E=1e5, nu=0.45, rho=1060.0, element="q1")


@pytest.fixture(scope="module")
def bar():
    mesh = fem.VoxelMesh.from_mask(np.ones((8, 2, 2), bool), 0.005)
    origin, insertion = (np.flatnonzero(np.isclose(mesh.nodes[:, 0], x)) for x in (0, 0.04))
    fibres = harmonic_fibres(mesh, origin, insertion)
    joint = elbow_joint(mesh, origin, insertion, 0.02, 0.03)
    bc = fem.BoundaryConditions.empty(mesh).fix(origin).fix(insertion)
    return mesh, origin, fibres, joint, bc, ActiveMuscle(fibres.directions)


def test_the_lift_turns_the_insertion_and_leaves_the_origin(bar):
    mesh, origin, fibres, joint, _, _ = bar
    lift = (lift_fields(mesh, joint, fibres.potential) @ (rotation(joint.axis, 0.4)
                                                          - np.eye(3)).ravel()).reshape(-1, 3)
    assert np.allclose(lift[joint.nodes], joint.displacement(mesh, 0.4), atol=1e-15)
    assert np.abs(lift[origin]).max() < 1e-15


def test_a_spanned_equilibrium_and_its_moment_come_back_exactly(bar):
    """Every Gauss point at its own weight and a basis holding the full equilibrium less its
    lift: the reduced equilibrium is the full one, and its moment the full model's."""
    mesh, _, fibres, joint, bc, muscle = bar
    [_, (a, delta, u)] = joint_equilibria(mesh, MAT, bc, muscle, joint, [0.6], [80])[:2]
    V = lift_fields(mesh, joint, fibres.potential)
    beyond = u.ravel() - V @ (rotation(joint.axis, delta) - np.eye(3)).ravel()
    m = fem.lumped_mass_vector(mesh, MAT)
    K, M = fem.assemble(mesh, MAT)
    modes = modal.eigenmodes(K, M, 4, fixed_dofs=bc.fixed_dofs).vectors
    U = np.column_stack([beyond / np.sqrt(beyond @ (m * beyond)), modes])
    every = brick_points(np.arange(mesh.n_elements))
    model = ReducedActive.from_cubature(mesh, MAT, muscle.with_activation(1.0),
                                        np.column_stack([U, V]), every, np.ones(len(every)))
    reduced = ReducedJoint(model, joint)
    q = reduced.solve(a, delta).q
    at = reduced.with_activation(a).with_turn(delta)
    assert np.abs(at.displacement(q) - u).max() < 1e-8 * np.abs(u).max()
    full = joint.moment(mesh, u, internal_force(mesh, MAT, u, muscle.with_activation(a)))
    assert at.moment(q) == pytest.approx(full, rel=1e-6)


def test_the_trained_model_predicts_untrained_angles_and_activations(bar):
    mesh, _, fibres, joint, bc, muscle = bar
    K, M = fem.assemble(mesh, MAT)
    modes = modal.eigenmodes(K, M, 8, fixed_dofs=bc.fixed_dofs).vectors
    rest = np.degrees(joint.rest_angle)
    reduced = train_joint(mesh, MAT, bc, muscle, joint, fibres.potential, modes,
                          activations=(0.3, 1.0), angles_deg=(rest - 30, rest + 30), size=16)
    for a, delta, u in joint_equilibria(mesh, MAT, bc, muscle, joint, [0.7],
                                        [rest - 15, rest + 20])[1:]:
        at = reduced.with_activation(a).with_turn(delta)
        q = reduced.solve(a, delta).q
        assert np.linalg.norm(at.displacement(q) - u) < 0.02 * np.linalg.norm(u)   # 0.6%
        full = joint.moment(mesh, u, internal_force(mesh, MAT, u, muscle.with_activation(a)))
        assert at.moment(q) == pytest.approx(full, rel=5e-3)                     # 5e-5


def test_the_incompatible_brick_is_refused(bar):
    mesh, _, fibres, joint, bc, muscle = bar
    with pytest.raises(fem.VoxmodalError, match="incompatible brick's bubbles"):
        train_joint(mesh, fem.Material(element="q1-incompatible"), bc, muscle, joint,
                    fibres.potential, np.zeros((mesh.n_dofs, 1)))


def test_a_potential_that_misses_an_attachment_is_refused(bar):
    mesh, origin, fibres, joint, bc, muscle = bar
    for wrong in (1.0 - fibres.potential, fibres.potential[:-1]):
        with pytest.raises(fem.VoxmodalError, match="1 on the joint's nodes and 0 on the other"):
            train_joint(mesh, MAT, bc, muscle, joint, wrong, np.zeros((mesh.n_dofs, 1)))
