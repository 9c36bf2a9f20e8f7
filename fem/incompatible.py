"""Wilson's incompatible modes in the nonlinear brick: each brick's nine bubble amplitudes
solve its own equilibrium, so the internal force stays a function of the nodal displacements.

With ``"q1-incompatible"`` the displacement of a brick is Σₐ Nₐ uₐ + Σₖ Pₖ αₖ with the bubbles
Pₖ of :mod:`fem.element`; for given nodal u each brick's α solves ∂W/∂α = 0 by Newton's method
(:func:`bubble_newton`), and the tangent is the condensed Kuu − Kuα Kαα⁻¹ Kαu — at rest exactly
the linear element's K. (Reduced StVK takes the element's K and the paper's brick's higher
terms: :meth:`modal.nonlinear.ReducedStVK.from_basis` says why.)
"""

from __future__ import annotations

import numpy as np

from .continuum import brick_rule, displacement_gradients, element_terms, law_arrays
from .errors import VoxmodalError
from .material import Material
from .mesh import VoxelMesh

#: bubble Newton per brick: stop when the step is below this fraction of the brick's motion
#: (or of its size: a brick at rest under an active stress has no motion to compare with)
BUBBLE_RTOL = 1e-12
BUBBLE_MAX_NEWTON = 50
#: a bubble step is halved where it inverts the brick or raises its residual this much
BUBBLE_GROWTH = 10.0


def has_bubbles(material: Material) -> bool:
    """Whether ``material``'s element has bubbles (``"q1-incompatible"``); a one-line error for
    ``"q1-bbar"``, which has no nonlinear counterpart (:func:`fem.continuum.brick_rule` says
    why)."""
    if material.element == "q1-bbar":
        raise VoxmodalError("element 'q1-bbar' has no nonlinear counterpart (its exact split "
                            "softens in compression): use 'q1-sri', its stable relative, or "
                            "'q1' or 'q1-incompatible'")
    return material.element == "q1-incompatible"


def _descent_steps(Kaa: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Newton's steps (n, 3, 3) on the bubbles, each brick's Kαα shifted to be positive
    definite where it is not (a brick near inversion): a descent step instead of a climb."""
    Kaa = 0.5 * (Kaa + np.swapaxes(Kaa, 1, 2))
    eig = np.linalg.eigvalsh(Kaa)
    shift = np.where(eig[:, 0] > 1e-3 * eig[:, -1], 0.0,
                     1e-3 * np.abs(eig[:, -1]) - np.minimum(eig[:, 0], 0.0))
    steps = np.linalg.solve(Kaa + shift[:, None, None] * np.eye(9), r[..., None])[..., 0]
    return steps.reshape(-1, 3, 3), shift > 0


def bubble_newton(elements, u, G, w, mix, props, params, model):
    """Each brick's bubble amplitudes (n_e, 3, 3) at its own equilibrium, and the (force,
    tangent) of the 33 parameters there. Newton's step is halved (up to 8 times) where it
    inverts the brick or raises the bubbles' residual :data:`BUBBLE_GROWTH`-fold. A brick
    whose bubbles do not settle (or that inverts) gets NaN forces, which the global line search
    cuts."""
    alpha = np.zeros((len(elements), 3, 3))
    ue = u[elements]
    size = float(np.abs(G).max()) ** -1               # ~ the brick's smallest edge
    motion = np.abs(ue - ue.mean(axis=1, keepdims=True)).max(axis=(1, 2)) + 1e-3 * size
    active = np.ones(len(elements), bool)
    fe, Ke = element_terms(elements, u, alpha, G, w, mix, props, params, model, True)
    for _ in range(BUBBLE_MAX_NEWTON):
        idx = np.flatnonzero(active)
        bad = ~np.isfinite(fe[idx]).all(axis=1)
        step, shifted = np.zeros((len(idx), 3, 3)), np.zeros(len(idx), bool)
        good = idx[~bad]
        if len(good):
            step[~bad], shifted[~bad] = _descent_steps(Ke[good, 24:, 24:], fe[good, 24:])
        settled = ~bad & ~shifted & (np.abs(step).max(axis=(1, 2), initial=0.0)
                                     <= BUBBLE_RTOL * motion[idx])
        # or a residual at round-off of the brick's own forces (a brick at rest under an
        # active stress: its Kαα may be indefinite, and there is nothing to solve)
        with np.errstate(invalid="ignore"):
            settled |= ~bad & (np.abs(fe[idx, 24:]).max(axis=1)
                               <= 1e-13 * np.abs(fe[idx, :24]).max(axis=1))
        pending = np.flatnonzero(~bad & ~settled)         # positions in idx: still moving
        before = np.linalg.norm(fe[idx, 24:], axis=1)
        length = 1.0
        for _cut in range(9):
            at = idx[pending]
            trial = alpha[at] - length * step[pending]
            f_t, K_t = element_terms(elements[at], u, trial, G, w, mix, props[at], params,
                                     model, True)
            better = np.linalg.norm(f_t[:, 24:], axis=1) <= BUBBLE_GROWTH * before[pending]
            keep = better | (_cut == 8)
            alpha[at[keep]], fe[at[keep]], Ke[at[keep]] = trial[keep], f_t[keep], K_t[keep]
            pending, length = pending[~keep], 0.5 * length
            if not len(pending):
                break
        active[idx[settled | bad]] = False
        if not active.any():
            break
    fe[active] = np.nan
    return alpha, fe, Ke


def condensed_terms(elements, u, G, w, mix, props, params, model, tangent):
    """Nodal forces (n_e, 24) and, with ``tangent``, the condensed tangents (n_e, 24, 24)."""
    _, fe, Ke = bubble_newton(elements, u, G, w, mix, props, params, model)
    Kua = Ke[:, :24, 24:]
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(fe).all(axis=1)
        Kaa = np.where(bad[:, None, None], np.eye(9), Ke[:, 24:, 24:])
        solved = np.linalg.solve(Kaa, np.concatenate([fe[:, 24:, None],
                                                      np.swapaxes(Kua, 1, 2)], axis=2))
    f = fe[:, :24] - (Kua @ solved[:, :, :1])[..., 0]    # the residual's own α correction
    f[bad] = np.nan
    if not tangent:
        return f, np.zeros((1, 24, 24))
    return f, Ke[:, :24, :24] - Kua @ solved[:, :, 1:]


def element_gradients(mesh: VoxelMesh, material: Material, u, model="stvk") -> np.ndarray:
    """(n_e, 8, 3, 3) displacement gradients at the Gauss points with the material's element:
    the nodal ones (:func:`displacement_gradients`), plus each brick's bubbles at their
    equilibrium for ``"q1-incompatible"`` — the strains the energy and the stress see."""
    if not has_bubbles(material):
        return displacement_gradients(mesh, u)
    props, params, number = law_arrays(material, mesh.n_elements, model)
    G, w, mix = brick_rule(mesh, material)
    elements = np.ascontiguousarray(mesh.elements, np.int64)
    u = np.ascontiguousarray(np.asarray(u, float).reshape(-1, 3))
    alpha, _, _ = bubble_newton(elements, u, G, w, mix, props, params, number)
    ue = np.concatenate([u[elements], alpha], axis=1)
    return np.einsum("eai,qaj->eqij", ue, G)
