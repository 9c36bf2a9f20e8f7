"""The reduced solvers: on a complete basis the reduced StVK model is the full model, so its
static and Newmark solutions must equal the full reference's; the linear model's Newmark
converges at second order to the exact modal response; failures are refusals."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.hyperelastic import solve_nonlinear
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear
from voxmodal.modal.nonlinear import (
    LinearModal,
    ReducedStVK,
    integrate_reduced,
    mass_orthonormal,
    solve_reduced_static,
)


@pytest.fixture(scope="module")
def complete():
    """A soft bar and the complete mass-orthonormal basis of its free DOFs (the paper's brick,
    on which reduced StVK is the full model's polynomial: with bubbles it is not)."""
    mesh = fem.VoxelMesh.from_mask(np.ones((4, 1, 1), bool), 0.01)
    mat = fem.Material(E=1e4, nu=0.3, rho=1000.0, element="q1")
    bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
          .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.04), total=(0, -2e-3, -6e-3)))
    m = fem.lumped_mass_vector(mesh, mat)
    V = np.eye(mesh.n_dofs)[:, bc.free_dofs]
    U = mass_orthonormal(V, m)
    return mesh, mat, bc, U, ReducedStVK.from_basis(mesh, mat, U)


def test_static_on_a_complete_basis_is_the_full_reference(complete):
    mesh, mat, bc, U, model = complete
    ref = solve_nonlinear(mesh, mat, bc).displacement
    assert np.abs(ref).max() > 0.2 * 0.04              # a large deflection (a quarter L)
    res = solve_reduced_static(model, U.T @ bc.forces.ravel())
    u = (U @ res.q).reshape(-1, 3)
    assert np.abs(u - ref).max() < 1e-8 * np.abs(ref).max()


def test_newmark_on_a_complete_basis_is_the_full_reference(complete):
    mesh, mat, bc, U, model = complete
    history = lambda t: min(t / 0.05, 1.0)             # noqa: E731 - a ramp, then held
    ref = integrate_nonlinear(mesh, mat, bc, history, 0.01, 20, alpha=2.0)
    red = integrate_reduced(model, U.T @ bc.forces.ravel(), history, 0.01, 20, alpha=2.0)
    u = np.einsum("dk,tk->td", U, red.q).reshape(ref.displacement.shape)
    assert np.abs(u - ref.displacement).max() < 1e-7 * np.abs(ref.displacement).max()
    assert red.iterations[1:].min() >= 1


def test_linear_newmark_converges_at_second_order():
    omega, zeta = np.array([3.0, 7.0]), 0.0
    load = np.array([9.0, 49.0])                       # static q = 1 for both
    t_end = 2.0
    exact = 1 - np.cos(omega * t_end)                  # undamped step response
    errors = []
    for n in (100, 200, 400):
        res = integrate_reduced(LinearModal(omega), load, lambda t: 1.0, t_end / n, n,
                                alpha=zeta)
        errors.append(np.abs(res.q[-1] - exact).max())
    slopes = np.diff(np.log(errors)) / np.log(0.5)
    assert np.all(np.abs(slopes - 2) < 0.1)


def test_failures_are_refusals():
    class Saturating:                                   # f(q) = tanh q never reaches 2
        size = 1

        def force(self, q):
            return np.tanh(q)

        def tangent(self, q):
            return np.array([[1 - np.tanh(q[0])**2]])

    with pytest.raises(fem.VoxmodalError, match="beyond load factor"):
        solve_reduced_static(Saturating(), np.array([2.0]), max_cuts=4)
    with pytest.raises(fem.VoxmodalError, match="dt = 0"):
        integrate_reduced(Saturating(), np.array([1.0]), lambda t: 1.0, 0, 5)


def test_the_live_stepper_follows_the_newmark_integration(complete):
    """Modified Newton with a reused factor reaches the same steps as full Newton."""
    from voxmodal.modal.nonlinear import ReducedStepper

    mesh, mat, bc, U, model = complete
    load = U.T @ bc.forces.ravel()
    history = lambda t: min(t / 0.05, 1.0)             # noqa: E731
    ref = integrate_reduced(model, load, history, 0.01, 20, alpha=2.0)
    stepper = ReducedStepper(model, load, 0.01, alpha=2.0, rtol=1e-10)
    qs = []
    for k in range(1, 21):
        stepper.advance([history(k * 0.01)])
        qs.append(stepper.q)
    assert np.abs(np.array(qs) - ref.q[1:]).max() < 1e-8 * np.abs(ref.q).max()
    assert stepper.factorizations < 20                 # the factor is reused
    with pytest.raises(fem.VoxmodalError, match="dt = 0"):
        ReducedStepper(model, load, 0.0)


class Spring:
    """q'' + ω² q = 0 with ω = 2π (period 1 s)."""

    size = 1

    def force(self, q):
        return 4 * np.pi**2 * q

    def tangent(self, q):
        return np.array([[4 * np.pi**2]])


def ring(gamma: float, dt: float, periods: float) -> float:
    """The largest |q| over the last period of a free spring started at q = 1."""
    from voxmodal.modal.nonlinear import ReducedStepper

    stepper = ReducedStepper(Spring(), np.zeros(1), dt, gamma=gamma)
    stepper.q[:], stepper.a[:] = 1.0, -4 * np.pi**2
    n = int(round(periods / dt))
    out = []
    for _ in range(n):
        stepper.advance([0.0])
        out.append(abs(stepper.q[0]))
    return max(out[-int(round(1 / dt)):])


@pytest.mark.parametrize("gamma", [0.55, 0.6])
def test_newmarks_dissipative_member_damps_as_its_closed_form(gamma):
    """γ > ½, β_N = (γ + ½)²/4: a resolved period decays by exp(−ζ ω t) with the algorithmic
    ζ ≈ (γ − ½) ωΔt / 2; an unresolved one (ωΔt = 2π) is gone in 20 steps; γ = ½ keeps both."""
    dt, periods, omega = 1e-3, 10, 2 * np.pi
    zeta = (gamma - 0.5) * omega * dt / 2
    expected = np.exp(-zeta * omega * (periods - 0.5))     # mid of the last period's peaks
    assert ring(gamma, dt, periods) == pytest.approx(expected, rel=2e-3)
    assert ring(0.5, dt, periods) == pytest.approx(1.0, abs=1e-6)
    assert ring(gamma, 1.0, 20) < 0.2 < 0.9 < ring(0.5, 1.0, 20)


def test_newmarks_gamma_outside_its_stable_range_is_refused():
    from voxmodal.modal.nonlinear import ReducedStepper

    with pytest.raises(fem.VoxmodalError, match="gamma = 0.4"):
        ReducedStepper(Spring(), np.zeros(1), 0.01, gamma=0.4)


class Contracting:
    """A one-column muscle: its own force k q − a g vanishes at its contracted rest a g / k."""

    size, k, g = 1, 4 * np.pi**2, 3.0

    def __init__(self, activation=0.0):
        self.activation = activation

    def with_activation(self, a):
        return Contracting(a)

    def force(self, q):
        return self.k * q - self.activation * self.g

    def tangent(self, q):
        return np.array([[self.k]])


def test_a_settled_muscle_keeps_converging_at_its_own_force_scale():
    """At the contracted equilibrium every force of the step vanishes; the residual is judged
    against the activation's own force at rest, so the settled steps still converge (judged
    against the vanishing forces, the tolerance fell below round-off and the step "failed")."""
    from voxmodal.modal.nonlinear import ReducedStepper

    stepper = ReducedStepper(Contracting(), np.zeros(1), 1e-2, alpha=20.0, rtol=1e-10)
    assert stepper.active_scale == pytest.approx(Contracting.g)
    for _ in range(3000):               # 30 s at ζ ≈ 1.6: settled to round-off
        stepper.advance([0.0, 1.0])
    assert stepper.q[0] == pytest.approx(Contracting.g / Contracting.k, rel=1e-12)
