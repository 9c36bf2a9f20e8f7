"""Volume readers and writers, by file extension.

Units: NRRD, NIfTI, VTI and surface files are read in their own length unit (NIfTI's header
unit, NRRD's ``space units``, a VTI's ``length_unit`` field — which :func:`write_volume` writes —,
else ``length_unit``, by default millimetres as ParaView and Slicer write) and converted to
metres; ``.npy`` and raw files carry no geometry, so ``spacing`` (metres) is an argument, and
1 mm is assumed, with a warning, when it is not given. A geometry argument that a header
overrides is reported, not silently dropped.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .budget import available_memory, check_declared  # noqa: F401 - fem.io's since 0.2
from .errors import VoxmodalError
from .volume import Volume
from .voxelize import check_inside_volume, read_closed_surface, voxel_grid

_UNIT_TO_METRE = {"m": 1.0, "meter": 1.0, "metre": 1.0, "mm": 1e-3, "millimeter": 1e-3,
                  "micron": 1e-6, "um": 1e-6, "cm": 1e-2}
SURFACE_EXTS = (".stl", ".obj", ".ply", ".vtp")
log = logging.getLogger(__name__)


def file_suffix(path: Path) -> str:
    name = path.name.lower()
    return ".nii.gz" if name.endswith(".nii.gz") else path.suffix.lower()


def unit_scale(unit: str, source: str) -> float:
    try:
        return _UNIT_TO_METRE[unit.strip().lower()]
    except KeyError:
        raise VoxmodalError(f"{source}: unknown length unit {unit!r}") from None


def read_volume(path: str | os.PathLike, *, spacing=None, origin=(0.0, 0.0, 0.0),
                shape: tuple[int, int, int] | None = None, dtype: str | None = None,
                order: str = "C", surface_spacing: float | None = None,
                length_unit: str = "mm") -> Volume:
    """Read a volume: ``.npy``, ``.raw``, ``.nrrd``, ``.nii(.gz)``, ``.vti`` or a closed surface.

    Parameters
    ----------
    spacing : float or 3 floats, metres
        Voxel spacing for formats without geometry (``.npy``, ``.raw``); default 1 mm.
    shape, dtype, order
        Layout of a ``.raw`` file (the paper's "muscle raw file"); required for raw input.
    surface_spacing : float, metres
        Voxel size used to voxelize a surface (STL/OBJ/PLY/VTP); required for those.
    length_unit
        Unit of surface coordinates and of NRRD files without ``space units``.
    """
    p, src = Path(path), str(Path(path))
    if not p.is_file():
        raise VoxmodalError(f"{src}: no such file")
    ext = file_suffix(p)
    _report_ignored(src, ext, spacing=spacing, shape=shape, dtype=dtype,
                    surface_spacing=surface_spacing, order=None if order == "C" else order)
    if spacing is None and ext in (".npy", ".raw"):
        log.warning("%s: no spacing given; assuming 1 mm voxels", src)
    default_spacing = 1e-3 if spacing is None else spacing
    if ext == ".npy":
        return Volume(_read_npy(p), default_spacing, origin, source=src)
    if ext == ".raw":
        return _read_raw(p, shape, dtype, order, default_spacing, origin)
    if ext in (".nrrd", ".nhdr", ".vti"):
        return (_read_vti if ext == ".vti" else _read_nrrd)(p, length_unit)
    if ext in (".nii", ".nii.gz"):
        return _read_nifti(p)
    if ext in SURFACE_EXTS:
        if surface_spacing is None:
            raise VoxmodalError(f"{src}: a surface needs surface_spacing (metres) to voxelize")
        return voxelize_surface(p, surface_spacing, length_unit=length_unit)
    raise VoxmodalError(f"{src}: unknown volume format {ext!r} (expected .npy, .raw, .nrrd, "
                        f".nii, .nii.gz, .vti or a surface {', '.join(SURFACE_EXTS)})")


_USES = {".npy": {"spacing"}, ".raw": {"spacing", "shape", "dtype", "order"},
         **{ext: {"surface_spacing"} for ext in SURFACE_EXTS}}


def _report_ignored(src: str, ext: str, **given) -> None:
    """One line for each argument the file's own header decides instead."""
    for name, value in given.items():
        if value is not None and name not in _USES.get(ext, set()):
            log.warning("%s: %s = %s ignored: the %s file decides it", src, name, value, ext)


def _read_npy(p: Path) -> np.ndarray:
    src = str(p)
    try:
        with open(p, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, _, dtype = read_header(fh)
            offset = fh.tell()
    except Exception as exc:  # empty, truncated or not an .npy at all
        raise VoxmodalError(f"{src}: not a readable .npy file ({exc or type(exc).__name__})") \
            from None
    if dtype.hasobject or len(shape) != 3:
        raise VoxmodalError(f"{src}: expected a 3-D numeric array, found shape {shape} of "
                            f"{dtype}")
    check_declared(src, shape, dtype.itemsize, p.stat().st_size - offset)
    try:
        return np.load(p, allow_pickle=False)
    except ValueError as exc:
        raise VoxmodalError(f"{src}: not a plain numeric .npy array ({exc})") from None


def _read_raw(p: Path, shape, dtype, order, spacing, origin) -> Volume:
    src = str(p)
    if shape is None or dtype is None:
        raise VoxmodalError(f"{src}: a raw file needs shape and dtype")
    if len(shape) != 3 or min(shape) <= 0:
        raise VoxmodalError(f"{src}: shape must be three positive integers, got {shape}")
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise VoxmodalError(f"{src}: dtype {dtype!r} is not a numpy type (e.g. uint8, "
                            "int16, float32)") from None
    if dt.hasobject or dt.kind not in "biuf":
        raise VoxmodalError(f"{src}: dtype {dtype!r} is not a numeric voxel type")
    if order not in ("C", "F"):
        raise VoxmodalError(f"{src}: order {order!r}: expected 'C' (x slowest) or 'F'")
    check_declared(src, shape, dt.itemsize)
    expected = int(np.prod(shape)) * dt.itemsize
    actual = p.stat().st_size
    if actual != expected:
        raise VoxmodalError(f"{src}: file has {actual} bytes but shape {tuple(shape)} × {dt} "
                            f"needs {expected}")
    data = np.fromfile(p, dtype=dt).reshape(shape, order=order)
    return Volume(data, spacing, origin, source=src)


def _read_nrrd(p: Path, length_unit: str) -> Volume:
    import nrrd

    src = str(p)
    try:
        header = nrrd.read_header(str(p))
        sizes = header["sizes"]
        itemsize = _nrrd_itemsize(str(header["type"]))
    except Exception as exc:  # pynrrd raises its own error types
        raise VoxmodalError(f"{src}: cannot read the NRRD header ({exc})") from None
    raw = header.get("encoding", "raw") == "raw" and "data file" not in header
    check_declared(src, sizes, itemsize, p.stat().st_size if raw else None)
    try:
        data, header = nrrd.read(str(p))
    except Exception as exc:  # pynrrd raises its own error types
        raise VoxmodalError(f"{src}: cannot read NRRD ({exc})") from None
    if data.ndim != 3:
        raise VoxmodalError(f"{src}: expected 3-D data, got shape {data.shape}")
    if "space directions" in header:   # one row per grid axis: its step in world space
        steps = np.asarray(header["space directions"], dtype=float).T
    else:
        steps = np.diag(np.asarray(header.get("spacings", (1.0, 1.0, 1.0)), dtype=float))
    spacing, direction = grid_steps(steps, src)
    units = header.get("space units", [length_unit] * 3)
    scale = unit_scale(units[0], src)
    origin = np.asarray(header.get("space origin", (0.0, 0.0, 0.0)), dtype=float)
    return Volume(data, spacing * scale, origin * scale, source=src, direction=direction)


def volume_files(path: str | os.PathLike) -> list[Path]:
    """Every file a volume is read from: the file, and a detached NRRD header's data file (a
    name relative to the header; pynrrd reads no ``LIST`` or numbered pattern): a cache key
    must cover them all."""
    p = Path(path)
    if file_suffix(p) not in (".nrrd", ".nhdr"):
        return [p]
    import nrrd

    try:
        header = nrrd.read_header(str(p))
    except Exception:   # not readable: the reader refuses it by name later
        return [p]
    named = header.get("data file") or header.get("datafile")
    if not named:
        return [p]
    name = str(named).split()[0]
    return [p] if name == "LIST" or "%" in name else [p, p.parent / name]


def _nrrd_itemsize(kind: str) -> int:
    """Bytes per voxel of an NRRD ``type`` field (e.g. "unsigned short", "float", "int64")."""
    kind = kind.lower().replace("_t", "")
    for words, size in ((("longlong", "long long", "int64", "double"), 8),
                        (("char", "int8"), 1), (("short", "int16"), 2),
                        (("int", "float"), 4)):
        if any(w in kind for w in words):
            return size
    raise ValueError(f"unsupported NRRD type {kind!r}")


def grid_steps(steps: np.ndarray, src: str) -> tuple[np.ndarray, tuple]:
    """(spacing, direction) of a 3 × 3 matrix whose columns are the grid axes' world steps."""
    from .volume import orthonormal_direction

    spacing = np.linalg.norm(steps, axis=0)
    if not np.all(spacing > 0):
        raise VoxmodalError(f"{src}: a grid axis has zero length ({spacing.tolist()})")
    return spacing, orthonormal_direction(steps / spacing, src)


def _read_nifti(p: Path) -> Volume:
    import nibabel

    src = str(p)
    try:
        img = nibabel.load(str(p))   # the header only: the data are read below
        shape, itemsize = img.shape[:3], img.get_data_dtype().itemsize
        offset = int(img.dataobj.offset)
    except Exception as exc:  # nibabel raises several types
        raise VoxmodalError(f"{src}: cannot read the NIfTI header ({exc or type(exc).__name__})"
                            ) from None
    if len(img.shape) not in (3, 4) or (len(img.shape) == 4 and img.shape[3] != 1):
        raise VoxmodalError(f"{src}: expected a 3-D image, the header declares {img.shape}")
    least = int(img.header["sizeof_hdr"]) + 4
    if offset < least:
        raise VoxmodalError(f"{src}: vox_offset {offset} points into the header (a single-file "
                            f"NIfTI's data start at byte {least} or later)")
    gz = file_suffix(p) == ".nii.gz"
    check_declared(src, shape, itemsize, None if gz else p.stat().st_size - offset)
    try:
        data = np.asanyarray(img.dataobj)
    except Exception as exc:  # nibabel raises several types
        raise VoxmodalError(f"{src}: cannot read NIfTI data ({exc or type(exc).__name__})"
                            ) from None
    if data.ndim == 4 and data.shape[3] == 1:
        data = data[..., 0]
    unit = img.header.get_xyzt_units()[0]
    scale = unit_scale("mm" if unit in (None, "unknown") else unit, src)
    affine = np.asarray(img.affine, dtype=float)  # the sform, else the qform (nibabel's choice)
    spacing, direction = grid_steps(affine[:3, :3], src)
    return Volume(np.asarray(data), spacing * scale, affine[:3, 3] * scale, source=src,
                  direction=direction)


def read_vti_image(p: Path, itemsize: int = 8):
    """The VTK XML image data of ``p`` (a pyvista ImageData), its header's size checked
    against memory (:func:`check_declared`, ``itemsize`` bytes per point) before it is read."""
    import pyvista as pv

    src = str(p)
    with open(p, "rb") as fh:
        head = fh.read(1 << 16).decode("latin-1")
    extent = re.search(r'WholeExtent="\s*([-\d\s]+?)\s*"', head)
    if extent is None:
        raise VoxmodalError(f"{src}: not VTK XML image data (no WholeExtent in its header)")
    e = [int(v) for v in extent.group(1).split()]
    if len(e) != 6:
        raise VoxmodalError(f"{src}: WholeExtent {extent.group(1)!r} is not six integers")
    check_declared(src, (e[1] - e[0] + 1, e[3] - e[2] + 1, e[5] - e[4] + 1), itemsize)
    try:
        img = pv.read(str(p))
    except Exception as exc:  # VTK reader errors
        raise VoxmodalError(f"{src}: cannot read VTK image data ({exc})") from None
    if not isinstance(img, pv.ImageData):
        raise VoxmodalError(f"{src}: expected VTK ImageData, found {type(img).__name__}")
    return img


def _read_vti(p: Path, length_unit: str = "mm") -> Volume:
    src = str(p)
    img = read_vti_image(p)
    values, dims, origin = _vti_array(img, src)
    unit = str(img.field_data["length_unit"][0]) if "length_unit" in img.field_data \
        else length_unit
    scale = unit_scale(unit, src)
    return Volume(values.reshape(dims, order="F"), np.asarray(img.spacing) * scale,
                  origin * scale, source=src, direction=np.asarray(img.direction_matrix))


def _vti_array(img, src: str) -> tuple[np.ndarray, tuple, np.ndarray]:
    """The voxel values of VTK image data (the active scalars, else its only array), their
    grid shape and the first voxel's centre: point data lie on the points; cell data are the
    cells', whose centres lie half a spacing inside (in the image's axes)."""
    arrays = [("point", n) for n in img.point_data.keys()] + \
        [("cell", n) for n in img.cell_data.keys()]
    active = img.active_scalars_info
    where, name = (active.association.name.lower(), active.name) if active.name else \
        (arrays[0] if len(arrays) == 1 else (None, None))
    if name is None:
        raise VoxmodalError(f"{src}: {len(arrays)} data arrays and none active "
                            f"({', '.join(n for _, n in arrays) or 'none'}): need one scalar "
                            "array of voxel values")
    values = np.asarray((img.point_data if where == "point" else img.cell_data)[name])
    if values.ndim > 1 and values.shape[1] > 1:
        raise VoxmodalError(f"{src}: array {name!r} has {values.shape[1]} components per "
                            f"{where}; a volume needs one value per voxel (a density or label)")
    dims, origin = vti_grid(img, where)
    return values.ravel(), dims, origin


def vti_grid(img, where: str) -> tuple[tuple, np.ndarray]:
    """The grid shape and first voxel's centre of VTK image data's ``where`` ("point" or
    "cell") data: cell centres lie half a spacing inside, in the image's axes."""
    origin, dims = np.asarray(img.origin, float), tuple(int(d) for d in img.dimensions)
    if where == "cell":
        dims = tuple(max(d - 1, 1) for d in dims)
        origin = origin + np.asarray(img.direction_matrix) @ (0.5 * np.asarray(img.spacing))
    return dims, origin


def voxelize_surface(path: str | os.PathLike, spacing: float, *, length_unit: str = "mm",
                     pad: int = 2) -> Volume:
    """Voxelize a closed surface mesh into a 0/1 ``uint8`` volume with ``spacing`` metres, by
    the inclusion rule of :mod:`fem.voxelize`: a voxel is tissue when its centre lies inside
    the surface, and voxel faces, never centres, lie on the surface's bounding box."""
    src = str(path)
    surf = read_closed_surface(src)
    if not spacing > 0:
        raise VoxmodalError(f"{src}: surface_spacing must be positive, got {spacing}")
    surf.points = surf.points * unit_scale(length_unit, src)
    dims, centre = voxel_grid(surf, spacing, pad, src)
    check_declared(f"{src} at surface_spacing {spacing:g} m", dims, 8)
    import pyvista as pv

    ref = pv.ImageData(dimensions=dims, spacing=(spacing,) * 3, origin=centre)
    mask = surf.voxelize_binary_mask(reference_volume=ref)
    data = np.asarray(mask.active_scalars, dtype=np.uint8).reshape(dims, order="F")
    check_inside_volume(surf, data, spacing, src)
    return Volume(data, (spacing,) * 3, tuple(centre), source=src)


def write_volume(volume: Volume, path: str | os.PathLike) -> Path:
    """Write ``volume`` as ``.npy``, ``.vti``, ``.nrrd`` or ``.nii(.gz)`` (atomically); a
    boolean mask as 0/1 bytes, which every format holds."""
    p, ext = Path(path), file_suffix(Path(path))
    if volume.data.dtype == bool:
        volume = replace(volume, data=volume.data.astype(np.uint8))
    writers = {".npy": _write_npy, ".vti": _write_vti, ".nrrd": _write_nrrd,
               ".nii": _write_nifti, ".nii.gz": _write_nifti}
    if ext not in writers:
        raise VoxmodalError(f"{p}: cannot write format {ext!r} (use {', '.join(writers)})")
    with atomic_path(p) as tmp:
        writers[ext](volume, tmp)
    return p


def _write_npy(volume: Volume, path: Path) -> None:
    with open(path, "wb") as fh:
        np.save(fh, volume.data)


def _write_vti(volume: Volume, path: Path) -> None:
    import pyvista as pv

    mm = 1e3  # as ParaView and Slicer write it, with the unit stated in the file
    img = pv.ImageData(dimensions=volume.shape, spacing=np.asarray(volume.spacing) * mm,
                       origin=np.asarray(volume.origin) * mm,
                       direction_matrix=np.asarray(volume.direction))
    img.point_data["density"] = volume.data.ravel(order="F")
    img.field_data["length_unit"] = ["mm"]
    img.save(str(path))


def _write_nrrd(volume: Volume, path: Path) -> None:
    import nrrd

    mm = 1e3
    header = {"space dimension": 3, "space units": ["mm"] * 3,
              "space directions": (volume.affine[:3, :3] * mm).T,
              "space origin": np.asarray(volume.origin) * mm}
    nrrd.write(str(path), volume.data, header)


def _write_nifti(volume: Volume, path: Path) -> None:
    import nibabel

    mm = 1e3
    affine = volume.affine.copy()
    affine[:3] *= mm
    img = nibabel.Nifti1Image(volume.data, affine, dtype=volume.data.dtype)  # int64: by name
    img.header.set_xyzt_units("mm")
    nibabel.save(img, str(path))
