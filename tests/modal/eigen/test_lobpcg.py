
import numpy as np
import pytest
import scipy.sparse as sp
from beams import beam, dense_reference, free_system  # noqa: F401

from voxmodal import fem, modal
from voxmodal.fem import VoxmodalError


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
    from voxmodal.modal.eigen.lobpcg import lobpcg_modes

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


def test_columns_take_the_active_ones_in_the_cycles_precision():
    from voxmodal.modal.eigen.lobpcg import _columns

    A = np.random.default_rng(2).standard_normal((40_000, 7))
    active = np.array([1, 1, 0, 1, 0, 1, 1], bool)
    assert _columns(A, np.ones(7, bool)) is A     # all active, same precision: no copy
    single = _columns(A, active, np.float32)     # a float32 cycle's input, no double copy
    assert single.dtype == np.float32
    np.testing.assert_array_equal(single, A[:, active].astype(np.float32))


def _ritz_block(medium_beam, seed=1):
    from voxmodal.modal.eigen.lobpcg import _rayleigh_ritz, _residuals
    from voxmodal.modal.eigen.subspace import MassSpace, svqb

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    mass, rng = MassSpace(Mf), np.random.default_rng(seed)
    X, KX, lam = _rayleigh_ritz(Kf, mass, svqb(mass, rng.standard_normal((Kf.shape[0], 6))))
    X_kept = X.copy()
    R, _, _ = _residuals(mass, X, KX, lam, 1.0, 0.0)
    return Kf, Mf, mass, rng, X_kept, lam, R


def test_projected_matrix_equals_the_explicit_one(medium_beam):
    # _projected never forms K X: XᵀKX = Λ and XᵀKB = RᵀB for blocks M-orthogonal to X; a
    # block's own BᵀKB given as ``last`` replaces its product
    from voxmodal.modal.eigen.lobpcg import _projected
    from voxmodal.modal.eigen.subspace import orthonormal_to

    Kf, Mf, mass, rng, X, lam, R = _ritz_block(medium_beam)
    W = orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 4)), [X])
    P = orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 3)), [X, W])
    S = np.hstack([X, W, P])
    explicit = S.T @ (Kf @ S)
    H = _projected(mass, np.diag(lam), [R.T @ W, R.T @ P], [W, P], Kf)
    assert np.abs(H - explicit).max() < 1e-9 * np.abs(explicit).max()
    np.testing.assert_allclose(S.T @ (Mf @ S), np.eye(13), atol=1e-12)
    known = _projected(mass, np.diag(lam), [R.T @ W, R.T @ P], [W, P], Kf,
                       last=P.T @ (Kf @ P))
    np.testing.assert_allclose(known, H, rtol=0, atol=1e-12 * np.abs(H).max())


def test_projected_matrix_takes_an_x_block_that_is_not_diagonal(medium_beam):
    """X M-orthonormal but not the Ritz vectors of its span (here rotated by an orthogonal
    Q, so XᵀKX is full): with that block and R = KX − MXΛ, Λ its diagonal — what LOBPCG
    has after a step, with no Rayleigh–Ritz on X — the projection is still SᵀKS."""
    from voxmodal.modal.eigen.lobpcg import _fresh_projection, _projected
    from voxmodal.modal.eigen.subspace import orthonormal_to

    Kf, Mf, mass, rng, X, lam, _ = _ritz_block(medium_beam, seed=3)
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    X = X @ Q
    kept, KX, xx, diagonal, rotated = _fresh_projection(Kf, mass, X)
    assert kept is X and not rotated
    np.testing.assert_allclose(xx, Q.T @ np.diag(lam) @ Q, atol=1e-10 * lam.max())
    assert np.abs(xx - np.diag(diagonal)).max() > 1e-3 * lam.max()   # far from diagonal
    R = KX - Mf @ X * diagonal
    W = orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 4)), [X])
    P = orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 3)), [X, W])
    S = np.hstack([X, W, P])
    explicit = S.T @ (Kf @ S)
    H = _projected(mass, xx, [R.T @ W, R.T @ P], [W, P], Kf)
    assert np.abs(H - explicit).max() < 1e-9 * np.abs(explicit).max()


def test_search_directions_are_orthogonal_to_the_new_ritz_vectors_with_known_projection(
        medium_beam):
    """One step on S = [X, W, P]: X' = S Y are the Ritz vectors of span S (X'ᵀKX' = Λ'),
    P' = S C is M-orthogonal to X' with no Gram–Schmidt, and its projected K — carried as
    (C, H) — equals the product P'ᵀKP' formed explicitly, also after dropping a column."""
    from voxmodal.modal.eigen.lobpcg import _projected, _search_directions, _step
    from voxmodal.modal.eigen.subspace import orthonormal_to

    Kf, Mf, mass, rng, X, lam, R = _ritz_block(medium_beam, seed=2)
    W = orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 6)), [X])
    P = orthonormal_to(mass, rng.standard_normal((Kf.shape[0], 6)), [X, W])
    H = _projected(mass, np.diag(lam), [R.T @ W, R.T @ P], [W, P], Kf)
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


def test_gmg_lobpcg_with_assembled_products_converges_steadily():
    # with K·P carried through the updates (and the softest mode's preconditioned residual
    # dropped as "numerically zero" beside the others) this case oscillated near 1e-7 for 369
    # iterations at 4x; fresh products and scaled W columns: 43 (44 with PᵀKP from the small space)
    from voxmodal.fem.sparse import submatrix
    from voxmodal.modal.eigen import GmgLobpcg
    from voxmodal.modal.eigen.lobpcg import lobpcg_modes
    from voxmodal.modal.eigen.solvers import Problem

    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4))
    held = {s: h.region_nodes("origin", s) for s in h.sizes}
    q1 = fem.Material(element="q1")   # the case as it was found (no guard columns here)
    K, M = fem.assemble(h[4], q1)
    mg = fem.Multigrid.of(h, q1, held)
    Kf, Mf = submatrix(K, mg.free[0]), submatrix(M, mg.free[0])
    X0, _ = GmgLobpcg(mg).coarse_start(Problem(Kf, Mf, 0.0, 1e-10, {}, None), 20)
    lam, _, meta = lobpcg_modes(Kf, Mf, 20, X0, mg, 1e-10)   # K·X by the assembled Kf
    fixed = np.setdiff1d(np.arange(h[4].n_dofs), mg.free[0])
    ref = modal.eigenmodes(K, M, 20, fixed_dofs=fixed, method="block")
    assert meta["iterations"] < 80
    np.testing.assert_allclose(lam, ref.eigenvalues, rtol=1e-8)


def test_converged_columns_are_locked_out_of_the_products(medium_beam):
    """Hard locking: a column that has converged gets no further product (the operator sees
    fewer columns than the block holds) and is returned as it was locked; the pairs still
    equal dense eigh's, M-orthonormal, every residual below the check."""
    from scipy.sparse.linalg import splu

    from voxmodal.modal.eigen.lobpcg import guard_columns, lobpcg_modes

    _, K, M, fixed = medium_beam
    _, Kf, Mf = free_system(K, M, fixed)
    seen = []

    class Counting:   # the products' operator, counting the columns it is given
        shape = Kf.shape

        def __matmul__(self, X):
            seen.append(X.shape[1])
            return Kf @ X

    factor = splu(Kf.tocsc())
    lam, X, meta = lobpcg_modes(Kf, Mf, 8, None, factor.solve, 1e-10, operator=Counting())
    assert 0 < meta["n_locked"] and min(seen) < 8 + guard_columns(8) == max(seen)
    np.testing.assert_allclose(lam, dense_reference(K, M, fixed)[:8], rtol=1e-9)
    np.testing.assert_allclose(X.T @ (Mf @ X), np.eye(8), atol=1e-10)
    residuals = np.linalg.norm(Kf @ X - (Mf @ X) * lam, axis=0) / (lam * np.linalg.norm(
        Mf @ X, axis=0))
    assert residuals.max() < 1e-8


def test_locked_and_active_columns_merge_in_order_of_their_values():
    from voxmodal.modal.eigen.lobpcg import _Locked

    rng = np.random.default_rng(4)
    X = rng.standard_normal((50, 5))
    R = rng.standard_normal((50, 5))
    locked = _Locked(50)
    lam, res = np.array([1.0, 2.0, 3.0, 5.0, 6.0]), np.full(5, 1e-3)
    done = np.array([1, 0, 0, 1, 0], bool)   # values 1 and 5 lock
    kept, R_kept, lam_kept = locked.add(X.copy(), R.copy(), lam, res, done)
    np.testing.assert_array_equal(kept, X[:, ~done])
    np.testing.assert_array_equal(R_kept, R[:, ~done])
    np.testing.assert_array_equal(lam_kept, [2.0, 3.0, 6.0])
    order, converged, _ = locked.wanted(lam_kept, res[~done], np.array([0, 1, 0], bool), 4)
    np.testing.assert_array_equal(converged, [True, False, True, True])   # values 1, 2, 3, 5
    values, vectors = locked.result(kept, lam_kept, order)
    np.testing.assert_array_equal(values, [1.0, 2.0, 3.0, 5.0])
    np.testing.assert_array_equal(vectors, X[:, [0, 1, 2, 3]])


def test_roundoff_levels_are_formed_for_all_then_once_per_column_near_its_floor(monkeypatch):
    import voxmodal.modal.eigen.lobpcg as L
    from voxmodal.modal.eigen.checks import roundoff_level

    calls = []

    def counted(K, X, **options):
        calls.append(None if options.get("which") is None else list(options["which"]))
        return roundoff_level(K, X, **options)

    monkeypatch.setattr(L, "roundoff_level", counted)
    rng = np.random.default_rng(5)
    K, X = sp.random(300, 300, density=0.05, random_state=5, format="csr"), rng.random((300, 3))
    level, refreshed = L._roundoff_levels(K, X, None, None, None, None)
    expected = roundoff_level(K, X, factor=1.0)
    np.testing.assert_allclose(level, expected, rtol=1e-14)
    near = 10 * level
    X[:, 1:] *= 2.0            # the level moves: only a refresh sees it
    level, refreshed = L._roundoff_levels(K, X, np.array([1e30, *near[1:]]), level, refreshed,
                                          None)
    np.testing.assert_allclose(level, [expected[0], *(2 * expected[1:])], rtol=1e-14)
    for _ in range(2):          # now only column 0 is near and not yet refreshed
        level, refreshed = L._roundoff_levels(K, X, near, level, refreshed, None)
    assert calls == [None, [1, 2], [0]] and refreshed.all()


def test_a_ritz_block_off_m_orthonormal_is_rotated_back(medium_beam):
    """XᵀMX off I by more than ORTHONORMAL (what normalized search directions of tiny
    coefficients can leave): a Rayleigh–Ritz makes X exactly M-orthonormal again, its XᵀKX
    the Ritz values of the pencil on X's span, K X rotated with it."""
    import scipy.linalg as la

    from voxmodal.modal.eigen.lobpcg import ORTHONORMAL, _fresh_projection

    Kf, Mf, mass, rng, X, lam, _ = _ritz_block(medium_beam, seed=4)
    X = X + 1e-9 * np.roll(X, 1, axis=1)          # columns leaning on their neighbours
    assert np.abs(X.T @ (Mf @ X) - np.eye(6)).max() > 100 * ORTHONORMAL
    ritz = la.eigh(X.T @ (Kf @ X), X.T @ (Mf @ X), eigvals_only=True)
    Y, KY, xx, values, rotated = _fresh_projection(Kf, mass, X.copy())
    assert rotated
    np.testing.assert_allclose(Y.T @ (Mf @ Y), np.eye(6), atol=1e-13)
    np.testing.assert_allclose(values, ritz, rtol=1e-10)
    np.testing.assert_array_equal(xx, np.diag(values))
    np.testing.assert_allclose(KY, Kf @ Y, rtol=0, atol=1e-12 * np.abs(KY).max())
