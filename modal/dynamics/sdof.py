"""Exact integration of q̈ + c q̇ + ω² q = p(t) for p piecewise linear in time.

The state z = (q, q̇) obeys ż = F z + g p; with p linear on a step, the augmented system
(q, q̇, p, ṗ) is autonomous and linear, so the matrix exponential (Van Loan) of its 4×4 matrix
gives the exact one-step map  z⁺ = A z + B₀ p₀ + B₁ p₁  for every mode, damped or not, rigid
(ω = 0) or elastic. The only error left in modal superposition is then modal truncation.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from voxmodal.fem.kernels import compiled


def exact_step_matrices(omega: np.ndarray, c: np.ndarray, dt: float):
    """Per mode: A (k, 2, 2) and B (k, 2, 2) with z⁺ = A z + B @ (p_n, p_{n+1}).

    One batched 4×4 matrix exponential for all modes (cheap enough to redo every frame when
    the step follows the wall clock).
    """
    omega, c = np.asarray(omega, float), np.asarray(c, float)
    G = np.zeros((len(omega), 4, 4))
    G[:, 0, 1] = 1.0
    G[:, 1, 0], G[:, 1, 1], G[:, 1, 2] = -omega**2, -c, 1.0
    G[:, 2, 3] = 1.0
    E = expm(G * dt)
    A = np.ascontiguousarray(E[:, :2, :2])
    # p(t) = p_n + r (t − t_n), r = (p_{n+1} − p_n)/dt
    Bp, Br = E[:, :2, 2], E[:, :2, 3]
    B = np.stack([Bp - Br / dt, Br / dt], axis=-1)
    return A, B


@compiled()
def _recurrence(A, B, p, q0, v0):
    T, k = p.shape
    q = np.empty((T, k))
    v = np.empty((T, k))
    q[0], v[0] = q0, v0
    for n in range(T - 1):
        for i in range(k):
            qi, vi = q[n, i], v[n, i]
            p0, p1 = p[n, i], p[n + 1, i]
            q[n + 1, i] = A[i, 0, 0] * qi + A[i, 0, 1] * vi + B[i, 0, 0] * p0 + B[i, 0, 1] * p1
            v[n + 1, i] = A[i, 1, 0] * qi + A[i, 1, 1] * vi + B[i, 1, 0] * p0 + B[i, 1, 1] * p1
    return q, v


def integrate_exact(omega, c, dt, p, q0=None, v0=None):
    """Modal coordinates and velocities (T, k) for modal forces ``p`` (T, k) sampled every dt."""
    p = np.ascontiguousarray(p, dtype=float)
    k = p.shape[1]
    A, B = exact_step_matrices(np.asarray(omega, float), np.asarray(c, float), dt)
    q0 = np.zeros(k) if q0 is None else np.asarray(q0, float)
    v0 = np.zeros(k) if v0 is None else np.asarray(v0, float)
    return _recurrence(A, B, p, q0, v0)


def integrate_newmark(omega, c, dt, p, q0=None, v0=None, beta=0.25, gamma=0.5):
    """Newmark per mode (average acceleration by default), for comparison."""
    p = np.asarray(p, float)
    T, k = p.shape
    w2 = np.asarray(omega, float) ** 2
    c = np.asarray(c, float)
    q = np.zeros((T, k))
    v = np.zeros((T, k))
    q[0] = 0 if q0 is None else q0
    v[0] = 0 if v0 is None else v0
    a = p[0] - c * v[0] - w2 * q[0]
    for n in range(T - 1):
        qp = q[n] + dt * v[n] + dt**2 * (0.5 - beta) * a
        vp = v[n] + dt * (1 - gamma) * a
        a_new = (p[n + 1] - c * vp - w2 * qp) / (1.0 + gamma * dt * c + beta * dt**2 * w2)
        q[n + 1] = qp + beta * dt**2 * a_new
        v[n + 1] = vp + gamma * dt * a_new
        a = a_new
    return q, v
