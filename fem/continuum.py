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


#: the selectively integrated brick's laws (``"q1-sri"``): at each of its 8 Gauss points the
#: law without its λ term (λ' = 0: μ and the fibres), at its centre, with the brick's volume
#: as weight, the λ term alone (μ' = 0, no fibres) — an exact split of the law's energy
_GAUSS_PART = np.diag([0.0, 1.0, 1.0, 1.0, 1.0])
_CENTRE_PART = np.zeros((5, 5))
_CENTRE_PART[0, 0] = 1.0


def points_per_brick(material) -> int:
    """n_q, the points of ``material``'s brick rule (:func:`brick_rule`): 8 Gauss points, and
    with ``"q1-sri"`` the brick's centre too."""
    return 9 if getattr(material, "element", "q1") == "q1-sri" else 8


def brick_rule(mesh: VoxelMesh, material) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quadrature of ``material``'s element: (shape gradients (n_q, n, 3) in world axes,
    weights (n_q,) in m³, each point's linear map (n_q, 5, 5) of a brick's law properties
    (λ, μ, a₀) to its own).

    ``"q1"`` and ``"q1-incompatible"``: the 8 Gauss points of the whole law (the latter with
    the bubbles' gradients). ``"q1-sri"``: the λ term λ/2 (ln J)² (StVK: λ/2 (tr E)²) at the
    brick's centre alone, the rest — μ/2 (tr C − 3) − μ ln J, the fibres — at its 8 Gauss
    points (selective reduced integration): at rest exactly the linear ``"q1-sri"`` brick, free
    of volumetric locking; with the full rule for both parts it would be the ``"q1"`` brick's
    law, unchanged. Each part is stable on its own: the Gauss points' law stiffens under any
    volume change ((2μ/3) J^⅔ > 0 along a dilatation). (The exact split behind B-bar,
    λ/2 t² = −μ/3 t² + κ/2 t², is not: its Gauss points' part softens in compression, and the
    8× phantom's activation ramp diverged within 9 ms on it, at ν = 0.49 and 0.499 alike;
    ``"q1-bbar"`` is refused in the nonlinear reference.)

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((1, 1, 1), bool), 0.01)
    >>> G, w, mix = brick_rule(mesh, fem.Material(element="q1-sri"))
    >>> G.shape, round(float(w[8]) * 1e6, 12), (mix[:, :2] @ [5.0, 3, 0, 0, 0]).tolist()[7:]
    ((9, 8, 3), 1.0, [[0.0, 3.0], [5.0, 0.0]])

    (the centre's weight is the brick's 1 cm³; the last Gauss point has (λ', μ') = (0, μ),
    the centre (λ, 0))
    """
    element = getattr(material, "element", "q1")
    G, w = gauss_gradients(mesh, element == "q1-incompatible")
    weights, mix = np.full(8, w), np.repeat(np.eye(5)[None], 8, axis=0)
    if points_per_brick(material) == 9:
        centre = shape_gradients(np.full(3, 0.5), mesh.h) @ np.asarray(mesh.direction, float).T
        G = np.concatenate([G, centre[None]])
        weights = np.append(weights, 8.0 * w)
        mix = np.concatenate([np.repeat(_GAUSS_PART[None], 8, axis=0), _CENTRE_PART[None]])
    return np.ascontiguousarray(G), weights, np.ascontiguousarray(mix)

@compiled(inline="always")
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


@compiled(inline="always")
def _det(H):  # pragma: no cover - compiled
    return (H[0, 0] * (H[1, 1] * H[2, 2] - H[1, 2] * H[2, 1])
            - H[0, 1] * (H[1, 0] * H[2, 2] - H[1, 2] * H[2, 0])
            + H[0, 2] * (H[1, 0] * H[2, 1] - H[1, 1] * H[2, 0]))


@compiled(inline="always")
def _law(H, props, params, model, want_tangent, S, D, work):  # pragma: no cover - compiled
    """Second Piola S (3, 3) and, with ``want_tangent``, ℂ = ∂S/∂E (3, 3, 3, 3) into ``S`` and
    ``D`` at one point of displacement gradient H, for a brick's ``props`` (λ, μ, a₀) and the
    law's ``params``; ``work`` (3, 3, 3) is scratch. S is NaN where the point is inverted.

    Nothing is allocated: a kernel calls this at every Gauss point (allocating its 3 × 3
    temporaries took 5× the arithmetic). Everything is formed from H = F − I, never as a
    difference with I: at strains of 1e-7, ½(FᵀF − I) would keep only 9 digits (and Newton
    would stall there on small loads)."""
    E, Fi, Ci = work[0], work[1], work[2]
    lam, mu = props[0], props[1]
    for i in range(3):
        for j in range(3):
            acc = H[i, j] + H[j, i]
            for k in range(3):
                acc += H[k, i] * H[k, j]
            E[i, j] = 0.5 * acc
    if model == 0:
        tr = E[0, 0] + E[1, 1] + E[2, 2]
        for i in range(3):
            for j in range(3):
                S[i, j] = 2.0 * mu * E[i, j] + (lam * tr if i == j else 0.0)
                for k in range(3 if want_tangent else 0):
                    for m in range(3):
                        D[i, j, k, m] = (lam * (i == j) * (k == m)
                                         + mu * ((i == k) * (j == m) + (i == m) * (j == k)))
        return
    tr = H[0, 0] + H[1, 1] + H[2, 2]
    tr_hh = 0.0
    for i in range(3):
        for j in range(3):
            tr_hh += H[i, j] * H[j, i]
    J_minus_1 = tr + 0.5 * (tr * tr - tr_hh) + _det(H)
    if not -1.0 < J_minus_1 < 1e300:       # inverted, or a NaN/inf trial: no inverse
        S[:, :] = np.nan
        if want_tangent:
            D[:, :, :, :] = np.nan
        return
    J = 1.0 + J_minus_1
    for i in range(3):                     # F⁻¹ = cof(F)ᵀ / J: no LU to raise on a bad trial
        for j in range(3):
            a, b, c, d = (j + 1) % 3, (j + 2) % 3, (i + 1) % 3, (i + 2) % 3
            Fi[i, j] = ((H[a, c] + (a == c)) * (H[b, d] + (b == d))
                        - (H[a, d] + (a == d)) * (H[b, c] + (b == c))) / J
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += Fi[i, k] * Fi[j, k]
            Ci[i, j] = acc
    lnJ = np.log1p(J_minus_1)
    for i in range(3):                     # S = C⁻¹(2μE + λ ln J I) = μ(I − C⁻¹) + λ ln J C⁻¹
        for j in range(3):
            acc = lam * lnJ * Ci[i, j]
            for k in range(3):
                acc += 2.0 * mu * Ci[i, k] * E[k, j]
            S[i, j] = acc
            for k in range(3 if want_tangent else 0):
                for m in range(3):
                    D[i, j, k, m] = (lam * Ci[i, j] * Ci[k, m] + (mu - lam * lnJ)
                                     * (Ci[i, k] * Ci[j, m] + Ci[i, m] * Ci[j, k]))
    if model == _ACTIVE:
        _add_fibres(E, props[2:], params, S, D, want_tangent)


@compiled(inline="always")
def _first_piola(H, S, P):  # pragma: no cover - compiled
    """P = F S, F = I + H."""
    for i in range(3):
        for j in range(3):
            acc = S[i, j]
            for m in range(3):
                acc += H[i, m] * S[m, j]
            P[i, j] = acc


@compiled(inline="always")
def _moduli(H, S, D, FD, A):  # pragma: no cover - compiled
    """A_iJkL = ∂P_iJ/∂F_kL = δik S_JL + F_iM ℂ_MJNL F_kN into ``A``; ``FD`` scratch."""
    for i in range(3):
        for J in range(3):
            for N in range(3):
                for L in range(3):
                    acc = D[i, J, N, L]
                    for M in range(3):
                        acc += H[i, M] * D[M, J, N, L]
                    FD[i, J, N, L] = acc
    for i in range(3):
        for J in range(3):
            for k in range(3):
                for L in range(3):
                    acc = (S[J, L] if i == k else 0.0) + FD[i, J, k, L]
                    for N in range(3):
                        acc += FD[i, J, N, L] * H[k, N]
                    A[i, J, k, L] = acc


@compiled(parallel=True)
def element_terms(elements, u, alpha, G, weights, mix, props, params, model,
                  want_tangent):  # pragma: no cover
    # G: (n_q, n, 3) gradients of n = 8 nodes (+ 3 bubbles, whose amplitudes are ``alpha``)
    # at the rule's points (brick_rule), their ``weights`` and maps ``mix`` of the props
    n_e, n = elements.shape[0], G.shape[1]
    fe = np.zeros((n_e, 3 * n))
    Ke = np.zeros((n_e if want_tangent else 1, 3 * n, 3 * n))
    for e in numba.prange(n_e):
        ue, H, S, P = np.empty((n, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        work, B = np.empty((3, 3, 3)), np.empty((n, 3, 3, 3))
        D, FD, A = np.empty((3, 3, 3, 3)), np.empty((3, 3, 3, 3)), np.empty((3, 3, 3, 3))
        own = np.empty(5)
        for a in range(8):
            for i in range(3):
                ue[a, i] = u[elements[e, a], i]
        for a in range(8, n):
            for i in range(3):
                ue[a, i] = alpha[e, a - 8, i]
        for q in range(G.shape[0]):
            g, w = G[q], weights[q]
            for k in range(5):
                acc = 0.0
                for m in range(5):
                    acc += mix[q, k, m] * props[e, m]
                own[k] = acc
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for a in range(n):
                        acc += ue[a, i] * g[a, j]
                    H[i, j] = acc
            _law(H, own, params, model, want_tangent, S, D, work)
            _first_piola(H, S, P)
            for a in range(n):
                for i in range(3):
                    acc = 0.0
                    for j in range(3):
                        acc += P[i, j] * g[a, j]
                    fe[e, 3 * a + i] += w * acc
            if not want_tangent:
                continue
            _moduli(H, S, D, FD, A)
            for a in range(n):           # B_aikL = g_aJ A_iJkL, then Ke += w B_aikL g_bL
                for i in range(3):
                    for k in range(3):
                        for L in range(3):
                            acc = 0.0
                            for J in range(3):
                                acc += g[a, J] * A[i, J, k, L]
                            B[a, i, k, L] = acc
            for a in range(n):
                for i in range(3):
                    for b in range(n):
                        for k in range(3):
                            acc = 0.0
                            for L in range(3):
                                acc += B[a, i, k, L] * g[b, L]
                            Ke[e, 3 * a + i, 3 * b + k] += w * acc
    return fe, Ke


@compiled()
def point_terms(gradients, q, weights, props, params, model,
                want_tangent):  # pragma: no cover - compiled
    """A reduced model's terms summed over weighted points: each point p has the basis's
    displacement gradient ``gradients[p]`` (9, r) (row 3i + J: ∂u_i/∂X_J), its ``weights[p]``
    and ``props[p]``. Returns the reduced force Σ_p w_p G_pᵀ vec P(G_p q) (r,) and, with
    ``want_tangent``, w_p A_p G_p (n_p, 9, r), whose product with the stacked G_p is the
    reduced tangent (left to BLAS). NaN where a point is inverted."""
    n_p, r = gradients.shape[0], gradients.shape[2]
    f = np.zeros(r)
    AG = np.zeros((n_p if want_tangent else 0, 9, r))
    H, S, P, work = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3, 3))
    D, FD, A = np.empty((3, 3, 3, 3)), np.empty((3, 3, 3, 3)), np.empty((3, 3, 3, 3))
    h = np.empty(9)
    for p in range(n_p):
        Gp = gradients[p]
        h[:] = 0.0
        for c in range(r):       # nine sums side by side: one sum at a time waits on each add
            qc = q[c]
            for x in range(9):
                h[x] += Gp[x, c] * qc
        for x in range(9):
            H[x // 3, x % 3] = h[x]
        _law(H, props[p], params, model, want_tangent, S, D, work)
        _first_piola(H, S, P)
        w = weights[p]
        for x in range(9):
            s = w * P[x // 3, x % 3]
            for c in range(r):
                f[c] += s * Gp[x, c]
        if not want_tangent:
            continue
        _moduli(H, S, D, FD, A)
        for x in range(9):
            for y in range(9):
                s = w * A[x // 3, x % 3, y // 3, y % 3]
                for c in range(r):
                    AG[p, x, c] += s * Gp[y, c]
    return f, AG


@compiled(parallel=True)
def point_stresses(H, props, params, model):  # pragma: no cover - compiled
    """First Piola stresses (n_p, 3, 3) at displacement gradients ``H`` (n_p, 3, 3)."""
    out = np.empty_like(H)
    for p in numba.prange(H.shape[0]):
        S, D, work = np.empty((3, 3)), np.empty((1, 1, 1, 1)), np.empty((3, 3, 3))
        _law(H[p], props[p], params, model, False, S, D, work)
        _first_piola(H[p], S, out[p])
    return out


def displacement_gradients(mesh: VoxelMesh, u) -> np.ndarray:
    """(n_e, 8 Gauss points, 3, 3) displacement gradients H = ∇u (reference configuration)."""
    G, _ = gauss_gradients(mesh)
    return np.einsum("eai,qaj->eqij", np.asarray(u, float).reshape(-1, 3)[mesh.elements], G)




@compiled(parallel=True)
def point_derivatives(H, dH, props, params, model):  # pragma: no cover - compiled
    """The first Piola stresses' derivatives A : dH (n_p, 3, 3) at displacement gradients
    ``H`` in the directions ``dH`` (both (n_p, 3, 3)): the tangent applied to one direction."""
    out = np.empty_like(H)
    for p in numba.prange(H.shape[0]):
        S, D, work = np.empty((3, 3)), np.empty((3, 3, 3, 3)), np.empty((3, 3, 3))
        FD, A = np.empty((3, 3, 3, 3)), np.empty((3, 3, 3, 3))
        _law(H[p], props[p], params, model, True, S, D, work)
        _moduli(H[p], S, D, FD, A)
        for i in range(3):
            for J in range(3):
                acc = 0.0
                for k in range(3):
                    for L in range(3):
                        acc += A[i, J, k, L] * dH[p, k, L]
                out[p, i, J] = acc
    return out
