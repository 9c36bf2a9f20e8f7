"""The dynamic nonlinear reference: implicit Newmark (average acceleration, β = ¼, γ = ½) with
Newton's method on the total-Lagrangian bricks of :mod:`fem.hyperelastic` at every step.

Each step solves R(u) = f(t) − f_int(u) − M a(u) − α M v(u) = 0 for the new displacement, with
a and v from Newmark's relations, by Newton with the tangent K_t(u) + M/(β Δt²) + αγ/(βΔt) M
(lumped M, mass-proportional damping α); every step's residual is checked. Undamped, the total
energy ½vᵀMv + W(u) − fᵀu of a dead load is conserved to O(Δt²) (tested), and at small
amplitude the steps are the linear Newmark's.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .assemble import lumped_mass_vector
from .bc import BoundaryConditions
from .continuum import brick_rule
from .errors import VoxmodalError
from .hyperelastic import (
    element_gradients,
    green_strain,
    has_bubbles,
    internal_force,
    inverted_bricks,
    symmetric_lu,
    tangent,
)
from .material import Material
from .mesh import VoxelMesh
from .muscle import ActiveMuscle

log = logging.getLogger(__name__)

BETA, GAMMA = 0.25, 0.5


def strain_energy(mesh: VoxelMesh, material: Material, u, model: str = "stvk") -> float:
    """W(u) = ∫ ψ(E) by the element's rule (:func:`fem.continuum.brick_rule`): StVK
    ψ = λ/2 (tr E)² + μ tr(E²); neo-Hookean ψ = μ/2 (tr C − 3) − μ ln J + λ/2 (ln J)²."""
    G, w, mix = brick_rule(mesh, material)
    lam, mu = material.lame(mesh.n_elements)
    lam, mu = (np.einsum("qm,em->eq", mix[:, k, :2], np.c_[lam, mu]) for k in (0, 1))
    if has_bubbles(material):
        H = element_gradients(mesh, material, u, model)
    else:
        H = np.einsum("eai,qaj->eqij", np.asarray(u, float).reshape(-1, 3)[mesh.elements], G)
    E = green_strain(H)
    trE = np.trace(E, axis1=-2, axis2=-1)
    if model == "stvk":
        psi = 0.5 * lam * trE**2 + mu * np.einsum("eqij,eqij->eq", E, E)
    else:
        lnJ = np.log(np.linalg.det(np.eye(3) + H))
        psi = mu * trE - mu * lnJ + 0.5 * lam * lnJ**2       # tr C − 3 = 2 tr E
    return float((psi * w).sum())


def _kinematics(x, un, vn, an, dt):
    """Newmark's acceleration and velocity at the new displacement ``x``."""
    acc = (x - un - dt * vn) / (BETA * dt**2) - (0.5 / BETA - 1.0) * an
    return acc, vn + dt * ((1 - GAMMA) * an + GAMMA * acc)


def _step(mesh, material, model, free, m, f, un, vn, an, dt, alpha, rtol, max_newton, k,
          held=None):
    """One Newmark step by Newton from the predictor, the held DOFs at ``held`` (indices,
    values) if given: (u, iterations)."""
    c = (1.0 + alpha * GAMMA * dt) / (BETA * dt**2)     # d(M a + α M v)/du, per unit mass
    x = un + dt * vn + dt**2 * (0.5 - BETA) * an        # the predictor
    if held is not None:
        x[held[0]] = held[1][held[0]]

    def residual(y):
        acc, vel = _kinematics(y, un, vn, an, dt)
        inertia = m * (acc + alpha * vel)
        f_int = internal_force(mesh, material, y.reshape(-1, 3), model).ravel()
        return (f - f_int - inertia)[free], inertia, f_int

    for it in range(1, max_newton + 1):
        r, inertia, f_int = residual(x)
        scale = max(np.linalg.norm(f[free]), np.linalg.norm(inertia[free]), 1e-300)
        if isinstance(model, ActiveMuscle) or held is not None:   # the supports' reactions
            scale = max(scale, np.linalg.norm(np.delete(f_int, free)))
        if not np.all(np.isfinite(r)):
            break                                  # an inverted brick: the step is cut
        if np.linalg.norm(r) <= rtol * scale:
            if inverted_bricks(mesh, material, x, model):
                break                              # StVK's energy allows it; no body does
            return x, it
        Kt = tangent(mesh, material, x.reshape(-1, 3), model)[free][:, free]
        x = x.copy()
        x[free] += symmetric_lu(Kt + sp.diags(c * m[free])).solve(r)
    raise StepFailed(f"Newton left the relative residual at {np.linalg.norm(r) / scale:.1e} "
                     f"after {it} iterations")


class StepFailed(VoxmodalError):
    """A Newmark step whose Newton iteration did not converge (or inverted a brick)."""


def _advance(args, history, state, t, dt, depth, max_cuts, k):
    """Advance ``state`` (u, v, a) from ``t`` by ``dt``, halving the step where Newton fails,
    at most ``max_cuts`` times: (state, Newton iterations, substeps)."""
    mesh, material, models, free, m, f_unit, alpha, rtol, max_newton, moved = args
    u, v, a = state
    held = None if moved is None else (np.setdiff1d(np.arange(len(u)), free),
                                       np.asarray(moved(t + dt), float).ravel())
    try:
        u_new, it = _step(mesh, material, models(t + dt), free, m, history(t + dt) * f_unit,
                          u, v, a, dt, alpha, rtol, max_newton, k, held)
    except (StepFailed, RuntimeError) as failed:
        if depth >= max_cuts:
            raise VoxmodalError(f"Newmark step {k} (t = {t + dt:.4g} s): {failed} even at "
                                f"dt = {dt:.3g} s ({2**depth} substeps): the reference stops "
                                "here") from None
        half, i1, n1 = _advance(args, history, state, t, dt / 2, depth + 1, max_cuts, k)
        state, i2, n2 = _advance(args, history, half, t + dt / 2, dt / 2, depth + 1, max_cuts,
                                 k)
        return state, i1 + i2, n1 + n2
    a_new, v_new = _kinematics(u_new, u, v, a, dt)
    return (u_new, v_new, a_new), it, 1


@dataclass
class NonlinearResponse:
    """Displacements and velocities (T, n_nodes, 3) at ``times``, Newton iterations per step."""

    times: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    iterations: np.ndarray
    seconds: float
    substeps: np.ndarray | None = None   # per step: 1, or how many halved steps it took


def integrate_nonlinear(mesh: VoxelMesh, material: Material, bc: BoundaryConditions,
                        history, dt: float, n_steps: int, model: str = "stvk",
                        alpha: float = 0.0, rtol: float = 1e-9,
                        max_newton: int = 30, max_cuts: int = 6,
                        activation=None, prescribed=None) -> NonlinearResponse:
    """March ``n_steps`` of ``dt`` from rest under the load ``history(t) × bc.forces``; with
    ``activation`` (a function of t) the :class:`~fem.muscle.ActiveMuscle` ``model`` is at
    activation(t) at each step's end.

    A step whose Newton iteration does not reach ``rtol`` (relative to the larger of the load
    and the inertia force), or ends with an inverted brick, is cut in two halves and retried,
    down to ``dt / 2**max_cuts``; ``substeps`` says how many each step took. Raises, naming
    the step and the time, when even the smallest step fails.

    ``prescribed``, a function of t → (n_nodes, 3) values, moves the held DOFs (a joint
    turning, :meth:`fem.joint.Joint.prescribed`); without it they stay at rest (``bc.values``
    are not applied: a sudden step of a support is no motion a body can follow). Each step then
    starts from the predictor with the held DOFs at their new place, and the residual is
    measured against the supports' reactions too.
    """
    if not (dt > 0 and n_steps >= 1):
        raise VoxmodalError(f"dt = {dt!r}, n_steps = {n_steps!r}: need dt > 0, n_steps ≥ 1")
    t0 = time.perf_counter()
    free = np.setdiff1d(np.arange(mesh.n_dofs), bc.fixed_dofs)
    m = lumped_mass_vector(mesh, material)
    f_unit = np.asarray(bc.forces, float).ravel()
    n = mesh.n_dofs
    u, v = np.zeros(n), np.zeros(n)
    if activation is not None and not isinstance(model, ActiveMuscle):
        raise VoxmodalError("integrate_nonlinear: an activation history needs an "
                            "fem.muscle.ActiveMuscle model")
    models = (lambda t: model) if activation is None else (
        lambda t: model.with_activation(activation(t)))
    a = np.zeros(n)
    rest = internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)), models(0.0)).ravel()
    a[free] = (history(0.0) * f_unit[free] - rest[free]) / m[free]
    out_u, out_v, its, subs = [u.reshape(-1, 3).copy()], [v.reshape(-1, 3).copy()], [0], [1]
    args = mesh, material, models, free, m, f_unit, alpha, rtol, max_newton, prescribed
    if prescribed is not None and np.any(np.asarray(prescribed(0.0), float).ravel()[
            bc.fixed_dofs]):
        raise VoxmodalError("integrate_nonlinear: the prescribed motion must start at rest "
                            "(zero at t = 0)")
    for k in range(1, n_steps + 1):
        (u, v, a), it, substeps = _advance(args, history, (u, v, a), (k - 1) * dt, dt, 0,
                                           max_cuts, k)
        out_u.append(u.reshape(-1, 3).copy())
        out_v.append(v.reshape(-1, 3).copy())
        its.append(it)
        subs.append(substeps)
    if max(subs) > 1:
        log.info("nonlinear Newmark: %d of %d steps cut (up to %d substeps)",
                 sum(s > 1 for s in subs), n_steps, max(subs))
    return NonlinearResponse(dt * np.arange(n_steps + 1), np.array(out_u), np.array(out_v),
                             np.array(its), time.perf_counter() - t0, np.array(subs))
