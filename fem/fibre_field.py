"""Measured muscle fibres: a 3-component vector field read from a file, onto the voxel levels.

Where the fascicles were measured (diffusion MRI tractography, a dissection, an atlas), their
directions come as a vector field on the volume's grid: a 4-D NIfTI (x, y, z, 3) or
(x, y, z, 1, 3) — the NIfTI vector layout —, an NRRD with one vector axis of size 3 (any
position; its ``space directions`` entry ``none``), VTK image data (``.vti``) with one array of
3 components (the active vectors, else the only such array; on its points or its cells), or a
NumPy array (x, y, z, 3). Its
components are in **world axes** (the volume's physical frame, whatever the voxel axes'
orientation); only their direction matters, so neither their length nor their sign does.

A file with a header is matched to the volume by its world grid (:func:`fem.volume.on_grid_of`:
flipped or permuted axes land where they are in the world, another grid is refused); an
``.npy`` carries no geometry and must have the volume's shape. Every voxel that needs a fibre
must have a finite, non-zero vector.

A brick of a coarse level covers size³ voxels, whose fibres may differ. It takes their
**principal direction**: the leading eigenvector of Σ n nᵀ over its voxels (n the unit fibre
of each), which, unlike a plain mean, does not cancel opposite signs of one axial direction.

>>> import numpy as np
>>> from voxmodal import fem
>>> mesh = fem.VoxelMesh.from_mask(np.ones((4, 2, 2), bool), 0.01, voxel_size=2)
>>> field = np.zeros((8, 4, 4, 3)); field[..., 1] = 1.0; field[::2, ..., 1] = -1.0  # ±y
>>> f = brick_fibres(mesh, field, np.ones((8, 4, 4), bool))
>>> np.abs(f.directions).round(12).tolist()[0]       # ±y averages to y, not to zero
[0.0, 1.0, 0.0]
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .budget import check_declared
from .errors import VoxmodalError
from .fibres import Fibres
from .io import file_suffix, grid_steps, read_vti_image, unit_scale, vti_grid
from .mesh import VoxelMesh
from .volume import Volume, on_grid_of

#: the formats a fibre field may come in
FIELD_FORMATS = (".nii", ".nii.gz", ".nrrd", ".nhdr", ".vti", ".npy")


@dataclass(frozen=True, eq=False)
class VectorField:
    """A vector field read from ``source``: ``vectors`` (nx, ny, nz, 3), world components, and
    the ``grid`` it lies on (a :class:`Volume` of its voxels' geometry), None for an ``.npy``
    (no geometry)."""

    vectors: np.ndarray
    grid: Volume | None
    source: str


def read_vector_field(path: str | os.PathLike) -> VectorField:
    """Read a 3-component vector field (formats: module docstring).

    Parameters
    ----------
    path : a ``.nii``, ``.nii.gz``, ``.nrrd``, ``.nhdr``, ``.vti`` or ``.npy`` file

    Returns
    -------
    VectorField

    Raises
    ------
    VoxmodalError
        a missing file, another format, a field that is not 3-D with 3 components, or a
        header whose size the file or the memory cannot hold.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> path = os.path.join(tempfile.mkdtemp(), "f.npy")
    >>> np.save(path, np.ones((2, 3, 4, 3)))
    >>> read_vector_field(path).vectors.shape
    (2, 3, 4, 3)
    """
    p, src = Path(path), str(Path(path))
    if not p.is_file():
        raise VoxmodalError(f"{src}: no such fibre file")
    ext = file_suffix(p)
    if ext not in FIELD_FORMATS:
        raise VoxmodalError(f"{src}: a fibre field must be one of {', '.join(FIELD_FORMATS)}, "
                            f"not {ext or 'a file without extension'!r}")
    if ext == ".npy":
        vectors, grid = _read_npy_field(p), None
    elif ext in (".nii", ".nii.gz"):
        vectors, grid = _read_nifti_field(p)
    elif ext == ".vti":
        vectors, grid = _read_vti_field(p)
    else:
        vectors, grid = _read_nrrd_field(p)
    return VectorField(vectors, grid, src)


def _three_components(shape, src: str, layout: str) -> None:
    if len(shape) != 4 or shape[3] != 3:
        raise VoxmodalError(f"{src}: a fibre field needs {layout}, found shape {tuple(shape)}")


def _read_npy_field(p: Path) -> np.ndarray:
    src = str(p)
    try:
        data = np.load(p, mmap_mode="r", allow_pickle=False)
    except Exception as exc:   # empty, truncated, pickled or not an .npy at all
        raise VoxmodalError(f"{src}: not a readable .npy file ({exc or type(exc).__name__})") \
            from None
    _three_components(data.shape, src, "3 components per voxel, shape (nx, ny, nz, 3)")
    if data.dtype.kind not in "fiu":
        raise VoxmodalError(f"{src}: a fibre field needs numbers, found {data.dtype}")
    check_declared(src, (*data.shape[:2], 3 * data.shape[2]), data.dtype.itemsize)
    return np.asarray(data, float)


def _read_nifti_field(p: Path) -> tuple[np.ndarray, Volume]:
    import nibabel

    src = str(p)
    try:
        img = nibabel.load(str(p))
        shape = tuple(int(n) for n in img.shape)
    except Exception as exc:   # nibabel raises several types
        raise VoxmodalError(f"{src}: cannot read the NIfTI header ({exc or type(exc).__name__})"
                            ) from None
    if len(shape) == 5 and shape[3] == 1:        # NIfTI's vector layout: x, y, z, t = 1, 3
        shape = (*shape[:3], shape[4])
    _three_components(shape, src, "3 components per voxel, shape (nx, ny, nz, 3) or "
                                  "(nx, ny, nz, 1, 3)")
    check_declared(src, (*shape[:2], 3 * shape[2]), img.get_data_dtype().itemsize)
    try:
        data = np.asarray(img.dataobj, float).reshape(shape)
    except Exception as exc:   # nibabel raises several types
        raise VoxmodalError(f"{src}: cannot read NIfTI data ({exc or type(exc).__name__})"
                            ) from None
    unit = img.header.get_xyzt_units()[0]
    scale = unit_scale("mm" if unit in (None, "unknown") else unit, src)
    affine = np.asarray(img.affine, float)
    spacing, direction = grid_steps(affine[:3, :3], src)
    grid = Volume(np.zeros(shape[:3], np.uint8), spacing * scale, affine[:3, 3] * scale,
                  source=src, direction=direction)
    return data, grid


def _read_vti_field(p: Path) -> tuple[np.ndarray, Volume]:
    src = str(p)
    img = read_vti_image(p, 24)
    found = [(where, name, np.asarray(data[name])) for where, data in
             (("point", img.point_data), ("cell", img.cell_data)) for name in data.keys()]
    vectors = [f for f in found if f[2].ndim == 2 and f[2].shape[1] == 3]
    active = img.active_vectors_info
    chosen = [f for f in vectors if active.name and f[1] == active.name
              and f[0] == active.association.name.lower()] or (vectors if len(vectors) == 1
                                                                else [])
    if not chosen:
        names = ", ".join(f"{n} ({w}, {a.shape[1] if a.ndim == 2 else 1} components)"
                          for w, n, a in found) or "none"
        raise VoxmodalError(f"{src}: a fibre field needs one array of 3 components per voxel "
                            f"(the active vectors, or the only such array); found {names}")
    where, _, values = chosen[0]
    if values.dtype.kind not in "fiu":
        raise VoxmodalError(f"{src}: a fibre field needs numbers, found {values.dtype}")
    dims, origin = vti_grid(img, where)
    unit = str(img.field_data["length_unit"][0]) if "length_unit" in img.field_data else "mm"
    scale = unit_scale(unit, src)
    data = np.asarray(values, float).reshape((*dims, 3), order="F")
    return data, Volume(np.zeros(dims, np.uint8), np.asarray(img.spacing) * scale,
                        origin * scale, source=src, direction=np.asarray(img.direction_matrix))


def _read_nrrd_field(p: Path) -> tuple[np.ndarray, Volume]:
    import nrrd

    src = str(p)
    try:
        data, header = nrrd.read(str(p))
    except Exception as exc:   # pynrrd raises its own error types
        raise VoxmodalError(f"{src}: cannot read NRRD ({exc})") from None
    steps = header.get("space directions")
    if data.ndim != 4 or steps is None:
        raise VoxmodalError(f"{src}: a fibre field needs 4-D data with 'space directions' "
                            f"(one axis of 3 components), found shape {data.shape}")
    rows = [None if s is None or not np.all(np.isfinite(np.asarray(s, float))) else s
            for s in steps]
    vector = [i for i, s in enumerate(rows) if s is None]
    if len(vector) != 1 or data.shape[vector[0]] != 3:
        raise VoxmodalError(f"{src}: a fibre field needs exactly one axis of 3 components "
                            f"(space direction 'none'), found shape {data.shape}")
    data = np.moveaxis(np.asarray(data, float), vector[0], -1)
    spatial = np.asarray([s for s in rows if s is not None], float).T
    spacing, direction = grid_steps(spatial, src)
    scale = unit_scale(header.get("space units", ["mm"] * 3)[0], src)
    origin = np.asarray(header.get("space origin", (0.0, 0.0, 0.0)), float) * scale
    return data, Volume(np.zeros(data.shape[:3], np.uint8), spacing * scale, origin,
                        source=src, direction=direction)


def field_on_grid(field: VectorField, grid: Volume) -> np.ndarray:
    """``field``'s vectors on ``grid``'s voxels, matched by world position.

    Parameters
    ----------
    field : read by :func:`read_vector_field`; an ``.npy`` one must have ``grid``'s shape
    grid : the volume (its affine; its data are not used)

    Returns
    -------
    (nx, ny, nz, 3) array
        world components; zero on voxels the field does not cover

    Raises
    ------
    VoxmodalError
        an ``.npy`` of another shape, a grid that does not lie on the volume's
    """
    if field.grid is None:
        if field.vectors.shape[:3] != grid.shape:
            raise VoxmodalError(f"{field.source}: a fibre field of shape "
                                f"{field.vectors.shape[:3]} for a volume of shape {grid.shape}:"
                                " an .npy field carries no geometry, so it must have the "
                                "volume's shape")
        return field.vectors
    g = field.grid

    def component(c):
        return on_grid_of(Volume(field.vectors[..., c], g.spacing, g.origin,
                                 source=field.source, direction=g.direction), grid)

    first = component(0)
    said = logging.getLogger(on_grid_of.__module__)
    quiet, said.disabled = said.disabled, True      # what the first one said holds for all
    try:
        return np.stack([first, component(1), component(2)], axis=-1)
    finally:
        said.disabled = quiet


def check_covered(vectors: np.ndarray, needed: np.ndarray, grid: Volume | None,
                  source: str, what: str = "the muscle") -> np.ndarray:
    """The unit fibres of ``vectors``, checked where they are needed.

    Parameters
    ----------
    vectors : (…, 3) world components per voxel
    needed : bool (…), the voxels that need a direction
    grid : the volume, to say where a bad voxel lies in the world (None: by index only)
    source, what : the file and the part of the body, for the message

    Returns
    -------
    (…, 3) array
        unit vectors on ``needed``, zero elsewhere

    Raises
    ------
    VoxmodalError
        a zero or non-finite vector on a needed voxel: their count and the first's place
    """
    norm = np.linalg.norm(vectors, axis=-1)
    bad = needed & ~(np.isfinite(norm) & (norm > 0))
    if bad.any():
        first = np.argwhere(bad)[0]
        where = "" if grid is None else (
            " (" + ", ".join(f"{1e3 * x:.4g}" for x in
                                  (grid.affine @ [*first, 1.0])[:3]) + " mm in the world)")
        raise VoxmodalError(f"{source}: {int(bad.sum())} voxel(s) inside {what} have a zero or "
                            f"NaN fibre vector, the first at voxel {first.tolist()}{where}; "
                            "every muscle voxel needs a direction")
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = np.where(needed[..., None], vectors / norm[..., None], 0.0)
    return unit


def brick_fibres(mesh: VoxelMesh, unit: np.ndarray, covered: np.ndarray,
                 body: np.ndarray | None = None) -> Fibres:
    """Fibres of ``mesh``'s bricks from the unit voxel fibres ``unit`` (on the finest grid,
    nx × ny × nz × 3) of the voxels ``covered``: the principal direction of each brick's
    voxels (module docstring). A brick with no covered voxel keeps no fibres (a zero row: the
    passive matrix: a tendon, say) — except one with no voxel of the ``body`` (default: the
    covered voxels) at all, a coarse level's blocky outline, which takes its nearest fibred
    brick's.

    Parameters
    ----------
    mesh : the level (its bricks' voxel blocks: ``voxel_index`` × ``voxel_size``)
    unit : (nx, ny, nz, 3) unit fibres of the finest grid (:func:`check_covered`)
    covered : bool (nx, ny, nz), the voxels a fibre file covers
    body : bool (nx, ny, nz), the body's voxels (default ``covered``)

    Returns
    -------
    Fibres
        ``potential`` None (a measured field has none), ``residual`` 0
    """
    s = mesh.voxel_size
    pad = [(0, (-n) % s) for n in covered.shape]
    nb = tuple((n + p) // s for n, (_, p) in zip(covered.shape, pad))
    u = np.pad(unit, pad + [(0, 0)]).reshape(nb[0], s, nb[1], s, nb[2], s, 3)
    idx = np.minimum(mesh.voxel_index, np.array(nb) - 1)
    blocks = u[idx[:, 0], :, idx[:, 1], :, idx[:, 2]]          # (E, s, s, s, 3)
    blocks = blocks.reshape(mesh.n_elements, -1, 3)
    tensor = np.einsum("evi,evj->eij", blocks, blocks)
    _, vectors = np.linalg.eigh(tensor)
    directions = vectors[:, :, -1]
    flip = np.einsum("ei,ei->e", directions, blocks.sum(axis=1)) < 0
    directions[flip] *= -1.0
    def count(voxels: np.ndarray) -> np.ndarray:
        return np.pad(voxels, pad).reshape(nb[0], s, nb[1], s, nb[2], s).sum(
            axis=(1, 3, 5))[tuple(idx.T)]

    has = count(covered) > 0
    directions[~has] = 0.0
    outline = count(covered if body is None else body) == 0
    if outline.any() and has.any():
        from scipy.spatial import cKDTree

        centres = mesh.element_centers()
        _, nearest = cKDTree(centres[has]).query(centres[outline])
        directions[outline] = directions[has][nearest]
    return Fibres(np.ascontiguousarray(directions), None, 0.0)
