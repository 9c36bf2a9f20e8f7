"""Direct-integration references on the full FE system (fixed DOFs eliminated).

* ``paper``: the paper's scheme (Eqs. 4–9). Central differences for ẍ and ẋ with the stiffness
  taken at t + Δt: K* x_{t+Δt} = f*, K* = K + M/Δt² + C/(2Δt), one factorization for all steps.
  Deriving Eq. 8 from Eqs. 3–7 gives
      f* = (M/Δt² + C/(2Δt)) x_t + (M/Δt − C/2) u_t + f_{t+Δt},  u_t = (x_t − x_{t−Δt})/Δt,
  i.e. the u_t term is M/Δt − C/2 (the printed C/(2Δt) has the wrong units). Per mode the
  undamped recurrence is (1 + Ω²) x⁺ − 2x + x⁻ = 0 with Ω = ωΔt: |z| = (1 + Ω²)^(-1/2) < 1, so
  it is unconditionally stable and numerically damped (damping ratio ≈ Ω/2 for small Ω).
* ``newmark``: average acceleration (β = 1/4, γ = 1/2), unconditionally stable and
  energy-conserving without damping; one factorization of K + γC/(βΔt) + M/(βΔt²).
* ``central``: explicit central difference with lumped M (only M must be inverted, a diagonal),
  second order with Rayleigh damping (mass damping centred, stiffness damping by a second-order
  backward difference); its step is checked against :func:`central_difference_limit` at the
  element bound of :func:`omega_max_bound` (2/ω_max without damping, less with βK).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from voxmodal.fem import Material, VoxelMesh, VoxmodalError
from voxmodal.fem.petsc import cholesky_solver, solve_with

from .loads import Excitation
from .response import Response


def omega_max_bound(mesh: VoxelMesh, material: Material) -> float:
    """Upper bound of the mesh's highest ω (rad/s): the largest element ω_max (lumped mass).

    By the element eigenvalue theorem (Irons), no global frequency exceeds the largest one of
    the free elements; one 24×24 problem per distinct brick (weights and ρ) of the mesh is
    solved, with the material's element technology.
    """
    weights, matrices = material.terms(mesh.h, mesh.n_elements)
    _, _, rho = material.per_voxel(mesh.n_elements)
    m = rho * mesh.voxel_volume / 8.0
    best = 0.0
    for row in np.unique(np.column_stack([weights, m]), axis=0):
        w2 = la.eigvalsh(np.einsum("t,tij->ij", row[:-1], matrices))[-1] / row[-1]
        best = max(best, float(np.sqrt(w2)))
    return best


class DirectSystem:
    """K, M (diagonal), C = αM + βK on the free DOFs, with output node selection."""

    def __init__(self, K, M, fixed_dofs, alpha=0.0, beta=0.0, nodes=None):
        n = K.shape[0]
        self.n = n
        self.free = np.setdiff1d(np.arange(n), np.asarray(fixed_dofs, np.int64))
        K = sp.csr_matrix(K)
        self.K = K[self.free][:, self.free]
        self.m = sp.csr_matrix(M).diagonal()[self.free]
        self.alpha, self.beta = alpha, beta
        self.nodes = None if nodes is None else np.asarray(nodes, np.int64)

    def damping_times(self, v: np.ndarray) -> np.ndarray:
        return self.alpha * self.m * v + self.beta * (self.K @ v)

    def energies(self, x, v):
        return 0.5 * v @ (self.m * v), 0.5 * x @ (self.K @ x)

    def full(self, x: np.ndarray) -> np.ndarray:
        u = np.zeros(self.n)
        u[self.free] = x
        u = u.reshape(-1, 3)
        return u if self.nodes is None else u[self.nodes]


def integrate_direct(system: DirectSystem, excitation: Excitation, dt: float, n_steps: int,
                     method: str = "newmark", x0=None, v0=None, omega_max: float | None = None,
                     subcycle: bool = False, progress=None) -> Response:
    """Integrate from t = 0 for ``n_steps`` steps of ``dt``; returns every step.

    For ``central``, ``omega_max`` (e.g. :func:`omega_max_bound`) is required: a step above
    2/ω_max is refused, or split into equal substeps when ``subcycle`` is set. ``progress``,
    if given, is called with 1 after every step (e.g. a progress bar's ``update``).
    """
    times = dt * np.arange(n_steps + 1)
    P = excitation.patterns[system.free]
    amps = excitation.amplitudes(times)
    x = np.zeros(len(system.free)) if x0 is None else np.asarray(x0, float)[system.free]
    v = np.zeros_like(x) if v0 is None else np.asarray(v0, float)[system.free]
    t0 = time.perf_counter()
    trace = _Trace(system, progress)
    if method == "newmark":
        frames, kin, strain = _newmark(system, P, amps, dt, x, v, trace)
    elif method == "paper":
        frames, kin, strain = _paper(system, P, amps, dt, x, v, trace)
    elif method == "central":
        if omega_max is None:
            raise VoxmodalError("central difference needs omega_max (see omega_max_bound)")
        critical = central_difference_limit(omega_max, system.alpha, system.beta)
        sub = 1
        if dt > critical:
            if not subcycle:
                raise VoxmodalError(f"central difference is unstable for dt = {dt:.4g} s: the "
                                    f"critical step for ω_max = {omega_max:.4g} rad/s with "
                                    f"damping α = {system.alpha:g}, β = {system.beta:g} is "
                                    f"{critical:.4g} s")
            sub = int(np.ceil(dt / critical))
        frames, kin, strain = _central(system, P, excitation, times, dt, sub, x, v, trace)
    else:
        raise VoxmodalError(f"unknown direct method {method!r} (newmark, paper, central)")
    seconds = time.perf_counter() - t0
    u = np.stack([system.full(f) for f in frames])
    return Response(times, u, system.nodes, {"kinetic": kin, "strain": strain},
                    {"method": method, "dt": dt, "seconds": seconds})


class _Trace:
    """Frames and energies of a direct integration, one entry per output step."""

    def __init__(self, system: DirectSystem, progress=None):
        self.system, self.frames, self.kinetic, self.strain = system, [], [], []
        self.progress = progress

    def add(self, x: np.ndarray, v: np.ndarray) -> None:
        if self.progress is not None and self.frames:
            self.progress(1)
        kin, strain = self.system.energies(x, v)
        self.frames.append(x.copy())
        self.kinetic.append(kin)
        self.strain.append(strain)

    def result(self):
        return self.frames, np.array(self.kinetic), np.array(self.strain)


def _factored(system, diagonal_add: np.ndarray, k_scale: float):
    A = (k_scale * system.K + sp.diags(diagonal_add)).tocsr()
    ksp, _ = cholesky_solver(A, prefix="direct_")
    return ksp


def _close(ksp) -> None:
    ksp.getOperators()[0].destroy()
    ksp.destroy()


def _newmark(system, P, amps, dt, x, v, trace, beta=0.25, gamma=0.5):
    m, K = system.m, system.K
    a0 = 1.0 / (beta * dt**2)
    a1 = gamma / (beta * dt)
    # K_eff = K + a1 C + a0 M with C = αM + βK
    ksp = _factored(system, (a0 + a1 * system.alpha) * m, 1.0 + a1 * system.beta)
    f = amps @ P.T
    acc = (f[0] - system.damping_times(v) - K @ x) / m
    trace.add(x, v)
    try:
        for n in range(len(amps) - 1):
            # predictors, then solve for the new displacement
            xp = x + dt * v + dt**2 * (0.5 - beta) * acc
            vp = v + dt * (1 - gamma) * acc
            # (K + a0 M + a1 C) x = f + a0 M xp − C (vp − a1 xp)
            rhs = f[n + 1] + a0 * m * xp - system.damping_times(vp - a1 * xp)
            x_new = solve_with(ksp, rhs)
            acc = a0 * (x_new - xp)
            v = vp + gamma * dt * acc
            x = x_new
            trace.add(x, v)
    finally:
        _close(ksp)
    return trace.result()


def _paper(system, P, amps, dt, x, v, trace):
    m = system.m
    # K* = K + M/dt² + C/(2dt), C = αM + βK
    ksp = _factored(system, m / dt**2 + system.alpha * m / (2 * dt), 1.0 + system.beta / (2 * dt))
    f = amps @ P.T
    u = v.copy()  # u_t = (x_t − x_{t−Δt})/Δt, started from the initial velocity
    trace.add(x, v)
    try:
        for n in range(len(amps) - 1):
            rhs = (m * x / dt**2 + system.damping_times(x) / (2 * dt) + m * u / dt
                   - system.damping_times(u) / 2 + f[n + 1])
            x_new = solve_with(ksp, rhs)
            u = (x_new - x) / dt
            x = x_new
            trace.add(x, u)
    finally:
        _close(ksp)
    return trace.result()


def central_difference_limit(omega: float, alpha: float = 0.0, beta: float = 0.0) -> float:
    """The largest stable step of :func:`integrate_direct`'s central difference for a mode ω
    under Rayleigh damping C = αM + βK.

    The scheme per mode is (x⁺ − 2x + x⁻)/Δt² + α(x⁺ − x⁻)/(2Δt) + βω²(3x − 4x⁻ + x⁻⁻)/(2Δt)
    + ω²x = 0: mass damping centred (a diagonal, so still explicit), stiffness damping by the
    second-order backward difference of the velocity. Its step limit is the largest Δt at
    which every root of the characteristic cubic stays on or inside the unit circle (found by
    bisection; it is 2/ω without damping and falls as βω grows, e.g. 0.83/ω at βω = 1).

    >>> round(central_difference_limit(1.0), 6), round(central_difference_limit(1.0, 0, 1.0), 4)
    (2.0, 0.8284)
    """
    if omega <= 0:
        return np.inf

    def stable(dt: float) -> bool:
        a, b = alpha * dt / 2, beta * omega**2 * dt / 2
        roots = np.roots([1 + a, -2 + (omega * dt) ** 2 + 3 * b, 1 - a - 4 * b, b])
        return bool(np.abs(roots).max() <= 1 + 1e-10)

    lo, hi = 0.0, 2.0 / omega * (1 + 1e-9)
    if stable(hi):
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def _central(system, P, excitation, times, dt, sub, x, v, trace):
    m, K = system.m, system.K
    h = dt / sub
    alpha, beta = system.alpha, system.beta
    # M ẍ + αM ẋ (centred: implicit but diagonal) + βK ẋ (second-order backward difference,
    # explicit) + K x = f: second order in Δt with damping, explicit with lumped M
    trace.add(x, v)
    f = excitation.amplitudes(np.array([0.0])) @ P.T
    acc = (f[0] - system.damping_times(v) - K @ x) / m
    x_prev = x - h * v + 0.5 * h**2 * acc
    x_prev2 = x - 2 * h * v + 2 * h**2 * acc
    lhs = m / h**2 + alpha * m / (2 * h)
    t = 0.0
    for _ in range(len(times) - 1):
        for _sub in range(sub):
            f_now = (excitation.amplitudes(np.array([t])) @ P.T)[0]
            velocity = (3 * x - 4 * x_prev + x_prev2) / (2 * h)
            rhs = f_now - K @ (x + beta * velocity) + m * (2 * x - x_prev) / h**2 \
                + alpha * m * x_prev / (2 * h)
            x_prev2, x_prev, x = x_prev, x, rhs / lhs
            t += h
        if not np.abs(x).max(initial=0.0) < 1e27:  # NaN, inf, or past the observable universe
            raise VoxmodalError(f"central difference diverged by t = {t:.4g} s (step "
                                f"{h:.3g} s): the stability bound does not hold here")
        trace.add(x, (x - x_prev) / h)
    return trace.result()
