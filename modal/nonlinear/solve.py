"""Static and dynamic solves of a reduced nonlinear model in its r coordinates: Newton's method
on the dense r × r tangent, load stepping for statics, implicit Newmark (average acceleration)
for dynamics — the same schemes as the full reference (:mod:`fem.hyperelastic`,
:mod:`fem.nonlinear_dynamics`), so their difference is the reduction's alone.

A model is anything with ``force(q)`` and ``tangent(q)`` (:class:`ReducedStVK`, or the linear
``q ↦ Λ q``); its coordinates are mass-orthonormal, so the reduced mass is the identity.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgetrf, dgetrs

from voxmodal import fem
from voxmodal.fem.nonlinear_dynamics import (  # average acceleration, as the full reference
    BETA,
    GAMMA,
)
from voxmodal.fem.threads import blas_threads


def _newton(model, residual_of, q, rtol, scale, max_newton, shift=0.0):
    """Solve residual_of(q) = 0 from ``q`` with the tangent model.tangent(q) + shift·I:
    (q, iterations) or None if it does not reach ``rtol``·scale. On one BLAS thread: its
    products are small, and a threaded BLAS made a reduced step 5× slower here
    (:mod:`fem.threads`)."""
    with blas_threads(1):
        return _newton_iterations(model, residual_of, q, rtol, scale, max_newton, shift)


def _newton_iterations(model, residual_of, q, rtol, scale, max_newton, shift):
    eye = np.eye(model.size)
    for it in range(max_newton + 1):
        r = residual_of(q)
        norm = float(np.linalg.norm(r))
        if not np.isfinite(norm):
            return None
        if norm <= rtol * scale:
            return q, it
        if it == max_newton:
            return None
        try:
            q = q + np.linalg.solve(model.tangent(q) + shift * eye, r)
        except np.linalg.LinAlgError:     # a singular tangent (a limit point): cut the step
            return None
    return None


def _activated(model, factor: float):
    """``model`` at ``factor`` × its activation, for a model that has one (the reduced active
    muscle: continuation in activation, as the full reference's); else ``model`` itself."""
    ramp = getattr(model, "with_activation", None)
    return model if ramp is None else ramp(factor * model.activation)


@dataclass(frozen=True)
class ReducedStatic:
    """Reduced coordinates at load factor 1, the load factors reached, Newton iterations."""

    q: np.ndarray
    loads: np.ndarray
    iterations: int
    seconds: float


def solve_reduced_static(model, load: np.ndarray, steps: int = 4, rtol: float = 1e-10,
                         max_newton: int = 30, max_cuts: int = 20) -> ReducedStatic:
    """Equilibrium ``model.force(q) = load`` (reduced dead load, e.g. Uᵀ f) by load stepping
    and Newton: an increment that fails is halved (after a quick one it grows by 1.5); after
    ``max_cuts`` halvings it raises, naming the load factor reached. A model with an
    activation (:class:`ReducedActive`) has it rise with the load factor, as the full
    reference does (:func:`fem.hyperelastic.solve_nonlinear`).

    >>> import numpy as np
    >>> class Cubic:                       # f(q) = q + q³: a hardening spring
    ...     size = 1
    ...     def force(self, q): return q + q**3
    ...     def tangent(self, q): return np.array([[1 + 3 * q[0]**2]])
    >>> round(float(solve_reduced_static(Cubic(), np.array([10.0])).q[0]), 8)  # q + q³ = 10
    2.0
    """
    t0 = time.perf_counter()
    load = np.asarray(load, float)
    q = np.zeros(model.size)
    scale = max(float(np.linalg.norm(load)), float(np.linalg.norm(model.force(q))), 1e-300)
    s, increment, cuts, iterations, loads = 0.0, 1.0 / steps, 0, 0, []
    while s < 1.0 - 1e-12:
        target = min(1.0, s + increment)
        at = _activated(model, target)
        out = _newton(at, lambda x, t=target, at=at: t * load - at.force(x), q, rtol, scale,
                      max_newton)
        if out is None:
            cuts += 1
            if cuts > max_cuts:
                what = (f"activation {s * model.activation:.3g}"
                        if hasattr(model, "with_activation") else f"load factor {s:.3g}")
                raise fem.VoxmodalError(f"reduced Newton did not converge beyond {what}: "
                                        "the reduced model stops here")
            increment *= 0.5
            continue
        (q, its), s = out, target
        iterations += its
        loads.append(s)
        if its <= 5:
            increment *= 1.5
    return ReducedStatic(q, np.array(loads), iterations, time.perf_counter() - t0)


@dataclass(frozen=True)
class ReducedResponse:
    """Reduced coordinates and velocities (T, r) at ``times``; Newton iterations per step."""

    times: np.ndarray
    q: np.ndarray
    velocity: np.ndarray
    iterations: np.ndarray
    seconds: float

    @property
    def seconds_per_step(self) -> float:
        return self.seconds / max(len(self.times) - 1, 1)


def integrate_reduced(model, load: np.ndarray, history, dt: float, n_steps: int,
                      alpha: float = 0.0, rtol: float = 1e-10, max_newton: int = 30,
                      activation=None, max_cuts: int = 6) -> ReducedResponse:
    """March ``n_steps`` of ``dt`` from rest: q̈ + α q̇ + f(q) = history(t)·load (identity mass,
    mass-proportional damping α), implicit Newmark with Newton per step; with ``activation``
    (a function of t) the model (:class:`ReducedActive`) is at activation(t) at each step.

    A step whose Newton iteration fails is halved and retried, down to dt / 2**``max_cuts``;
    then it raises, naming the step.

    >>> import numpy as np
    >>> class Spring:                      # f(q) = ω² q, ω = 2π: period 1 s
    ...     size = 1
    ...     def force(self, q): return 4 * np.pi**2 * q
    ...     def tangent(self, q): return np.array([[4 * np.pi**2]])
    >>> res = integrate_reduced(Spring(), np.array([4 * np.pi**2]), lambda t: 1.0, 1e-3, 500)
    >>> round(float(res.q[-1, 0]), 4)       # a step load: 1 − cos(ωt) = 2 at t = ½ period
    2.0
    """
    if not (dt > 0 and n_steps >= 1):
        raise fem.VoxmodalError(f"dt = {dt!r}, n_steps = {n_steps!r}: need dt > 0, n_steps ≥ 1")
    t0 = time.perf_counter()
    load = np.asarray(load, float)
    at = (lambda t: model) if activation is None else (lambda t: model.with_activation(
        activation(t)))
    q, v = np.zeros(model.size), np.zeros(model.size)
    a = history(0.0) * load - at(0.0).force(q)
    out_q, out_v, its = [q], [v], [0]
    step = (at, history, load, alpha, rtol, max_newton)
    for k in range(1, n_steps + 1):
        state, it = _advance(step, (q, v, a), (k - 1) * dt, dt, 0, max_cuts, k)
        q, v, a = state
        out_q.append(q)
        out_v.append(v)
        its.append(it)
    return ReducedResponse(dt * np.arange(n_steps + 1), np.array(out_q), np.array(out_v),
                           np.array(its), time.perf_counter() - t0)


def _advance(step, state, t, dt, depth, max_cuts, k):
    """``state`` (q, v, a) advanced from ``t`` by ``dt``, halving the step where Newton fails
    (as the full reference does, :func:`fem.nonlinear_dynamics.integrate_nonlinear`):
    (state, Newton iterations)."""
    at, history, load, alpha, rtol, max_newton = step
    q, v, a = state
    f, step_model = history(t + dt) * load, at(t + dt)
    c = (1.0 + alpha * GAMMA * dt) / (BETA * dt**2)

    def kinematics(x):
        acc = (x - q - dt * v) / (BETA * dt**2) - (0.5 / BETA - 1.0) * a
        return acc, v + dt * ((1 - GAMMA) * a + GAMMA * acc)

    def residual(x):
        acc, vel = kinematics(x)
        return f - step_model.force(x) - acc - alpha * vel

    scale = max(float(np.linalg.norm(f)), float(np.linalg.norm(step_model.force(q))), 1e-300)
    out = _newton(step_model, residual, q + dt * v + dt**2 * (0.5 - BETA) * a, rtol, scale,
                  max_newton, shift=c)
    if out is None:
        if depth >= max_cuts:
            raise fem.VoxmodalError(f"reduced Newmark step {k} (t = {t + dt:.4g} s): Newton "
                                    f"did not converge even at dt = {dt:.3g} s: the reduced "
                                    "model stops here")
        half, i1 = _advance(step, state, t, dt / 2, depth + 1, max_cuts, k)
        end, i2 = _advance(step, half, t + dt / 2, dt / 2, depth + 1, max_cuts, k)
        return end, i1 + i2
    x, it = out
    acc, vel = kinematics(x)
    return (x, vel, acc), it


@dataclass(frozen=True, eq=False)
class LinearModal:
    """The linear model on mass-normalized modes, f(q) = ω² q, with the solvers' interface
    (so the linear and nonlinear models march by the same scheme)."""

    omega: np.ndarray

    @property
    def size(self) -> int:
        return len(self.omega)

    def force(self, q: np.ndarray) -> np.ndarray:
        return self.omega**2 * np.asarray(q, float)

    def tangent(self, q: np.ndarray) -> np.ndarray:
        return np.diag(self.omega**2)


class ReducedStepper:
    """Step-by-step implicit Newmark of a reduced model for live playback: the same scheme as
    :func:`integrate_reduced`, with the iteration matrix K_t + c I factored once and reused
    (modified Newton) until an iteration cuts the residual by less than ``refactor_ratio``
    (default 4-fold), then refactored at the current q — a model whose tangent costs many
    forces (the active muscle's) does better with a laxer ratio. Damping is Rayleigh's on the
    identity mass and the model's rest tangent K₀ (its passive one for a muscle): α q̇ + β K₀ q̇,
    as the linear modes have it — β is what damps the stiff columns the average-acceleration
    scheme keeps ringing.

    ``gamma`` > ½ takes Newmark's dissipative member (β_N = (γ + ½)²/4, unconditionally
    stable): it damps the columns whose period the step does not resolve and hardly the slow
    ones (algorithmic damping ≈ (γ − ½) ωΔt / 2 for ωΔt ≪ 1). The live views play γ = 0.55
    (:data:`render.live.LIVE_GAMMA`); the default ½ is the reference's average acceleration.

    The interface of :class:`modal.ModalStepper`: ``advance(amplitudes)`` (the load
    ``amplitudes[0]`` × ``load`` at the step's end; for a model with an activation,
    :class:`ReducedActive`, ``amplitudes[1]`` the activation there), ``q``, ``amp_prev``,
    ``reset()``.

    >>> import numpy as np
    >>> class Spring:
    ...     size = 1
    ...     def force(self, q): return 4 * np.pi**2 * q
    ...     def tangent(self, q): return np.array([[4 * np.pi**2]])
    >>> s = ReducedStepper(Spring(), np.array([4 * np.pi**2]), 1e-3)
    >>> for _ in range(500): s.advance([1.0])
    >>> round(float(s.q[0]), 4)
    2.0
    >>> s = ReducedStepper(Spring(), np.array([4 * np.pi**2]), 1e-3, beta=0.1)
    >>> for _ in range(6000): s.advance([1.0])     # ζ = βω/2 = 0.31: it settles on 1
    >>> round(float(s.q[0]), 4)
    1.0
    >>> s = ReducedStepper(Spring(), np.zeros(1), 1.0, gamma=0.6)    # ωΔt = 2π: unresolved
    >>> s.q[:], s.a[:] = 1.0, -4 * np.pi**2
    >>> for _ in range(20): s.advance([0.0])
    >>> bool(abs(s.q[0]) < 0.05)                  # damped out; γ = ½ keeps it ringing at 1
    True
    """

    def __init__(self, model, load: np.ndarray, dt: float, alpha: float = 0.0,
                 rtol: float = 1e-8, max_iterations: int = 30, refactor_ratio: float = 0.25,
                 beta: float = 0.0, gamma: float = GAMMA):
        if not dt > 0:
            raise fem.VoxmodalError(f"dt = {dt!r}: need dt > 0")
        if not 0.5 <= gamma <= 1.0:
            raise fem.VoxmodalError(f"gamma = {gamma!r}: Newmark's γ must lie in [0.5, 1]")
        # γ = ½ is the reference's average acceleration (β_N = ¼) exactly
        self.gamma, self.newmark_beta = float(gamma), (float(gamma) + 0.5) ** 2 / 4
        self.model, self.load, self.dt, self.alpha = model, np.asarray(load, float), dt, alpha
        self.rtol, self.max_iterations = rtol, max_iterations
        self.refactor_ratio = refactor_ratio
        self.beta, self.rest_stiffness = float(beta), None
        if self.beta:   # Rayleigh's β on the rest tangent (the passive one, for a muscle)
            rest = model.with_activation(0.0) if hasattr(model, "with_activation") else model
            self.rest_stiffness = np.asarray(rest.tangent(np.zeros(model.size)), float)
        # a muscle's residual scale: its own force at rest, a × that of full activation — at
        # its contracted equilibrium every other force vanishes, and a tolerance relative to
        # them fell below round-off (the 16x live muscle "failed" once it had settled)
        self.active_scale = float(np.linalg.norm(model.with_activation(1.0).force(
            np.zeros(model.size)))) if hasattr(model, "with_activation") else 0.0
        self.factorizations = 0
        self._set_dt(dt)
        self.reset()

    def reset(self) -> None:
        n = self.model.size
        self.q, self.v, self.a = np.zeros(n), np.zeros(n), np.zeros(n)
        self.amp_prev = np.zeros(1)
        self._lu = None
        self._force_q = np.zeros(n)   # f_int(q), kept from the last converged iteration

    def _factor(self, model, q):
        # LAPACK's getrf/getrs without scipy's wrappers (whose checks cost a fifth of a live
        # step): a singular or non-finite iteration matrix shows in the residual norm, which
        # ends the iteration
        matrix = model.tangent(q) + self.c * np.eye(self.model.size)
        if self.beta:
            matrix = matrix + (self.gamma / (self.newmark_beta * self.dt)) * (
                self.beta * self.rest_stiffness)
        lu, piv, _ = dgetrf(matrix)
        self._lu = lu, piv
        self.factorizations += 1

    def advance(self, amplitudes, dt: float | None = None) -> None:
        """One step of ``dt`` (the stepper's; another length refactors) to the load
        ``amplitudes[0]``·load. Where even a fresh tangent does not converge, the step is
        taken as two halves (the amplitudes interpolated), down to a sixteenth; then it
        raises."""
        if dt is not None and dt != self.dt:
            self._set_dt(dt)
        amps = np.atleast_1d(np.asarray(amplitudes, float))
        if self._step(amps):
            return
        whole, start = self.dt, np.resize(self.amp_prev, amps.shape)
        try:
            self._halves(start, amps, whole, 1)
        finally:
            self._set_dt(whole)

    def _set_dt(self, dt: float) -> None:
        self.dt, self._lu = dt, None
        self.c = (1.0 + self.alpha * self.gamma * dt) / (self.newmark_beta * dt**2)

    def _halves(self, start, end, dt, depth) -> None:
        self._set_dt(dt / 2)
        for amps in (0.5 * (start + end), end):
            if self._step(amps):
                continue
            if depth >= 4:
                raise fem.VoxmodalError(f"the reduced model did not converge at a load of "
                                        f"{end[0]:.3g} × its pattern even in steps of "
                                        f"{dt / 2:.3g} s: beyond its range")
            self._halves(self.amp_prev if amps is end else start, amps, dt / 2, depth + 1)
            self._set_dt(dt / 2)

    def _step(self, amps) -> bool:
        """One Newmark step of the stepper's dt to ``amps``: whether it converged."""
        dt, q, v, a = self.dt, self.q, self.v, self.a
        gamma, beta_n = self.gamma, self.newmark_beta
        f = amps[0] * self.load
        model = self.model
        if len(amps) > 1 and hasattr(model, "with_activation"):   # the muscle's activation
            model = model.with_activation(amps[1])
        # the last position as the first guess: extrapolating by v and a carried the stiff
        # modes' oscillation into trial states where a cubature brick inverts (the active
        # muscle's Newton then halved steps even at rest)
        x = q.copy()
        scale = max(float(np.linalg.norm(f)), float(np.linalg.norm(self._force_q)),
                    amps[1] * self.active_scale if len(amps) > 1 else 0.0, 1e-300)
        if self._lu is None:
            self._factor(model, x)
        previous = np.inf
        for it in range(self.max_iterations):
            acc = (x - q - dt * v) / (beta_n * dt**2) - (0.5 / beta_n - 1.0) * a
            vel = v + dt * ((1 - gamma) * a + gamma * acc)
            force = model.force(x)
            if it == 0:     # an active muscle at rest: its own force sets the scale
                scale = max(scale, math.sqrt(float(force @ force)))
            r = f - force - acc - self.alpha * vel
            if self.beta:
                r = r - self.beta * (self.rest_stiffness @ vel)
            norm = math.sqrt(float(r @ r))
            if not norm > self.rtol * scale:
                if not math.isfinite(norm):
                    break
                self.q, self.v, self.a, self.amp_prev = x, vel, acc, amps
                self._force_q = force
                return True
            if norm > self.refactor_ratio * previous:   # slow: the tangent moved, refactor
                self._factor(model, x)
            previous = norm
            x = x + dgetrs(*self._lu, r)[0]
        self._lu = None
        return False
