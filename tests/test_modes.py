import logging

import numpy as np
import pytest
import scipy.linalg as la

import modal
from fem import BoundaryConditions, Material, VoxelMesh, VoxmodalError, assemble, select_nodes
from modal.cache import checksum


def beam(n: int, length_per_width: int = 6, width: float = 0.01, rho=1000.0, E=1e6, nu=0.3):
    h = width / n
    mesh = VoxelMesh.from_mask(np.ones((length_per_width * n, n, n), bool), spacing=h)
    K, M = assemble(mesh, Material(E=E, nu=nu, rho=rho))
    clamp = BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
    return mesh, K, M, clamp.fixed_dofs


def dense_reference(K, M, fixed_dofs):
    free = np.setdiff1d(np.arange(K.shape[0]), fixed_dofs)
    return la.eigh(K[free][:, free].toarray(), M[free][:, free].toarray(), eigvals_only=True)


@pytest.fixture(scope="module")
def small_beam():
    return beam(2, length_per_width=3)


@pytest.mark.parametrize("backend", ["slepc", "scipy"])
def test_eigenvalues_match_dense_eigh(small_beam, backend):
    _, K, M, fixed = small_beam
    ref = dense_reference(K, M, fixed)
    basis = modal.eigenmodes(K, M, 8, fixed_dofs=fixed, backend=backend)
    np.testing.assert_allclose(basis.eigenvalues, ref[:8], rtol=1e-10)
    assert basis.residuals.max() < 1e-8 and basis.n_rigid == 0
    gram = basis.vectors.T @ (M @ basis.vectors)
    assert np.abs(gram - np.eye(8)).max() < 1e-10
    assert np.all(basis.vectors[fixed] == 0)


def test_free_body_has_six_rigid_modes(small_beam):
    _, K, M, _ = small_beam
    ref = dense_reference(K, M, [])
    basis = modal.eigenmodes(K, M, 12)
    assert basis.n_rigid == 6
    np.testing.assert_array_equal(basis.omega[:6], 0.0)
    np.testing.assert_allclose(basis.eigenvalues[6:], ref[6:12], rtol=1e-9)
    clamped = modal.eigenmodes(K, M, 6, fixed_dofs=small_beam[3])
    assert clamped.n_rigid == 0 and clamped.omega[0] > 0


def test_square_beam_has_degenerate_bending_pairs(small_beam):
    _, K, M, fixed = small_beam
    basis = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
    assert basis.omega[1] == pytest.approx(basis.omega[0], rel=1e-9)
    gram = basis.vectors[:, :2].T @ (M @ basis.vectors[:, :2])
    np.testing.assert_allclose(gram, np.eye(2), atol=1e-10)


def test_cantilever_frequency_converges_to_beam_theory():
    E, rho, width, ratio = 1e6, 1000.0, 0.01, 10
    length = ratio * width
    inertia, area = width**4 / 12, width**2
    euler_bernoulli = 1.875104**2 * np.sqrt(E * inertia / (rho * area * length**4))
    ns = np.array([1, 2, 4])
    omegas = []
    for n in ns:
        _, K, M, fixed = beam(n, ratio, width, rho, E, nu=0.0)
        omegas.append(modal.eigenmodes(K, M, 1, fixed_dofs=fixed).omega[0])
    omegas = np.array(omegas)
    assert np.all(np.diff(omegas) < 0)  # too stiff on coarse meshes, relaxing with refinement
    order = np.log2((omegas[0] - omegas[1]) / (omegas[1] - omegas[2]))
    limit = omegas[2] - (omegas[1] - omegas[2]) / (2**order - 1)
    slope = np.polyfit(np.log(1.0 / ns), np.log(omegas - limit), 1)[0]
    assert 1.6 < order < 2.4 and 1.6 < slope < 2.4
    # shear and rotary inertia (Timoshenko) lower the Euler-Bernoulli value by ~1% at L/b = 10
    assert 0.97 * euler_bernoulli < limit < euler_bernoulli


def test_band_request_returns_every_mode_below(small_beam):
    _, K, M, fixed = small_beam
    ref = dense_reference(K, M, fixed)
    f_max = 0.5 * (np.sqrt(ref[14]) + np.sqrt(ref[15])) / (2 * np.pi)
    basis = modal.eigenmodes(K, M, max_freq_hz=f_max, fixed_dofs=fixed)
    assert basis.n_modes == 15
    np.testing.assert_allclose(basis.eigenvalues, ref[:15], rtol=1e-10)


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
    from modal.lobpcg import lobpcg_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = _free_system(K, M, fixed)
    with pytest.raises(VoxmodalError, match=r"LOBPCG: \d+ of 10 modes converged in 3 "):
        lobpcg_modes(Kf, Mf, 10, None, lambda R: R / Kf.diagonal()[:, None], 1e-10, max_it=3)


def test_runtime_options_reach_slepc(small_beam):
    _, K, M, fixed = small_beam
    basis = modal.eigenmodes(K, M, 3, fixed_dofs=fixed, options={"eps_ncv": 17})
    assert basis.meta["ncv"] == 17


def test_non_convergence_names_the_count(small_beam):
    _, K, M, fixed = small_beam
    with pytest.raises(VoxmodalError, match=r"SLEPc converged \d+ of 30 requested modes"):
        modal.eigenmodes(K, M, 30, fixed_dofs=fixed, options={"eps_max_it": 1, "eps_ncv": 31})


def test_missing_slepc_is_a_clear_error(small_beam, monkeypatch):
    from petsc4py import PETSc

    monkeypatch.setattr(modal.eigen, "petsc_modules", lambda: (PETSc, None))
    _, K, M, fixed = small_beam
    with pytest.raises(VoxmodalError, match="slepc4py is not installed"):
        modal.eigenmodes(K, M, 2, fixed_dofs=fixed)


def test_cache_hit_is_identical_and_tampering_is_caught(small_beam, tmp_path, caplog):
    _, K, M, fixed = small_beam
    first = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, cache_dir=tmp_path)
    again = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, cache_dir=tmp_path)
    assert (first.meta["cache"], again.meta["cache"]) == ("miss", "hit")
    assert np.array_equal(first.vectors, again.vectors)
    assert np.array_equal(first.omega, again.omega)
    # other inputs, other key
    other = modal.eigenmodes(K * 2.0, M, 4, fixed_dofs=fixed, cache_dir=tmp_path)
    assert other.meta["cache"] == "miss"
    np.testing.assert_allclose(other.omega, np.sqrt(2) * first.omega, rtol=1e-9)
    # tamper with the stored vectors: the checksum no longer matches
    (path,) = [p for p in tmp_path.glob("modes-*.npz") if _stored_checksum(p) == checksum(first)]
    with np.load(path) as data:
        arrays = dict(data)
    arrays["vectors"] = arrays["vectors"] + 1e-3
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    with caplog.at_level(logging.WARNING):
        fresh = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, cache_dir=tmp_path)
    assert fresh.meta["cache"] == "miss" and "checksum" in caplog.text
    np.testing.assert_allclose(fresh.omega, first.omega, rtol=1e-12)
    path.write_bytes(b"not a zip file")
    assert modal.eigenmodes(K, M, 4, fixed_dofs=fixed, cache_dir=tmp_path).meta["cache"] == "miss"


def _stored_checksum(path):
    with np.load(path) as data:
        return str(data["checksum"])


@pytest.fixture(scope="module")
def medium_beam():
    return beam(3, length_per_width=5)


def _free_system(K, M, fixed):
    from fem import submatrix

    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    return free, submatrix(K, free), submatrix(M, free)


@pytest.mark.parametrize("block", [2, 5])
def test_block_lanczos_matches_dense_eigh(medium_beam, block, monkeypatch):
    import modal.block

    monkeypatch.setattr(modal.block, "BLOCK", block)
    _, K, M, fixed = medium_beam
    ref = dense_reference(K, M, fixed)
    basis = modal.eigenmodes(K, M, 20, fixed_dofs=fixed, method="block")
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
    from modal.block import block_lanczos_modes
    from modal.checks import residuals

    _, K, M, fixed = medium_beam
    _, Kf, Mf = _free_system(K, M, fixed)
    for tol in (1e-4, 1e-7):
        lam, X, meta = block_lanczos_modes(Kf, Mf, 10, None, 0.0, tol, block=3)
        true = residuals(Kf, Mf, lam, X, np.zeros(10, bool))
        assert meta["lanczos_estimate_max"] <= tol
        assert true.max() < 3 * tol  # the free estimate is what the expensive check sees


def test_thick_restart_converges_to_the_same_modes(medium_beam):
    from modal.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = _free_system(K, M, fixed)
    ref = dense_reference(K, M, fixed)[:12]
    lam, _, meta = block_lanczos_modes(Kf, Mf, 12, None, 0.0, 1e-10, block=3, max_dim=24)
    assert meta["restarts"] > 0 and meta["basis"] <= 24
    np.testing.assert_allclose(lam, ref, rtol=1e-9)
    with pytest.raises(VoxmodalError, match="converged after 1 restarts"):
        block_lanczos_modes(Kf, Mf, 12, None, 0.0, 1e-10, block=3, max_dim=18,
                            max_restarts=1)


def test_exact_start_converges_in_one_block_solve(medium_beam):
    from modal.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    free, Kf, Mf = _free_system(K, M, fixed)
    _, V = la.eigh(Kf.toarray(), Mf.toarray(), subset_by_index=[0, 3])
    lam, _, meta = block_lanczos_modes(Kf, Mf, 4, V, 0.0, 1e-10, block=4)
    assert meta["iterations"] == 1 and meta["n_solves"] == 4


def test_block_lanczos_survives_an_invariant_krylov_space(medium_beam):
    # starting from 4 exact modes, S·X stays in span(X): the block vanishes and is refilled
    from modal.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = _free_system(K, M, fixed)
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

    import modal.block
    from modal.block import block_lanczos_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = _free_system(K, M, fixed)
    consistent = Mf + sp.eye(Mf.shape[0], k=3) * 1e-3 * Mf.diagonal().mean()
    with pytest.raises(VoxmodalError, match="diagonal"):
        block_lanczos_modes(Kf, consistent + consistent.T, 4, None, 0.0, 1e-10)
    monkeypatch.setattr(modal.block, "MEMORY_LIMIT_GB", 1e-6)
    with pytest.raises(VoxmodalError, match="needs a basis"):
        block_lanczos_modes(Kf, Mf, 4, None, 0.0, 1e-10)


def test_residual_floor_accepts_only_roundoff_level_excess(small_beam):
    from modal.checks import roundoff_floor, verify

    _, K, M, fixed = small_beam
    basis = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    Kf, Mf, X = K[free][:, free], M[free][:, free], basis.vectors[free]
    floor = roundoff_floor(Kf, Mf, basis.eigenvalues, X, np.zeros(4, bool))
    assert np.all(floor < 1e-9)  # a small mesh: the floor lies far below the tolerance
    bad = X.copy()
    bad[:, 0] += 1e-6 * np.random.default_rng(0).standard_normal(len(free))
    with pytest.raises(VoxmodalError, match=r"fail the residual check.*modes \[0\]"):
        verify(Kf, Mf, basis.eigenvalues, bad, 1e-8, ortho_tol=1.0)


def test_sliver_and_near_incompressible_modes_are_checked():
    # a one-voxel-thick plate: every pair still passes the residual check
    mesh = VoxelMesh.from_mask(np.ones((8, 6, 1), bool), spacing=1e-3)
    with pytest.warns(UserWarning, match="lock"):
        mat = Material(E=1e5, nu=0.499, rho=1000.0)
    K, M = assemble(mesh, mat)
    fixed = BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
    basis = modal.eigenmodes(K, M, 6, fixed_dofs=fixed.fixed_dofs)
    ref = dense_reference(K, M, fixed.fixed_dofs)
    np.testing.assert_allclose(basis.eigenvalues, ref[:6], rtol=1e-9)


def test_shift_invert_with_gamg_inner_solves_agrees(small_beam):
    mesh, K, M, fixed = small_beam
    ks = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
    it = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method="sinvert-gamg",
                          coordinates=mesh.nodes)
    assert it.meta["pc_type"] == "gamg" and it.meta["factor"] == "none"
    np.testing.assert_allclose(it.omega, ks.omega, rtol=1e-9)


def test_inexact_inner_solves_are_caught_by_the_residual_check(small_beam):
    mesh, K, M, fixed = small_beam
    with pytest.raises(VoxmodalError, match="fail the residual check"):
        modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method="sinvert-gamg",
                         coordinates=mesh.nodes, options={"st_ksp_rtol": "1e-3"})


def test_abs_product_equals_the_formed_absolute_matrix():
    import scipy.sparse as sp

    from modal.checks import abs_product

    A = sp.random(300, 300, 0.05, format="csr", random_state=2)
    A.data -= 0.5
    X = np.random.default_rng(1).standard_normal((300, 4))
    np.testing.assert_allclose(abs_product(A, X), abs(A) @ np.abs(X), rtol=1e-14)
    np.testing.assert_allclose(abs_product(A, X[:, 0]), abs(A) @ np.abs(X[:, 0]), rtol=1e-14)
