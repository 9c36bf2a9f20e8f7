"""Heavier checks on the phantom itself (`make test-slow`)."""

import numpy as np
import pytest

import fem
import modal


@pytest.mark.slow
def test_phantom_2x_modes_agree_between_slepc_and_scipy(phantom_hierarchy):
    mesh = phantom_hierarchy[2]
    K, M = fem.assemble(mesh, fem.Material())
    bc = fem.BoundaryConditions.empty(mesh).fix(phantom_hierarchy.region_nodes("origin", 2))
    slepc = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    scipy = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs, backend="scipy")
    np.testing.assert_allclose(slepc.omega, scipy.omega, rtol=1e-9)
    assert slepc.residuals.max() < 1e-8 and slepc.n_rigid == 0


@pytest.mark.slow
def test_phantom_static_mapping_error_falls_with_the_coarse_level(phantom_hierarchy):
    h, mat = phantom_hierarchy, fem.Material()

    def solve(size):
        fixed, loaded = h.region_nodes("origin", size), h.region_nodes("insertion", size)
        bc = fem.attachment_conditions(h[size], fixed, loaded, 1e-3)
        return fem.solve_static(h[size], mat, bc).displacement

    fine = solve(2)
    errors = []
    for coarse in (8, 4):
        P, _ = fem.prolongation_matrix(h, coarse, 2)
        errors.append(np.linalg.norm(P @ solve(coarse) - fine) / np.linalg.norm(fine))
    assert errors[1] < 0.5 * errors[0]
