import numpy as np
import pytest

from voxmodal.fem.element import elasticity_matrix, element_stiffness, lame_matrices, strain_matrix
from voxmodal.fem.mesh import HEX_CORNERS

H = (0.5, 0.3, 0.4)


def rigid_modes(points: np.ndarray) -> np.ndarray:
    """(3N, 6): three translations and three rotations of ``points``."""
    n = len(points)
    R = np.zeros((n, 3, 6))
    for axis in range(3):
        R[:, axis, axis] = 1.0
    x, y, z = (points - points.mean(axis=0)).T
    R[:, 0, 3], R[:, 1, 3] = -y, x
    R[:, 1, 4], R[:, 2, 4] = -z, y
    R[:, 0, 5], R[:, 2, 5] = z, -x
    return R.reshape(3 * n, 6)


def test_element_is_symmetric_with_six_rigid_modes():
    K = element_stiffness(H, 1.3, 0.7)
    np.testing.assert_allclose(K, K.T, atol=1e-14)
    eig = np.linalg.eigvalsh(K)
    assert np.sum(np.abs(eig) < 1e-10 * eig.max()) == 6
    assert eig.min() > -1e-12 * eig.max()
    R = rigid_modes(HEX_CORNERS * np.array(H))
    assert np.linalg.norm(K @ R) < 1e-12 * np.linalg.norm(K)


@pytest.mark.parametrize("seed", range(3))
def test_uniform_strain_energy_is_exact(seed):
    # u = eps·x is reproduced exactly by trilinear bricks and 2×2×2 Gauss integrates its energy
    # exactly: u^T K u = V eps^T D eps.
    rng = np.random.default_rng(seed)
    grad = rng.normal(size=(3, 3))
    x = HEX_CORNERS * np.array(H)
    u = (x @ grad.T).ravel()
    eps = np.array([grad[0, 0], grad[1, 1], grad[2, 2], grad[1, 2] + grad[2, 1],
                    grad[0, 2] + grad[2, 0], grad[0, 1] + grad[1, 0]])
    lam, mu = 2.0, 0.9
    K = element_stiffness(H, lam, mu)
    assert u @ K @ u == pytest.approx(np.prod(H) * eps @ elasticity_matrix(lam, mu) @ eps,
                                      rel=1e-12)


def test_strain_matrix_differentiates_a_linear_field():
    grad = np.arange(9.0).reshape(3, 3)
    u = (HEX_CORNERS * np.array(H)) @ grad.T
    eps = strain_matrix(np.array([0.2, 0.7, 0.4]), H) @ u.ravel()
    np.testing.assert_allclose(eps[:3], np.diag(grad), atol=1e-12)
    np.testing.assert_allclose(eps[3], grad[1, 2] + grad[2, 1])


def test_lame_split_matches_direct_sum():
    A, B = lame_matrices(H)
    np.testing.assert_allclose(element_stiffness(H, 3.0, 5.0, "q1"), 3.0 * A + 5.0 * B)
