"""Reduced St. Venant–Kirchhoff: the exact internal force of u = U q as polynomials in q.

At a Gauss point the Green strain of u = U q is E = Σᵢ qᵢ εᵢ + Σ_{i≤j} qᵢqⱼ b̃ᵢⱼ, with εᵢ the
symmetric gradient of column i and b̃ᵢⱼ = sym(Hᵢᵀ Hⱼ) (halved on the diagonal). The StVK energy
density ½λ(tr E)² + μ E:E is ½|ζ(E)|² for the linear map ζ(X) = (√(wλ) tr X, √(2wμ) X in
Voigt form), so over all Gauss points

    W(q) = ½ qᵀ K q + qᵀ A z + ½ zᵀ B z,    z = (qᵢ qⱼ)_{i≤j},

with K = LᵀL, A = LᵀQ, B = QᵀQ for the stacked maps L (of q) and Q (of z): a quartic energy,
cubic force and quadratic tangent with no pass over the mesh. This is Barbič & James's
precomputation (2005) formed by one matrix product per chunk of bricks; the cubic and quartic
parts are then kept by their unique monomials (:mod:`.polynomial`), whose gradient is two
multiply-adds per coefficient over a megabyte at r = 48.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numba
import numpy as np

from voxmodal import fem
from voxmodal.fem.assemble import stiffness
from voxmodal.fem.hyperelastic import gauss_gradients
from voxmodal.fem.kernels import compiled

from . import polynomial

#: √2 on the shear terms makes the Voigt dot product the tensor double contraction
_VOIGT = ((0, 0, 1.0), (1, 1, 1.0), (2, 2, 1.0), (0, 1, np.sqrt(2)), (0, 2, np.sqrt(2)),
          (1, 2, np.sqrt(2)))


def _features(X: np.ndarray, s_lam: np.ndarray, s_mu: np.ndarray) -> np.ndarray:
    """ζ of symmetric tensors X (n, c, 3, 3) at n Gauss points → (n, 7, c)."""
    tr = np.trace(X, axis1=-2, axis2=-1) * s_lam[:, None]
    voigt = [X[:, :, i, j] * (f * s_mu[:, None]) for i, j, f in _VOIGT]
    return np.stack([tr] + voigt, axis=1)


@compiled(parallel=True)
def _pair_features(H, s_lam, s_mu, iu, ju, half):  # pragma: no cover - compiled
    """ζ(b̃_p) for every Gauss point n and pair p = (iu, ju): rows 7n … 7n+6 of (7n, P)."""
    n, P = H.shape[0], iu.size
    out = np.empty((7 * n, P))
    r2 = np.sqrt(2.0)
    for g in numba.prange(n):
        for p in range(P):
            a, b = H[g, iu[p]], H[g, ju[p]]
            M = np.zeros((3, 3))                       # Hₐᵀ H_b
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for k in range(3):
                        acc += a[k, i] * b[k, j]
                    M[i, j] = acc
            c = half[p]
            out[7 * g, p] = c * s_lam[g] * (M[0, 0] + M[1, 1] + M[2, 2])
            for v, (i, j) in enumerate(((0, 0), (1, 1), (2, 2))):
                out[7 * g + 1 + v, p] = c * s_mu[g] * M[i, j]
            for v, (i, j) in enumerate(((0, 1), (0, 2), (1, 2))):
                out[7 * g + 4 + v, p] = c * s_mu[g] * r2 * 0.5 * (M[i, j] + M[j, i])
    return out


@dataclass(frozen=True, eq=False)
class ReducedStVK:
    """W, f and ∂f/∂q of the reduced StVK model on the columns of ``basis``.

    Attributes
    ----------
    basis : (n_dofs, r) the columns U (mass-orthonormal for the dynamics)
    stiffness : (r, r) Uᵀ K U
    cubic : the energy's cubic part by its unique monomials, (C(r+2, 3),) (:mod:`.polynomial`)
    quartic : the quartic part likewise, (C(r+3, 4),)
    seconds : the precomputation's cost
    """

    basis: np.ndarray
    stiffness: np.ndarray
    cubic: np.ndarray
    quartic: np.ndarray
    seconds: float = 0.0
    meta: dict = field(default_factory=dict)

    @property
    def size(self) -> int:
        return self.stiffness.shape[0]

    @cached_property
    def square_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The tangent's tables (:func:`.polynomial.squares`), made on first use."""
        return polynomial.squares(self.cubic, self.quartic)

    @classmethod
    def from_basis(cls, mesh: fem.VoxelMesh, material: fem.Material, basis: np.ndarray,
                   chunk: int = 512) -> ReducedStVK:
        """Precompute the polynomial coefficients of ``mesh``'s StVK energy on ``basis``.

        With the paper's brick (``"q1"``) the force is the full model's on u = U q exactly.
        With ``"q1-incompatible"`` the full model's bubbles solve each brick's nonlinear
        equilibrium, which no polynomial in q holds (and ``"q1-sri"``'s λ term is the paper's
        brick's only at rest); the model then
        takes its cubic and quartic terms from the paper's brick (objective: a rigid rotation
        still costs nothing at that order) and its quadratic term from the element, Uᵀ K U,
        so its tangent at rest is the element's. Measured on an 8-brick, one-brick-thick
        cantilever against the full incompatible reference with a complete basis: 1.3% at a
        tip deflection of 43% of its length, 0.14% at 13% (bubbles following u linearly
        instead: 20% and 4.3% — not objective).

        Examples
        --------
        >>> import numpy as np
        >>> from voxmodal import fem
        >>> from voxmodal.fem.hyperelastic import internal_force
        >>> mesh = fem.VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
        >>> U = np.random.default_rng(1).normal(size=(mesh.n_dofs, 3))
        >>> q1 = fem.Material(element="q1")
        >>> model = ReducedStVK.from_basis(mesh, q1, U)
        >>> q = np.array([0.01, -0.02, 0.005])
        >>> full = U.T @ internal_force(mesh, q1, (U @ q).reshape(-1, 3)).ravel()
        >>> bool(np.allclose(model.force(q), full, rtol=1e-10))
        True
        """
        t0 = time.perf_counter()
        U = np.asarray(basis, float)
        r = U.shape[1]
        iu, ju, _ = polynomial.pair_index(r)     # the pair order the tables assume
        half = np.where(iu == ju, 0.5, 1.0)      # z counts each off-diagonal pair once
        element_K = stiffness(mesh, material) if material.element != "q1" else None
        G, w = gauss_gradients(mesh)
        lam, mu = material.lame(mesh.n_elements)
        Un = U.reshape(mesh.n_nodes, 3, r)
        K = np.zeros((r, r))
        A = np.zeros((r, iu.size))
        B = np.zeros((iu.size, iu.size))
        for e0 in range(0, mesh.n_elements, chunk):
            el = mesh.elements[e0:e0 + chunk]
            H = np.einsum("eaic,qaj->eqcij", Un[el], G).reshape(-1, r, 3, 3)
            s_lam = np.repeat(np.sqrt(w * lam[e0:e0 + chunk]), 8)
            s_mu = np.repeat(np.sqrt(2 * w * mu[e0:e0 + chunk]), 8)
            eps = 0.5 * (H + np.swapaxes(H, -1, -2))
            L = _features(eps, s_lam, s_mu).reshape(-1, r)
            Q = _pair_features(np.ascontiguousarray(H), s_lam, s_mu, iu, ju, half)
            K += L.T @ L
            A += L.T @ Q
            B += Q.T @ Q
        cubic, quartic = polynomial.from_pair_forms(A, 0.5 * (B + B.T))
        if element_K is not None:          # the element's quadratic term (see above)
            K = U.T @ (element_K @ U)
        return cls(U, 0.5 * (K + K.T), cubic, quartic, time.perf_counter() - t0,
                   {"gauss_points": 8 * mesh.n_elements})

    def single(self) -> ReducedStVK:
        """This model with its cubic and quartic coefficients in float32: force and tangent read
        half the bytes and run twice the lanes — for live playback, whose iterations stop at a
        relative residual far above float32's resolution (and whose tangent is only the
        iteration matrix of a modified Newton)."""
        return replace(self, cubic=self.cubic.astype(np.float32),
                       quartic=self.quartic.astype(np.float32))

    def energy(self, q: np.ndarray) -> float:
        """W(q), joules."""
        q = np.asarray(q, float)
        return float(0.5 * q @ self.stiffness @ q) + polynomial.energy(self.cubic, self.quartic, q)

    def force(self, q: np.ndarray) -> np.ndarray:
        """∂W/∂q = Uᵀ f_int(U q), (r,)."""
        q = np.asarray(q, float)
        return self.stiffness @ q + polynomial.gradient(self.cubic, self.quartic, q)

    def tangent(self, q: np.ndarray) -> np.ndarray:
        """∂²W/∂q² = Uᵀ K_t(U q) U, (r, r), symmetric."""
        q = np.asarray(q, float)
        return self.stiffness + polynomial.hessian(self.cubic, self.quartic, q, self.square_rows)
