"""World coordinates: a volume's voxel → world affine (rotations and flips) is honoured exactly,
and the mechanics do not depend on how the grid is turned."""

import importlib

import nibabel
import nrrd
import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.mesh import HEX_CORNERS


def rotation(deg: float, flip_x: bool = True) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return R @ np.diag([-1.0 if flip_x else 1.0, 1, 1])


def blob() -> np.ndarray:
    data = np.zeros((9, 7, 6), np.float32)
    data[1:8, 1:5, 1:4] = 1.0
    data[1:3, 5, 1:3] = 1.0
    return data


def write_native(path, data, affine_mm):
    """The volume as nibabel / pynrrd / pyvista write it (not through voxmodal)."""
    if path.suffix == ".nii":
        img = nibabel.Nifti1Image(data, affine_mm)
        img.header.set_xyzt_units("mm")
        nibabel.save(img, str(path))
    elif path.suffix == ".nrrd":
        nrrd.write(str(path), data, {"space": "right-anterior-superior",
                                     "space directions": affine_mm[:3, :3].T,
                                     "space origin": affine_mm[:3, 3], "space units": ["mm"] * 3})
    else:
        import pyvista as pv

        steps = affine_mm[:3, :3]
        spacing = np.linalg.norm(steps, axis=0)
        img = pv.ImageData(dimensions=data.shape, spacing=spacing, origin=affine_mm[:3, 3],
                           direction_matrix=steps / spacing)
        img.point_data["density"] = data.ravel(order="F")
        img.save(str(path))


@pytest.mark.parametrize("suffix", [".nii", ".nrrd", ".vti"])
@pytest.mark.parametrize("deg, flip", [(0.0, True), (30.0, True), (-75.0, False)])
def test_world_nodes_are_the_files_affine_at_the_voxel_corners(tmp_path, suffix, deg, flip):
    spacing_mm = np.array([0.8, 1.0, 1.5])
    affine = np.eye(4)
    affine[:3, :3] = rotation(deg, flip) * spacing_mm
    affine[:3, 3] = (12.0, -40.0, 7.5)
    path = tmp_path / f"v{suffix}"
    write_native(path, blob(), affine)
    vol = fem.read_volume(path)
    np.testing.assert_allclose(vol.affine[:3] * 1e3, affine[:3], atol=1e-9)
    mesh = fem.build_hierarchy(fem.segment(vol, sigma=0.0), sizes=(1,))[1]
    corners = mesh.voxel_index[:, None, :] + HEX_CORNERS[None] - 0.5     # voxel corners
    expected = nibabel.affines.apply_affine(affine, corners.reshape(-1, 3)) * 1e-3
    np.testing.assert_allclose(mesh.nodes[mesh.elements].reshape(-1, 3), expected, atol=1e-12)
    # a voxel's centre lands where the file's affine puts it (a flipped x: at negative x)
    np.testing.assert_allclose((vol.affine @ [4, 0, 0, 1])[:3],
                               (affine @ [4, 0, 0, 1])[:3] * 1e-3, atol=1e-12)


@pytest.mark.parametrize("suffix", [".nii", ".nrrd", ".vti"])
def test_voxmodals_writers_round_trip_the_affine(tmp_path, suffix):
    vol = fem.Volume(blob(), spacing=(8e-4, 1e-3, 1.5e-3), origin=(0.01, -0.02, 0.003),
                     direction=rotation(40.0))
    fem.write_volume(vol, tmp_path / f"w{suffix}")
    back = fem.read_volume(tmp_path / f"w{suffix}")
    np.testing.assert_allclose(back.affine, vol.affine, atol=1e-12)
    np.testing.assert_array_equal(back.data, vol.data)


def test_a_sheared_grid_is_refused(tmp_path):
    affine = np.eye(4)
    affine[0, 1] = 0.3                       # the y axis leans into x
    write_native(tmp_path / "shear.nii", blob(), affine)
    with pytest.raises(fem.VoxmodalError, match=r"shear.nii: the grid's axes are not orthogonal "
                                                r"\(sheared by"):
        fem.read_volume(tmp_path / "shear.nii")


def test_the_mechanics_turn_with_the_grid():
    R = rotation(35.0)
    mask = np.zeros((12, 3, 3), bool)
    mask[:, :, :] = True
    mat = fem.Material(E=1e5, nu=0.3, rho=1000.0)
    straight = fem.VoxelMesh.from_mask(mask, spacing=(2e-3, 1e-3, 1e-3))
    turned = fem.VoxelMesh.from_mask(mask, spacing=(2e-3, 1e-3, 1e-3), origin=(0.1, 0.2, 0.3),
                                     direction=R)
    np.testing.assert_allclose(turned.nodes - 0.0, (straight.nodes @ R.T) + (0.1, 0.2, 0.3),
                               atol=1e-15)
    modal = importlib.import_module("voxmodal.modal")   # fem's tests do not import modal
    results = []
    for mesh, d in ((straight, np.array([0.0, 0.0, 1.0])), (turned, R @ [0.0, 0.0, 1.0])):
        held = np.flatnonzero(mesh.lattice[:, 0] == 0)
        tip = np.flatnonzero(mesh.lattice[:, 0] == 12)
        bc = fem.BoundaryConditions.empty(mesh).fix(held).add_force(tip, total=1e-3 * d)
        results.append(fem.solve_static(mesh, mat, bc))
        K, M = fem.assemble(mesh, mat)
        results.append(modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs))
    (u0, b0), (u1, b1) = results[:2], results[2:]
    np.testing.assert_allclose(u1.displacement, u0.displacement @ R.T, atol=1e-12 *
                               np.abs(u0.displacement).max())          # vectors turn alike
    np.testing.assert_allclose(b1.omega, b0.omega, rtol=1e-10)        # frequencies do not
    assert u1.max_strain == pytest.approx(u0.max_strain, rel=1e-10)    # strain is invariant
    vm0 = fem.von_mises(straight, mat, u0.displacement)
    np.testing.assert_allclose(fem.von_mises(turned, mat, u1.displacement), vm0, rtol=1e-9)


def test_the_levels_of_a_turned_volume_nest_and_interpolate_exactly():
    data = np.zeros((16, 8, 8), np.float32)
    data[:, :, :] = 1.0
    vol = fem.Volume(data, spacing=1e-3, origin=(0.05, 0.0, -0.02), direction=rotation(25.0))
    h = fem.build_hierarchy(fem.segment(vol, sigma=0.0), sizes=(4, 2))
    P, outside = fem.prolongation_matrix(h, 4, 2)
    def linear(x):
        return x @ [1.0, -2.0, 0.5] + 3.0
    assert outside == 0
    np.testing.assert_allclose(P @ linear(h[4].nodes), linear(h[2].nodes), atol=1e-12)
    # the coarse bricks' corners are fine nodes (an octree in world space)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(h[2].nodes).query(h[4].nodes)
    assert dist.max() < 1e-12


def test_rounded_direction_cosines_are_a_rotation_and_a_real_shear_is_not(tmp_path):
    """A scanner's cosines rounded to 5 decimals (|cos| between axes ~1e-5) read as the
    nearest rotation; a 1° shear is still refused."""
    affine = np.eye(4)
    affine[:3, :3] = np.round(rotation(33.0), 5)
    write_native(tmp_path / "rounded.nii", blob(), affine)
    d = np.asarray(fem.read_volume(tmp_path / "rounded.nii").direction)
    np.testing.assert_allclose(d.T @ d, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(d, rotation(33.0), atol=1e-4)
    affine[:3, 1] += np.radians(1.0) * affine[:3, 0]
    write_native(tmp_path / "shear1.nii", blob(), affine)
    with pytest.raises(fem.VoxmodalError, match=r"sheared by 1(\.\d*)?°"):
        fem.read_volume(tmp_path / "shear1.nii")


def test_a_second_grid_lands_on_the_voxels_it_covers_in_the_world():
    from voxmodal.fem.volume import on_grid_of

    base = fem.Volume(blob(), spacing=(1e-3, 2e-3, 1e-3), origin=(0.01, 0.0, -0.02),
                      direction=rotation(20.0))
    # the same voxels stored flipped along the volume's first axis and with y, z swapped
    flipped = np.flip(base.data, axis=0).transpose(0, 2, 1)
    R = np.asarray(base.direction)
    last = base.affine[:3] @ np.array([8, 0, 0, 1.0])
    other = fem.Volume(flipped, spacing=(1e-3, 1e-3, 2e-3), origin=tuple(last),
                       direction=np.column_stack([-R[:, 0], R[:, 2], R[:, 1]]))
    np.testing.assert_array_equal(on_grid_of(other, base), base.data)
    # a crop: a 3-voxel box starting at voxel (2, 1, 1) lands there, zeros elsewhere
    crop = fem.Volume(np.ones((3, 3, 3)), base.spacing,
                      tuple(base.affine[:3] @ np.array([2, 1, 1, 1.0])), direction=R)
    placed = on_grid_of(crop, base)
    assert placed.sum() == 27 and placed[2:5, 1:4, 1:4].all()
    for bad, why in [(fem.Volume(base.data, base.spacing, tuple(base.affine[:3] @ np.array(
                          [0.5, 0, 0, 1.0])), direction=R), r"0\.5 of a voxel off"),
                     (fem.Volume(base.data, (1e-3, 1e-3, 1e-3), base.origin, direction=R),
                      r"does not lie on the volume's \(spacing 1, 1, 1 mm"),
                     (fem.Volume(base.data, base.spacing, base.origin,
                                 direction=rotation(25.0)), "does not lie on the volume's")]:
        with pytest.raises(fem.VoxmodalError, match=why):
            on_grid_of(bad, base)
