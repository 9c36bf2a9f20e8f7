import numpy as np
import pytest
import scipy.linalg as la

from voxmodal import modal
from voxmodal.fem import (
    BoundaryConditions,
    Material,
    VoxelMesh,
    VoxmodalError,
    assemble,
    select_nodes,
)
from voxmodal.modal.dynamics.sdof import integrate_exact, integrate_newmark

MAT = Material(E=1e5, nu=0.3, rho=1000.0)


@pytest.fixture(scope="module")
def bar():
    """A small clamped bar with a tip load pattern and its complete modal basis."""
    mesh = VoxelMesh.from_mask(np.ones((4, 1, 1), bool), spacing=0.01)
    K, M = assemble(mesh, MAT)
    fixed = BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
    tip = select_nodes(mesh, plane_axis=0, at=0.04)
    load = BoundaryConditions.empty(mesh).add_force(tip, total=(0.0, 0.0, 1e-3)).forces.ravel()
    n_free = mesh.n_dofs - len(fixed.fixed_dofs)
    full = modal.eigenmodes(K, M, n_free - 1, fixed_dofs=fixed.fixed_dofs, method="scipy")
    return mesh, K, M, fixed.fixed_dofs, load, full


def test_exact_sdof_step_and_ramp():
    omega, dt = np.array([3.0, 0.0]), 0.01
    t = dt * np.arange(500)
    p = np.ones((len(t), 2))
    q, v = integrate_exact(omega, np.zeros(2), dt, p, q0=np.zeros(2), v0=np.zeros(2))
    # a step applied at t = 0 (p linear between samples, constant here)
    np.testing.assert_allclose(q[:, 0], (1 - np.cos(3 * t)) / 9, atol=1e-13)
    np.testing.assert_allclose(q[:, 1], t**2 / 2, atol=1e-12)  # rigid mode: free flight
    ramp = np.stack([t, t], axis=1)
    q, _ = integrate_exact(np.array([3.0, 3.0]), np.array([0.0, 0.6]), dt, ramp)
    np.testing.assert_allclose(q[:, 0], (t - np.sin(3 * t) / 3) / 9, atol=1e-13)


def test_newmark_per_mode_converges_at_second_order():
    omega, c = np.array([5.0]), np.array([0.4])
    T = 2.0
    errs, dts = [], [0.04, 0.02, 0.01]
    for dt in dts:
        t = np.arange(0, T + dt / 2, dt)
        p = np.sin(2 * t)[:, None]
        exact, _ = integrate_exact(omega, c, dt, p)
        # the exact integrator treats p as linear between samples; refine its reference too
        fine = np.arange(0, T + dt / 200, dt / 100)
        ref, _ = integrate_exact(omega, c, dt / 100, np.sin(2 * fine)[:, None])
        nm, _ = integrate_newmark(omega, c, dt, p)
        errs.append(abs(nm[-1, 0] - ref[-1, 0]))
        assert abs(exact[-1, 0] - ref[-1, 0]) < errs[-1]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 1.8 < slope < 2.2


def test_all_mode_superposition_equals_exact_full_system(bar):
    mesh, K, M, fixed, load, basis = bar
    free = np.setdiff1d(np.arange(mesh.n_dofs), fixed)
    alpha, beta = 2.0, 1e-4
    dt, n = 2e-4, 200
    times = dt * np.arange(n + 1)
    hist = modal.Sinusoid(amplitude=1.0, freq_hz=40.0)
    exc = modal.Excitation(load, (hist,))
    # Independent reference: Van Loan exponential of the full first-order system, load linear
    # between samples.
    Kf, Mf = K[free][:, free].toarray(), M[free][:, free].toarray()
    Cf = alpha * Mf + beta * Kf
    nf = len(free)
    Minv = np.linalg.inv(Mf)
    G = np.zeros((2 * nf + 2, 2 * nf + 2))
    G[:nf, nf:2 * nf] = np.eye(nf)
    G[nf:2 * nf, :nf] = -Minv @ Kf
    G[nf:2 * nf, nf:2 * nf] = -Minv @ Cf
    G[nf:2 * nf, 2 * nf] = Minv @ load[free]
    G[2 * nf, 2 * nf + 1] = 1.0
    E = la.expm(G * dt)
    a = hist(times)
    z = np.zeros(2 * nf)
    ref = [z[:nf].copy()]
    for k in range(n):
        r = (a[k + 1] - a[k]) / dt
        z = E[:2 * nf, :2 * nf] @ z + E[:2 * nf, 2 * nf] * a[k] + E[:2 * nf, 2 * nf + 1] * r
        ref.append(z[:nf].copy())
    ref = np.array(ref)
    model = modal.ModalModel(basis, exc, alpha, beta)
    u = model.simulate(times).displacement.reshape(n + 1, -1)[:, free]
    # the basis misses one of the free DOFs' modes (scipy's eigsh cannot return all)
    assert np.abs(u - ref).max() < 1e-3 * np.abs(ref).max()
    full = modal.ModalBasis(*_dense_modes(Kf, Mf, free, mesh.n_dofs))
    u_all = modal.ModalModel(full, exc, alpha, beta).simulate(times).displacement
    u_all = u_all.reshape(n + 1, -1)[:, free]
    assert np.abs(u_all - ref).max() < 1e-9 * np.abs(ref).max()


def _dense_modes(Kf, Mf, free, n):
    lam, X = la.eigh(Kf, Mf)
    V = np.zeros((n, len(lam)))
    V[free] = X
    return np.sqrt(lam), V, np.zeros(len(lam))


def test_newmark_conserves_energy_at_huge_steps(bar):
    mesh, K, M, fixed, load, basis = bar
    system = modal.DirectSystem(K, M, fixed)
    x0 = 1e-4 * basis.vectors[:, 0] + 1e-5 * basis.vectors[:, 3]
    dt = 100 * 2 / modal.omega_max_bound(mesh, MAT)
    res = modal.integrate_direct(system, modal.Excitation(load, (modal.Step(0.0),)), dt, 10_000,
                                 "newmark", x0=x0)
    energy = res.energies["kinetic"] + res.energies["strain"]
    assert np.abs(energy / energy[0] - 1).max() < 1e-10


def test_central_difference_limit_is_real(bar):
    mesh, K, M, fixed, load, _ = bar
    system = modal.DirectSystem(K, M, fixed)
    bound = modal.omega_max_bound(mesh, MAT)
    free = np.setdiff1d(np.arange(mesh.n_dofs), fixed)
    true_max = np.sqrt(la.eigh(K[free][:, free].toarray(), M[free][:, free].toarray(),
                               eigvals_only=True)[-1])
    assert true_max <= bound * (1 + 1e-12)
    exc = modal.Excitation(load, (modal.Step(1.0),))
    with pytest.raises(VoxmodalError, match="critical step"):
        modal.integrate_direct(system, exc, 1.01 * 2 / bound, 10, "central", omega_max=bound)
    ok = modal.integrate_direct(system, exc, 0.99 * 2 / bound, 3000, "central", omega_max=bound)
    assert np.abs(ok.displacement).max() < 1e-3
    # pretend a lower ω_max to get past the check: a step above the true limit blows up,
    # and the integrator says so instead of returning inf
    dt = 1.05 * 2 / true_max
    with pytest.raises(VoxmodalError, match="diverged"):
        modal.integrate_direct(system, exc, dt, 3000, "central", omega_max=2 / dt)
    sub = modal.integrate_direct(system, exc, 3 * 2 / bound, 1000, "central", omega_max=bound,
                                 subcycle=True)
    assert np.abs(sub.displacement).max() < 1e-3


def test_paper_scheme_is_stable_with_the_predicted_numerical_damping(bar):
    mesh, K, M, fixed, load, basis = bar
    system = modal.DirectSystem(K, M, fixed)
    phi, omega = basis.vectors[:, 0], basis.omega[0]
    dt = 0.5 / omega
    res = modal.integrate_direct(system, modal.Excitation(load, (modal.Step(0.0),)), dt, 400,
                                 "paper", x0=1e-4 * phi)
    # the solution stays along φ, with the scalar recurrence (1 + Ω²)x⁺ − 2x + x⁻ = 0
    amp = res.displacement.reshape(len(res.times), -1) @ (M @ phi) / 1e-4
    x, prev, cur = [1.0], 1.0, 1.0  # u_0 = 0 → x_{-1} = x_0
    for _ in range(400):
        nxt = (2 * cur - prev) / (1 + (omega * dt) ** 2)
        prev, cur = cur, nxt
        x.append(cur)
    np.testing.assert_allclose(amp, x, atol=1e-9)
    assert abs(amp[-1]) < 1e-3  # numerically damped; |z|^n with |z| = (1 + Ω²)^-½
    big = modal.integrate_direct(system, modal.Excitation(load, (modal.Step(1.0),)),
                                 100 * 2 / modal.omega_max_bound(mesh, MAT), 200, "paper")
    assert np.all(np.isfinite(big.displacement))


def test_stepper_reproduces_simulate_and_float32(bar):
    mesh, K, M, fixed, load, basis = bar
    exc = modal.Excitation(load, (modal.Sinusoid(1.0, 30.0),))
    dt = 1e-3
    times = dt * np.arange(300)
    surface = np.arange(0, mesh.n_nodes, 2)
    model = modal.ModalModel(basis.truncated(10), exc, 1.0, 1e-4, nodes=surface)
    batch = model.simulate(times).displacement
    stepper = model.stepper(dt)
    amps = exc.amplitudes(times)
    streamed = np.stack([np.zeros((len(surface), 3))] + [stepper.step(a) for a in amps[1:]])
    np.testing.assert_allclose(streamed, batch, rtol=0, atol=1e-12 * np.abs(batch).max())
    m32 = modal.ModalModel(basis.truncated(10), exc, 1.0, 1e-4, nodes=surface,
                           dtype=np.float32)
    u32 = m32.simulate(times).displacement
    assert u32.dtype == np.float32
    np.testing.assert_allclose(u32, batch, atol=1e-5 * np.abs(batch).max())


def test_static_correction_recovers_the_static_solution(bar):
    from voxmodal.fem import solve_static

    mesh, K, M, fixed, load, basis = bar
    few = basis.truncated(2)
    exc = modal.Excitation(load, (modal.Ramp(1.0, 0.0, 0.05),))
    times = 1e-3 * np.arange(2001)
    bc = (BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force(np.arange(mesh.n_nodes), per_node=load.reshape(-1, 3)))
    static = solve_static(mesh, MAT, bc).displacement
    plain = modal.ModalModel(few, exc, alpha=200.0).simulate(times).displacement[-1]
    corr_model = modal.ModalModel(few, exc, alpha=200.0, K=K, fixed_dofs=fixed,
                                  static_correction=True)
    corrected = corr_model.simulate(times).displacement[-1]
    err = lambda u: np.abs(u - static).max() / np.abs(static).max()  # noqa: E731
    assert err(corrected) < 1e-8 < 1e-3 < err(plain)
    capture = corr_model.capture[0]
    assert 0 < capture < 1
    assert err(plain) == pytest.approx(1 - capture, rel=0.5)


def test_central_difference_is_second_order_with_rayleigh_damping(bar):
    mesh, K, M, fixed, load, _ = bar
    system = modal.DirectSystem(K, M, fixed, alpha=2.0, beta=1e-4)   # the scenes' damping
    exc = modal.Excitation(load, (modal.Sinusoid(1.0, 20.0),))   # smooth in time
    bound = modal.omega_max_bound(mesh, MAT)
    T, dt0 = 0.05, 0.5 * modal.central_difference_limit(bound, 2.0, 1e-4)
    n0 = int(np.ceil(T / dt0))

    def tip(level):
        n = n0 * 2**level
        res = modal.integrate_direct(system, exc, T / n, n, "central", omega_max=bound)
        return res.displacement[-1]

    ref = tip(6)
    errors = [np.linalg.norm(tip(k) - ref) for k in (1, 2, 3)]
    order = np.polyfit(np.log([1, 0.5, 0.25]), np.log(errors), 1)[0]
    assert order > 1.9   # the lagged stiffness-damping velocity gave 1.06 here


def test_central_difference_guard_uses_the_damped_limit(bar):
    mesh, K, M, fixed, load, _ = bar
    alpha, beta = 1.0, 1e-4
    system = modal.DirectSystem(K, M, fixed, alpha, beta)
    free = np.setdiff1d(np.arange(mesh.n_dofs), fixed)
    true_max = np.sqrt(la.eigh(K[free][:, free].toarray(), M[free][:, free].toarray(),
                               eigvals_only=True)[-1])
    limit = modal.central_difference_limit(true_max, alpha, beta)
    assert limit < 0.8 * 2 / true_max            # stiffness damping lowers it well below 2/ω
    exc = modal.Excitation(load, (modal.Step(1.0),))
    with pytest.raises(VoxmodalError, match="critical step"):
        modal.integrate_direct(system, exc, 1.01 * limit, 10, "central", omega_max=true_max)
    ok = modal.integrate_direct(system, exc, 0.99 * limit, 4000, "central", omega_max=true_max)
    assert np.abs(ok.displacement).max() < 1e-2
    # just above the damped limit (still below 2/ω_max) the scheme really does blow up
    with pytest.raises(VoxmodalError, match="diverged"):
        modal.integrate_direct(system, exc, 1.05 * limit, 4000, "central",
                               omega_max=0.9 * true_max)  # a bound too low lets it through



def test_stepper_steps_of_any_length_stay_exact(bar):
    """The live view steps by the wall clock: irregular steps, load linear in time, must land
    on the uniform simulation's state (the exact integrator has no step-size error)."""
    mesh, K, M, fixed, load, basis = bar
    exc = modal.Excitation(load, (modal.Ramp(2.0, 0.0, 1.0),))   # linear on [0, 0.3]
    times = 1e-3 * np.arange(301)
    model = modal.ModalModel(basis.truncated(8), exc, 1.0, 1e-4)
    uniform = model.simulate(times).displacement[-1]
    steps = np.random.default_rng(3).uniform(0.2, 1.8, 40)
    steps *= 0.3 / steps.sum()
    stepper = model.stepper(1e-3)
    t = 0.0
    for dt in steps:
        t += dt
        stepper.advance(exc.amplitudes(np.array([t]))[0], dt)
    live = model.reconstruct(stepper.q[None])[0]
    np.testing.assert_allclose(live, uniform, atol=1e-9 * np.abs(uniform).max())
    with pytest.raises(VoxmodalError, match="step length -0.1"):
        stepper.advance([0.0], -0.1)
