import numpy as np
import pytest

from voxmodal.fem import (
    BoundaryConditions,
    Material,
    VoxelMesh,
    VoxmodalError,
    select_nodes,
    solve_static,
    von_mises,
)
from voxmodal.fem.segment import largest_component
from voxmodal.fem.surface import boundary_faces


def uniaxial(mesh, length: float, total: float) -> BoundaryConditions:
    """Sliding supports on the three coordinate planes, a traction ``total`` on x = length."""
    return (BoundaryConditions.empty(mesh)
            .fix(select_nodes(mesh, plane_axis=0, at=0.0), components=(0,))
            .fix(select_nodes(mesh, plane_axis=1, at=0.0), components=(1,))
            .fix(select_nodes(mesh, plane_axis=2, at=0.0), components=(2,))
            .add_force(select_nodes(mesh, plane_axis=0, at=length), total=(total, 0, 0),
                       mesh=mesh, weighting="area"))


def test_uniaxial_bar_is_exact():
    h = (0.5e-3, 0.3e-3, 0.4e-3)
    mesh = VoxelMesh.from_mask(np.ones((6, 2, 3), bool), spacing=h)
    E, nu, sigma = 2e5, 0.3, 1e3
    L = 6 * h[0]
    area = 2 * h[1] * 3 * h[2]
    bc = uniaxial(mesh, L, sigma * area)
    mat = Material(E=E, nu=nu)
    res = solve_static(mesh, mat, bc)
    x = mesh.nodes
    expected = np.stack([sigma * x[:, 0] / E, -nu * sigma * x[:, 1] / E,
                         -nu * sigma * x[:, 2] / E], axis=1)
    np.testing.assert_allclose(res.displacement, expected, rtol=1e-10, atol=1e-15)
    assert res.displacement[:, 0].max() == pytest.approx(sigma * L / E, rel=1e-12)
    np.testing.assert_allclose(von_mises(mesh, mat, res.displacement), sigma, rtol=1e-9)
    assert res.residual < 1e-12


def test_patch_test_on_an_irregular_mask():
    rng = np.random.default_rng(7)
    mask = np.ones((8, 7, 6), bool)
    mask[rng.random(mask.shape) < 0.12] = False
    mask = largest_component(mask)[0]
    mesh = VoxelMesh.from_mask(mask, spacing=1e-3)
    grad = rng.normal(scale=1e-3, size=(3, 3))
    field = mesh.nodes @ grad.T + np.array([1e-4, -2e-4, 3e-4])
    faces, _ = boundary_faces(mesh)
    boundary = np.unique(faces)
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary)
    assert len(interior) > 50
    bc = BoundaryConditions.empty(mesh).fix(boundary, values=field[boundary])
    res = solve_static(mesh, Material(E=1e5, nu=0.35), bc)
    err = np.abs(res.displacement[interior] - field[interior]).max()
    assert err < 1e-10 * np.abs(field).max()


def cantilever_tip(n: int, E=1000.0, length=10.0, width=1.0, P=0.1) -> float:
    h = width / n
    mesh = VoxelMesh.from_mask(np.ones((int(round(length / h)), n, n), bool), spacing=h)
    tip = select_nodes(mesh, plane_axis=0, at=length)
    bc = (BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force(tip, total=(0, 0, -P), mesh=mesh, weighting="area"))
    res = solve_static(mesh, Material(E=E, nu=0.0, rho=1.0), bc)
    return -res.displacement[tip, 2].mean()


def test_cantilever_converges_to_timoshenko_at_second_order():
    E, L, b, P = 1000.0, 10.0, 1.0, 0.1
    inertia, area, G, kappa = b**4 / 12, b * b, E / 2, 5 / 6
    timoshenko = P * L**3 / (3 * E * inertia) + P * L / (kappa * G * area)
    ns = np.array([2, 4, 8])  # one brick through the depth is pre-asymptotic
    tips = np.array([cantilever_tip(n, E, L, b, P) for n in ns])
    assert np.all(np.diff(tips) > 0)  # bricks are too stiff in bending; refinement relaxes
    # Observed order from three meshes (Richardson) and from a slope fit against the limit.
    order = np.log2((tips[1] - tips[0]) / (tips[2] - tips[1]))
    limit = tips[2] + (tips[2] - tips[1]) / (2**order - 1)
    slope = np.polyfit(np.log(1.0 / ns), np.log(limit - tips), 1)[0]
    assert 1.7 < order < 2.3 and 1.7 < slope < 2.3
    assert limit == pytest.approx(timoshenko, rel=0.005)


def test_unheld_part_is_named():
    mask = np.zeros((5, 1, 1), bool)
    mask[:2] = mask[3:] = True
    mesh = VoxelMesh.from_mask(mask)
    bc = (BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force([mesh.n_nodes - 1], total=(1, 0, 0)))
    with pytest.raises(VoxmodalError, match=r"no fixed node holds part 1 \(12 nodes\)"):
        solve_static(mesh, Material(), bc)


def test_huge_force_warns_about_linear_theory():
    mesh = VoxelMesh.from_mask(np.ones((4, 1, 1), bool), spacing=1e-3)
    bc = (BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force(select_nodes(mesh, plane_axis=0, at=4e-3), total=(0, 0, 1e3)))
    with pytest.warns(UserWarning, match="linear"):
        res = solve_static(mesh, Material(), bc)
    assert res.max_strain > 0.05


def test_even_and_area_weights_sum_to_the_total():
    mesh = VoxelMesh.from_mask(np.ones((3, 3, 1), bool))
    top = select_nodes(mesh, plane_axis=2, at=1.0)
    for weighting in ("even", "area"):
        bc = BoundaryConditions.empty(mesh).add_force(top, total=(0, 0, 9.0), mesh=mesh,
                                                      weighting=weighting)
        assert bc.forces[:, 2].sum() == pytest.approx(9.0)
    # area weights on 3×3 faces (4×4 nodes): corners 1/36, edge nodes 2/36, inner nodes 4/36
    w = bc.forces[top, 2] / 9.0
    np.testing.assert_allclose(np.sort(w), np.sort([1] * 4 + [2] * 8 + [4] * 4) / 36)


def test_stiff_inclusion_ratio_ten_thousand_is_exact_in_series():
    # a bar of two materials in series (E ratio 1e4): tip displacement σ(L1/E1 + L2/E2)
    h = 1e-3
    mesh = VoxelMesh.from_mask(np.ones((8, 2, 2), bool), spacing=h)
    E = np.where(mesh.element_centers()[:, 0] < 4 * h, 1e4, 1e8)
    sigma, area = 10.0, 4 * h * h
    bc = uniaxial(mesh, 8 * h, sigma * area)
    res = solve_static(mesh, Material(E=E, nu=0.0), bc)
    tip = res.displacement[select_nodes(mesh, plane_axis=0, at=8 * h), 0]
    np.testing.assert_allclose(tip, sigma * (4 * h / 1e4 + 4 * h / 1e8), rtol=1e-9)
    assert res.residual < 1e-9


def test_one_voxel_thick_sliver_in_tension_is_exact():
    h = 0.5e-3
    mesh = VoxelMesh.from_mask(np.ones((10, 6, 1), bool), spacing=h)
    E, nu, sigma = 5e4, 0.3, 100.0
    area = 6 * h * h
    bc = uniaxial(mesh, 10 * h, sigma * area)
    u = solve_static(mesh, Material(E=E, nu=nu), bc).displacement
    np.testing.assert_allclose(u[:, 0], sigma * mesh.nodes[:, 0] / E, atol=1e-12)
    np.testing.assert_allclose(u[:, 2], -nu * sigma * mesh.nodes[:, 2] / E, atol=1e-12)


def test_iterative_static_solve_matches_cholesky():
    mesh = VoxelMesh.from_mask(np.ones((16, 4, 3), bool), spacing=1e-3)
    bc = (BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force(select_nodes(mesh, plane_axis=0, at=16e-3), total=(0, 0, -1e-3)))
    mat = Material(E=1e5, nu=0.3)
    direct = solve_static(mesh, mat, bc)
    iterative = solve_static(mesh, mat, bc, method="cg-gamg")
    assert iterative.solver == "cg+gamg" and iterative.residual < 1e-9
    np.testing.assert_allclose(iterative.displacement, direct.displacement, rtol=0,
                               atol=1e-8 * np.abs(direct.displacement).max())


def test_a_mechanism_through_a_vertex_joint_is_refused_not_returned():
    mask = np.zeros((4, 4, 4), bool)
    mask[:2, :2, :2] = True                 # held cube
    mask[2:, 2:, 2:] = True                 # joined to it by one vertex only
    mesh = VoxelMesh.from_mask(mask, spacing=0.01)
    held = select_nodes(mesh, plane_axis=0, at=0.0)
    tip = select_nodes(mesh, plane_axis=0, at=0.04)
    bc = BoundaryConditions.empty(mesh).fix(held).add_force(tip, total=(0.0, 0.0, 1e-3))
    with pytest.raises(VoxmodalError, match=r"residual .* > 1e-08 \(1 edge/vertex-only joint"):
        solve_static(mesh, Material(E=1e5, nu=0.3), bc)


def sheet(thickness: float):
    mesh = VoxelMesh.from_mask(np.ones((6, 6, 2), bool), spacing=(1e-2, 1e-2, thickness))
    bc = (BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force(select_nodes(mesh, plane_axis=0, at=0.06), total=(0.0, 1e-3, 0.0)))
    return mesh, bc


def test_extreme_bricks_warn_and_a_missed_residual_is_refused():
    # aspect ratio 1000: warned, and still solved to the tolerance
    mesh, bc = sheet(1e-5)
    with pytest.warns(UserWarning, match="aspect ratio 1000 "):
        result = solve_static(mesh, Material(E=1e5, nu=0.3), bc)
    assert result.residual <= 1e-8
    # aspect ratio 10000: K too ill-conditioned for the residual (4e-7 here): refused, saying why
    mesh, bc = sheet(1e-6)
    with pytest.warns(UserWarning, match="aspect ratio 10000"), pytest.raises(
            VoxmodalError, match=r"static solve refused: .* \(bricks of aspect ratio 10000"):
        solve_static(mesh, Material(E=1e5, nu=0.3), bc)
