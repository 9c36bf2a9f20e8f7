"""The 8-node trilinear brick (hexahedron), isotropic linear elasticity, 2×2×2 Gauss points.

Node order and local coordinates (ξ, η, ζ) ∈ [0, 1]³ are VTK's (see :mod:`fem.mesh`); node a
sits at corner (ξa, ηa, ζa) and its shape function is

    N_a(ξ, η, ζ) = ξ̂a · η̂a · ζ̂a,   where ξ̂a = ξ if ξa = 1 else 1 − ξ  (likewise η̂, ζ̂).

Element DOFs are interleaved: ``3*a + axis``. Strains are in Voigt order
(εxx, εyy, εzz, γyz, γxz, γxy) with engineering shear strains γ = 2ε.

For a brick of edges h = (hx, hy, hz) the stiffness splits into two material-free matrices,
``Ke = λ·A + μ·B``, since D = λ·Dλ + μ·Dμ; every voxel of a level shares A and B.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .mesh import HEX_CORNERS

#: the 2-point Gauss rule on [0, 1] (each brick integrates on its 2×2×2 product)
GAUSS_POINTS = 0.5 + np.array([-1.0, 1.0]) / (2.0 * np.sqrt(3.0))
_GAUSS = GAUSS_POINTS

D_LAMBDA = np.zeros((6, 6))
D_LAMBDA[:3, :3] = 1.0
D_MU = np.diag([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])


def shape_gradients(xi: np.ndarray, h) -> np.ndarray:
    """(8, 3) gradients dN_a/dx of the shape functions at local point ``xi`` of a brick ``h``."""
    xi = np.asarray(xi, dtype=float)
    c = HEX_CORNERS.astype(float)
    f = np.where(c == 1, xi, 1.0 - xi)          # (8, 3) factor per axis
    df = np.where(c == 1, 1.0, -1.0)            # d factor / d local coordinate
    grads = np.empty((8, 3))
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        grads[:, axis] = df[:, axis] * f[:, others[0]] * f[:, others[1]]
    return grads / np.asarray(h, dtype=float)


def strain_matrix(xi: np.ndarray, h) -> np.ndarray:
    """(6, 24) strain-displacement matrix B at local point ``xi``: ε = B u_e."""
    g = shape_gradients(xi, h)
    B = np.zeros((6, 24))
    for a in range(8):
        gx, gy, gz = g[a]
        B[:, 3 * a:3 * a + 3] = [[gx, 0, 0], [0, gy, 0], [0, 0, gz],
                                 [0, gz, gy], [gz, 0, gx], [gy, gx, 0]]
    return B


@lru_cache(maxsize=32)
def _lame_matrices(h: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    weight = np.prod(h) / 8.0  # 8 Gauss points, each with weight 1/8 of the volume
    A = np.zeros((24, 24))
    B = np.zeros((24, 24))
    for xi in _GAUSS:
        for eta in _GAUSS:
            for zeta in _GAUSS:
                Bm = strain_matrix(np.array([xi, eta, zeta]), h)
                A += weight * Bm.T @ D_LAMBDA @ Bm
                B += weight * Bm.T @ D_MU @ Bm
    A = 0.5 * (A + A.T)
    B = 0.5 * (B + B.T)
    A.setflags(write=False)
    B.setflags(write=False)
    return A, B


def lame_matrices(h) -> tuple[np.ndarray, np.ndarray]:
    """The brick's material-free stiffness parts (A, B): ``Ke = λ A + μ B`` (24×24 each)."""
    return _lame_matrices(tuple(float(x) for x in np.broadcast_to(h, (3,))))


def element_stiffness(h, lam: float, mu: float) -> np.ndarray:
    """24×24 stiffness of one brick with Lamé parameters ``lam``, ``mu``.

    >>> K = element_stiffness(1.0, 1.0, 1.0)
    >>> bool(np.allclose(K, K.T)), int(np.sum(np.linalg.eigvalsh(K) < 1e-10))
    (True, 6)
    """
    A, B = lame_matrices(h)
    return lam * A + mu * B


def elasticity_matrix(lam: float, mu: float) -> np.ndarray:
    """6×6 isotropic elasticity matrix D (Voigt, engineering shear)."""
    return lam * D_LAMBDA + mu * D_MU
