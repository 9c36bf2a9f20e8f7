"""Nodal 3×3 blocks: the smoother's block-diagonal D⁻¹, against dense products."""

import numpy as np
import pytest
import scipy.sparse as sp

from voxmodal.fem.nodeblocks import apply_blocks, chebyshev_step, jacobi_blocks


def test_jacobi_blocks_invert_each_nodes_block_or_its_diagonal():
    rng = np.random.default_rng(6)
    B = rng.standard_normal((5, 3, 3))
    blocks = B @ B.transpose(0, 2, 1) + 3 * np.eye(3)          # SPD node blocks
    A = sp.block_diag(list(blocks), format="csr") + sp.diags(rng.uniform(0.1, 0.2, 14), 1,
                                                             shape=(15, 15))
    A = (A + A.T).tocsr()        # off-block couplings must not enter D
    inv = jacobi_blocks(A, "block-jacobi")
    dense = A.toarray()
    for b in range(5):
        np.testing.assert_allclose(inv[b] @ dense[3 * b:3 * b + 3, 3 * b:3 * b + 3], np.eye(3),
                                   atol=1e-12)
    diag = jacobi_blocks(A, "jacobi")
    np.testing.assert_allclose(diag.reshape(5, 9)[:, [0, 4, 8]].ravel(), 1 / A.diagonal())
    assert np.count_nonzero(diag) == 15


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_a_chebyshev_step_in_place_equals_the_block_products(dtype):
    """step = a·step + b·D⁻¹R, then x += step: one fused pass on blocks, numpy on a vector."""
    rng = np.random.default_rng(4)
    inv = rng.standard_normal((7, 3, 3)).astype(dtype)
    R, step, x = (rng.standard_normal((21, 5)).astype(dtype) for _ in range(3))
    D_R = np.einsum("bij,bjm->bim", inv.astype(float), R.astype(float).reshape(7, 3, 5))
    new_step = 0.3 * step.astype(float) - 1.5 * D_R.reshape(21, 5)
    new_x = x.astype(float) + new_step
    chebyshev_step(inv, R, step, x, 0.3, -1.5)
    tol = 1e-5 if dtype == np.float32 else 1e-13
    assert step.dtype == x.dtype == dtype
    np.testing.assert_allclose(step, new_step, rtol=tol, atol=tol)
    np.testing.assert_allclose(x, new_x, rtol=tol, atol=tol)
    r, s, v = R[:, 0].copy(), step[:, 0].copy(), x[:, 0].copy()     # a vector: numpy's path
    expected_s = 2.0 * s + 0.5 * apply_blocks(inv, r)
    chebyshev_step(inv, r, s, v, 2.0, 0.5)
    np.testing.assert_allclose(s, expected_s, rtol=1e-5)
    np.testing.assert_allclose(v, x[:, 0] + expected_s, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("columns", [5, 1], ids=["block", "vector"])
def test_a_first_chebyshev_step_reads_neither_the_old_step_nor_x(columns):
    """a = 0 and ``fresh``: step = b·D⁻¹R and x = step, whatever the two held (NaN here) —
    the smoother's first step writes both blocks without zeroing them first."""
    rng = np.random.default_rng(5)
    inv = rng.standard_normal((7, 3, 3))
    R = rng.standard_normal((21, columns)).squeeze()
    step, x = np.full_like(R, np.nan), np.full_like(R, np.nan)
    chebyshev_step(inv, R, step, x, 0.0, 0.25, fresh=True)
    expected = 0.25 * apply_blocks(inv, R)
    np.testing.assert_allclose(step, expected, rtol=1e-13)
    np.testing.assert_array_equal(x, step)


def test_node_block_inverses_hold_on_ill_conditioned_blocks():
    """The adjugate inverse against numpy's LU on SPD blocks of condition up to 1e8 (a thin
    sheet's node blocks are far better: the smoother needs no more)."""
    rng = np.random.default_rng(8)
    Q, _ = np.linalg.qr(rng.standard_normal((40, 3, 3)))
    spread = 10.0 ** rng.uniform(0, 8, (40, 1))
    values = np.concatenate([np.ones((40, 1)), np.sqrt(spread), spread], axis=1)
    blocks = Q @ (values[:, :, None] * Q.transpose(0, 2, 1))
    A = sp.block_diag(list(blocks), format="csr")
    inv = jacobi_blocks(A, "block-jacobi")
    expected = np.linalg.inv(blocks)
    scale = np.abs(expected).max(axis=(1, 2), keepdims=True)
    assert np.all(np.abs(inv - expected) <= 1e-6 * scale)
