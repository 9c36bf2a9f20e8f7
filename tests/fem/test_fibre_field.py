"""Fibres read from a vector field file: NIfTI, NRRD and NumPy layouts read alike; a file
matched to the volume by its world grid (flipped and permuted axes land where they lie); a
coarse brick's principal direction; one-line refusals of what cannot be a fibre field."""

import nibabel
import nrrd
import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.fibre_field import (
    brick_fibres,
    check_covered,
    field_on_grid,
    read_vector_field,
)

TURN = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # 90° about z


def grid_volume(shape=(6, 4, 4), spacing=1e-3, direction=TURN) -> fem.Volume:
    return fem.Volume(np.ones(shape, np.uint8), spacing, (0.01, -0.02, 0.003),
                      direction=direction)


def varying_field(volume: fem.Volume) -> np.ndarray:
    """A fibre turning with the world x of each voxel centre: no two layers alike."""
    idx = np.indices(volume.shape).reshape(3, -1).T
    x = (np.c_[idx, np.ones(len(idx))] @ volume.affine.T)[:, 0]
    angle = 40.0 * (x - x.min())
    out = np.stack([np.cos(angle), np.sin(angle), 0.3 + 0 * angle], axis=1)
    return out.reshape(*volume.shape, 3)


def write_nifti(path, vectors, affine_m, vector_layout=True):
    mm = affine_m.copy()
    mm[:3] *= 1e3
    data = vectors[:, :, :, None, :] if vector_layout else vectors
    img = nibabel.Nifti1Image(data.astype(np.float32), mm)
    img.header.set_xyzt_units("mm")
    nibabel.save(img, str(path))
    return path


def test_the_three_formats_read_the_same_field(tmp_path):
    """One field as a NIfTI (x, y, z, 1, 3), a NIfTI (x, y, z, 3), an NRRD with its vector axis
    first, and an .npy: the same vectors on the same grid."""
    vol = grid_volume()
    field = varying_field(vol)
    np.save(tmp_path / "f.npy", field)
    write_nifti(tmp_path / "f.nii.gz", field, vol.affine)
    write_nifti(tmp_path / "g.nii", field, vol.affine, vector_layout=False)
    steps = (vol.affine[:3, :3] * 1e3).T                         # rows: each axis's step, mm
    nrrd.write(str(tmp_path / "f.nrrd"), np.moveaxis(field, -1, 0),
               {"space": "right-anterior-superior", "space units": ["mm"] * 3,
                "space directions": [[np.nan] * 3, *steps.tolist()],   # 'none'
                "space origin": (vol.affine[:3, 3] * 1e3).tolist(), "kinds": ["vector"] +
                ["domain"] * 3})
    for name in ("f.npy", "f.nii.gz", "g.nii", "f.nrrd"):
        on_grid = field_on_grid(read_vector_field(tmp_path / name), vol)
        assert np.abs(on_grid - field).max() < 1e-6, name        # float32 in the NIfTIs


def test_a_flipped_permuted_file_lands_where_it_lies_in_the_world(tmp_path):
    """The field written with its axes permuted and one flipped (an affine saying so): on
    the volume's grid it is the field itself; components are world components, untouched."""
    vol = grid_volume()
    field = varying_field(vol)
    perm = np.transpose(field, (2, 0, 1, 3))[:, ::-1]             # file axes: (z, -x, y)
    index = np.zeros((4, 4))                     # file index → volume index
    index[2, 0] = 1.0
    index[0, 1], index[0, 3] = -1.0, vol.shape[0] - 1
    index[1, 2] = 1.0
    index[3, 3] = 1.0
    path = write_nifti(tmp_path / "p.nii.gz", perm, vol.affine @ index)
    assert np.abs(field_on_grid(read_vector_field(path), vol) - field).max() < 1e-6


def test_a_brick_takes_its_voxels_principal_direction():
    """A 2³ block with 6 voxels along ±x (opposite signs) and 2 along y: x, not the mean."""
    mesh = fem.VoxelMesh.from_mask(np.ones((1, 1, 1), bool), 2e-3, voxel_size=2)
    unit = np.zeros((2, 2, 2, 3))
    unit[..., 0] = 1.0
    unit[0, 0, :, 0] = -1.0
    unit[1, 1, :] = [0.0, 1.0, 0.0]
    f = brick_fibres(mesh, unit, np.ones((2, 2, 2), bool))
    assert np.allclose(np.abs(f.directions[0]), [1.0, 0.0, 0.0], atol=1e-12)
    assert f.potential is None


def test_a_uniform_field_on_a_turned_grid_is_every_bricks_fibre():
    """Any level of a turned grid: every brick's fibre is the field's world direction."""
    d = np.array([1.0, 2.0, -2.0]) / 3.0
    for size in (1, 2):
        mesh = fem.VoxelMesh.from_mask(np.ones((6 // size, 4 // size, 4 // size), bool),
                                       1e-3 * size, direction=TURN, voxel_size=size)
        unit = check_covered(np.broadcast_to(5.0 * d, (6, 4, 4, 3)).copy(),
                             np.ones((6, 4, 4), bool), None, "f")
        assert np.abs(brick_fibres(mesh, unit, np.ones((6, 4, 4), bool)).directions
                      - d).max() < 1e-12


def test_bricks_without_covered_voxels_stay_passive_but_the_outline_borrows():
    """A brick whose body voxels are not covered keeps no fibre; one with no body voxel at all
    (a coarse level's outline) takes its nearest brick's."""
    mesh = fem.VoxelMesh.from_mask(np.ones((3, 1, 1), bool), 2e-3, voxel_size=2)
    unit = np.zeros((6, 2, 2, 3))
    unit[:2, ..., 2] = 1.0
    covered = np.zeros((6, 2, 2), bool)
    covered[:2] = True
    body = covered.copy()
    body[2:4] = True                        # brick 1: body, not covered; brick 2: no body
    f = brick_fibres(mesh, unit, covered, body)
    order = np.argsort(mesh.voxel_index[:, 0])
    assert f.directions[order].tolist() == [[0, 0, 1], [0, 0, 0], [0, 0, 1]]


def test_what_cannot_be_a_fibre_field_is_one_line(tmp_path):
    vol = grid_volume()
    field = varying_field(vol)
    cases = {"none.nii": (None, "no such fibre file"),
             "f.vtk": (b"<VTKFile/>", "must be one of .nii, .nii.gz, .nrrd, .nhdr, .vti, .npy"),
             "f.vti": (b"<VTKFile/>", r"f.vti: not VTK XML image data"),
             "two.npy": (field[..., :2], r"3 components per voxel, shape \(nx, ny, nz, 3\), "
                                         r"found shape \(6, 4, 4, 2\)"),
             "scalar.npy": (field[..., 0], r"found shape \(6, 4, 4\)"),
             "small.npy": (field[:3], r"a fibre field of shape \(3, 4, 4\) for a volume of "
                                      r"shape \(6, 4, 4\)")}
    for name, (content, message) in cases.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            np.save(path, content)
        with pytest.raises(fem.VoxmodalError, match=message):
            field_on_grid(read_vector_field(path), vol)
    coarse = vol.affine.copy()
    coarse[:3, :3] *= 2.0                                        # another spacing
    write_nifti(tmp_path / "coarse.nii.gz", field, coarse)
    with pytest.raises(fem.VoxmodalError, match="its grid does not lie on the volume's"):
        field_on_grid(read_vector_field(tmp_path / "coarse.nii.gz"), vol)


def test_a_muscle_voxel_without_a_direction_is_named_with_its_place():
    vol = grid_volume()
    field = varying_field(vol)
    inside = np.zeros(vol.shape, bool)
    inside[1:5] = True
    field[0] = 0.0                                              # outside the muscle: fine
    assert np.allclose(np.linalg.norm(check_covered(field, inside, vol, "f.nii")[inside],
                                      axis=1), 1.0)
    for bad in (0.0, np.nan):
        broken = field.copy()
        broken[2, 1, 3] = bad
        broken[4, 0, 0] = bad
        where = (vol.affine @ [2, 1, 3, 1.0])[:3] * 1e3
        with pytest.raises(fem.VoxmodalError, match=(
                r"f.nii: 2 voxel\(s\) inside the muscle have a zero or NaN fibre vector, the "
                r"first at voxel \[2, 1, 3\] \(" + ", ".join(f"{x:.4g}" for x in where) +
                " mm in the world\\)")):
            check_covered(broken, inside, vol, "f.nii")


def test_a_field_reaching_beyond_the_volume_is_reported_once(tmp_path, caplog):
    """A file one voxel layer larger than the volume: its vectors on the volume's grid, and
    the voxels outside reported in one line (not once per component)."""
    vol = grid_volume()
    field = varying_field(vol)
    larger = np.concatenate([field[:1], field], axis=0)            # a layer before x index 0
    shift = np.eye(4)
    shift[0, 3] = -1.0
    path = write_nifti(tmp_path / "big.nii.gz", larger, vol.affine @ shift)
    with caplog.at_level("WARNING"):
        on_grid = field_on_grid(read_vector_field(path), vol)
    assert np.abs(on_grid - field).max() < 1e-6
    assert sum("lie outside" in r.getMessage() for r in caplog.records) == 1


def write_vti(path, vectors, volume, cells=False, extra=None):
    """VTK image data in mm on ``volume``'s world grid: the field on its points, or on its
    cells (points half a voxel outside the centres)."""
    import pyvista as pv

    d = np.asarray(volume.direction)
    spacing = np.asarray(volume.spacing) * 1e3
    origin = np.asarray(volume.origin) * 1e3 - (d @ (0.5 * spacing) if cells else 0.0)
    img = pv.ImageData(dimensions=np.array(volume.shape) + (1 if cells else 0),
                       spacing=spacing, origin=origin, direction_matrix=d)
    data = img.cell_data if cells else img.point_data
    data["fibres"] = vectors.reshape(-1, 3, order="F")
    if extra is not None:
        data["other"] = extra.reshape(-1, 3, order="F")
    img.save(str(path))
    return path


def test_vti_fields_on_points_or_cells_read_the_same_field(tmp_path):
    vol = grid_volume()
    field = varying_field(vol)
    for name, cells in (("p.vti", False), ("c.vti", True)):
        path = write_vti(tmp_path / name, field, vol, cells)
        assert np.abs(field_on_grid(read_vector_field(path), vol) - field).max() < 1e-12, name


def test_a_vti_with_two_vector_arrays_and_none_active_is_refused_naming_them(tmp_path):
    vol = grid_volume()
    field = varying_field(vol)
    path = write_vti(tmp_path / "two.vti", field, vol, extra=-field)
    with pytest.raises(fem.VoxmodalError, match=r"two.vti: a fibre field needs one array of 3 "
                                                r"components .* fibres \(point, 3 components\)"):
        read_vector_field(path)
