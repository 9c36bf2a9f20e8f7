"""The reduced active muscle: its cubature, force and tangent against the full bricks', and
its equilibria and ramps against the full active reference."""

import numpy as np
import pytest

from voxmodal import fem, modal
from voxmodal.fem.continuum import (
    law_arrays,
    point_derivatives,
    point_stresses,
    points_per_brick,
)
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear, tangent
from voxmodal.fem.muscle import ActiveMuscle
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear
from voxmodal.modal.nonlinear.bubbles import bubble_basis
from voxmodal.modal.nonlinear.cubature import (
    ReducedActive,
    brick_points,
    train_active,
)


def bar(element, shape=(6, 2, 2)):
    """A cantilevered muscle bar, 1 cm bricks, its fibres tilted in the x–z plane (so that
    activation both shortens and bends it)."""
    mesh = fem.VoxelMesh.from_mask(np.ones(shape, bool), 0.01)
    mat = fem.Material(E=1e5, nu=0.45, rho=1060.0, element=element)
    bc = fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
    fibre = np.array([1.0, 0.0, 0.3]) / np.linalg.norm([1.0, 0.0, 0.3])
    return mesh, mat, bc, ActiveMuscle(np.tile(fibre, (mesh.n_elements, 1)), 0.0,
                                       sigma_max=2e4)


def test_the_points_tangent_in_a_direction_is_the_stress_derivative():
    """point_derivatives (A : dH, what the cubature's tangent rows use) against central
    differences of point_stresses, on the active law at strains of 10%."""
    mesh, mat, _, muscle = bar("q1", (2, 1, 1))
    props, params, number = law_arrays(mat, mesh.n_elements, muscle.with_activation(0.7))
    props = np.repeat(props, 8, axis=0)
    rng = np.random.default_rng(5)
    H, dH = rng.normal(size=(16, 3, 3)) * 0.1, rng.normal(size=(16, 3, 3))
    eps = 1e-6
    fd = (point_stresses(H + eps * dH, props, params, number)
          - point_stresses(H - eps * dH, props, params, number)) / (2 * eps)
    exact = point_derivatives(H, dH, props, params, number)
    assert np.abs(fd - exact).max() < 1e-6 * np.abs(exact).max()


@pytest.mark.parametrize("element", ["q1", "q1-incompatible", "q1-sri"])
def test_all_bricks_at_unit_weight_are_the_full_model_on_the_basis(element):
    mesh, mat, bc, muscle = bar(element, (3, 2, 1))
    muscle = muscle.with_activation(0.6)
    rng = np.random.default_rng(2)
    U = rng.normal(size=(mesh.n_dofs, 5)) * 1e-3
    U[bc.fixed_dofs] = 0.0
    bubbles = bubble_basis(mesh, mat, muscle, U) if element == "q1-incompatible" else None
    nq = points_per_brick(mat)                  # 9 with q1-sri: its centre too
    model = ReducedActive.from_cubature(mesh, mat, muscle, U,
                                        brick_points(np.arange(mesh.n_elements), nq),
                                        np.ones(nq * mesh.n_elements), bubbles)
    K = tangent(mesh, mat, np.zeros((mesh.n_nodes, 3)), muscle.with_activation(0.0))
    # at rest, with the bubbles condensed linearly: exactly the element's stiffness
    passive = model.with_activation(0.0)
    assert np.allclose(passive.tangent(np.zeros(5)), U.T @ K @ U, rtol=1e-10,
                       atol=1e-12 * np.abs(U.T @ K @ U).max())
    q = rng.normal(size=5) * 2.0
    if element != "q1-incompatible":       # the full force of U q, summed over every brick
        full = U.T @ internal_force(mesh, mat, (U @ q).reshape(-1, 3), muscle).ravel()
        assert np.allclose(model.force(q), full, rtol=1e-10, atol=1e-12 * np.abs(full).max())
    # the tangent is the force's derivative (central differences)
    eps = 1e-6
    fd = np.column_stack([(model.force(q + eps * e) - model.force(q - eps * e)) / (2 * eps)
                          for e in np.eye(5)])
    T = model.tangent(q)
    assert np.abs(fd - T).max() < 1e-6 * np.abs(T).max()
    assert np.allclose(T, T.T, atol=1e-9 * np.abs(T).max())


@pytest.mark.parametrize("element", [
    "q1", pytest.param("q1-incompatible", marks=pytest.mark.slow)])   # its compile: ~10 s cold
def test_the_reduced_active_bar_is_within_5_percent_of_the_full_reference(element):
    mesh, mat, bc, muscle = bar(element)
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 8, fixed_dofs=bc.fixed_dofs)
    model = train_active(mesh, mat, bc, muscle, modes.vectors, modes.omega,
                         activations=(0.3, 0.6, 1.0), size=16, derivative_modes=3)
    assert model.n_points < 8 * mesh.n_elements and model.fit_error <= 2e-3
    for a in (0.45, 1.0):          # one between the training activations, one on them
        ref = solve_nonlinear(mesh, mat, bc, model=muscle.with_activation(a), steps=2)
        res = modal.nonlinear.solve_reduced_static(model.with_activation(a), np.zeros(model.size))
        u = (model.basis @ res.q).reshape(-1, 3)
        shortening = -ref.displacement[:, 0].min()
        assert shortening > 0.1 * 0.06 * a           # it contracts, by ≥ 10% of its length
        assert np.linalg.norm(u - ref.displacement) < 0.05 * np.linalg.norm(ref.displacement)


@pytest.mark.parametrize("cubature", ["points", "bricks"])
def test_an_activation_ramp_follows_the_full_dynamics(cubature):
    mesh, mat, bc, muscle = bar("q1")
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 8, fixed_dofs=bc.fixed_dofs)
    # 20 columns: 7 are the three equilibria and four contracted modes, spanned exactly
    model = train_active(mesh, mat, bc, muscle, modes.vectors, modes.omega,
                         activations=(0.3, 0.6, 1.0), size=20, derivative_modes=3,
                         cubature=cubature)
    if cubature == "bricks":        # whole bricks: all eight points of each, at one weight
        assert model.n_points == 8 * model.n_bricks
        assert np.all(model.weights.reshape(-1, 8) == model.weights[::8, None])
    ramp = lambda t: min(t / 0.05, 1.0)                      # noqa: E731 - 50 ms to a = 1
    dt, n = 2.5e-3, 40
    full = integrate_nonlinear(mesh, mat, bc, lambda t: 0.0, dt, n,
                               model=muscle.with_activation(1.0), alpha=20.0, activation=ramp)
    red = modal.nonlinear.integrate_reduced(model, np.zeros(model.size), lambda t: 0.0, dt, n,
                                  alpha=20.0, activation=ramp)
    u_red = np.einsum("dr,tr->td", model.basis, red.q)
    u_full = full.displacement.reshape(n + 1, -1)
    scale = np.linalg.norm(u_full, axis=1).max()
    assert scale > 1e-3                                     # millimetres: it moves
    assert np.linalg.norm(u_red - u_full, axis=1).max() < 0.05 * scale
    # the live stepper (modified Newton, the activation as its second amplitude) marches the
    # same scheme
    stepper = modal.nonlinear.ReducedStepper(model, np.zeros(model.size), dt, alpha=20.0,
                                             rtol=1e-10)
    for k in range(1, n + 1):
        stepper.advance([0.0, ramp(k * dt)])
    assert np.linalg.norm(stepper.q - red.q[-1]) < 1e-6 * np.linalg.norm(red.q[-1])


def test_the_basis_holds_the_trained_equilibria_and_the_contracted_vibrations():
    """On every Gauss point (no cubature) the reduced model's equilibria at the training
    activations are the full ones, and its lowest frequencies at full activation are the full
    tangent's: both are spanned exactly (``exact_snapshots``, ``tangent_modes``)."""
    mesh, mat, bc, muscle = bar("q1")
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 8, fixed_dofs=bc.fixed_dofs)
    model = train_active(mesh, mat, bc, muscle, modes.vectors, modes.omega,
                         activations=(0.3, 0.6, 1.0), size=16, derivative_modes=3)
    U = model.basis
    every = ReducedActive.from_cubature(mesh, mat, muscle.with_activation(1.0), U,
                                        brick_points(np.arange(mesh.n_elements)),
                                        np.ones(8 * mesh.n_elements))
    ref = solve_nonlinear(mesh, mat, bc, model=muscle.with_activation(1.0), steps=2,
                          stops=[0.3])
    for a in (0.3, 1.0):
        u_ref = ref.displacements[int(np.argmin(abs(ref.loads - a)))].ravel()
        res = modal.nonlinear.solve_reduced_static(every.with_activation(a),
                                                   np.zeros(every.size))
        assert np.linalg.norm(U @ res.q - u_ref) < 1e-7 * np.linalg.norm(u_ref)
    u1 = ref.displacement.ravel()
    q1 = U.T @ (M.diagonal() * u1)
    Kt = tangent(mesh, mat, ref.displacement, muscle.with_activation(1.0))
    full = modal.eigenmodes(Kt, M, 4, fixed_dofs=bc.fixed_dofs).omega
    reduced = np.sqrt(np.linalg.eigvalsh(every.tangent(q1))[:4])
    assert np.allclose(reduced, full, rtol=1e-6)
    rest = modal.eigenmodes(K, M, 1, fixed_dofs=bc.fixed_dofs).omega[0]
    assert full[0] > 1.3 * rest         # the contracted muscle is stiffer: a real change


def test_bad_activations_are_one_line():
    mesh, mat, bc, muscle = bar("q1", (2, 1, 1))
    U = np.eye(mesh.n_dofs)[:, :3]
    model = ReducedActive.from_cubature(mesh, mat, muscle, U, [0], [1.0])
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(fem.VoxmodalError, match="activation = .*: allowed 0 … 1"):
            model.with_activation(bad)
    with pytest.raises(fem.VoxmodalError, match="need values in"):
        train_active(mesh, mat, bc, muscle, U, np.ones(3), activations=(0.0, 0.5))
    with pytest.raises(fem.VoxmodalError, match=r"cubature = 'cells': allowed \['points', "
                                                 r"'bricks'\]"):
        train_active(mesh, mat, bc, muscle, U, np.ones(3), activations=(0.5,),
                     cubature="cells")
    with pytest.raises(fem.VoxmodalError, match="needs the basis's bubble amplitudes"):
        ReducedActive.from_cubature(mesh, fem.Material(), muscle, U, [0], [1.0])


def test_a_sweep_already_solved_trains_the_same_model():
    """``reference=``: the sweep the caller solved (with its stops) gives the model that
    solving it inside gives; a sweep without an equilibrium at a training activation is
    refused by name."""
    mesh, mat, bc, muscle = bar("q1")
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 8, fixed_dofs=bc.fixed_dofs)
    kw = dict(activations=(0.3, 0.6, 1.0), size=16, derivative_modes=3)
    inside = train_active(mesh, mat, bc, muscle, modes.vectors, modes.omega, **kw)
    sweep = solve_nonlinear(mesh, mat, bc, model=muscle.with_activation(1.0), steps=4,
                            stops=[0.3, 0.45, 0.6])        # 0.45: a stop not trained on
    given = train_active(mesh, mat, bc, muscle, modes.vectors, modes.omega, reference=sweep,
                         **kw)
    assert given.n_bricks == inside.n_bricks

    def shape(model, a):
        q = modal.nonlinear.solve_reduced_static(model.with_activation(a), np.zeros(model.size)).q
        return model.basis @ q

    for a in (0.45, 1.0):
        assert np.linalg.norm(shape(given, a) - shape(inside, a)) < 1e-6 * np.linalg.norm(
            shape(inside, a))
    coarse = solve_nonlinear(mesh, mat, bc, model=muscle.with_activation(1.0), steps=4)
    with pytest.raises(fem.VoxmodalError, match="no equilibrium at activation 0.3"):
        train_active(mesh, mat, bc, muscle, modes.vectors, modes.omega, reference=coarse, **kw)
