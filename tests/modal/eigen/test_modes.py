import logging

import numpy as np
import pytest
from beams import beam, dense_reference, free_system, gmg_box  # noqa: F401

from voxmodal import fem, modal
from voxmodal.fem import (
    BoundaryConditions,
    Material,
    VoxelMesh,
    VoxmodalError,
    assemble,
    select_nodes,
)
from voxmodal.fem.cache import checksum


@pytest.mark.parametrize("method", ["krylovschur", "scipy"])
def test_eigenvalues_match_dense_eigh(small_beam, method):
    _, K, M, fixed = small_beam
    ref = dense_reference(K, M, fixed)
    basis = modal.eigenmodes(K, M, 8, fixed_dofs=fixed, method=method)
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
        _, K, M, fixed = beam(n, ratio, width, rho, E, nu=0.0, element="q1")  # the paper's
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


def test_runtime_options_reach_slepc(small_beam):
    _, K, M, fixed = small_beam
    basis = modal.eigenmodes(K, M, 3, fixed_dofs=fixed, options={"eps_ncv": 17})
    assert basis.meta["ncv"] == 17


def test_non_convergence_names_the_count(small_beam):
    _, K, M, fixed = small_beam
    with pytest.raises(VoxmodalError, match=r"SLEPc \S+ converged \d+ of 30 requested modes"):
        modal.eigenmodes(K, M, 30, fixed_dofs=fixed, options={"eps_max_it": 1, "eps_ncv": 31})


def test_missing_slepc_is_a_clear_error(small_beam, monkeypatch):
    from petsc4py import PETSc

    monkeypatch.setattr(modal.eigen.slepc, "petsc_modules", lambda: (PETSc, None))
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
    (path,) = [p for p in tmp_path.glob("modes-*.npz")
               if _stored_checksum(p) == checksum(first.arrays())]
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


def test_the_cache_key_is_the_solver_s_content_not_its_address(small_beam, tmp_path):
    """A fresh solver object with the same settings hits (the next process builds a fresh
    one); other settings, another multigrid or a solver without a content digest do not."""
    from voxmodal.modal.eigen import GmgLobpcg
    from voxmodal.modal.eigen.solvers import Auto, BlockLanczos, KrylovSchur

    _, K, M, fixed = small_beam

    def cached(method, K=K, M=M, fixed=fixed):
        return modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method=method,
                                cache_dir=tmp_path).meta["cache"]

    assert [cached(KrylovSchur()), cached(KrylovSchur())] == ["miss", "hit"]
    assert [cached(BlockLanczos(8)), cached(BlockLanczos(8)), cached(BlockLanczos(4))] == \
        ["miss", "hit", "miss"]
    Kb, Mb, mg, fixed_b = gmg_box()
    assert cached(GmgLobpcg(mg), Kb, Mb, fixed_b) == "miss"
    assert cached(GmgLobpcg(gmg_box()[2]), Kb, Mb, fixed_b) == "hit"     # built again
    stiffer = gmg_box(material=Material(E=2e5))[2]    # same K given, other cycle: other key
    assert cached(GmgLobpcg(stiffer), Kb, Mb, fixed_b) == "miss"
    assert cached(Auto(beyond=lambda: GmgLobpcg(mg))).startswith("off (function has no")
    assert len(list(tmp_path.glob("modes-*.npz"))) == 5


def _stored_checksum(path):
    with np.load(path) as data:
        return str(data["__checksum__"])


def test_sliver_and_near_incompressible_modes_are_checked():
    # a one-voxel-thick plate: every pair still passes the residual check
    mesh = VoxelMesh.from_mask(np.ones((8, 6, 1), bool), spacing=1e-3)
    with pytest.warns(UserWarning, match="lock"):
        mat = Material(E=1e5, nu=0.499, rho=1000.0, element="q1")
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


@pytest.mark.slow
def test_phantom_2x_modes_agree_between_slepc_and_scipy(phantom_hierarchy):
    mesh = phantom_hierarchy[2]
    K, M = fem.assemble(mesh, fem.Material())
    bc = fem.BoundaryConditions.empty(mesh).fix(phantom_hierarchy.region_nodes("origin", 2))
    slepc = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    scipy = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs, method="scipy")
    np.testing.assert_allclose(slepc.omega, scipy.omega, rtol=1e-9)
    assert slepc.residuals.max() < 1e-8 and slepc.n_rigid == 0
    block = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs, method="block")
    np.testing.assert_allclose(block.omega, slepc.omega, rtol=1e-10)
    assert block.residuals.max() < 1e-8
