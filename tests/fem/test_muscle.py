"""The active muscle: Hill's curves (the Stern model's), the fibre law's closed forms — an
isometric block's end force, a free block's contraction, the bulk bound on its volume — its
consistent tangent and objectivity, and the activation sweep of the full reference."""

import contextlib

import numpy as np
import pytest
from scipy.optimize import fsolve

from voxmodal import fem
from voxmodal.fem.hyperelastic import internal_force, inverted_bricks, solve_nonlinear, tangent
from voxmodal.fem.muscle import ActiveMuscle, force_velocity, length_tension
from voxmodal.modal.dynamics import SternMuscle

ELEMENTS = ("q1", "q1-incompatible", "q1-sri")


def block(n=4):
    mesh = fem.VoxelMesh.from_mask(np.ones((n, 2, 2), bool), 0.01)
    return mesh, np.tile([1.0, 0.0, 0.0], (mesh.n_elements, 1))


def test_the_curves_are_hills_and_the_stern_models():
    assert length_tension(1.0) == 1.0 and length_tension(1.5) == pytest.approx(np.exp(-1))
    assert force_velocity(0.0, 0.25, 1.8) == 1.0
    assert force_velocity(4.0, 0.25, 1.8) == 0.0          # v_max = b/r
    assert force_velocity(-0.99, 0.25, 1.8) == 1.8        # the eccentric cap
    m = SternMuscle()
    assert m.force(m.rest_angle, 0.0) == pytest.approx(m.max_isometric_force, rel=1e-12)


@pytest.mark.parametrize("element", ELEMENTS)
def test_an_isometric_block_carries_a_sigma_max_A_at_its_ends(element):
    mesh, fibres = block()
    mat = fem.Material(E=1e5, nu=0.49, element=element)
    f = internal_force(mesh, mat, np.zeros((mesh.n_nodes, 3)), ActiveMuscle(fibres, 0.6))
    ends = [fem.select_nodes(mesh, plane_axis=0, at=x) for x in (0.0, 0.04)]
    assert f[ends[1], 0].sum() == pytest.approx(0.6 * 0.3e6 * 0.02**2, rel=1e-9)
    assert f[ends[0], 0].sum() == pytest.approx(-0.6 * 0.3e6 * 0.02**2, rel=1e-9)
    inside = np.setdiff1d(np.arange(mesh.n_nodes), np.concatenate(ends))
    assert np.abs(f[inside]).max() < 1e-9 * 0.6 * 0.3e6 * 0.02**2   # u = 0 is its equilibrium


def test_a_brick_without_fibres_is_the_passive_matrix():
    """Fibres in the first half of a bar only: at rest its internal force is a σ_max A out of
    the active half's two end faces — the far end gets nothing — and in any state the passive
    half's bricks give exactly the neo-Hookean force."""
    mesh, fibres = block(4)
    active = mesh.element_centers()[:, 0] < 0.02
    fibres[~active] = 0.0
    mat = fem.Material(E=1e5, nu=0.49, element="q1")
    muscle = ActiveMuscle(fibres, 0.6)
    f = internal_force(mesh, mat, np.zeros((mesh.n_nodes, 3)), muscle)
    faces = {x: fem.select_nodes(mesh, plane_axis=0, at=x) for x in (0.0, 0.02, 0.04)}
    end = 0.6 * 0.3e6 * 0.02**2
    assert f[faces[0.0], 0].sum() == pytest.approx(-end, rel=1e-9)
    assert f[faces[0.02], 0].sum() == pytest.approx(end, rel=1e-9)
    assert np.abs(f[faces[0.04]]).max() < 1e-9 * end
    # deformed: the bar's force is its active half's (a muscle) plus its passive half's
    # (neo-Hookean), each computed on its own mesh and added at the shared nodes
    u = 1e-3 * np.random.default_rng(1).standard_normal((mesh.n_nodes, 3))
    total = internal_force(mesh, mat, u, muscle)
    summed = np.zeros_like(total)
    for x0, model in ((0.0, ActiveMuscle(np.tile([1.0, 0, 0], (8, 1)), 0.6)),
                      (0.02, "neo-hookean")):
        half = fem.VoxelMesh.from_mask(np.ones((2, 2, 2), bool), 0.01, origin=(x0, 0, 0))
        at = np.array([np.flatnonzero(np.all(np.isclose(mesh.nodes, x), axis=1))[0]
                       for x in half.nodes])
        np.add.at(summed, at, internal_force(half, mat, u[at], model))
    np.testing.assert_allclose(total, summed, rtol=0, atol=1e-12 * np.abs(total).max())


def closed_form_contraction(activation, lam, mu):
    """The free fibre-aligned block's stretches (λ₁ along, λ₂ across) from the documented law:
    S₁₁ = μ(1 − λ₁⁻²) + λ ln J λ₁⁻² + τ_f(λ₁) λ₁⁻² = 0, S₂₂ = μ(1 − λ₂⁻²) + λ ln J λ₂⁻² = 0."""
    x = np.array([1.0, 1.0])
    for a in np.linspace(0, activation, 21)[1:]:        # continuation from rest
        def equations(v, a=a):
            l1, l2 = v
            lnJ = np.log(l1 * l2 * l2)
            tau = l1 * a * 0.3e6 * np.exp(-(((l1 - 1) / 0.5) ** 2))     # τ_f = λ P_f
            return [mu * (1 - l1**-2) + lam * lnJ / l1**2 + tau / l1**2,
                    mu * (1 - l2**-2) + lam * lnJ / l2**2]
        x = fsolve(equations, x, xtol=1e-12)
    return x


@pytest.mark.parametrize("element, nu", [("q1", 0.499), ("q1-incompatible", 0.49),
                                         ("q1-sri", 0.499)])
@pytest.mark.parametrize("activation", [0.05, 1.0])
def test_a_free_block_contracts_to_where_passive_and_active_balance(element, nu, activation):
    mesh, fibres = block()
    with pytest.warns(UserWarning) if element == "q1" else contextlib.nullcontext():
        mat = fem.Material(E=1e5, nu=nu, element=element)
    bc = fem.BoundaryConditions.empty(mesh)
    for axis in range(3):                                   # symmetry planes: free to contract
        bc = bc.fix(fem.select_nodes(mesh, plane_axis=axis, at=0.0), components=(axis,))
    res = solve_nonlinear(mesh, mat, bc, model=ActiveMuscle(fibres, activation), steps=4)
    end = fem.select_nodes(mesh, plane_axis=0, at=0.04)
    l1, l2 = closed_form_contraction(activation, *mat.lame())
    assert 1 + res.displacement[end, 0].mean() / 0.04 == pytest.approx(l1, rel=1e-9)
    volume = fem.hyperelastic.volume_change(mesh, res.displacement)
    assert volume == pytest.approx(l1 * l2 * l2 - 1, rel=1e-6, abs=1e-12)
    # the bulk term holds the volume: at a = 1, 0.2% (ν = 0.499) and 1.9% (ν = 0.49)
    assert abs(volume) < (0.005 if nu >= 0.499 else 0.025)
    assert res.loads[-1] == 1.0 and (activation < 0.5 or l1 < 0.51)   # a = 1: 49% shorter


def test_the_incompatible_brick_stops_where_strong_compression_makes_its_bubbles_unstable():
    """A known limit of incompatible-mode (enhanced-strain) bricks at finite strain (Wriggers &
    Reese 1996): in strong compression of a nearly incompressible body the bubbles' stiffness
    vanishes and the condensed tangent blows up. At ν = 0.499 the free block gets to 28%
    shortening (a = 0.19); the reference then says where it stopped, in one line."""
    mesh, fibres = block()
    mat = fem.Material(E=1e5, nu=0.499, element="q1-incompatible")
    bc = fem.BoundaryConditions.empty(mesh)
    for axis in range(3):
        bc = bc.fix(fem.select_nodes(mesh, plane_axis=axis, at=0.0), components=(axis,))
    with pytest.raises(fem.VoxmodalError, match=r"did not converge beyond activation 0\.1"):
        solve_nonlinear(mesh, mat, bc, model=ActiveMuscle(fibres, 1.0), steps=4, max_cuts=3)



@pytest.mark.parametrize("element", ELEMENTS)
def test_the_tangent_is_consistent_symmetric_and_the_law_objective(element):
    mesh = fem.VoxelMesh.from_mask(np.ones((3, 2, 2), bool), 0.01)
    rng = np.random.default_rng(0)
    fibres = rng.standard_normal((mesh.n_elements, 3))
    fibres /= np.linalg.norm(fibres, axis=1)[:, None]
    mat, muscle = fem.Material(element=element), ActiveMuscle(fibres, 0.7)
    u = 5e-4 * rng.standard_normal((mesh.n_nodes, 3))
    K = tangent(mesh, mat, u, muscle)
    d, eps = rng.standard_normal((mesh.n_nodes, 3)), 1e-7
    fd = (internal_force(mesh, mat, u + eps * d, muscle)
          - internal_force(mesh, mat, u - eps * d, muscle)).ravel() / (2 * eps)
    assert np.abs(K @ d.ravel() - fd).max() < 5e-8 * np.abs(fd).max()
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    turned = (mesh.nodes + u) @ R.T - mesh.nodes             # the same state, turned
    f = internal_force(mesh, mat, u, muscle)
    assert np.abs(internal_force(mesh, mat, turned, muscle) - f @ R.T).max() < 1e-12 * abs(f).max()


def test_no_activation_and_no_fibre_stretch_is_the_neo_hookean_matrix():
    mesh, fibres = block(3)
    u = -0.02 * mesh.nodes * np.array([1.0, 0.0, 0.0])      # compressed along the fibres
    mat = fem.Material()
    np.testing.assert_allclose(internal_force(mesh, mat, u, ActiveMuscle(fibres, 0.0)),
                               internal_force(mesh, mat, u, "neo-hookean"), rtol=0, atol=1e-12)


def test_an_activation_sweep_lands_on_its_stops():
    mesh, fibres = block()
    mat = fem.Material(nu=0.49, element="q1")
    bc = fem.BoundaryConditions.empty(mesh)
    for axis in range(3):
        bc = bc.fix(fem.select_nodes(mesh, plane_axis=axis, at=0.0), components=(axis,))
    seen = []
    res = solve_nonlinear(mesh, mat, bc, model=ActiveMuscle(fibres, 1.0), steps=2,
                          stops=[0.25, 0.5], progress=seen.append)
    assert seen == res.loads.tolist() and seen[-1] == 1.0 and {0.25, 0.5} <= set(seen)
    end = fem.select_nodes(mesh, plane_axis=0, at=0.04)
    for a in (0.25, 0.5):
        u = res.displacements[int(np.argmin(abs(res.loads - a)))]
        l1, _ = closed_form_contraction(a, *mat.lame())
        assert 1 + u[end, 0].mean() / 0.04 == pytest.approx(l1, rel=1e-8)


def test_bad_muscle_values_are_one_line():
    _, fibres = block(1)
    with pytest.raises(fem.VoxmodalError, match=r"activation = 1.5: allowed 0 … 1"):
        ActiveMuscle(fibres, 1.5)
    with pytest.raises(fem.VoxmodalError, match=r"fibres\[1\] = \[0.5, 0.0, 0.0\]: expected a"):
        ActiveMuscle(np.array([[1.0, 0, 0], [0.5, 0, 0]]))
    with pytest.raises(fem.VoxmodalError, match="every brick's is zero"):
        ActiveMuscle(np.zeros((2, 3)))
    with pytest.raises(fem.VoxmodalError, match="sigma_max = -1: allowed 0 … 2e"):
        ActiveMuscle(fibres, 0.5, sigma_max=-1.0)
    mesh, _ = block(2)
    with pytest.raises(fem.VoxmodalError, match="4 fibres for a mesh of 8 bricks"):
        internal_force(mesh, fem.Material(), np.zeros((mesh.n_nodes, 3)), ActiveMuscle(fibres))


def test_inverted_bricks_are_counted():
    mesh, _ = block(2)
    mat = fem.Material(element="q1")
    assert inverted_bricks(mesh, mat, np.zeros((mesh.n_nodes, 3))) == 0
    assert inverted_bricks(mesh, mat, -2.0 * mesh.nodes) == mesh.n_elements   # F = −I
