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
    block = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs, method="block")
    np.testing.assert_allclose(block.omega, slepc.omega, rtol=1e-10)
    assert block.residuals.max() < 1e-8


@pytest.mark.slow
def test_phantom_4x_lobpcg_converges_where_slepc_lobpcg_breaks_down(phantom_hierarchy):
    mesh = phantom_hierarchy[4]
    K, M = fem.assemble(mesh, fem.Material())
    fixed = fem.BoundaryConditions.empty(mesh).fix(
        phantom_hierarchy.region_nodes("origin", 4)).fixed_dofs
    ks = modal.eigenmodes(K, M, 10, fixed_dofs=fixed)
    lob = modal.eigenmodes(K, M, 10, fixed_dofs=fixed, method="lobpcg", coordinates=mesh.nodes)
    np.testing.assert_allclose(lob.omega, ks.omega, rtol=1e-9)
    with pytest.raises(fem.VoxmodalError):  # SLEPc 3.18's EPSLOBPCG: sygvd breakdown
        modal.eigenmodes(K, M, 10, fixed_dofs=fixed, method="slepc-lobpcg",
                         coordinates=mesh.nodes, options={"eps_max_it": 300})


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
