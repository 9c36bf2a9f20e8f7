import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem import VoxelMesh, build_hierarchy
from voxmodal.render import draw
from voxmodal.render.resample import resample_deformed
from voxmodal.render.surface import Surface


def foreground(img: np.ndarray) -> np.ndarray:
    """Pixels that are not the white background."""
    return np.any(img < 250, axis=2)


def bbox(mask: np.ndarray):
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return rows[0], rows[-1], cols[0], cols[-1]


@pytest.fixture(scope="module")
def bar():
    return VoxelMesh.from_mask(np.ones((8, 2, 2), bool), spacing=1.0)


def test_surface_has_the_boundary_points_only():
    mesh = VoxelMesh.from_mask(np.ones((3, 3, 3), bool))
    surf = Surface.of(mesh)
    assert surf.n_points == 64 - 8  # every lattice node but the 2×2×2 inner ones
    assert len(surf.faces) == 6 * 9


def test_wireframe_image_has_the_mesh_aspect_ratio(bar):
    img = draw.wireframe_lods([bar], window_size=(800, 400))
    r0, r1, c0, c1 = bbox(foreground(img[40:]))  # below the caption
    # camera looks along z with y up: the bar is 8 wide and 2 tall on screen
    assert (c1 - c0) / (r1 - r0) == pytest.approx(4.0, rel=0.1)


def test_deformed_render_differs_where_the_body_moved(bar):
    surf = Surface.of(bar)
    u = np.zeros((bar.n_nodes, 3))
    right = bar.nodes[:, 0] > 4
    u[right, 1] = 0.8 * (bar.nodes[right, 0] - 4) / 4  # bend the right half upwards
    panels = draw.deformed_panels(surf, [np.zeros_like(u), u], ["rest", "bent"],
                                   window_size=(1200, 400))
    left_panel, right_panel = panels[40:, :600], panels[40:, 600:]  # below the captions
    diff = np.any(left_panel.astype(int) != right_panel.astype(int), axis=2)
    assert diff.any()
    cols = np.flatnonzero(diff.any(axis=0))
    fg = bbox(foreground(left_panel))
    middle = 0.5 * (fg[2] + fg[3])
    # changes lie in the right half of the bar (its left half did not move)
    assert np.mean(cols > middle - 0.05 * (fg[3] - fg[2])) > 0.9


def test_animation_frames_change_over_time(tmp_path, bar):
    surf = Surface.of(bar)
    t = np.linspace(0, 1, 4)
    shape = np.zeros((surf.n_points, 3))
    shape[:, 1] = surf.points()[:, 0] / 8
    frames = np.sin(2 * np.pi * t)[:, None, None] * shape[None]
    images = draw.animate(surf, frames, tmp_path / "a.gif", fps=4, window_size=(320, 240))
    diffs = [np.abs(a.astype(int) - b.astype(int)).sum() for a, b in zip(images, images[1:])]
    assert all(d > 0 for d in diffs)
    assert (tmp_path / "a.gif").stat().st_size > 1000


def test_mode_normalization_is_deterministic():
    v = np.array([0.0, -3.0, 1.0, 2.0, 0.5, 0.0])
    a, b = draw.normalized_mode(v, 1.0), draw.normalized_mode(-v, 1.0)
    np.testing.assert_allclose(a, b)
    assert a.ravel()[1] == 1.0 and np.abs(a).max() == 1.0


def test_resampling_reproduces_rest_and_translation():
    rng = np.random.default_rng(3)
    mask = np.zeros((12, 10, 8), bool)
    mask[3:9, 2:8, 2:6] = True
    density = mask.astype(np.float32) * (0.5 + 0.5 * rng.random(mask.shape))
    mesh = VoxelMesh.from_mask(mask, spacing=(1e-3, 1e-3, 1e-3), origin=(-0.5e-3,) * 3)
    img, origin, _ = resample_deformed(density, mesh, np.zeros((mesh.n_nodes, 3)), pad=0)
    # at rest the output grid covers the mesh voxels exactly: the density comes back
    np.testing.assert_allclose(img, density[3:9, 2:8, 2:6], atol=1e-6)
    shift = np.array([2e-3, -1e-3, 1e-3])  # a whole number of voxels
    img2, origin2, _ = resample_deformed(density, mesh, np.tile(shift, (mesh.n_nodes, 1)),
                                         pad=0)
    def centroid(im, org):
        idx = np.argwhere(im > 0.25)
        return (idx * 1e-3 + org).mean(axis=0)
    np.testing.assert_allclose(centroid(img2, origin2) - centroid(img, origin), shift,
                               atol=1e-9)


def test_static_mapping_error_decreases_with_finer_coarse_levels():
    mask = np.ones((32, 8, 8), bool)
    h = build_hierarchy(mask, sizes=(4, 2, 1), spacing=1e-3)
    mat = fem.Material(E=1e5, nu=0.3)

    def solve(size):
        m = h[size]
        x0, x1 = m.nodes[:, 0].min(), m.nodes[:, 0].max()
        bc = (fem.BoundaryConditions.empty(m).fix(fem.select_nodes(m, plane_axis=0, at=x0))
              .add_force(fem.select_nodes(m, plane_axis=0, at=x1), total=(0, 0, -1e-3),
                         mesh=m, weighting="area"))
        return fem.solve_static(m, mat, bc).displacement

    fine = solve(1)
    errors = []
    for size in (4, 2):
        P, outside = fem.prolongation_matrix(h, size, 1)
        assert outside == 0
        mapped = P @ solve(size)
        errors.append(np.linalg.norm(mapped - fine) / np.linalg.norm(fine))
    assert errors[1] < 0.5 * errors[0]
