"""Hostile volume files: every reader refuses a lying or broken file with one line naming it
and what it declared — before allocating what it declared — and never raises anything else."""

import struct

import nibabel
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from voxmodal import fem
from voxmodal.fem import VoxmodalError, read_volume


def npy_with_header(path, shape, dtype="<f8", data=b""):
    header = f"{{'descr': '{dtype}', 'fortran_order': False, 'shape': {tuple(shape)}, }}"
    header = header.ljust(118 - 10 + 10 - 1) + "\n"
    path.write_bytes(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode()
                     + data)
    return path


def lying_nifti(path, shape, version=1, data=b"\0" * 32, vox_offset=None):
    hdr = nibabel.Nifti1Header() if version == 1 else nibabel.Nifti2Header()
    hdr.set_data_dtype(np.float32)
    hdr.set_data_shape(shape)
    offset = 352 if version == 1 else 544
    hdr["vox_offset"] = offset if vox_offset is None else vox_offset
    path.write_bytes(hdr.binaryblock + b"\0" * (offset - len(hdr.binaryblock)) + data)
    return path


def cases(tmp):
    import nrrd
    import pyvista as pv

    nrrd.write(str(tmp / "ok.nrrd"), np.zeros((2, 2, 2), np.uint8), {"encoding": "raw"})
    text = (tmp / "ok.nrrd").read_bytes()
    (tmp / "lie.nrrd").write_bytes(text.replace(b"sizes: 2 2 2", b"sizes: 500 500 500"))
    (tmp / "huge.vti").write_text(
        '<?xml version="1.0"?><VTKFile type="ImageData"><ImageData '
        'WholeExtent="0 99999 0 99999 0 99999" Origin="0 0 0" Spacing="1 1 1">'
        '</ImageData></VTKFile>')
    (tmp / "noext.vti").write_text("<VTKFile>nothing here</VTKFile>")
    pv.Sphere().save(str(tmp / "ball.stl"))
    pv.Plane().save(str(tmp / "open.stl"))
    for name in ("empty.nii", "empty.nrrd", "empty.vti", "empty.stl"):
        (tmp / name).write_bytes(b"")
    (tmp / "garbage.nii.gz").write_bytes(b"\x1f\x8b not really gzip")
    (tmp / "folder.npy").mkdir()
    return {
        "huge.npy": (npy_with_header(tmp / "huge.npy", (99999, 99999, 9)), {},
                     r"huge.npy: declares \(99999, 99999, 9\) voxels .* file holds only 0"),
        "2d.npy": (npy_with_header(tmp / "2d.npy", (3, 3), data=b"\0" * 72), {},
                   r"2d.npy: expected a 3-D numeric array, found shape \(3, 3\)"),
        "obj.npy": (npy_with_header(tmp / "obj.npy", (1, 1, 1), "|O"), {},
                    r"obj.npy: .*(object|expected a 3-D numeric)"),
        "trunc.npy": (npy_with_header(tmp / "trunc.npy", (4, 4, 4), data=b"\0" * 100), {},
                      r"declares \(4, 4, 4\) voxels of 8 byte\(s\) = 512 bytes"),
        "lie.nii": (lying_nifti(tmp / "lie.nii", (1024, 1024, 1024)), {},
                    r"lie.nii: declares \(1024, 1024, 1024\) voxels of 4 byte\(s\)"),
        "huge2.nii": (lying_nifti(tmp / "huge2.nii", (100000,) * 3, version=2), {},
                      r"huge2.nii: declares \(100000, 100000, 100000\)"),
        "4d.nii": (lying_nifti(tmp / "4d.nii", (2, 2, 2, 3), data=b"\0" * 96), {},
                   r"4d.nii: expected a 3-D image, the header declares \(2, 2, 2, 3\)"),
        "empty.nii": (tmp / "empty.nii", {}, r"empty.nii: cannot read the NIfTI header"),
        "offset.nii": (lying_nifti(tmp / "offset.nii", (1, 1, 1), vox_offset=0), {},
                       r"offset.nii: vox_offset 0 points into the header"),
        "garbage.nii.gz": (tmp / "garbage.nii.gz", {}, r"garbage.nii.gz: cannot read the NIfTI"),
        "lie.nrrd": (tmp / "lie.nrrd", {}, r"lie.nrrd: declares \(500, 500, 500\) voxels of 1"),
        "empty.nrrd": (tmp / "empty.nrrd", {}, r"empty.nrrd: cannot read the NRRD header"),
        "huge.vti": (tmp / "huge.vti", {}, r"huge.vti: declares \(100000, 100000, 100000\) = "
                     r"1,000,000,000,000,000 voxels; .* GB available"),
        "noext.vti": (tmp / "noext.vti", {}, r"noext.vti: not VTK XML image data"),
        "empty.vti": (tmp / "empty.vti", {}, r"empty.vti: not VTK XML image data"),
        "fine.stl": (tmp / "ball.stl", {"surface_spacing": 1e-7},
                     r"ball.stl at surface_spacing 1e-07 m: declares .* GB available"),
        "nospacing.stl": (tmp / "ball.stl", {}, r"ball.stl: a surface needs surface_spacing"),
        "open.stl": (tmp / "open.stl", {"surface_spacing": 0.1}, r"open.stl: the surface is not "
                     r"closed"),
        "empty.stl": (tmp / "empty.stl", {"surface_spacing": 0.1},
                      r"empty.stl: (cannot read|the surface has no faces)"),
        "dtype.raw": (tmp / "ok.nrrd", {}, r"ok.nrrd"),  # placeholder, replaced below
        "folder.npy": (tmp / "folder.npy", {}, r"folder.npy: no such file"),
        "missing.nii": (tmp / "missing.nii", {}, r"missing.nii: no such file"),
    }


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hostile")
    table = cases(tmp)
    raw = tmp / "x.raw"
    raw.write_bytes(b"\0" * 64)
    table["dtype.raw"] = (raw, {"shape": (2, 2, 2), "dtype": "foo"},
                          r"x.raw: dtype 'foo' is not a numpy type")
    table["complex.raw"] = (raw, {"shape": (2, 2, 1), "dtype": "complex128"},
                            r"x.raw: dtype 'complex128' is not a numeric voxel type")
    table["order.raw"] = (raw, {"shape": (2, 2, 2), "dtype": "uint64", "order": "X"},
                          r"x.raw: order 'X'")
    table["shape.raw"] = (raw, {"shape": (2, 2), "dtype": "uint8"},
                          r"x.raw: shape must be three positive integers")
    table["huge.raw"] = (raw, {"shape": (10**6, 10**6, 10**6), "dtype": "uint8"},
                         r"x.raw: declares \(1000000, 1000000, 1000000\)")
    return table


NAMES = ["huge.npy", "2d.npy", "obj.npy", "trunc.npy", "lie.nii", "huge2.nii", "4d.nii",
         "empty.nii", "offset.nii", "garbage.nii.gz", "lie.nrrd", "empty.nrrd", "huge.vti",
         "noext.vti", "empty.vti", "fine.stl", "nospacing.stl", "open.stl", "empty.stl",
         "dtype.raw", "complex.raw", "order.raw", "shape.raw", "huge.raw", "folder.npy",
         "missing.nii"]


@pytest.mark.parametrize("name", NAMES)
def test_a_hostile_file_is_one_line_naming_it(hostile, name):
    import tracemalloc

    path, kwargs, message = hostile[name]
    # tracemalloc sees numpy's buffers when they are asked for, touched or not (the resident
    # size does not grow for an untouched np.empty of any size)
    tracemalloc.start()
    try:
        with pytest.raises(VoxmodalError, match=message) as info:
            read_volume(path, **kwargs)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "\n" not in str(info.value)
    assert peak < 200e6   # refused from the header: nothing of the declared size allocated


def test_the_memory_check_sees_an_untouched_allocation():
    """The check above would catch a reader that allocates the declared size and fails later."""
    import tracemalloc

    tracemalloc.start()
    try:
        block = np.empty((1024, 1024, 64))      # 512 MB asked for, no page touched
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    del block
    assert peak > 500e6


HOSTILE_SETTINGS = dict(deadline=None,
                        suppress_health_check=[HealthCheck.function_scoped_fixture])


@settings(max_examples=60, **HOSTILE_SETTINGS)
@given(shape=st.lists(st.integers(0, 2**21), min_size=1, max_size=4),
       dtype=st.sampled_from(["<f8", "<f4", "|u1", "<i2", "<c16", "|b1"]),
       n_bytes=st.integers(0, 600))
def test_any_npy_header_reads_exactly_or_is_refused(tmp_path, shape, dtype, n_bytes):
    path = npy_with_header(tmp_path / "h.npy", shape, dtype, b"\x01" * n_bytes)
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    try:
        vol = read_volume(path)
    except VoxmodalError as exc:
        assert "h.npy" in str(exc) and "\n" not in str(exc)
    else:
        assert len(shape) == 3 and size <= n_bytes and vol.shape == tuple(shape)


@settings(max_examples=40, **HOSTILE_SETTINGS)
@given(shape=st.lists(st.integers(1, 5000), min_size=3, max_size=4),
       n_bytes=st.integers(0, 400))
def test_any_nifti_header_reads_exactly_or_is_refused(tmp_path, shape, n_bytes):
    path = lying_nifti(tmp_path / "h.nii", tuple(shape), data=b"\0" * n_bytes)
    try:
        vol = read_volume(path)
    except VoxmodalError as exc:
        assert "h.nii" in str(exc) and "\n" not in str(exc)
    else:
        assert vol.shape == tuple(shape[:3]) and 4 * int(np.prod(shape)) <= n_bytes


def test_a_good_file_still_reads(tmp_path):
    data = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    for name in ("v.npy", "v.nii", "v.nrrd", "v.vti"):
        fem.write_volume(fem.Volume(data, spacing=2e-3), tmp_path / name)
        np.testing.assert_array_equal(read_volume(tmp_path / name).data, data)
