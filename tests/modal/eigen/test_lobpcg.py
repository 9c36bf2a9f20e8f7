
import numpy as np
import pytest
from beams import beam, dense_reference, free_system  # noqa: F401

import fem
import modal
from fem import VoxmodalError


def test_slepc_lobpcg_gamg_path_agrees(small_beam):
    mesh, K, M, fixed = small_beam
    ks = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
    lob = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method="slepc-lobpcg",
                           coordinates=mesh.nodes, tol=1e-10)
    assert lob.meta["eps_type"] == "lobpcg" and lob.meta["pc_type"] == "gamg"
    np.testing.assert_allclose(lob.omega, ks.omega, rtol=1e-8)


def test_lobpcg_gamg_matches_dense_eigh(medium_beam):
    mesh, K, M, fixed = medium_beam
    ref = dense_reference(K, M, fixed)[:10]
    lob = modal.eigenmodes(K, M, 10, fixed_dofs=fixed, method="lobpcg", coordinates=mesh.nodes)
    assert lob.meta["preconditioner"] == "gamg" and lob.meta["n_preconditioner_columns"] > 0
    np.testing.assert_allclose(lob.eigenvalues, ref, rtol=1e-9)
    gram = lob.vectors.T @ (M @ lob.vectors)
    assert np.abs(gram - np.eye(10)).max() < 1e-10 and lob.residuals.max() < 1e-8


def test_lobpcg_finds_the_rigid_modes_of_a_free_body(small_beam):
    mesh, K, M, _ = small_beam
    lob = modal.eigenmodes(K, M, 9, method="lobpcg", coordinates=mesh.nodes)
    assert lob.n_rigid == 6
    np.testing.assert_allclose(lob.eigenvalues[6:], dense_reference(K, M, [])[6:9], rtol=1e-8)


def test_lobpcg_names_how_many_modes_converged(medium_beam):
    from modal.eigen.lobpcg import lobpcg_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    with pytest.raises(VoxmodalError, match=r"LOBPCG: \d+ of 10 modes converged in 3 "):
        lobpcg_modes(Kf, Mf, 10, None, lambda R: R / Kf.diagonal()[:, None], 1e-10, max_it=3)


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
