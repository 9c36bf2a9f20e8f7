"""Fibres from the harmonic potential: a bar's axis exactly, a curved sheet's circumferential
direction (φ = θ/θ₀ is harmonic), any grid rotation, and one-line refusals."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.fibres import harmonic_fibres, scalar_laplacian


def test_a_turned_bar_has_its_axis_as_fibres_and_a_linear_potential():
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    mesh = fem.VoxelMesh.from_mask(np.ones((8, 2, 3), bool), 0.005, direction=R)
    along = mesh.lattice[:, 0] * 0.005                      # along the grid's first axis
    fb = harmonic_fibres(mesh, np.flatnonzero(along < 1e-9), np.flatnonzero(along > 0.04 - 1e-9))
    assert np.abs(fb.directions - R[:, 0]).max() < 1e-12
    assert np.abs(fb.potential - along / 0.04).max() < 1e-12 and fb.residual < 1e-12


def test_the_laplacian_annihilates_constants_and_integrates_a_gradient_exactly():
    mesh = fem.VoxelMesh.from_mask(np.random.default_rng(1).random((4, 3, 3)) > 0.2, 0.01)
    L = scalar_laplacian(mesh)
    assert np.abs(L @ np.ones(mesh.n_nodes)).max() < 1e-15
    g = mesh.nodes @ np.array([1.0, -2.0, 0.5])            # ∫|∇φ|² = |g|² V
    volume = mesh.n_elements * mesh.voxel_volume
    assert g @ L @ g == pytest.approx(5.25 * volume, rel=1e-12)


def test_a_quarter_annulus_has_circumferential_fibres():
    n = 30
    c = (np.arange(n) + 0.5) / n
    r = np.hypot(*np.meshgrid(c, c, indexing="ij"))
    mesh = fem.VoxelMesh.from_mask(((r >= 0.5) & (r <= 1.0))[:, :, None], 1.0 / n)
    x, y = mesh.nodes[:, 0], mesh.nodes[:, 1]
    fb = harmonic_fibres(mesh, np.flatnonzero(y < 1e-9), np.flatnonzero(x < 1e-9))
    assert np.abs(fb.potential - np.arctan2(y, x) / (np.pi / 2)).max() < 0.03   # staircase
    centre = mesh.element_centers()
    tangent = np.stack([-centre[:, 1], centre[:, 0], 0 * centre[:, 0]], 1)
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    angle = np.degrees(np.arccos(np.clip(np.abs(np.sum(fb.directions * tangent, 1)), 0, 1)))
    assert np.median(angle) < 1.0 and angle.mean() < 3.0      # measured 0.3° and 1.4°


def test_missing_touching_and_unreachable_regions_are_one_line():
    mesh = fem.VoxelMesh.from_mask(np.ones((4, 1, 1), bool), 0.01)
    ends = fem.select_nodes(mesh, plane_axis=0, at=0.0), fem.select_nodes(mesh, plane_axis=0,
                                                                          at=0.04)
    with pytest.raises(fem.VoxmodalError, match="the origin region holds no node"):
        harmonic_fibres(mesh, [], ends[1])
    with pytest.raises(fem.VoxmodalError, match=r"touch \(2 shared nodes\)"):
        harmonic_fibres(mesh, ends[0], np.r_[ends[1], ends[0][:2]])
    two = np.zeros((5, 1, 1), bool)
    two[:2] = two[3:] = True                                 # two parts, one reached
    apart = fem.VoxelMesh.from_mask(two, 0.01)
    left = fem.select_nodes(apart, plane_axis=0, at=0.0)
    with pytest.raises(fem.VoxmodalError, match=r"1 part\(s\) of the body \(12 nodes\) touch"):
        harmonic_fibres(apart, left[:2], left[2:])


def test_belly_measures_are_zero_for_a_rigid_motion_and_exact_for_a_stretch():
    """A turned and shifted bar has not changed shape (objectivity); a homogeneous stretch
    along the line of action and a thickening across it are read back exactly, whichever
    way the body lies."""
    from voxmodal.fem.fibres import belly_measures

    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array([[c, -s, 0], [s, c, 0],
                                                                 [0, 0, 1]])
    mesh = fem.VoxelMesh.from_mask(np.ones((10, 4, 2), bool), 0.01, direction=R)
    local = (mesh.nodes - mesh.nodes[0]) @ R             # along, across, thin
    origin = np.flatnonzero(local[:, 0] < 1e-9)
    insertion = np.flatnonzero(local[:, 0] > 0.1 - 1e-9)
    Q = np.array([[np.cos(1.1), -np.sin(1.1), 0], [np.sin(1.1), np.cos(1.1), 0], [0, 0, 1]])
    rigid = mesh.nodes @ Q.T + [0.3, -0.2, 0.1] - mesh.nodes
    m = belly_measures(mesh, rigid, origin, insertion)
    assert max(abs(m[k]) for k in m) < 1e-12
    stretch = np.diag([0.7, 1.0, 1.25])                   # 30% shorter, 25% thicker
    u = (local @ stretch - local) @ R.T
    m = belly_measures(mesh, u, origin, insertion)
    assert abs(m["shortening"] - 0.3) < 1e-12 and abs(m["bulging"] - 0.25) < 1e-12
    assert abs(m["volume_change"] - (0.7 * 1.25 - 1)) < 1e-12
