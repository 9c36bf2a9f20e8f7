
import numpy as np
import pytest
import scipy.linalg as la
from beams import beam, dense_reference, free_system  # noqa: F401

from voxmodal import modal
from voxmodal.fem import Material, VoxelMesh, VoxmodalError, assemble
from voxmodal.modal.eigen import BlockLanczos


@pytest.mark.parametrize("block", [2, 5])
def test_block_lanczos_matches_dense_eigh(medium_beam, block):
    _, K, M, fixed = medium_beam
    ref = dense_reference(K, M, fixed)
    basis = modal.eigenmodes(K, M, 20, fixed_dofs=fixed, method=BlockLanczos(block=block))
    np.testing.assert_allclose(basis.eigenvalues, ref[:20], rtol=1e-10)
    gram = basis.vectors.T @ (M @ basis.vectors)
    assert np.abs(gram - np.eye(20)).max() < 1e-10 and basis.residuals.max() < 1e-8
    meta = basis.meta
    assert meta["block"] == block and meta["n_solves"] == block * meta["iterations"]


def test_block_lanczos_free_body_and_degenerate_pairs(small_beam):
    _, K, M, _ = small_beam
    ref = dense_reference(K, M, [])
    basis = modal.eigenmodes(K, M, 12, method="block")
    assert basis.n_rigid == 6
    np.testing.assert_allclose(basis.eigenvalues[6:], ref[6:12], rtol=1e-9)
    clamped = modal.eigenmodes(K, M, 4, fixed_dofs=small_beam[3], method="block")
    assert clamped.omega[1] == pytest.approx(clamped.omega[0], rel=1e-9)  # equal bending pair


def test_lanczos_estimate_predicts_the_true_residual_of_purified_vectors(medium_beam):
    from voxmodal.modal.eigen.block import block_lanczos_modes
    from voxmodal.modal.eigen.checks import residuals

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    for tol in (1e-4, 1e-7):
        lam, X, meta = block_lanczos_modes(Kf, Mf, 10, None, 0.0, tol, block=3)
        true = residuals(Kf, Mf, lam, X, np.zeros(10, bool))
        assert meta["lanczos_estimate_max"] <= tol
        assert true.max() < 3 * tol  # the free estimate is what the expensive check sees


def test_thick_restart_converges_to_the_same_modes(medium_beam):
    from voxmodal.modal.eigen.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    ref = dense_reference(K, M, fixed)[:12]
    lam, _, meta = block_lanczos_modes(Kf, Mf, 12, None, 0.0, 1e-10, block=3, max_dim=24)
    assert meta["restarts"] > 0 and meta["basis"] <= 24
    np.testing.assert_allclose(lam, ref, rtol=1e-9)
    with pytest.raises(VoxmodalError, match="converged after 1 restarts"):
        block_lanczos_modes(Kf, Mf, 12, None, 0.0, 1e-10, block=3, max_dim=18,
                            max_restarts=1)


def test_exact_start_converges_in_one_block_solve(medium_beam):
    from voxmodal.modal.eigen.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    free, Kf, Mf = free_system(K, M, fixed)
    _, V = la.eigh(Kf.toarray(), Mf.toarray(), subset_by_index=[0, 3])
    lam, _, meta = block_lanczos_modes(Kf, Mf, 4, V, 0.0, 1e-10, block=4)
    assert meta["iterations"] == 1 and meta["n_solves"] == 4


def test_block_lanczos_survives_an_invariant_krylov_space(medium_beam):
    # starting from 4 exact modes, S·X stays in span(X): the block vanishes and is refilled
    from voxmodal.modal.eigen.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    ref, V = la.eigh(Kf.toarray(), Mf.toarray(), subset_by_index=[0, 5])
    lam, _, _ = block_lanczos_modes(Kf, Mf, 6, V[:, :4], 0.0, 1e-10, block=4)
    np.testing.assert_allclose(lam, ref, rtol=1e-10)


def test_block_lanczos_on_a_tiny_problem():
    # 36 DOF, 10 modes: blocks shrink to 8 and the basis restarts within the whole space
    mesh = VoxelMesh.from_mask(np.ones((2, 1, 1), bool), spacing=1e-2)
    K, M = assemble(mesh, Material(E=1e6, nu=0.3, rho=1000.0))
    basis = modal.eigenmodes(K, M, 10, method="block")
    assert basis.meta["block"] == 8
    np.testing.assert_allclose(basis.eigenvalues[6:], dense_reference(K, M, [])[6:10],
                               rtol=1e-9)


def test_block_lanczos_refuses_what_it_cannot_do(medium_beam, monkeypatch):
    import scipy.sparse as sp

    import voxmodal.modal.eigen.block as block_module
    from voxmodal.modal.eigen.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    consistent = Mf + sp.eye(Mf.shape[0], k=3) * 1e-3 * Mf.diagonal().mean()
    with pytest.raises(VoxmodalError, match="diagonal"):
        block_lanczos_modes(Kf, consistent + consistent.T, 4, None, 0.0, 1e-10)
    monkeypatch.setattr(block_module, "MEMORY_LIMIT_GB", 1e-6)
    with pytest.raises(VoxmodalError, match="needs a basis"):
        block_lanczos_modes(Kf, Mf, 4, None, 0.0, 1e-10)
