
import numpy as np
import pytest
from beams import beam, dense_reference, free_system  # noqa: F401

from voxmodal import modal
from voxmodal.fem import VoxmodalError


def test_residual_floor_accepts_only_roundoff_level_excess(small_beam):
    from voxmodal.modal.eigen.checks import roundoff_floor, verify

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


def test_roundoff_level_of_node_blocks_equals_the_formed_product():
    # the one-pass node-block kernel (norms only, the chosen columns in their order) against
    # |A||X| formed by scipy: several row chunks, an odd choice of columns, one vector
    import scipy.sparse as sp

    from voxmodal.modal.eigen.checks import roundoff_level

    A = sp.random(1503, 1503, 0.01, format="csr", random_state=4)
    A.data -= 0.5
    X = np.random.default_rng(5).standard_normal((1503, 7))
    which = np.array([5, 0, 3])
    ref = 64 * np.finfo(float).eps * np.linalg.norm(abs(A) @ np.abs(X[:, which]), axis=0)
    B = A.tobsr(blocksize=(3, 3))
    np.testing.assert_allclose(roundoff_level(B, X, which=which), ref, rtol=1e-13)
    np.testing.assert_allclose(roundoff_level(B, X), roundoff_level(A, X), rtol=1e-13)
    np.testing.assert_allclose(roundoff_level(B, X[:, 2]), roundoff_level(A, X[:, 2]),
                               rtol=1e-13)
