"""The 8-node trilinear brick (hexahedron), isotropic linear elasticity, 2×2×2 Gauss points —
in three element technologies.

Node order and local coordinates (ξ, η, ζ) ∈ [0, 1]³ are VTK's (see :mod:`fem.mesh`); node a
sits at corner (ξa, ηa, ζa) and its shape function is

    N_a(ξ, η, ζ) = ξ̂a · η̂a · ζ̂a,   where ξ̂a = ξ if ξa = 1 else 1 − ξ  (likewise η̂, ζ̂).

Element DOFs are interleaved: ``3*a + axis``. Strains are in Voigt order
(εxx, εyy, εzz, γyz, γxz, γxy) with engineering shear strains γ = 2ε.

Elements (:data:`ELEMENTS`):

* ``"q1"`` — the paper's brick, full integration. It locks: in bending (+22% in the first
  bending frequency of a cantilever with one brick through the thickness, +6% with two) and
  volumetrically as ν → 0.5.
* ``"q1-incompatible"`` (the default) — Wilson's nine incompatible modes (the bubbles
  Pₖ = 4ξₖ(1 − ξₖ) on each displacement component), condensed per brick: exact in pure bending
  of a rectangular brick, free of volumetric locking on bricks. Taylor's correction (the
  bubbles' gradients taken with the centre's Jacobian) changes nothing on a box, whose Jacobian
  is constant; it is what makes the patch test pass, and it does. The condensed matrix is
  μ K̂(λ/μ): one 24×24 matrix per distinct Poisson ratio of a level.
* ``"q1-bbar"`` — Hughes' B-bar (mean dilatation, the Q1–P0 mixed element with its pressure
  condensed): cures volumetric locking only, and is too soft with one brick through a bending
  thickness.
* ``"q1-sri"`` — selective reduced integration of the λ term (Hughes 1977): λ (div u)² at the
  brick's centre, the μ terms at its 8 Gauss points. Like B-bar it cures volumetric locking
  only, but its split of the energy carries over to finite strain unchanged (λ/2 (ln J)² at
  the centre, the rest of the neo-Hookean or StVK law at the Gauss points, each part stable:
  :func:`fem.continuum.brick_rule`), which makes it the nearly incompressible active muscle's
  brick.

Every technology is a sum of a few fixed 24×24 matrices weighted per brick,
``Ke = Σₜ cₑₜ Mₜ`` (:func:`brick_terms`): for ``"q1"`` and ``"q1-bbar"`` the weights are
(λ, μ), since D = λ·Dλ + μ·Dμ; for ``"q1-incompatible"`` one term per Poisson ratio weighted by
μ. Every brick of a level shares the matrices, so assembly and the matrix-free operator keep
their speed and K its sparsity.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .errors import VoxmodalError
from .mesh import HEX_CORNERS

#: the 2-point Gauss rule on [0, 1] (each brick integrates on its 2×2×2 product)
GAUSS_POINTS = 0.5 + np.array([-1.0, 1.0]) / (2.0 * np.sqrt(3.0))
_GAUSS = GAUSS_POINTS

#: the element technologies; the first is the paper's
ELEMENTS = ("q1", "q1-incompatible", "q1-bbar", "q1-sri")
#: the default: the only one within 1% in bending at two bricks through the thickness and
#: unlocked at ν = 0.499 (``benchmarks/bench_element.py``)
DEFAULT_ELEMENT = "q1-incompatible"
#: at most this many distinct Poisson ratios on a level for ``"q1-incompatible"``
MAX_POISSON_VALUES = 8

D_LAMBDA = np.zeros((6, 6))
D_LAMBDA[:3, :3] = 1.0
D_MU = np.diag([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])


def check_element(element: str, where: str = "element") -> str:
    """``element`` if it is one of :data:`ELEMENTS`, else a one-line error naming it.

    >>> check_element("q1")
    'q1'
    """
    if element not in ELEMENTS:
        raise VoxmodalError(f"{where} = {element!r}: allowed {', '.join(ELEMENTS)}")
    return element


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


def bubble_gradients(xi: np.ndarray, h) -> np.ndarray:
    """(3, 3) gradients of the incompatible modes Pₖ = 4ξₖ(1 − ξₖ) at local point ``xi``: row
    k is ∇Pₖ, along axis k only. They vanish at the centre and average to zero over the brick
    (which is why the patch test passes)."""
    xi = np.asarray(xi, dtype=float)
    return np.diag(4.0 * (1.0 - 2.0 * xi) / np.asarray(h, dtype=float))


def enhanced_gradients(xi: np.ndarray, h) -> np.ndarray:
    """(11, 3): the 8 shape gradients, then the 3 bubbles' — the incompatible element's 33
    displacement parameters are 8 nodes and 3 bubbles, 3 components each."""
    return np.vstack([shape_gradients(xi, h), bubble_gradients(xi, h)])


def gradient_strain_matrix(grads: np.ndarray) -> np.ndarray:
    """(6, 3n) strain-displacement matrix of the (n, 3) gradients of n interpolation functions."""
    B = np.zeros((6, 3 * len(grads)))
    for a, (gx, gy, gz) in enumerate(grads):
        B[:, 3 * a:3 * a + 3] = [[gx, 0, 0], [0, gy, 0], [0, 0, gz],
                                 [0, gz, gy], [gz, 0, gx], [gy, gx, 0]]
    return B


def strain_matrix(xi: np.ndarray, h) -> np.ndarray:
    """(6, 24) strain-displacement matrix B at local point ``xi``: ε = B u_e."""
    return gradient_strain_matrix(shape_gradients(xi, h))


@lru_cache(maxsize=32)
def _gauss_parts(h: tuple[float, float, float], enhanced: bool) -> tuple[np.ndarray, ...]:
    """(A, B) = ∫ Bᵀ Dλ B, ∫ Bᵀ Dμ B by the 2×2×2 rule: 24×24, or 33×33 with the bubbles."""
    weight = np.prod(h) / 8.0  # 8 Gauss points, each with weight 1/8 of the volume
    gradients = enhanced_gradients if enhanced else shape_gradients
    n = 33 if enhanced else 24
    A, B = np.zeros((n, n)), np.zeros((n, n))
    for xi in _GAUSS:
        for eta in _GAUSS:
            for zeta in _GAUSS:
                Bm = gradient_strain_matrix(gradients(np.array([xi, eta, zeta]), h))
                A += weight * Bm.T @ D_LAMBDA @ Bm
                B += weight * Bm.T @ D_MU @ Bm
    return _frozen(A), _frozen(B)


def _frozen(M: np.ndarray) -> np.ndarray:
    M = 0.5 * (M + M.T)
    M.setflags(write=False)
    return M


def _box(h) -> tuple[float, float, float]:
    return tuple(float(x) for x in np.broadcast_to(h, (3,)))


def lame_matrices(h) -> tuple[np.ndarray, np.ndarray]:
    """The ``"q1"`` brick's material-free stiffness parts (A, B): ``Ke = λ A + μ B``."""
    return _gauss_parts(_box(h), False)


@lru_cache(maxsize=32)
def _bbar_matrices(h: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    # B̄ = B + ⅓ m (b̄ − b)ᵀ with b = mᵀB the divergence row, b̄ its mean: mᵀB̄ = b̄, so the λ part
    # is V b̄ b̄ᵀ and the μ part B − ⅔A + ⅔ V b̄ b̄ᵀ (Dμ m = 2m, mᵀ Dμ m = 6)
    A, B = lame_matrices(h)
    mean_divergence = strain_matrix(np.full(3, 0.5), h)[:3].sum(axis=0)  # bilinear: centre = mean
    A_mean = np.prod(h) * np.outer(mean_divergence, mean_divergence)
    return _frozen(A_mean.copy()), _frozen(B - 2.0 / 3.0 * A + 2.0 / 3.0 * A_mean)


@lru_cache(maxsize=32)
def _sri_matrices(h: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    # the λ part at the centre alone, V b̄ b̄ᵀ (bilinear divergence: the centre's is the mean);
    # the μ part fully integrated
    _, B = lame_matrices(h)
    divergence = strain_matrix(np.full(3, 0.5), h)[:3].sum(axis=0)
    return _frozen(np.prod(h) * np.outer(divergence, divergence)), B


@lru_cache(maxsize=64)
def _condensed(h: tuple[float, float, float], ratio: float) -> np.ndarray:
    """K̂ = Kuu − Kuα Kαα⁻¹ Kαu of the incompatible element at λ = ``ratio``, μ = 1."""
    A, B = _gauss_parts(h, True)
    K = ratio * A + B
    Kua, Kaa = K[:24, 24:], K[24:, 24:]
    return _frozen(K[:24, :24] - Kua @ np.linalg.solve(Kaa, Kua.T))


def brick_terms(h, element: str, lam, mu) -> tuple[np.ndarray, np.ndarray]:
    """(weights (n_e, k), matrices (k, 24, 24)) with ``Ke = Σₜ weights[e, t] matrices[t]`` for
    bricks of edges ``h`` and Lamé parameters ``lam``, ``mu`` (scalars or one per brick).

    >>> w, M = brick_terms(1.0, "q1-incompatible", np.full(5, 2.0), np.full(5, 1.0))
    >>> w.shape, M.shape        # one Poisson ratio: one matrix, weighted by μ
    ((5, 1), (1, 24, 24))
    """
    check_element(element)
    lam, mu = np.broadcast_arrays(np.atleast_1d(np.asarray(lam, float)),
                                  np.atleast_1d(np.asarray(mu, float)))
    box = _box(h)
    if element != "q1-incompatible":
        parts = {"q1": lame_matrices, "q1-bbar": _bbar_matrices, "q1-sri": _sri_matrices}
        A, B = parts[element](box)
        return np.stack([lam, mu], axis=1), np.stack([A, B])
    # one matrix per Poisson ratio: λ/μ = 2ν/(1 − 2ν), grouped past the round-off of λ and μ
    ratios, which = np.unique(np.round(lam / mu, 12), return_inverse=True)
    if len(ratios) > MAX_POISSON_VALUES:
        raise VoxmodalError(f"element 'q1-incompatible' takes at most {MAX_POISSON_VALUES} "
                            f"distinct Poisson ratios on a level, the material has "
                            f"{len(ratios)}: use element 'q1-bbar' or fewer values")
    weights = np.zeros((len(lam), len(ratios)))
    weights[np.arange(len(lam)), which.ravel()] = mu
    return weights, np.stack([_condensed(box, float(r)) for r in ratios])


def element_stiffness(h, lam: float, mu: float, element: str = DEFAULT_ELEMENT) -> np.ndarray:
    """24×24 stiffness of one brick with Lamé parameters ``lam``, ``mu``.

    >>> K = element_stiffness(1.0, 1.0, 1.0)
    >>> bool(np.allclose(K, K.T)), int(np.sum(np.linalg.eigvalsh(K) < 1e-10))
    (True, 6)
    """
    weights, matrices = brick_terms(h, element, lam, mu)
    return np.einsum("t,tij->ij", weights[0], matrices)


def elasticity_matrix(lam: float, mu: float) -> np.ndarray:
    """6×6 isotropic elasticity matrix D (Voigt, engineering shear)."""
    return lam * D_LAMBDA + mu * D_MU
