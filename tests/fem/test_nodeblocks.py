"""Nodal 3×3 blocks: the smoother's block-diagonal D⁻¹, against dense products."""

import numpy as np
import pytest
import scipy.sparse as sp

from fem.nodeblocks import add_blocks, apply_blocks, jacobi_blocks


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
def test_add_blocks_in_place_equals_the_block_product(dtype):
    rng = np.random.default_rng(4)
    inv = rng.standard_normal((7, 3, 3)).astype(dtype)
    R = rng.standard_normal((21, 5)).astype(dtype)
    out = rng.standard_normal((21, 5)).astype(dtype)
    expected = out.astype(float) + 0.3 * np.einsum("bij,bjm->bim", inv.astype(float),
                                                   R.astype(float).reshape(7, 3, 5)).reshape(21, 5)
    assert add_blocks(inv, R, out, 0.3) is out and out.dtype == dtype
    np.testing.assert_allclose(out, expected, rtol=1e-5 if dtype == np.float32 else 1e-13)
    one = rng.standard_normal(21).astype(dtype)   # a vector takes the unfused path
    np.testing.assert_allclose(add_blocks(inv, R[:, 0], one.copy(), 2.0),
                               one + 2.0 * apply_blocks(inv, R[:, 0]), rtol=1e-6)
