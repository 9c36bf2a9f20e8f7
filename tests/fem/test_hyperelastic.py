"""The geometrically nonlinear bricks: tangent, objectivity, the linear limit, Newton's
quadratic convergence and a large-deflection cantilever against the elastica."""

from dataclasses import replace

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.hyperelastic import MODELS, internal_force, solve_nonlinear, tangent


@pytest.fixture(scope="module")
def block():
    return fem.VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01), fem.Material()


def rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    W = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * W + (1 - np.cos(angle)) * W @ W


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("element, size", [("q1", 0.002), ("q1-incompatible", 0.0005),
                                           ("q1-sri", 0.002)])
def test_tangent_is_the_derivative_of_the_force(block, model, element, size):
    mesh, mat = block[0], replace(block[1], element=element)
    rng = np.random.default_rng(0)
    u = size * rng.standard_normal((mesh.n_nodes, 3))     # random strains of ~20% / 5%
    K = tangent(mesh, mat, u, model)
    d = rng.standard_normal((mesh.n_nodes, 3))
    eps = 1e-7
    fd = (internal_force(mesh, mat, u + eps * d, model)
          - internal_force(mesh, mat, u - eps * d, model)).ravel() / (2 * eps)
    assert np.abs(K @ d.ravel() - fd).max() < 1e-7 * np.abs(fd).max()
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("angle", [0.5, np.pi / 2, 3.0])
def test_a_rigid_motion_of_any_angle_has_no_internal_force(block, model, angle):
    mesh, mat = block
    R = rotation((1.0, -2.0, 0.5), angle)
    u = mesh.nodes @ R.T - mesh.nodes + np.array([0.3, -0.1, 0.2])
    small = 1e-3 * np.random.default_rng(1).standard_normal((mesh.n_nodes, 3))
    scale = np.abs(internal_force(mesh, mat, small, model)).max()   # forces at ~10% strain
    assert np.abs(internal_force(mesh, mat, u, model)).max() < 1e-9 * scale


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("element", ["q1-incompatible", "q1-sri"])
def test_at_small_strain_both_are_linear_elasticity(block, model, element):
    """At rest the tangent is the linear element's K — for the selectively integrated brick,
    its λ term at the centre alone (:func:`fem.continuum.brick_rule`)."""
    mesh, mat = block[0], replace(block[1], element=element)
    K, _ = fem.assemble(mesh, mat)
    K0 = tangent(mesh, mat, np.zeros((mesh.n_nodes, 3)), model)
    assert abs(K0 - K).max() < 1e-13 * abs(K).max()
    d = np.random.default_rng(2).standard_normal(mesh.n_dofs)
    for eps in (1e-6, 1e-8):    # f(εd)/ε → K d, the difference shrinking like ε
        err = np.abs(internal_force(mesh, mat, eps * d.reshape(-1, 3), model).ravel() / eps
                     - K @ d).max() / np.abs(K @ d).max()
        assert err < 500 * eps


def cantilever(n=4, length=0.2, thickness=0.02):
    mesh = fem.VoxelMesh.from_mask(np.ones((10 * n, n, n), bool), thickness / n)
    mat = fem.Material(E=1e6, nu=0.0, element="q1")   # EI is the mesh's own: any element
    clamp = np.flatnonzero(mesh.nodes[:, 0] < 1e-9)
    tip = np.flatnonzero(mesh.nodes[:, 0] > length - 1e-9)

    def load(P):
        per = np.zeros((len(tip), 3))
        per[:, 1] = P / len(tip)
        return fem.BoundaryConditions.empty(mesh).fix(clamp).add_force(tip, per_node=per)

    # the mesh's own bending stiffness, from its linear tip deflection: EI = P L³ / 3δ
    delta = fem.solve_static(mesh, mat, load(1e-4)).displacement[tip, 1].mean()
    return mesh, mat, tip, load, 1e-4 * length**3 / (3 * delta)


def test_the_load_going_to_zero_recovers_the_linear_solution():
    mesh, mat, tip, load, _ = cantilever(n=2)
    for P in (1e-5, 1e-4):
        bc = load(P)
        lin = fem.solve_static(mesh, mat, bc).displacement
        nonlin = solve_nonlinear(mesh, mat, bc, steps=1).displacement
        rel = np.abs(nonlin - lin).max() / np.abs(lin).max()
        assert rel < 2e2 * P     # the nonlinear part vanishes with the load


@pytest.mark.parametrize("model", MODELS)
def test_large_deflection_cantilever_matches_the_elastica(model):
    """Mattiasson (1981), tip-loaded cantilever at PL²/EI = 1: tip deflection 0.30172 L and
    shortening 0.05643 L (the linear theory says 1/3 L and 0). EI is the mesh's own (its
    linear deflection), so the comparison tests the geometric nonlinearity."""
    mesh, mat, tip, load, EI = cantilever()
    length = 0.2
    res = solve_nonlinear(mesh, mat, load(EI / length**2), model=model, steps=5)
    v = res.displacement[tip, 1].mean() / length
    w = -res.displacement[tip, 0].mean() / length
    assert v == pytest.approx(0.30172, rel=0.01)
    assert w == pytest.approx(0.05643, rel=0.015)
    # Newton converges quadratically once close: the last update of every load step is within
    # C·(the one before)² (‖Δu‖/‖u‖; a linear rate would leave it at a fixed fraction)
    assert res.loads[-1] == 1.0
    for history, steps in zip(res.residuals, res.increments):
        assert history[-1] <= 1e-9
        assert steps[-1] <= 50 * steps[-2] ** 2, steps


def test_the_load_path_lands_on_its_stops_at_the_equilibria_there():
    mesh, mat, tip, load, EI = cantilever(n=2)
    bc = load(EI / 0.2**2)                     # the elastica's load: far from linear
    res = solve_nonlinear(mesh, mat, bc, steps=2, stops=[0.3, 0.7])
    assert {0.3, 0.7} <= set(np.round(res.loads, 15)) and res.loads[-1] == 1.0
    for stop in (0.3, 0.7):
        on_path = res.displacement_at(stop)
        alone = solve_nonlinear(mesh, mat, replace(bc, forces=stop * bc.forces)).displacement
        assert np.abs(on_path - alone).max() < 1e-6 * np.abs(alone).max()
        # held to rtol of its own load (the residuals are relative to the full load)
        assert res.residuals[int(np.argmin(abs(res.loads - stop)))][-1] <= 1e-9 * stop
    with pytest.raises(fem.VoxmodalError, match=r"stops \[1.5\]: need load factors in \(0, 1\)"):
        solve_nonlinear(mesh, mat, bc, stops=[1.5])


def test_refusals_name_the_problem(block):
    mesh, mat = block
    with pytest.raises(fem.VoxmodalError, match=r"model = 'hooke': allowed \['stvk', "):
        internal_force(mesh, mat, np.zeros((mesh.n_nodes, 3)), "hooke")
    with pytest.raises(fem.VoxmodalError, match="the load is zero"):
        solve_nonlinear(mesh, mat, fem.BoundaryConditions.empty(mesh).fix([0, 1, 2, 3]))


def test_a_nearly_incompressible_bar_stretches_as_the_closed_form_and_keeps_its_volume():
    """Neo-Hookean, ν = 0.499, incompatible bricks, a 30% uniaxial stretch (symmetry planes,
    dead end load): the nominal stress of the incompressible law, P = μ(λ − λ⁻²), gives the
    stretch to 0.5%, and the volume changes by no more than twice the mean stress over the
    bulk modulus allows."""
    mesh = fem.VoxelMesh.from_mask(np.ones((4, 1, 1), bool), 0.01)
    mat = fem.Material(E=1e5, nu=0.499, element="q1-incompatible")
    lam, mu = mat.lame()
    stretch = 1.3
    P = mu * (stretch - stretch**-2)
    bc = fem.BoundaryConditions.empty(mesh)
    for axis in range(3):
        bc = bc.fix(fem.select_nodes(mesh, plane_axis=axis, at=0.0), components=(axis,))
    end = fem.select_nodes(mesh, plane_axis=0, at=0.04)
    bc = bc.add_force(end, total=(P * 1e-4, 0, 0))
    res = solve_nonlinear(mesh, mat, bc, model="neo-hookean", steps=4)
    got = 1 + res.displacement[end, 0].mean() / 0.04
    assert got == pytest.approx(stretch, rel=5e-3)
    kappa = lam + 2 * mu / 3
    mean_stress = P * got / 3                  # Cauchy σ ≈ P λ, uniaxial
    assert abs(fem.hyperelastic.volume_change(mesh, res.displacement)) < 2 * mean_stress / kappa


def test_the_sri_brick_does_not_lock_as_the_body_becomes_incompressible():
    """A cantilever of ν = 0.499 under a small tip load: the nonlinear q1-sri brick deflects as
    the linear one does (to the load's own nonlinearity) and as the same beam of
    ν = 0.3 (bending is not volumetric: within 5%), where the paper's brick deflects less
    than half of that (locked)."""
    def deflection(nu, element, nonlinear):
        mesh, _, tip, load, _ = cantilever(n=2)
        mat = fem.Material(E=1e6, nu=nu, element=element)
        bc = load(1e-4)
        if nonlinear:
            u = solve_nonlinear(mesh, mat, bc, model="neo-hookean", steps=1).displacement
        else:
            u = fem.solve_static(mesh, mat, bc).displacement
        return u[tip, 1].mean()

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)       # q1 at ν > 0.49 warns it locks
        sri = deflection(0.499, "q1-sri", True)
        assert sri == pytest.approx(deflection(0.499, "q1-sri", False), rel=1e-3)
        assert sri == pytest.approx(deflection(0.3, "q1-sri", False), rel=0.05)
        assert deflection(0.499, "q1", True) < 0.5 * sri
