import os

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem import Volume, VoxmodalError, read_volume, write_volume


@pytest.fixture
def volume(rng):
    data = rng.integers(0, 200, size=(5, 6, 7)).astype(np.int16)
    return Volume(data, spacing=(0.5e-3, 0.6e-3, 0.7e-3), origin=(1e-3, -2e-3, 3e-3))


@pytest.mark.parametrize("ext", [".vti", ".nrrd", ".nii", ".nii.gz"])
def test_round_trip_keeps_data_and_geometry(tmp_path, volume, ext):
    path = write_volume(volume, tmp_path / f"v{ext}")
    back = read_volume(path)
    np.testing.assert_array_equal(back.data, volume.data)
    np.testing.assert_allclose(back.spacing, volume.spacing, rtol=1e-6)
    np.testing.assert_allclose(back.origin, volume.origin, rtol=1e-6, atol=1e-12)


def test_npy_round_trip_takes_spacing_argument(tmp_path, volume):
    path = write_volume(volume, tmp_path / "v.npy")
    back = read_volume(path, spacing=0.25e-3)
    np.testing.assert_array_equal(back.data, volume.data)
    assert back.spacing == (0.25e-3,) * 3


def test_raw_reads_given_layout(tmp_path, volume):
    path = tmp_path / "m.raw"
    volume.data.astype(np.uint16).tofile(path)
    back = read_volume(path, shape=volume.shape, dtype="uint16", spacing=(1e-3, 2e-3, 3e-3))
    np.testing.assert_array_equal(back.data, volume.data)
    assert back.spacing == (1e-3, 2e-3, 3e-3)


def test_raw_size_mismatch_names_file_and_sizes(tmp_path):
    path = tmp_path / "bad.raw"
    np.zeros(100, np.uint8).tofile(path)
    with pytest.raises(VoxmodalError, match=r"bad\.raw.*100 bytes.*needs 120"):
        read_volume(path, shape=(4, 5, 6), dtype="uint8")


def test_surface_is_voxelized_to_the_right_volume(tmp_path):
    import pyvista as pv

    radius = 5.0  # mm
    pv.Sphere(radius=radius, theta_resolution=64, phi_resolution=64).save(tmp_path / "s.stl")
    vol = read_volume(tmp_path / "s.stl", surface_spacing=0.25e-3)
    measured = vol.data.astype(bool).sum() * np.prod(vol.spacing)
    exact = 4 / 3 * np.pi * (radius * 1e-3) ** 3
    assert measured == pytest.approx(exact, rel=0.03)


@pytest.mark.parametrize("spacing", [1e-3, 0.5e-3])
def test_a_box_on_the_grid_is_voxelized_exactly(tmp_path, spacing):
    """Voxel centres inside the surface; the box's faces lie on voxel faces, not centres."""
    import pyvista as pv

    pv.Box(bounds=(0, 10, 0, 6, 0, 4)).save(tmp_path / "box.stl")        # mm
    vol = read_volume(tmp_path / "box.stl", surface_spacing=spacing)
    inside = vol.data.astype(bool)
    assert inside.sum() * spacing**3 == pytest.approx(240e-9, rel=1e-12)
    # in world coordinates: the first tissue voxel's centre is half a voxel inside the box
    first = np.argwhere(inside).min(axis=0)
    assert np.allclose(np.asarray(vol.origin) + first * spacing, 0.5 * spacing)


@pytest.mark.parametrize("spacing, match", [
    (1.5e-3, r"0\.0015 m leaves the body 2\.7 voxels across .*use at most 0\.001 m"),
    (20e-3, r"leaves the body 0\.2 voxels across"),
])
def test_a_spacing_too_coarse_for_the_body_is_refused(tmp_path, spacing, match):
    import pyvista as pv

    pv.Box(bounds=(0, 10, 0, 6, 0, 4)).save(tmp_path / "box.stl")
    with pytest.raises(VoxmodalError, match=match):
        read_volume(tmp_path / "box.stl", surface_spacing=spacing)


def test_a_surface_whose_voxels_disagree_with_its_volume_is_refused(tmp_path):
    """Two nested closed boxes in one file: the inside test reads the inner one as a hole
    (784 mm³), the enclosed volume counts both shells (1,216 mm³)."""
    import pyvista as pv

    both = pv.Box(bounds=(0, 10, 0, 10, 0, 10)) + pv.Box(bounds=(2, 8, 2, 8, 2, 8))
    both.save(tmp_path / "nested.stl")
    with pytest.raises(VoxmodalError, match="self-intersecting, nested, or its faces"):
        read_volume(tmp_path / "nested.stl", surface_spacing=0.5e-3)


def test_open_surface_is_refused(tmp_path):
    import pyvista as pv

    pv.Plane().save(tmp_path / "p.stl")
    with pytest.raises(VoxmodalError, match="not closed"):
        read_volume(tmp_path / "p.stl", surface_spacing=0.1)


@pytest.mark.parametrize("data, match", [
    (np.zeros((3, 3)), "3-D"),
    (np.full((2, 2, 2), np.nan), "NaN"),
    (np.array([[[np.inf]]]), "NaN or infinite"),
])
def test_bad_arrays(data, match):
    with pytest.raises(VoxmodalError, match=match):
        Volume(data)


@pytest.mark.parametrize("spacing", [0.0, -1.0, (1.0, 0.0, 1.0)])
def test_non_positive_spacing(spacing):
    with pytest.raises(VoxmodalError, match="spacing must be positive"):
        Volume(np.zeros((2, 2, 2)), spacing=spacing)


def test_unknown_format_named(tmp_path):
    path = tmp_path / "v.xyz"
    path.write_text("hello")
    with pytest.raises(VoxmodalError, match=r"v\.xyz.*unknown volume format '\.xyz'"):
        read_volume(path)


def test_non_3d_npy_file_is_refused_by_name(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((4, 4)))
    with pytest.raises(VoxmodalError, match=r"flat\.npy.*3-D"):
        read_volume(tmp_path / "flat.npy")


def test_failed_write_leaves_nothing(tmp_path, volume, monkeypatch):
    def boom(*_a, **_k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(fem.io, "_write_vti", boom)
    with pytest.raises(RuntimeError):
        write_volume(volume, tmp_path / "v.vti")
    assert os.listdir(tmp_path) == []


def test_a_paraview_vti_is_millimetres_and_ours_says_its_unit(tmp_path):
    import pyvista as pv

    img = pv.ImageData(dimensions=(4, 5, 6), spacing=(0.4, 0.4, 0.8), origin=(10, 0, 0))
    img.point_data["density"] = np.arange(120, dtype=np.float32)
    img.save(str(tmp_path / "slicer.vti"))          # no unit in the file: ParaView's mm
    vol = read_volume(tmp_path / "slicer.vti")
    np.testing.assert_allclose(vol.spacing, (4e-4, 4e-4, 8e-4))
    np.testing.assert_allclose(vol.origin, (0.01, 0, 0))
    assert read_volume(tmp_path / "slicer.vti", length_unit="m").spacing == (0.4, 0.4, 0.8)
    fem.write_volume(vol, tmp_path / "ours.vti")     # states "mm": read back the same
    again = read_volume(tmp_path / "ours.vti", length_unit="m")
    np.testing.assert_allclose(again.spacing, vol.spacing, rtol=1e-12)
    np.testing.assert_array_equal(again.data, vol.data)


def test_raw_in_fortran_order(tmp_path):
    data = np.arange(2 * 3 * 4, dtype=np.uint16).reshape(2, 3, 4)
    path = tmp_path / "x_fastest.raw"
    path.write_bytes(data.tobytes(order="F"))
    vol = read_volume(path, shape=(2, 3, 4), dtype="uint16", order="F", spacing=1e-3)
    np.testing.assert_array_equal(vol.data, data)
    assert not np.array_equal(read_volume(path, shape=(2, 3, 4), dtype="uint16",
                                          spacing=1e-3).data, data)


def test_an_argument_the_header_overrides_is_reported(tmp_path, caplog):
    import logging

    fem.write_volume(Volume(np.ones((3, 3, 3)), spacing=2e-3), tmp_path / "v.nii")
    with caplog.at_level(logging.WARNING):
        vol = read_volume(tmp_path / "v.nii", spacing=5e-3)
    assert vol.spacing == pytest.approx((2e-3,) * 3)
    assert "spacing = 0.005 ignored: the .nii file decides it" in caplog.text


def test_an_implausible_body_size_is_flagged(caplog):
    import logging

    data = np.pad(np.ones((4, 4, 4)), 1)
    with caplog.at_level(logging.WARNING):
        fem.segment(Volume(data, spacing=2.0), sigma=0)      # 8 m of "muscle"
    assert "8 m across" in caplog.text and "unit mistake" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        fem.segment(Volume(data, spacing=2e-3), sigma=0)
    assert "across" not in caplog.text


def test_vti_cell_data_are_the_voxels_centred_half_a_spacing_inside(tmp_path):
    import pyvista as pv

    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # 90° about z
    img = pv.ImageData(dimensions=(5, 4, 3), spacing=(1.0, 2.0, 3.0), origin=(10, 20, 30),
                       direction_matrix=turn)
    values = np.arange(4 * 3 * 2, dtype=float).reshape((4, 3, 2), order="F")
    img.cell_data["density"] = values.ravel(order="F")
    img.field_data["length_unit"] = ["mm"]
    img.save(tmp_path / "cells.vti")
    vol = read_volume(tmp_path / "cells.vti")
    assert vol.shape == (4, 3, 2) and np.array_equal(vol.data, values)
    # the first cell's centre in world coordinates: the VTK cell's own centre
    centre = np.asarray(img.cell_centers().points[0]) * 1e-3
    assert np.allclose(vol.origin, centre, atol=1e-12)


def test_a_vti_vector_array_is_refused_by_name(tmp_path):
    import pyvista as pv

    img = pv.ImageData(dimensions=(3, 3, 3))
    img.point_data["velocity"] = np.ones((27, 3))
    img.save(tmp_path / "vec.vti")
    with pytest.raises(VoxmodalError, match="array 'velocity' has 3 components per point"):
        read_volume(tmp_path / "vec.vti")


@pytest.mark.parametrize("ext", ["nii.gz", "nrrd", "vti", "npy"])
@pytest.mark.parametrize("dtype", [bool, np.int64, np.uint16, np.float32])
def test_every_format_writes_and_reads_back_every_voxel_type(tmp_path, ext, dtype):
    """A boolean mask as 0/1 bytes; 64-bit labels (NIfTI refused them without a name)."""
    data = np.zeros((6, 5, 4), dtype)
    data[1:5, 1:4, 1:3] = 1
    if dtype is np.int64:
        data[2, 2, 2] = 2**40            # a label beyond 32 bits survives
    path = fem.write_volume(fem.Volume(data, spacing=1e-3), tmp_path / f"v.{ext}")
    back = read_volume(path, spacing=1e-3 if ext == "npy" else None)
    assert np.array_equal(back.data.astype(np.float64), data.astype(np.float64))
