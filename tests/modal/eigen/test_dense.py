"""modal.eigen.dense: the chunked Gram matrices and block updates against plain numpy products,
on both the numba path (double, C-ordered, several chunks) and the numpy one."""

import numpy as np
import pytest

from voxmodal.modal.eigen.dense import (
    CHUNK,
    column_squares,
    inner,
    residual_in_place,
    scale_columns,
    take_columns,
    update,
)

LONG = 2 * CHUNK + 123     # several chunks, the last one short: the threaded kernels


@pytest.mark.parametrize("n, dtype", [(LONG, np.float64), (LONG, np.float32), (500, np.float64)],
                         ids=["chunks", "float32", "short"])
def test_inner_is_the_weighted_gram_matrix(n, dtype):
    rng = np.random.default_rng(1)
    A, B = rng.standard_normal((n, 7)).astype(dtype), rng.standard_normal((n, 5)).astype(dtype)
    d = rng.uniform(0.5, 2.0, n)
    tol = 1e-12 if dtype == np.float64 else 1e-4
    A64, B64 = A.astype(float), B.astype(float)
    for weights, expected in ((d, A64.T @ (d[:, None] * B64)), (None, A64.T @ B64)):
        got = inner(A, B, weights)
        assert got.shape == (7, 5)
        np.testing.assert_allclose(got, expected, rtol=0, atol=tol * np.abs(expected).max())


@pytest.mark.parametrize("n, dtype", [(LONG, np.float64), (LONG, np.float32), (500, np.float64)],
                         ids=["chunks", "float32", "short"])
def test_update_is_beta_out_plus_alpha_a_c_in_out_s_memory(n, dtype):
    """With beta = 0 out's old contents (NaN here) are never read, as in BLAS."""
    rng = np.random.default_rng(3)
    A, C = rng.standard_normal((n, 6)).astype(dtype), rng.standard_normal((6, 4)).astype(dtype)
    old = rng.standard_normal((n, 4)).astype(dtype)
    tol = 1e-12 if dtype == np.float64 else 1e-4
    for alpha, beta in ((1.0, 0.0), (-1.0, 1.0), (0.5, -2.0)):
        out = old.copy() if beta else np.full_like(old, np.nan)
        expected = alpha * (A.astype(float) @ C.astype(float)) + beta * old.astype(float)
        assert update(out, A, C, alpha, beta) is out
        np.testing.assert_allclose(out, expected, rtol=0, atol=tol * np.abs(expected).max())


def test_update_in_place_with_a_square_c():
    """A ← A T in A's own memory: each chunk is read whole before its rows are written."""
    rng = np.random.default_rng(4)
    A, T = rng.standard_normal((LONG, 6)), rng.standard_normal((6, 6))
    expected = A @ T
    assert update(A, A, T) is A
    np.testing.assert_allclose(A, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("n", [LONG, 500], ids=["chunks", "short"])
def test_residual_in_place_is_kx_minus_mx_lambda_with_its_sums_of_squares(n):
    """One pass forms R = KX − MXΛ in KX's memory and the squared column norms of MX, R and
    X — the same numbers as the plain numpy expressions, on the threaded path and the short one."""
    rng = np.random.default_rng(5)
    X, KX = rng.standard_normal((n, 6)), rng.standard_normal((n, 6))
    d, lam = rng.uniform(0.5, 2.0, n), rng.uniform(1.0, 3.0, 6)
    MX = d[:, None] * X
    R = KX - MX * lam
    sums = residual_in_place(X, KX, d, lam)
    np.testing.assert_allclose(KX, R, rtol=0, atol=1e-14 * np.abs(R).max())
    for got, block in zip(sums, (MX, R, X)):
        np.testing.assert_allclose(got, (block ** 2).sum(axis=0), rtol=1e-12)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_take_columns_equals_fancy_indexing_in_the_precision_asked(dtype):
    rng = np.random.default_rng(6)
    A = rng.standard_normal((LONG, 7))
    columns = np.array([5, 0, 3])
    got = take_columns(A, columns, dtype)
    assert got.dtype == dtype and got.flags.c_contiguous and not np.shares_memory(got, A)
    np.testing.assert_array_equal(got, A[:, columns].astype(dtype))
    view = A[:, :5]   # not contiguous: numpy's path, the same numbers
    np.testing.assert_array_equal(take_columns(view, [4, 1]), A[:, [4, 1]])


@pytest.mark.parametrize("n", [7, 3 * CHUNK + 5])   # numpy's path, and the threaded one
def test_column_squares_and_scaled_columns_equal_numpy_s(n):
    rng = np.random.default_rng(7)
    A, B = rng.standard_normal((n, 6)), rng.standard_normal((n, 6))
    s = rng.standard_normal(6)
    np.testing.assert_allclose(column_squares(A), (A * A).sum(axis=0), rtol=1e-13)
    U = A.copy()
    assert scale_columns(U, s) is U
    np.testing.assert_allclose(U, A * s, rtol=1e-15)
    U = A.copy()
    assert scale_columns(U, s, add=B) is U
    np.testing.assert_allclose(U, A * s + B, rtol=1e-14, atol=1e-15)
    F = np.asfortranarray(A)                 # not C-ordered: numpy's path, in F's memory
    assert scale_columns(F, s, add=B) is F
    np.testing.assert_allclose(F, A * s + B, rtol=1e-14, atol=1e-15)
