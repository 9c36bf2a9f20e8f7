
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


def _ritz_block(medium_beam, seed=1):
    from modal.eigen.lobpcg import _rayleigh_ritz, _residuals, _Space, _svqb

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    mass, rng = _Space(Mf), np.random.default_rng(seed)
    X, KX, lam = _rayleigh_ritz(Kf, mass, _svqb(mass, rng.standard_normal((Kf.shape[0], 6))))
    X_kept = X.copy()
    R, _, _ = _residuals(mass, X, KX, lam, 1.0, 0.0)
    return Kf, Mf, mass, rng, X_kept, lam, R


def test_projected_matrix_equals_the_explicit_one(medium_beam):
    # _projected never forms K X: XᵀKX = Λ and XᵀKB = RᵀB for blocks M-orthogonal to X; a
    # block's own BᵀKB given as ``last`` replaces its product
    from modal.eigen.lobpcg import _orthonormal_to, _projected

    Kf, Mf, mass, rng, X, lam, R = _ritz_block(medium_beam)
    W = _orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 4)), [X])
    P = _orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 3)), [X, W])
    S = np.hstack([X, W, P])
    explicit = S.T @ (Kf @ S)
    H = _projected(mass, lam, [R.T @ W, R.T @ P], [W, P], Kf)
    assert np.abs(H - explicit).max() < 1e-9 * np.abs(explicit).max()
    np.testing.assert_allclose(S.T @ (Mf @ S), np.eye(13), atol=1e-12)
    known = _projected(mass, lam, [R.T @ W, R.T @ P], [W, P], Kf, last=P.T @ (Kf @ P))
    np.testing.assert_allclose(known, H, rtol=0, atol=1e-12 * np.abs(H).max())


def test_gram_schmidt_leaves_nothing_along_the_bases_even_from_a_near_dependent_block(
        medium_beam, monkeypatch):
    """W = X C + 1e-9·noise: one pass takes all but 1e-9 of it, so the test asks for the
    second; a random W needs one. Either way W ends M-orthonormal and M-orthogonal to X."""
    import modal.eigen.lobpcg as L

    Kf, Mf, mass, rng, X, _, _ = _ritz_block(medium_beam)
    passes = []
    project_out = L._project_out

    def counted(*args):
        passes.append(1)
        return project_out(*args)

    monkeypatch.setattr(L, "_project_out", counted)
    for noise in (1.0, 1e-9):
        passes.clear()
        W = X @ rng.standard_normal((6, 4)) + noise * rng.standard_normal((len(X), 4))
        W = L._orthonormal_to(mass, W, [X])
        assert len(passes) == (1 if noise == 1.0 else 2)
        assert np.abs(X.T @ (Mf @ W)).max() < 1e-12
        np.testing.assert_allclose(W.T @ (Mf @ W), np.eye(W.shape[1]), atol=1e-12)


def test_search_directions_are_orthogonal_to_the_new_ritz_vectors_with_known_projection(
        medium_beam):
    """One step on S = [X, W, P]: X' = S Y are the Ritz vectors of span S (X'ᵀKX' = Λ'),
    P' = S C is M-orthogonal to X' with no Gram–Schmidt, and its projected K — carried as
    (C, H) — equals the product P'ᵀKP' formed explicitly, also after dropping a column."""
    from modal.eigen.lobpcg import _orthonormal_to, _projected, _search_directions, _step

    Kf, Mf, mass, rng, X, lam, R = _ritz_block(medium_beam, seed=2)
    W = _orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 6)), [X])
    P = _orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 6)), [X, W])
    H = _projected(mass, lam, [R.T @ W, R.T @ P], [W, P], Kf)
    S = np.hstack([X, W, P])
    X2, P2, carried = _step(mass, X.copy(), [W, P], H, 6)
    ritz = np.linalg.eigvalsh(H)[:6]
    np.testing.assert_allclose(X2.T @ (Kf @ X2), np.diag(ritz), atol=1e-10 * ritz.max())
    np.testing.assert_allclose(P2, S @ carried[0], atol=1e-12 * np.abs(P2).max())
    assert np.abs(X2.T @ (Mf @ P2)).max() < 1e-12 * np.abs(P2).max()
    active = np.array([1, 1, 0, 1, 1, 1], bool)
    P3, known = _search_directions(mass, P2, active, carried)
    np.testing.assert_allclose(P3.T @ (Mf @ P3), np.eye(P3.shape[1]), atol=1e-12)
    explicit = P3.T @ (Kf @ P3)
    np.testing.assert_allclose(known, explicit, atol=1e-10 * np.abs(explicit).max())


def test_in_place_transforms_equal_the_plain_products():
    """LOBPCG's blocks are transformed in their own memory (its peak is the sum of its blocks):
    the result equals A T and A[:, keep] on a copy, and lies on A's buffer, C-contiguous, also
    when columns are dropped and the rows span several chunks."""
    from modal.eigen.lobpcg import _combine, _transform

    rng = np.random.default_rng(2)
    A = rng.standard_normal((40_000, 7))
    for T, keep in ((rng.standard_normal((7, 7)), None), (rng.standard_normal((7, 4)), None),
                    (None, np.array([1, 0, 1, 1, 0, 0, 1], bool))):
        B = A.copy()
        expected = B @ T if T is not None else B[:, keep]
        out = _transform(B, T, keep)
        np.testing.assert_allclose(out, expected, rtol=1e-13, atol=1e-13)
        assert np.shares_memory(out, B) and out.flags.c_contiguous
    view = A[:, :5]                                     # not contiguous: a plain product
    out = _transform(view, np.eye(5)[:, :3])
    assert not np.shares_memory(out, A)
    np.testing.assert_array_equal(out, A[:, :3])
    active = np.array([1, 1, 0, 1, 0, 1, 1], bool)
    from modal.eigen.lobpcg import _columns

    assert _columns(A, np.ones(7, bool)) is A     # all active, same precision: no copy
    single = _columns(A, active, np.float32)     # a float32 cycle's input, no double copy
    assert single.dtype == np.float32
    np.testing.assert_array_equal(single, A[:, active].astype(np.float32))
    Z = rng.standard_normal((12, 3))
    parts = [A, A[:, :5].copy()]
    np.testing.assert_allclose(_combine(parts, Z), np.hstack(parts) @ Z, rtol=0, atol=1e-12)


def test_gmg_lobpcg_with_assembled_products_converges_steadily():
    # with K·P carried through the updates (and the softest mode's preconditioned residual
    # dropped as "numerically zero" beside the others) this case oscillated near 1e-7 for 369
    # iterations at 4x; fresh products and scaled W columns: 43 (44 with PᵀKP from the small space)
    from fem.sparse import submatrix
    from modal.eigen import GmgLobpcg
    from modal.eigen.lobpcg import lobpcg_modes
    from modal.eigen.solvers import Problem

    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4))
    held = {s: h.region_nodes("origin", s) for s in h.sizes}
    K, M = fem.assemble(h[4], fem.Material())
    mg = fem.Multigrid.of(h, fem.Material(), held)
    Kf, Mf = submatrix(K, mg.free[0]), submatrix(M, mg.free[0])
    X0, _ = GmgLobpcg(mg).coarse_start(Problem(Kf, Mf, 0.0, 1e-10, {}, None), 20)
    lam, _, meta = lobpcg_modes(Kf, Mf, 20, X0, mg, 1e-10)   # K·X by the assembled Kf
    fixed = np.setdiff1d(np.arange(h[4].n_dofs), mg.free[0])
    ref = modal.eigenmodes(K, M, 20, fixed_dofs=fixed, method="block")
    assert meta["iterations"] < 80
    np.testing.assert_allclose(lam, ref.eigenvalues, rtol=1e-8)
