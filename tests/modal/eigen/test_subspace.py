"""modal.eigen.subspace: SVQB, Gram–Schmidt against bases and the in-place block transforms,
against explicit dense products."""

import numpy as np
import scipy.sparse as sp

import voxmodal.modal.eigen.subspace as S


def _mass_and_basis(n=6000, m=6, seed=1):
    rng = np.random.default_rng(seed)
    mass = S.MassSpace(sp.diags(rng.uniform(0.5, 2.0, n), format="csr"))
    return mass, mass.M, rng, S.svqb(mass, rng.standard_normal((n, m)))


def test_svqb_drops_a_dependent_column_and_leaves_the_rest_orthonormal():
    mass, M, rng, X = _mass_and_basis()
    U = np.hstack([X[:, :3], X[:, :1] + X[:, 1:2]])    # the fourth column is dependent
    V = S.svqb(mass, U)
    assert V.shape[1] == 3
    np.testing.assert_allclose(V.T @ (M @ V), np.eye(3), atol=1e-12)


def test_gram_schmidt_leaves_nothing_along_the_bases_even_from_a_near_dependent_block(
        monkeypatch):
    """W = X C + 1e-9·noise: one pass takes all but 1e-9 of it, so the test asks for the
    second; a random W needs one. Either way W ends M-orthonormal and M-orthogonal to X."""
    mass, M, rng, X = _mass_and_basis()
    passes = []
    project_out = S.project_out

    def counted(*args):
        passes.append(1)
        return project_out(*args)

    monkeypatch.setattr(S, "project_out", counted)
    for noise in (1.0, 1e-9):
        passes.clear()
        W = X @ rng.standard_normal((6, 4)) + noise * rng.standard_normal((len(X), 4))
        W = S.orthonormal_to(mass, W, [X])
        assert len(passes) == (1 if noise == 1.0 else 2)
        assert np.abs(X.T @ (M @ W)).max() < 1e-12
        np.testing.assert_allclose(W.T @ (M @ W), np.eye(W.shape[1]), atol=1e-12)


def test_the_second_gram_schmidt_pass_takes_only_the_columns_that_need_it(monkeypatch):
    """Two columns within 1e-5 of X among random ones: the second pass gets just those two,
    and the block still ends M-orthonormal and M-orthogonal to X to 1e-12."""
    mass, M, rng, X = _mass_and_basis()
    widths = []
    project_out = S.project_out

    def counted(mass_space, U, bases):
        widths.append(U.shape[1])
        return project_out(mass_space, U, bases)

    monkeypatch.setattr(S, "project_out", counted)
    W = S.unit_columns(mass, rng.standard_normal((len(X), 5)))
    near = S.unit_columns(mass, X @ rng.standard_normal((6, 2)))
    W[:, [1, 3]] = near + 1e-5 * S.unit_columns(mass, rng.standard_normal((len(X), 2)))
    before = W.copy()
    W = S.orthonormal_to(mass, W, [X])
    assert widths == [5, 2]
    assert np.abs(X.T @ (M @ W)).max() < 1e-12
    np.testing.assert_allclose(W.T @ (M @ W), np.eye(5), atol=1e-12)
    # the same span as the block made orthogonal to X by a dense projection
    dense = before - X @ (X.T @ (M @ before))
    Q = np.linalg.qr(np.sqrt(M.diagonal())[:, None] * dense)[0]
    V = np.sqrt(M.diagonal())[:, None] * W
    np.testing.assert_allclose(np.linalg.svd(Q.T @ V, compute_uv=False), 1.0, atol=1e-6)


def test_unit_columns_scale_each_column_and_leave_a_zero_one():
    mass, _, rng, _ = _mass_and_basis()
    W = rng.standard_normal((6000, 3)) * [1e-9, 1.0, 0.0]
    S.unit_columns(mass, W)
    np.testing.assert_allclose(np.linalg.norm(W, axis=0), [1.0, 1.0, 0.0], rtol=1e-14)


def test_in_place_transforms_equal_the_plain_products():
    """LOBPCG's blocks are transformed in their own memory (its peak is the sum of its blocks):
    the result equals A T and A[:, keep] on a copy, and lies on A's buffer, C-contiguous, also
    when columns are dropped and the rows span several chunks."""
    rng = np.random.default_rng(2)
    A = rng.standard_normal((40_000, 7))
    for T, keep in ((rng.standard_normal((7, 7)), None), (rng.standard_normal((7, 4)), None),
                    (None, np.array([1, 0, 1, 1, 0, 0, 1], bool))):
        B = A.copy()
        expected = B @ T if T is not None else B[:, keep]
        out = S.transform(B, T, keep)
        np.testing.assert_allclose(out, expected, rtol=1e-13, atol=1e-13)
        assert np.shares_memory(out, B) and out.flags.c_contiguous
    view = A[:, :5]                                     # not contiguous: a plain product
    out = S.transform(view, np.eye(5)[:, :3])
    assert not np.shares_memory(out, A)
    np.testing.assert_array_equal(out, A[:, :3])
    Z = rng.standard_normal((12, 3))
    parts = [A, A[:, :5].copy()]
    np.testing.assert_allclose(S.combine(parts, Z), np.hstack(parts) @ Z, rtol=0, atol=1e-12)
    U, B, c = A[:, :3].copy(), A[:, 3:].copy(), rng.standard_normal((4, 3))
    expected = U - B @ c
    S.subtract(U, B, c)
    np.testing.assert_allclose(U, expected, rtol=0, atol=1e-12)
