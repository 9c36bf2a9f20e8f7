"""Geometrically nonlinear bricks: total-Lagrangian hex8, 2×2×2 Gauss points, St. Venant–
Kirchhoff or compressible neo-Hookean, with the consistent tangent — the full reference for
large deformation.

At a Gauss point of a brick, F = I + Σₐ uₐ ⊗ ∇Nₐ (gradients in the reference configuration)
and the first Piola stress P = F S gives the internal force fₐ = Σ_q w_q P ∇Nₐ:

* ``"stvk"``:  S = λ tr(E) I + 2μ E,  E = ½(FᵀF − I);
* ``"neo-hookean"``:  S = μ (I − C⁻¹) + λ ln J C⁻¹,  C = FᵀF, J = det F

(both are linear elasticity with the same λ, μ at small strain). The tangent ∂f/∂u uses
∂P/∂F = δᵢₖ S_JL + F_iM ℂ_MJNL F_kN with each model's ℂ = ∂S/∂E, assembled like K. Static
equilibrium is found by load stepping and Newton's method with a backtracking line search
(:func:`solve_nonlinear`); every step's residual is checked.

The material's element technology carries over: with ``"q1-incompatible"`` the displacement of
a brick is Σₐ Nₐ uₐ + Σₖ Pₖ αₖ with Wilson's bubbles Pₖ (:mod:`fem.element`), and each brick's
nine amplitudes α solve its own equilibrium ∂W/∂α = 0 by Newton's method for the given nodal u
(:func:`fem.incompatible.bubble_newton`), so the internal force stays a function of u alone;
the tangent is the condensed Kuu − Kuα Kαα⁻¹ Kαu, at rest exactly the linear element's K.
With ``"q1-sri"`` the law's λ term is integrated at each brick's centre alone and the rest at
its Gauss points (:func:`fem.continuum.brick_rule`): at rest exactly the linear brick's K, and
free of volumetric locking as ν → 0.5. ``"q1-bbar"`` has no nonlinear counterpart here and is
refused with one line.

>>> import numpy as np
>>> from voxmodal import fem
>>> mesh = fem.VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
>>> R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])            # a rotation by 90°
>>> u = mesh.nodes @ R.T - mesh.nodes
>>> bool(np.abs(internal_force(mesh, fem.Material(), u)).max() < 1e-9)   # objectivity
True
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .bc import BoundaryConditions
from .continuum import (
    MODELS,
    brick_rule,
    displacement_gradients,
    element_terms,
    gauss_gradients,
    law_arrays,
)
from .errors import VoxmodalError
from .incompatible import condensed_terms, element_gradients, has_bubbles
from .material import Material
from .mesh import VoxelMesh
from .muscle import ActiveMuscle

#: what other modules import from here
__all__ = ["MODELS", "BrickKernel", "displacement_gradients", "element_gradients",
           "gauss_gradients", "green_strain", "has_bubbles", "internal_force", "inverted_bricks",
           "line_search", "solve_nonlinear", "symmetric_lu", "tangent", "volume_change",
           "NonlinearResult"]


@dataclass(frozen=True, eq=False)
class BrickKernel:
    """The compiled brick law of ``model`` on some bricks, with everything but the displacement
    prepared once: what the bubbles' condensation and the full model's passes evaluate.

    ``elements`` (n_e, 8) index the nodes of the displacement ``terms`` is given; for a subset
    of a mesh's bricks (:meth:`of` with ``bricks``) they are renumbered onto the subset's own
    ``nodes`` (indices into the mesh's), in order.
    """

    elements: np.ndarray
    nodes: np.ndarray
    G: np.ndarray
    weights: np.ndarray
    mix: np.ndarray
    props: np.ndarray
    params: np.ndarray
    number: int
    enhanced: bool

    @classmethod
    def of(cls, mesh: VoxelMesh, material: Material, model, bricks=None) -> BrickKernel:
        """The kernel of ``mesh``'s bricks (all, or the indices ``bricks``) under ``model``."""
        props, params, number = law_arrays(material, mesh.n_elements, model)
        enhanced = has_bubbles(material)
        G, weights, mix = brick_rule(mesh, material)
        elements = np.asarray(mesh.elements, np.int64)
        nodes = np.arange(mesh.n_nodes)
        if bricks is not None:
            bricks = np.asarray(bricks, np.int64)
            nodes, local = np.unique(elements[bricks], return_inverse=True)
            elements, props = local.reshape(-1, 8), props[bricks]
        return cls(np.ascontiguousarray(elements), nodes, G, weights, mix,
                   np.ascontiguousarray(props), params, number, enhanced)

    def terms(self, u, tangent: bool, params=None, bubbles=None):
        """Each brick's nodal forces (n_e, 24) and, with ``tangent``, tangents (n_e, 24, 24),
        at nodal displacements ``u`` (n_nodes, 3) with the law's ``params`` (default: the
        model's own; an :class:`~fem.muscle.ActiveMuscle`'s ``params()`` at another
        activation). With bubbles, each brick's own equilibrium condenses them — unless their
        amplitudes ``bubbles`` (n_e, 3, 3) are given: then the forces and tangents of all 33
        parameters there, (n_e, 33) and (n_e, 33, 33)."""
        u = np.ascontiguousarray(np.asarray(u, float).reshape(-1, 3))
        params = self.params if params is None else params
        args = self.elements, u, self.G, self.weights, self.mix, self.props, params, self.number
        if self.enhanced and bubbles is None:
            return condensed_terms(*args, tangent)
        if bubbles is None:
            bubbles = np.zeros((len(self.elements), 0, 3))
        return element_terms(self.elements, u, np.ascontiguousarray(bubbles, float),
                             *args[2:], tangent)


def _terms(mesh: VoxelMesh, material: Material, u, model, tangent: bool):
    kernel = BrickKernel.of(mesh, material, model)
    fe, Ke = kernel.terms(u, tangent)
    dofs = (3 * kernel.elements[:, :, None] + np.arange(3)).reshape(-1, 24)
    return dofs, fe, Ke


def internal_force(mesh: VoxelMesh, material: Material, u, model: str | ActiveMuscle = "stvk",
                   magnitude: bool = False):
    """(n_nodes, 3) internal nodal forces of displacement ``u`` (n_nodes, 3), newtons.

    With ``magnitude``, also the sums of the bricks' |contributions| per DOF: what the sum
    cancels from, so 64 ε times it is the round-off floor of the force (and of a residual).
    """
    dofs, fe, _ = _terms(mesh, material, u, model, False)
    f = np.bincount(dofs.ravel(), fe.ravel(), minlength=mesh.n_dofs).reshape(-1, 3)
    if not magnitude:
        return f
    return f, np.bincount(dofs.ravel(), np.abs(fe).ravel(), minlength=mesh.n_dofs)


def tangent(mesh: VoxelMesh, material: Material, u,
            model: str | ActiveMuscle = "stvk") -> sp.csr_matrix:
    """The consistent tangent stiffness ∂f/∂u at ``u`` (3N × 3N CSR)."""
    dofs, _, Ke = _terms(mesh, material, u, model, True)
    rows = np.repeat(dofs, 24, axis=1).ravel()
    cols = np.tile(dofs, (1, 24)).ravel()
    K = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(mesh.n_dofs, mesh.n_dofs))
    return K


def volume_change(mesh: VoxelMesh, u) -> float:
    """(deformed − undeformed) / undeformed volume of the body displaced by ``u`` (n_nodes, 3):
    ∫ det(I + ∇u) by the 2×2×2 rule, which is exact for trilinear bricks.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((2, 2, 2), bool), 0.01)
    >>> round(volume_change(mesh, 0.1 * mesh.nodes), 12)      # 10% stretch each way
    0.331
    """
    J = np.linalg.det(np.eye(3) + displacement_gradients(mesh, u))
    return float(J.mean() - 1.0)      # every Gauss point carries the same weight

def green_strain(H: np.ndarray) -> np.ndarray:
    """E = ½(H + Hᵀ + HᵀH) for displacement gradients H (…, 3, 3), formed from H itself."""
    Ht = np.swapaxes(H, -1, -2)
    return 0.5 * (H + Ht + Ht @ H)


@dataclass
class NonlinearResult:
    """Displacement at each load step, Newton's residual history, and the cost."""

    loads: np.ndarray                       # load factors reached (0 … 1]
    displacements: list = field(default_factory=list)   # (n_nodes, 3) per load step
    residuals: list = field(default_factory=list)       # per step: relative residuals
    increments: list = field(default_factory=list)      # per step: ‖Δu‖/‖u‖ per iteration
    seconds: float = 0.0

    @property
    def displacement(self) -> np.ndarray:
        return self.displacements[-1]

    def displacement_at(self, load: float) -> np.ndarray:
        """The equilibrium whose load factor is nearest ``load`` (a stop asked of the solve
        lands on it exactly)."""
        return self.displacements[int(np.argmin(abs(self.loads - load)))]


def _floor(mesh, material, u, model, free) -> float:
    _, magnitude = internal_force(mesh, material, u.reshape(-1, 3), model, magnitude=True)
    return 64 * np.finfo(float).eps * float(np.linalg.norm(magnitude[free]))


def line_search(residual, u, du, free, r, tries: int = 8, growth: float = 1e3):
    """The step length along Newton's ``du``: the full step unless the residual there is not
    finite (e.g. an inverted neo-Hookean brick: halved) or grew more than ``growth``-fold;
    then secant updates on g(α) = du·r(u + α du), the slope of the potential energy along du,
    clipped to [0.1, 1], until |g| halves. The residual norm is a poor merit function here: the
    first Newton step of a bending beam or of the phantom's sheet raises it 25–70-fold and then
    converges quadratically, and cutting that step stalls. Returns (step, residual there)."""
    d = du[free]
    g0 = float(d @ r)
    step, g_prev, a_prev = 1.0, g0, 0.0
    trial = r
    for _ in range(tries):
        trial = residual(u + step * du)
        if not np.all(np.isfinite(trial)):
            step *= 0.5
            continue
        g = float(d @ trial)
        if np.linalg.norm(trial) <= growth * np.linalg.norm(r) or abs(g) <= 0.5 * abs(g0):
            return step, trial
        secant = step - g * (step - a_prev) / (g - g_prev) if g != g_prev else step
        a_prev, g_prev = step, g
        step = float(np.clip(secant, 0.1, 1.0))
    if not np.all(np.isfinite(trial)):
        raise VoxmodalError("Newton: every trial step inverts a brick (J ≤ 0): take more "
                            "load steps")
    return step, trial


def solve_nonlinear(mesh: VoxelMesh, material: Material, bc: BoundaryConditions,
                    model: str | ActiveMuscle = "stvk", steps: int = 10, rtol: float = 1e-9,
                    max_newton: int = 25, max_cuts: int = 12,
                    stops=(), progress=None, prescribed=None, activation=None,
                    start=None) -> NonlinearResult:
    """Static equilibrium f_int(u) = s·f_ext up to s = 1 (dead loads) by Newton's method, in
    ``steps`` equal load increments to start with; the steps also land on each load factor in
    ``stops`` (0 < s < 1), whose equilibria are then among ``displacements`` at ``loads``.

    A step ends when ‖r‖ ≤ ``rtol`` ‖f_ext‖ on the free DOFs — a step onto a stop at ``rtol``
    times its own load, s‖f_ext‖ (its equilibrium is a result, e.g. a snapshot) — or at the
    round-off floor of the internal force (64 ε ‖Σ|fₑ|‖: a tiny load on a stiff body cannot do
    better). A step whose Newton iteration does not get there in ``max_newton`` iterations is
    retried from the last equilibrium with half the increment (after a quick step the
    increment grows again); after ``max_cuts`` halvings it raises, naming the load factor
    reached. An equilibrium with an inverted brick (det F ≤ 0 at a Gauss point, which StVK's
    energy allows) is not accepted: the step is cut like one that did not converge.

    With an :class:`~fem.muscle.ActiveMuscle` as ``model`` the activation rises with the load
    factor too, a(s) = s · ``model.activation`` (continuation in activation; ``stops`` then give
    the equilibria of an activation sweep), and the residual is measured against the larger of
    ‖f_ext‖ and the full activation's internal force at rest.

    The held DOFs move with the load factor to ``prescribed(s)`` ((n_nodes, 3) values; by
    default s × ``bc.values``, e.g. a joint turning, :meth:`fem.joint.Joint.prescribed`): each
    step starts from the last equilibrium with the held DOFs moved and the free ones following
    by the tangent's linear response, and the residual is also measured against the supports'
    reactions to the linear response of the whole motion.

    ``activation`` (a function of s; an ActiveMuscle only) replaces a(s) = s · activation,
    and ``start`` (n_nodes, 3), an equilibrium at s = 0 with the held DOFs at
    ``prescribed(0)``, the rest shape: a joint turned at a constant activation, say, from the
    activated muscle's equilibrium (a = 1 throughout, ``prescribed`` turning it).

    ``progress``, if given, is called with the load factor reached after every equilibrium.
    """
    if activation is not None and not isinstance(model, ActiveMuscle):
        raise VoxmodalError("solve_nonlinear: an activation path needs an "
                            "fem.muscle.ActiveMuscle model")
    level = (lambda x: x * model.activation) if activation is None else activation
    at = (lambda x: model.with_activation(float(level(x)))) if isinstance(
        model, ActiveMuscle) else (lambda x: model)
    stops = sorted(float(x) for x in stops)
    if any(not 0 < x < 1 for x in stops):
        raise VoxmodalError(f"solve_nonlinear: stops {stops}: need load factors in (0, 1)")
    t0 = time.perf_counter()
    f_ext = np.asarray(bc.forces, float).ravel()
    free, held = bc.free_dofs, bc.fixed_dofs
    moved = (lambda x: x * np.asarray(bc.values, float).ravel()) if prescribed is None else (
        lambda x: np.asarray(prescribed(x), float).ravel())
    scale = _reference_scale(mesh, material, model, f_ext, moved(1.0), free, held)
    u = np.zeros(mesh.n_dofs) if start is None else np.asarray(start, float).ravel().copy()
    if u.shape != (mesh.n_dofs,) or np.any(u[held] != moved(0.0)[held]):
        raise VoxmodalError(f"solve_nonlinear: start must be ({mesh.n_nodes}, 3) with the held "
                            "DOFs at prescribed(0)")
    s, increment, cuts = 0.0, 1.0 / steps, 0
    result = NonlinearResult(np.empty(0))
    loads = []
    while s < 1.0 - 1e-12:
        target = min([1.0, s + increment] + [x for x in stops if x > s + 1e-12][:1])
        step_rtol = rtol * target if target in stops else rtol
        first = u
        if np.any(moved(target)[held] != u[held]):
            try:
                first = _lift(mesh, material, at(target), u, moved(target), free, held)
            except RuntimeError:           # a singular tangent: cut the increment
                first = None
        converged, trial, history, steps_taken = (False, u, [np.inf], []) if first is None \
            else _newton(mesh, material, at(target), f_ext, free, scale, first, target,
                         step_rtol, max_newton)
        if not converged:
            cuts += 1
            if cuts > max_cuts:
                what = (f"activation {level(s):.3g}" if isinstance(model, ActiveMuscle)
                        and activation is None and prescribed is None else
                        f"load factor {s:.3g}")
                raise VoxmodalError(f"Newton did not converge beyond {what} (relative "
                                    f"residual {history[-1]:.1e} with increment "
                                    f"{increment:.1e}): the reference stops here")
            increment *= 0.5
            continue
        u, s = trial, target
        loads.append(s)
        result.displacements.append(u.reshape(-1, 3).copy())
        result.residuals.append(history)
        result.increments.append(steps_taken)
        if progress is not None:
            progress(s)
        if len(history) <= 6:
            increment *= 1.5
    result.loads = np.array(loads)
    result.seconds = time.perf_counter() - t0
    return result


def _reference_scale(mesh, material, model, f_ext, values, free, held) -> float:
    """What the residual is measured against: the load on the free DOFs, an active muscle's
    full internal force at rest, and the supports' reactions to the held DOFs' ``values`` in
    linear response. Raises when all are zero."""
    scale = float(np.linalg.norm(f_ext[free]))
    rest = np.zeros((mesh.n_nodes, 3))
    if isinstance(model, ActiveMuscle):
        scale = max(scale, float(np.linalg.norm(internal_force(mesh, material, rest, model))))
    if np.any(values[held]):
        K = tangent(mesh, material, rest, "stvk").tocsr()
        lifted = _lift(mesh, material, "stvk", rest.ravel(), values, free, held, K)
        scale = max(scale, float(np.linalg.norm((K @ lifted)[held])))
    if scale == 0:
        raise VoxmodalError("solve_nonlinear: the load is zero on the free DOFs (and no "
                            "muscle is active, no held DOF moves)")
    return scale


def _lift(mesh, material, model, u, values, free, held, Kt=None) -> np.ndarray:
    """``u`` with its held DOFs moved to ``values`` and the free ones following by the
    tangent's linear response, K_ff Δu_f = −K_fh Δu_h (``Kt``: that tangent, CSR, if known)."""
    if Kt is None:
        Kt = tangent(mesh, material, u.reshape(-1, 3), model).tocsr()
    du = np.zeros(mesh.n_dofs)
    du[held] = values[held] - u[held]
    du[free] = symmetric_lu(Kt[free][:, free].tocsc()).solve(-(Kt[free][:, held] @ du[held]))
    return u + du


def _newton(mesh, material, model, f_ext, free, scale, u, s, rtol, max_newton):
    """Newton iterations at load factor ``s`` from ``u``: (converged, u, relative residuals,
    relative increments); ``model`` at that load factor's activation."""

    def residual(v):
        return (s * f_ext - internal_force(mesh, material, v, model).ravel())[free]

    u = u.copy()
    r = residual(u)
    history, increments = [np.linalg.norm(r) / scale], []
    while history[-1] > max(rtol, _floor(mesh, material, u, model, free) / scale):
        if len(history) > max_newton or not np.isfinite(history[-1]):
            return False, u, history, increments
        Kt = tangent(mesh, material, u, model)[free][:, free].tocsc()
        du = np.zeros(mesh.n_dofs)
        try:
            du[free] = symmetric_lu(Kt).solve(r)
        except RuntimeError:   # a singular tangent (a limit point): cut the increment
            return False, u, history, increments
        try:
            step, r = line_search(residual, u, du, free, r)
        except VoxmodalError:
            return False, u, history, increments
        u = u + step * du
        history.append(np.linalg.norm(r) / scale)
        increments.append(float(np.linalg.norm(step * du) / max(np.linalg.norm(u), 1e-300)))
    if inverted_bricks(mesh, material, u, model):    # an equilibrium no body can reach
        return False, u, history + [np.inf], increments
    return True, u, history, increments


def symmetric_lu(A: sp.spmatrix):
    """SuperLU of a symmetric (possibly indefinite) tangent, in its symmetric mode: a minimum
    degree ordering of A + Aᵀ and diagonal pivots where they are not tiny: on the phantom's
    active sweep to a = 1 at 4x (8,628 DOF) about 30% less time than SuperLU's default
    ordering, with the same Newton iterations and the same equilibria."""
    from scipy.sparse.linalg import splu

    return splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=1e-3,
                options={"SymmetricMode": True})


def inverted_bricks(mesh: VoxelMesh, material: Material, u, model="stvk") -> int:
    """How many bricks of displacement ``u`` have det F ≤ 0 at a Gauss point (with the
    element's bubbles, at their equilibrium)."""
    H = element_gradients(mesh, material, np.asarray(u).reshape(-1, 3), model)
    with np.errstate(invalid="ignore"):
        J = np.linalg.det(np.eye(3) + H)
    return int(np.sum(~np.all(J > 0, axis=1)))
