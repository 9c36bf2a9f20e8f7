"""The implicit nonlinear Newmark reference: energy conservation at large amplitude, the linear
Newmark at small amplitude."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from test_hyperelastic import cantilever

from voxmodal import fem
from voxmodal.fem.assemble import lumped_mass_vector
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear, strain_energy

# the paper's brick: the scheme's properties do not depend on it, and it runs 5× faster here
MAT = fem.Material(E=1e6, nu=0.0, rho=1000.0, element="q1")


def energy_drift(dt, steps):
    """Undamped swing under a dead tip load (PL²/EI = 1, the tip reaching ~0.55 L): the
    drift of ½vᵀMv + W(u) − fᵀu, relative to the load's work."""
    mesh, _, tip, load, EI = cantilever(n=2)
    bc = load(EI / 0.2**2)
    res = integrate_nonlinear(mesh, MAT, bc, lambda t: 1.0, dt=dt, n_steps=steps)
    m, f = lumped_mass_vector(mesh, MAT), bc.forces.ravel()
    energy = np.array([0.5 * (m * v.ravel() ** 2).sum() + strain_energy(mesh, MAT, u)
                       - f @ u.ravel() for u, v in zip(res.displacement, res.velocity)])
    swing = res.displacement[:, tip, 1].mean(axis=1).max() / 0.2
    return np.abs(energy - energy[0]).max() / abs(f @ res.displacement[-1].ravel()), swing, res


def test_energy_is_conserved_to_second_order_at_large_amplitude():
    coarse, swing, res = energy_drift(4e-3, 75)
    fine, _, _ = energy_drift(2e-3, 150)
    assert swing > 0.4                         # far beyond the linear regime
    assert fine < 1e-3
    assert coarse / fine > 2.5                 # O(Δt²): halving the step quarters the drift
    assert res.iterations[1:].max() <= 8       # Newton converges in a few iterations a step


def test_small_amplitude_is_the_linear_newmark():
    mesh, _, _, load, EI = cantilever(n=2)
    bc = load(1e-6 * EI / 0.2**2)
    dt, steps = 2e-3, 40
    res = integrate_nonlinear(mesh, MAT, bc, lambda t: 1.0, dt=dt, n_steps=steps)
    K, _ = fem.assemble(mesh, MAT)
    free = np.setdiff1d(np.arange(mesh.n_dofs), bc.fixed_dofs)
    m, f = lumped_mass_vector(mesh, MAT)[free], bc.forces.ravel()[free]
    lu = splu((K[free][:, free] + sp.diags(4 * m / dt**2)).tocsc())
    u, v, a = np.zeros(len(free)), np.zeros(len(free)), f / m
    linear = [u]
    for _ in range(steps):   # average-acceleration Newmark, written out independently
        new = lu.solve(f + m * (4 * u / dt**2 + 4 * v / dt + a))
        a_new = 4 * (new - u - dt * v) / dt**2 - a
        v, a, u = v + 0.5 * dt * (a + a_new), a_new, new
        linear.append(u)
    linear = np.array(linear)
    nonlinear = res.displacement.reshape(steps + 1, -1)[:, free]
    assert np.abs(nonlinear - linear).max() < 1e-5 * np.abs(linear).max()


def test_refusals():
    mesh, _, _, load, _ = cantilever(n=2)
    with pytest.raises(fem.VoxmodalError, match=r"dt = 0.0, n_steps = 5: need dt > 0"):
        integrate_nonlinear(mesh, MAT, load(1.0), lambda t: 1.0, dt=0.0, n_steps=5)


@pytest.mark.parametrize("model", ["stvk", "neo-hookean"])
def test_the_internal_force_is_the_gradient_of_the_strain_energy(model):
    from voxmodal.fem.hyperelastic import internal_force

    mesh = fem.VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
    rng = np.random.default_rng(4)
    u = 0.002 * rng.standard_normal((mesh.n_nodes, 3))
    d = rng.standard_normal((mesh.n_nodes, 3))
    eps = 1e-7
    slope = (strain_energy(mesh, MAT, u + eps * d, model)
             - strain_energy(mesh, MAT, u - eps * d, model)) / (2 * eps)
    assert slope == pytest.approx(float((internal_force(mesh, MAT, u, model) * d).sum()),
                                  rel=1e-6)


def test_mass_damping_only_takes_energy_out():
    mesh, _, _, load, EI = cantilever(n=2)
    bc = load(EI / 0.2**2)
    res = integrate_nonlinear(mesh, MAT, bc, lambda t: 1.0, dt=4e-3, n_steps=75, alpha=20.0)
    m, f = lumped_mass_vector(mesh, MAT), bc.forces.ravel()
    energy = np.array([0.5 * (m * v.ravel() ** 2).sum() + strain_energy(mesh, MAT, u)
                       - f @ u.ravel() for u, v in zip(res.displacement, res.velocity)])
    work = abs(f @ res.displacement[-1].ravel())
    assert np.diff(energy).max() < 2e-3 * work     # never gains (beyond the scheme's drift)
    assert energy[-1] < energy[0] - 0.2 * work     # and loses a good part of it


def test_a_step_newton_cannot_take_is_cut_and_retried():
    """PL²/EI = 3 released at once with Newton held to 8 iterations: a 16 ms step fails (it
    raised before), its quarters converge; the run cuts where it must, says so, and follows the
    4 ms run; a failure at the smallest step names the step and the time."""
    mesh, _, tip, load, EI = cantilever(n=2)
    bc = load(3 * EI / 0.2**2)
    cut = integrate_nonlinear(mesh, MAT, bc, lambda t: 1.0, dt=0.016, n_steps=5, max_newton=8)
    fine = integrate_nonlinear(mesh, MAT, bc, lambda t: 1.0, dt=0.004, n_steps=20,
                               max_newton=8)
    assert cut.substeps[1] >= 4 and np.all(fine.substeps == 1)
    reach = np.abs(fine.displacement[:, tip, 1]).max()
    assert np.abs(cut.displacement[:, tip, 1] - fine.displacement[::4, tip, 1]).max() < (
        0.05 * reach)
    with pytest.raises(fem.VoxmodalError, match=r"Newmark step 1 \(t = 0.008 s\): Newton .* "
                                                r"even at dt = 0.008 s \(2 substeps\)"):
        integrate_nonlinear(mesh, MAT, bc, lambda t: 1.0, dt=0.016, n_steps=5, max_newton=8,
                            max_cuts=1)
