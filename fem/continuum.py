"""Pointwise hyperelasticity and its brick kernel: stresses, internal forces and tangents of
bricks at their Gauss points (the numba kernels :mod:`fem.hyperelastic` and
:mod:`fem.incompatible` share).
"""

from __future__ import annotations

import numba
import numpy as np

from .element import GAUSS_POINTS, enhanced_gradients, shape_gradients
from .kernels import compiled
from .mesh import VoxelMesh

MODELS = ("stvk", "neo-hookean")


def gauss_gradients(mesh: VoxelMesh, enhanced: bool = False) -> tuple[np.ndarray, float]:
    """(8 Gauss points, 8 nodes, 3) reference shape gradients in world axes, and the weight;
    ``enhanced``: (8, 11, 3), the 3 bubbles' gradients after the 8 nodes'."""
    R = np.asarray(mesh.direction, float)
    gradients = enhanced_gradients if enhanced else shape_gradients
    grads = [gradients(np.array([x, y, z]), mesh.h) @ R.T
             for x in GAUSS_POINTS for y in GAUSS_POINTS for z in GAUSS_POINTS]
    return np.ascontiguousarray(grads), float(np.prod(mesh.h)) / 8.0

@compiled()
def _stress(H, lam, mu, model):  # pragma: no cover - compiled
    """Second Piola S and ℂ = ∂S/∂E (3,3,3,3) at one point of displacement gradient H.

    Everything is formed from H = F − I, never as a difference with I: at strains of 1e-7,
    ½(FᵀF − I) would keep only 9 digits (and Newton would stall there on small loads)."""
    eye = np.eye(3)
    E = 0.5 * (H + H.T + H.T @ H)
    D = np.zeros((3, 3, 3, 3))
    if model == 0:
        S = lam * np.trace(E) * eye + 2.0 * mu * E
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    for m in range(3):
                        D[i, j, k, m] = (lam * eye[i, j] * eye[k, m]
                                         + mu * (eye[i, k] * eye[j, m] + eye[i, m] * eye[j, k]))
    else:
        tr = np.trace(H)
        J_minus_1 = tr + 0.5 * (tr * tr - np.trace(H @ H)) + np.linalg.det(H)
        if J_minus_1 <= -1.0:
            S = np.full((3, 3), np.nan)
            return S, D
        Ci = np.linalg.inv(eye + 2.0 * E)
        lnJ = np.log1p(J_minus_1)
        S = Ci @ (2.0 * mu * E + lam * lnJ * eye)    # = μ(I − C⁻¹) + λ ln J C⁻¹
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    for m in range(3):
                        D[i, j, k, m] = (lam * Ci[i, j] * Ci[k, m] + (mu - lam * lnJ)
                                         * (Ci[i, k] * Ci[j, m] + Ci[i, m] * Ci[j, k]))
    return S, D


@compiled(parallel=True)
def element_terms(elements, u, alpha, G, w, lam, mu, model, want_tangent):  # pragma: no cover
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
            H = ue.T @ g
            F = np.eye(3) + H
            S, D = _stress(H, lam[e], mu[e], model)
            P = F @ S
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


