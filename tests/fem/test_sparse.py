"""fem.sparse: the free-DOF submatrix and the parallel CSR / node-block × block products,
against scipy."""

import numpy as np
import pytest
import scipy.sparse as sp

from voxmodal.fem.sparse import block_product, submatrix


def random_csr(rows, cols, seed, dtype=np.float64):
    A = sp.random(rows, cols, density=0.05, random_state=seed, format="csr")
    return A.astype(dtype)


def test_submatrix_is_scipy_s_principal_block():
    A = random_csr(40, 40, 0)
    keep = np.sort(np.random.default_rng(1).choice(40, 17, replace=False))
    np.testing.assert_array_equal(submatrix(A, keep).toarray(), A[keep][:, keep].toarray())


@pytest.mark.parametrize("nodal", [False, True], ids=["csr", "bsr3"])
@pytest.mark.parametrize("dtype, tol", [(np.float64, 1e-13), (np.float32, 1e-5)])
@pytest.mark.parametrize("alpha, beta", [(1.0, 0.0), (-1.0, 1.0), (0.5, -2.0)])
def test_block_product_is_beta_out_plus_alpha_a_x(dtype, tol, alpha, beta, nodal):
    """CSR, and 3×3 node blocks (BSR: the multigrid's cycle levels), whose own kernel reads
    each row of X once for a node's three output rows."""
    rng = np.random.default_rng(2)
    A = random_csr(300, 201, 3, dtype)
    if nodal:
        A = A.tobsr(blocksize=(3, 3))
        assert A.blocksize == (3, 3)
    X = rng.standard_normal((201, 7)).astype(dtype)
    out0 = rng.standard_normal((300, 7)).astype(dtype)
    expected = beta * out0.astype(float) + alpha * (A.astype(float) @ X.astype(float))
    out = out0.copy()
    got = block_product(A, X, out, alpha=alpha, beta=beta)
    assert got is out and got.dtype == dtype
    scale = np.abs(expected).max()
    np.testing.assert_allclose(got, expected, rtol=0, atol=tol * scale)
    fresh = block_product(A, X, alpha=alpha)     # no out: a new block, beta ignored
    np.testing.assert_allclose(fresh, alpha * (A.astype(float) @ X.astype(float)), rtol=0,
                               atol=tol * scale)


@pytest.mark.parametrize("matrix", ["csr", "bsr3", "csc"])
def test_a_residual_is_one_pass_from_c(matrix):
    """``c``: beta·c + alpha·A X with c apart from out — a residual b − A x in one pass,
    into a new block or into c's own memory; b stays as it was unless it is the out."""
    rng = np.random.default_rng(10)
    A = random_csr(300, 300, 11)
    A = {"csr": A, "bsr3": A.tobsr(blocksize=(3, 3)), "csc": A.tocsc()}[matrix]
    x, b = rng.standard_normal((300, 6)), rng.standard_normal((300, 6))
    expected = b - A.toarray() @ x
    before = b.copy()
    r = block_product(A, x, alpha=-1.0, beta=1.0, c=b)
    np.testing.assert_allclose(r, expected, rtol=0, atol=1e-13 * np.abs(expected).max())
    np.testing.assert_array_equal(b, before)
    same = block_product(A, x, b, alpha=-1.0, beta=1.0, c=b)
    assert same is b
    np.testing.assert_allclose(b, expected, rtol=0, atol=1e-13 * np.abs(expected).max())


def test_a_parallel_copy_is_numpy_s_in_either_precision():
    from voxmodal.fem.sparse import copy_block

    X = np.random.default_rng(12).standard_normal((400, 7)).astype(np.float32)
    for dtype in (np.float32, np.float64, None):
        Y = copy_block(X, dtype)
        assert Y.dtype == (dtype or X.dtype) and not np.shares_memory(X, Y)
        np.testing.assert_array_equal(Y, X.astype(dtype or X.dtype))
    strided = X[:, ::2]                       # not C-ordered: numpy's path, the same copy
    np.testing.assert_array_equal(copy_block(strided, np.float64), strided.astype(float))


def test_block_product_falls_back_to_scipy_with_the_same_result():
    A = random_csr(50, 30, 4)
    x = np.random.default_rng(5).standard_normal(30)
    np.testing.assert_allclose(block_product(A, x), A @ x, rtol=1e-14)
    X = np.asfortranarray(np.random.default_rng(6).standard_normal((30, 3)))  # not C-ordered
    out = np.ones((50, 3))
    np.testing.assert_allclose(block_product(A.tocsc(), X, out, alpha=2.0, beta=1.0),
                               1.0 + 2.0 * (A @ X), rtol=1e-13)


def test_beta_zero_never_reads_out():
    """As BLAS: with beta = 0 the old contents (here NaN) do not reach the result."""
    A = random_csr(21, 21, 8)
    X = np.random.default_rng(9).standard_normal((21, 4))
    # both kernels, then two fallbacks
    for matrix in (A, A.tobsr(blocksize=(3, 3)), A.tobsr(blocksize=(1, 1)), A.tocsc()):
        out = np.full((21, 4), np.nan)
        np.testing.assert_allclose(block_product(matrix, X, out), A @ X, rtol=1e-13)


def test_block_product_refuses_an_out_of_the_wrong_shape():
    A = random_csr(10, 10, 7)
    with pytest.raises(ValueError, match="shape"):
        block_product(A, np.ones((10, 2)), np.ones((9, 2)))


@pytest.mark.parametrize("columns", [300, 40])   # 40: a halo operator's ghost part
def test_abs_product_equals_the_formed_absolute_matrix(columns):
    from voxmodal.fem.sparse import abs_product

    A = sp.random(300, columns, 0.05, format="csr", random_state=2)
    A.data -= 0.5
    X = np.random.default_rng(1).standard_normal((columns, 4))
    np.testing.assert_allclose(abs_product(A, X), abs(A) @ np.abs(X), rtol=1e-14)
    np.testing.assert_allclose(abs_product(A, X[:, 0]), abs(A) @ np.abs(X[:, 0]), rtol=1e-14)
    if columns % 3 == 0:   # in 3×3 node blocks (the multigrid's assembled K), as they are
        np.testing.assert_allclose(abs_product(A.tobsr(blocksize=(3, 3)), X),
                                   abs(A) @ np.abs(X), rtol=1e-14)
