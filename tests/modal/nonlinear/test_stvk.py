"""Reduced StVK: the polynomial force, tangent and energy equal the full bricks' on u = U q, for
any basis, at any amplitude, with per-voxel material (the paper's brick); with incompatible
modes the tangent at rest is that element's reduced K and the force agrees to second order."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.hyperelastic import internal_force, tangent
from voxmodal.fem.nonlinear_dynamics import strain_energy
from voxmodal.modal.nonlinear import ReducedStVK


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(3)
    mesh = fem.VoxelMesh.from_mask(rng.random((4, 3, 2)) > 0.3, 0.01)
    mat = fem.Material(E=rng.uniform(1e3, 5e3, mesh.n_elements),
                       nu=rng.uniform(0.2, 0.45, mesh.n_elements), element="q1")
    U = rng.standard_normal((mesh.n_dofs, 6))
    # a small chunk: several chunks of bricks, one partial, must add up
    return mesh, mat, U, ReducedStVK.from_basis(mesh, mat, U, chunk=5)


@pytest.mark.parametrize("amplitude", [1e-6, 1e-3, 0.05])
def test_force_and_tangent_equal_the_full_bricks(case, amplitude):
    mesh, mat, U, model = case
    q = amplitude * np.random.default_rng(4).standard_normal(U.shape[1])
    u = (U @ q).reshape(-1, 3)
    full_f = U.T @ internal_force(mesh, mat, u).ravel()
    full_K = U.T @ tangent(mesh, mat, u) @ U
    assert np.abs(model.force(q) - full_f).max() < 1e-11 * np.abs(full_f).max()
    assert np.abs(model.tangent(q) - full_K).max() < 1e-11 * np.abs(full_K).max()


def test_energy_is_the_full_energy_and_the_force_its_gradient(case):
    mesh, mat, U, model = case
    rng = np.random.default_rng(5)
    q = 0.03 * rng.standard_normal(U.shape[1])
    assert model.energy(q) == pytest.approx(strain_energy(mesh, mat, U @ q), rel=1e-11)
    d, eps = rng.standard_normal(U.shape[1]), 1e-6
    fd = (model.energy(q + eps * d) - model.energy(q - eps * d)) / (2 * eps)
    assert fd == pytest.approx(model.force(q) @ d, rel=1e-7)


def test_at_rest_the_tangent_is_the_reduced_linear_stiffness(case):
    mesh, mat, U, model = case
    K, _ = fem.assemble(mesh, mat)
    assert np.abs(model.tangent(np.zeros(U.shape[1])) - U.T @ K @ U).max() < (
        1e-12 * np.abs(model.stiffness).max())
    assert np.array_equal(model.force(np.zeros(U.shape[1])), np.zeros(U.shape[1]))


def test_the_single_precision_tables_change_force_and_tangent_only_at_float32_resolution(case):
    mesh, mat, U, model = case
    q = 0.05 * np.random.default_rng(6).standard_normal(U.shape[1])
    single = model.single()
    assert single.quartic.dtype == np.float32 and model.quartic.dtype == np.float64
    assert single.cubic.dtype == np.float32
    f, f32 = model.force(q), single.force(q)
    assert 0 < np.abs(f32 - f).max() < 1e-5 * np.abs(f).max()
    T, T32 = model.tangent(q), single.tangent(q)
    assert 0 < np.abs(T32 - T).max() < 1e-5 * np.abs(T).max()


def test_with_bubbles_the_tangent_at_rest_is_that_elements_reduced_stiffness():
    rng = np.random.default_rng(7)
    mesh = fem.VoxelMesh.from_mask(rng.random((4, 3, 2)) > 0.3, 0.01)
    mat = fem.Material(E=rng.uniform(1e3, 5e3, mesh.n_elements),
                       nu=rng.choice([0.3, 0.45], mesh.n_elements), element="q1-incompatible")
    U = rng.standard_normal((mesh.n_dofs, 4))
    model = ReducedStVK.from_basis(mesh, mat, U, chunk=5)
    K, _ = fem.assemble(mesh, mat)
    assert np.abs(model.stiffness - U.T @ K @ U).max() < 1e-12 * np.abs(model.stiffness).max()
    # the full brick's bubbles solve the nonlinear brick, the model's higher terms are q1's:
    # the forces differ only from second order on, so the gap shrinks as the amplitude²
    q = 1e-5 * rng.standard_normal(U.shape[1])
    gaps = [np.linalg.norm(model.force(t * q) - U.T @ internal_force(
        mesh, mat, (U @ (t * q)).reshape(-1, 3)).ravel()) for t in (1.0, 0.5)]
    assert 3.5 < gaps[0] / gaps[1] < 8.5
