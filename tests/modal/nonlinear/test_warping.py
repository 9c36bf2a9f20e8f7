"""Modal warping: a linearized rotation becomes the exact finite rotation; small motion is
linear; a bending cantilever is bent into an arc, closer to the nonlinear reference."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.hyperelastic import solve_nonlinear
from voxmodal.modal.nonlinear import ModalWarping, rotation_basis, warp


def rotation(w):
    t = np.linalg.norm(w)
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / t
    return np.eye(3) + np.sin(t) * W + (1 - np.cos(t)) * W @ W


@pytest.mark.parametrize("angle", [1e-5, 0.3, 1.0, 2.5])
def test_a_linearized_rotation_is_warped_into_the_exact_rotation(angle):
    mesh = fem.VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
    w = angle * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    x = mesh.nodes - mesh.nodes.mean(0)
    linear = np.cross(w, x)                                  # u = ω × x: a mode of spin
    omega = rotation_basis(mesh, linear.reshape(-1, 1))[:, :, 0]
    assert np.allclose(omega, w, atol=1e-12)
    exact = x @ rotation(w).T - x
    assert np.abs(warp(linear, omega) - exact).max() < 1e-12 * np.abs(x).max()
    if angle > 0.1:
        assert np.abs(linear - exact).max() > 0.05 * np.abs(exact).max()


def test_a_bending_cantilever_is_closer_to_the_nonlinear_reference():
    mesh = fem.VoxelMesh.from_mask(np.ones((10, 1, 1), bool), 0.01)
    mat = fem.Material(E=1e5, nu=0.3, rho=1000.0)
    bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
          .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.1), total=(0, 0, -0.005)))
    K, M = fem.assemble(mesh, mat)
    from voxmodal import modal

    modes = modal.eigenmodes(K, M, 12, fixed_dofs=bc.fixed_dofs)
    q = modes.vectors.T @ bc.forces.ravel() / modes.omega**2
    linear = (modes.vectors @ q).reshape(-1, 3)
    warped = ModalWarping.of(mesh, modes.vectors).displacement(q)
    ref = solve_nonlinear(mesh, mat, bc).displacement

    def error(u):
        return np.linalg.norm(u - ref) / np.linalg.norm(ref)

    assert error(linear) > 0.1                      # a large deflection: linear is poor
    assert error(warped) < 0.6 * error(linear)    # measured: 0.044 vs 0.113 (tip at L/5)
