"""Pointwise hyperelasticity and its brick kernel: stresses, internal forces and tangents of
bricks at their Gauss points (the numba kernels :mod:`fem.hyperelastic` and
:mod:`fem.incompatible` share).
"""

from __future__ import annotations

import numba
import numpy as np

from .element import GAUSS_POINTS, enhanced_gradients, shape_gradients
from .errors import VoxmodalError
from .kernels import compiled
from .mesh import VoxelMesh
from .muscle import ActiveMuscle

MODELS = ("stvk", "neo-hookean")
#: the compiled models: the two above, and the active muscle (neo-Hookean + fibres)
_ACTIVE = 2


def law_arrays(material, n_elements: int, model) -> tuple[np.ndarray, np.ndarray, int]:
    """(per-brick properties (n_e, 5): λ, μ and the fibre a₀; the law's constants (5,); the
    compiled model's number) for ``model``: a name of :data:`MODELS` or an
    :class:`fem.muscle.ActiveMuscle`."""
    lam, mu = material.lame(n_elements)
    props = np.zeros((n_elements, 5))
    props[:, 0], props[:, 1] = lam, mu
    if isinstance(model, ActiveMuscle):
        if len(model.fibres) != n_elements:
            raise VoxmodalError(f"active muscle: {len(model.fibres)} fibres for a mesh of "
                                f"{n_elements} bricks")
        props[:, 2:] = model.fibres
        return props, model.params(), _ACTIVE
    if model not in MODELS:
        raise VoxmodalError(f"model = {model!r}: allowed {list(MODELS)} or an "
                            "fem.muscle.ActiveMuscle")
    return props, np.zeros(5), MODELS.index(model)


def gauss_gradients(mesh: VoxelMesh, enhanced: bool = False) -> tuple[np.ndarray, float]:
    """(8 Gauss points, 8 nodes, 3) reference shape gradients in world axes, and the weight;
    ``enhanced``: (8, 11, 3), the 3 bubbles' gradients after the 8 nodes'."""
    R = np.asarray(mesh.direction, float)
    gradients = enhanced_gradients if enhanced else shape_gradients
    grads = [gradients(np.array([x, y, z]), mesh.h) @ R.T
             for x in GAUSS_POINTS for y in GAUSS_POINTS for z in GAUSS_POINTS]
    return np.ascontiguousarray(grads), float(np.prod(mesh.h)) / 8.0

@compiled()
def _add_fibres(E, a0, params, S, D, want_tangent):  # pragma: no cover - compiled
    """S += τ_f(λ)/λ² a₀⊗a₀ and ℂ += 2 g'(c) a₀⊗a₀⊗a₀⊗a₀, g(c) = τ_f(√c)/c, c = a₀·C a₀ = λ²
    (:mod:`fem.muscle`); λ − 1 from a₀·E a₀ directly, not as a difference with 1."""
    e = 0.0
    for i in range(3):
        for j in range(3):
            e += a0[i] * E[i, j] * a0[j]
    c = 1.0 + 2.0 * e
    if c <= 0.0:
        S[:, :] = np.nan
        return
    stretch = np.sqrt(c)
    dl = 2.0 * e / (1.0 + stretch)                 # λ − 1
    act, smax, width, p1, p2 = params[0], params[1], params[2], params[3], params[4]
    fl = np.exp(-(dl / width) ** 2)
    nominal = smax * act * fl                      # P_f(λ): the Hill curves act on force
    dnominal = smax * act * fl * (-2.0 * dl / width**2)
    if dl > 0.0:
        grow = np.exp(p2 * dl)
        nominal += smax * p1 * (grow - 1.0)
        dnominal += smax * p1 * p2 * grow
    tau = stretch * nominal                        # τ_f = λ P_f (Blemker et al. 2005)
    dtau = nominal + stretch * dnominal
    g = tau / c
    dg = dtau / (2.0 * stretch * c) - tau / (c * c)
    for i in range(3):
        for j in range(3):
            S[i, j] += g * a0[i] * a0[j]
            if not want_tangent:
                continue
            for k in range(3):
                for m in range(3):
                    D[i, j, k, m] += 2.0 * dg * a0[i] * a0[j] * a0[k] * a0[m]


@compiled()
def _mm(A, B):  # pragma: no cover - compiled
    """A @ B by loops: numba's ``@`` calls BLAS, whose call costs more than a 3×3 product
    (the force kernel ran 5× slower with it)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            for j in range(B.shape[1]):
                out[i, j] += a * B[k, j]
    return out


@compiled()
def _det(H):  # pragma: no cover - compiled
    return (H[0, 0] * (H[1, 1] * H[2, 2] - H[1, 2] * H[2, 1])
            - H[0, 1] * (H[1, 0] * H[2, 2] - H[1, 2] * H[2, 0])
            + H[0, 2] * (H[1, 0] * H[2, 1] - H[1, 1] * H[2, 0]))


@compiled()
def _inverse(F, J):  # pragma: no cover - compiled
    """F⁻¹ = cof(F)ᵀ / J by cofactors: no LU that could raise on a nearly singular trial F
    (numba's inverse raises where NumPy's would), and J from H keeps its digits."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            a, b = (j + 1) % 3, (j + 2) % 3
            c, d = (i + 1) % 3, (i + 2) % 3
            out[i, j] = (F[a, c] * F[b, d] - F[a, d] * F[b, c]) / J
    return out


@compiled()
def _stress(H, props, params, model, want_tangent):  # pragma: no cover - compiled
    """Second Piola S and ℂ = ∂S/∂E (3,3,3,3) at one point of displacement gradient H, for a
    brick's ``props`` (λ, μ, a₀) and the law's ``params`` (ℂ left zero unless
    ``want_tangent``: the force alone is what a reduced model asks for most).

    Everything is formed from H = F − I, never as a difference with I: at strains of 1e-7,
    ½(FᵀF − I) would keep only 9 digits (and Newton would stall there on small loads)."""
    eye = np.eye(3)
    lam, mu = props[0], props[1]
    E = 0.5 * (H + H.T + _mm(H.T, H))
    D = np.zeros((3, 3, 3, 3)) if want_tangent else np.zeros((1, 1, 1, 1))
    if model == 0:
        S = lam * np.trace(E) * eye + 2.0 * mu * E
        for i in range(3 if want_tangent else 0):
            for j in range(3):
                for k in range(3):
                    for m in range(3):
                        D[i, j, k, m] = (lam * eye[i, j] * eye[k, m]
                                         + mu * (eye[i, k] * eye[j, m] + eye[i, m] * eye[j, k]))
    else:
        tr = np.trace(H)
        J_minus_1 = tr + 0.5 * (tr * tr - np.trace(_mm(H, H))) + _det(H)
        if not -1.0 < J_minus_1 < 1e300:       # inverted, or a NaN/inf trial: no inverse
            S = np.full((3, 3), np.nan)
            return S, D
        Fi = _inverse(eye + H, 1.0 + J_minus_1)
        Ci = _mm(Fi, Fi.T)
        lnJ = np.log1p(J_minus_1)
        S = _mm(Ci, 2.0 * mu * E + lam * lnJ * eye)    # = μ(I − C⁻¹) + λ ln J C⁻¹
        for i in range(3 if want_tangent else 0):
            for j in range(3):
                for k in range(3):
                    for m in range(3):
                        D[i, j, k, m] = (lam * Ci[i, j] * Ci[k, m] + (mu - lam * lnJ)
                                         * (Ci[i, k] * Ci[j, m] + Ci[i, m] * Ci[j, k]))
        if model == _ACTIVE:
            _add_fibres(E, props[2:], params, S, D, want_tangent)
    return S, D


@compiled(parallel=True)
def element_terms(elements, u, alpha, G, w, props, params, model,
                  want_tangent):  # pragma: no cover
    # G: (8, n, 3) gradients of n = 8 nodes (+ 3 bubbles, whose amplitudes are ``alpha``)
    n_e, n = elements.shape[0], G.shape[1]
    fe = np.zeros((n_e, 3 * n))
    Ke = np.zeros((n_e if want_tangent else 1, 3 * n, 3 * n))
    for e in numba.prange(n_e):
        ue = np.empty((n, 3))
        for a in range(8):
            for i in range(3):
                ue[a, i] = u[elements[e, a], i]
        for a in range(8, n):
            for i in range(3):
                ue[a, i] = alpha[e, a - 8, i]
        for q in range(8):
            g = G[q]
            H = _mm(ue.T, g)
            F = np.eye(3) + H
            S, D = _stress(H, props[e], params, model, want_tangent)
            P = _mm(F, S)
            for a in range(n):
                for i in range(3):
                    acc = 0.0
                    for j in range(3):
                        acc += P[i, j] * g[a, j]
                    fe[e, 3 * a + i] += w * acc
            if not want_tangent:
                continue
            # A_iJkL = δik S_JL + F_iM ℂ_MJNL F_kN
            FD = np.zeros((3, 3, 3, 3))   # F_iM ℂ_MJNL F_kN
            for i in range(3):
                for J in range(3):
                    for N in range(3):
                        for L in range(3):
                            acc = 0.0
                            for M in range(3):
                                acc += F[i, M] * D[M, J, N, L]
                            FD[i, J, N, L] = acc
            A = np.zeros((3, 3, 3, 3))
            for i in range(3):
                for J in range(3):
                    for k in range(3):
                        for L in range(3):
                            acc = S[J, L] if i == k else 0.0
                            for N in range(3):
                                acc += FD[i, J, N, L] * F[k, N]
                            A[i, J, k, L] = acc
            for a in range(n):
                for b in range(n):
                    for i in range(3):
                        for k in range(3):
                            acc = 0.0
                            for J in range(3):
                                for L in range(3):
                                    acc += g[a, J] * A[i, J, k, L] * g[b, L]
                            Ke[e, 3 * a + i, 3 * b + k] += w * acc
    return fe, Ke

def displacement_gradients(mesh: VoxelMesh, u) -> np.ndarray:
    """(n_e, 8 Gauss points, 3, 3) displacement gradients H = ∇u (reference configuration)."""
    G, _ = gauss_gradients(mesh)
    return np.einsum("eai,qaj->eqij", np.asarray(u, float).reshape(-1, 3)[mesh.elements], G)


