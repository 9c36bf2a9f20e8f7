"""The joint: a segment turning the insertion about an axis, in the static and the dynamic
nonlinear reference — rigid turns, the moment by virtual work, the supports' work."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.assemble import lumped_mass_vector
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear
from voxmodal.fem.joint import Joint, elbow_joint, rotation
from voxmodal.fem.muscle import ActiveMuscle
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear, strain_energy

MAT = fem.Material(E=1e4, nu=0.45, rho=1000.0, element="q1")


def block():
    mesh = fem.VoxelMesh.from_mask(np.ones((4, 2, 2), bool), 0.01)
    base, tip = (np.flatnonzero(np.isclose(mesh.nodes[:, 0], x)) for x in (0.0, 0.04))
    return mesh, base, tip


def test_rotation_is_orthonormal_and_turns_right_handed():
    R = rotation((0.3, -0.2, 0.9), 2.1)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-14) and np.isclose(np.linalg.det(R), 1)
    assert np.allclose(rotation((0, 0, 1), np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)


def test_both_ends_turned_alike_carry_the_body_rigidly():
    """Objectivity with held DOFs that move: turning both ends by 1.2 rad about an oblique
    axis leaves the body unstrained, the equilibrium is the rigid turn itself."""
    mesh, base, tip = block()
    ends = np.union1d(base, tip)
    joint = Joint(np.array([0.01, -0.02, 0.0]), np.array([0.3, 0.2, 1.0]), ends, 1.0)
    bc = fem.BoundaryConditions.empty(mesh).fix(ends)
    res = solve_nonlinear(mesh, MAT, bc, model="neo-hookean", steps=4,
                          prescribed=joint.prescribed(mesh, bc, 1.2))
    rigid = (mesh.nodes - joint.centre) @ (rotation(joint.axis, 1.2) - np.eye(3)).T
    assert np.abs(res.displacement - rigid).max() < 1e-9 * np.abs(rigid).max()


def test_the_moment_is_minus_the_energy_rate():
    """Virtual work: at equilibrium the moment on the segment is −dW/dδ (central difference
    of the strain energy of two neighbouring equilibria)."""
    mesh, base, tip = block()
    joint = Joint(np.zeros(3), np.array([0.0, 0.0, 1.0]), tip, 0.0)
    bc = fem.BoundaryConditions.empty(mesh).fix(base).fix(tip)

    def solved(delta):
        u = solve_nonlinear(mesh, MAT, bc, model="neo-hookean", steps=4,
                            prescribed=joint.prescribed(mesh, bc, delta)).displacement
        return u, strain_energy(mesh, MAT, u, "neo-hookean")

    u, _ = solved(0.3)
    moment = joint.moment(mesh, u, internal_force(mesh, MAT, u, "neo-hookean"))
    h = 1e-4
    rate = (solved(0.3 + h)[1] - solved(0.3 - h)[1]) / (2 * h)
    assert moment < 0                               # the bent block resists
    assert abs(moment + rate) < 1e-6 * abs(rate)


def test_held_values_are_applied_as_the_linear_solve_applies_them():
    """``bc.values`` reach the nonlinear reference (they were ignored): a tiny prescribed
    pull gives the linear solution."""
    mesh, base, tip = block()
    bc = fem.BoundaryConditions.empty(mesh).fix(base).fix(tip, values=np.tile(
        [1e-8, 2e-9, 0.0], (len(tip), 1)))
    linear = fem.solve_static(mesh, MAT, bc).displacement
    u = solve_nonlinear(mesh, MAT, bc, model="neo-hookean", steps=1).displacement
    assert np.abs(u - linear).max() < 1e-6 * np.abs(linear).max()


def test_elbow_joint_places_the_axis_at_the_stated_distances():
    mesh, base, tip = block()
    joint = elbow_joint(mesh, base, tip, 0.025, 0.035)
    o, i = mesh.nodes[base].mean(axis=0), mesh.nodes[tip].mean(axis=0)
    assert np.isclose(np.linalg.norm(o - joint.centre), 0.025, rtol=1e-12)
    assert np.isclose(np.linalg.norm(i - joint.centre), 0.035, rtol=1e-12)
    law_of_cosines = np.arccos((0.025**2 + 0.035**2 - 0.04**2) / (2 * 0.025 * 0.035))
    assert np.isclose(joint.rest_angle, law_of_cosines, rtol=1e-12)
    # a positive turn opens the joint: the attachments move apart
    moved = i + joint.displacement(mesh, 0.1).mean(axis=0)
    assert np.linalg.norm(moved - o) > 0.04
    with pytest.raises(fem.VoxmodalError, match="no triangle"):
        elbow_joint(mesh, base, tip, 0.01, 0.02)


def test_an_activated_muscle_pulls_the_joint_closed():
    mesh, base, tip = block()
    joint = elbow_joint(mesh, base, tip, 0.025, 0.035)
    bc = fem.BoundaryConditions.empty(mesh).fix(base).fix(tip)
    muscle = ActiveMuscle(np.tile([1.0, 0.0, 0.0], (mesh.n_elements, 1)), activation=0.5)
    u = solve_nonlinear(mesh, MAT, bc, model=muscle, steps=2).displacement
    moment = joint.moment(mesh, u, internal_force(mesh, MAT, u, muscle))
    # isometric: the fibres carry a σ_max over the section, pulling along the block's axis
    arm = np.cross(joint.axis, mesh.nodes[tip].mean(axis=0) - joint.centre)
    pull = 0.5 * muscle.sigma_max * 0.02 * 0.02
    assert np.isclose(moment, -pull * arm[0], rtol=1e-6)


def test_the_supports_work_is_the_energy_gained():
    """Undamped dynamics with the tip turned smoothly by 0.4 rad: the work the turning
    supports do, Σ ½(gₖ + gₖ₊₁)·Δu (g their force: internal force and the held nodes'
    inertia), equals the kinetic and strain energy gained, to O(Δt²)."""
    mesh, base, tip = block()
    joint = Joint(np.zeros(3), np.array([0.0, 0.0, 1.0]), tip, 0.0)
    bc = fem.BoundaryConditions.empty(mesh).fix(base).fix(tip)
    T = 0.2
    turn = lambda t: 0.4 * (min(t, T) / T - np.sin(2 * np.pi * min(t, T) / T) / (2 * np.pi))  # noqa: E731

    def drift(dt):
        n = int(round(1.5 * T / dt))
        res = integrate_nonlinear(mesh, MAT, bc, lambda t: 0.0, dt, n, model="neo-hookean",
                                  prescribed=joint.prescribed(mesh, bc, turn))
        m = lumped_mass_vector(mesh, MAT)
        held = bc.fixed_dofs
        v = res.velocity.reshape(n + 1, -1)
        a = np.zeros_like(v)
        for k in range(n):                      # Newmark's γ = ½: a from the velocities
            a[k + 1] = 2 * (v[k + 1] - v[k]) / dt - a[k]
        g = [(internal_force(mesh, MAT, u, "neo-hookean").ravel() + m * a[k])[held]
             for k, u in enumerate(res.displacement)]
        u = res.displacement.reshape(n + 1, -1)[:, held]
        work = np.concatenate([[0.0], np.cumsum([0.5 * (g[k] + g[k + 1]) @ (u[k + 1] - u[k])
                                                 for k in range(n)])])
        energy = np.array([0.5 * m @ vk**2 + strain_energy(mesh, MAT, uk, "neo-hookean")
                           for uk, vk in zip(res.displacement, v)])
        return np.abs(energy - work).max() / work.max()

    coarse, fine = drift(4e-3), drift(2e-3)
    assert fine < 2e-4                          # 9e-5 measured
    assert coarse / fine > 3.0                  # second order


def test_a_motion_that_does_not_start_at_rest_is_refused():
    mesh, base, tip = block()
    joint = Joint(np.zeros(3), np.array([0.0, 0.0, 1.0]), tip, 0.0)
    bc = fem.BoundaryConditions.empty(mesh).fix(base).fix(tip)
    with pytest.raises(fem.VoxmodalError, match="start at rest"):
        integrate_nonlinear(mesh, MAT, bc, lambda t: 0.0, 1e-3, 2, model="neo-hookean",
                            prescribed=joint.prescribed(mesh, bc, lambda t: 0.1 + t))


def test_a_turn_that_stops_names_the_angle_it_reached(monkeypatch):
    import voxmodal.fem.joint as joint_module

    mesh, base, tip = block()
    joint = Joint(np.zeros(3), np.array([0.0, 0.0, 1.0]), tip, np.radians(100))
    bc = fem.BoundaryConditions.empty(mesh).fix(base).fix(tip)

    def half_way(*args, progress=None, **kwargs):
        progress(0.5)
        raise fem.VoxmodalError("Newton did not converge")

    monkeypatch.setattr(joint_module, "solve_nonlinear", half_way)
    muscle = ActiveMuscle(np.tile([1.0, 0.0, 0.0], (mesh.n_elements, 1)))
    with pytest.raises(joint_module.JointStopped, match=r"toward 60° stops at 80.0°") as info:
        joint_module.turn_joint(mesh, MAT, bc, muscle, joint, 0.0, [90, 60], None)
    assert info.value.angle_deg == pytest.approx(80.0)
