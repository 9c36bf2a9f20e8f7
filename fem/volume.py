"""Volumes: a 3-D scalar array on a regular grid, with spacing and origin in metres.

Conventions: ``data[i, j, k]`` is the value at the centre of voxel ``(i, j, k)``, located in
world coordinates at ``origin + direction @ ((i, j, k) * spacing)`` — :attr:`Volume.affine` —
where the columns of ``direction`` are the world directions of the grid's axes (a rotation,
possibly with flips, as NIfTI's sform, NRRD's ``space directions`` and VTI's ``Direction``
give it; a sheared grid is refused).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import VoxmodalError
from .regions import Region

Triple = tuple[float, float, float]


IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: axes this close to orthogonal (|cos| between two of them; 1e-3 ≈ 0.06°) are a rotation whose
#: cosines a scanner rounded (headers store them in float32 or to 6 decimals): they are taken
#: as the nearest rotation; farther off is a sheared grid, refused
ORTHOGONAL_TOLERANCE = 1e-3
#: a second grid lies on a volume's when its voxel centres fall on the volume's within this
#: fraction of a voxel (and its spacing matches to this relative tolerance)
GRID_TOLERANCE = 1e-3


def orthonormal_direction(direction, source: str = "<array>") -> tuple:
    """``direction`` (3 × 3, columns = the grid axes in world) as the nearest rotation (with
    flips), or an error naming the shear when the axes are not orthogonal within
    :data:`ORTHOGONAL_TOLERANCE`.

    >>> import numpy as np
    >>> c, s = np.cos(0.3), np.sin(0.3)
    >>> rounded = np.round([[c, -s, 0], [s, c, 0], [0, 0, 1]], 6)  # a header's 6 decimals
    >>> d = np.array(orthonormal_direction(rounded))
    >>> bool(np.abs(d.T @ d - np.eye(3)).max() < 1e-12)
    True
    """
    d = np.asarray(direction, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(d)):
        raise VoxmodalError(f"{source}: the direction matrix is not finite")
    norms = np.linalg.norm(d, axis=0)
    if np.any(norms == 0):
        raise VoxmodalError(f"{source}: a grid axis has zero length in the direction matrix")
    d = d / norms
    gram = d.T @ d
    off = np.abs(gram - np.eye(3)).max()
    if off > ORTHOGONAL_TOLERANCE:
        angle = np.degrees(np.arcsin(min(1.0, off)))
        raise VoxmodalError(f"{source}: the grid's axes are not orthogonal (sheared by "
                            f"{angle:.3g}°): voxmodal needs a rectilinear grid; resample it")
    u, _, vt = np.linalg.svd(d)          # the nearest orthogonal matrix (polar factor)
    return tuple(tuple(float(v) for v in row) for row in u @ vt)


def _triple(value, name: str, source: str) -> Triple:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,))
    if not np.all(np.isfinite(arr)):
        raise VoxmodalError(f"{source}: {name} must be finite, got {tuple(arr)}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True, eq=False)
class Volume:
    """A 3-D image with voxel ``spacing`` and ``origin`` in metres.

    ``regions`` optionally names physical regions on the volume (e.g. the muscle's attachments).

    >>> v = Volume(np.zeros((2, 3, 4)), spacing=0.001)
    >>> v.shape, v.spacing
    ((2, 3, 4), (0.001, 0.001, 0.001))
    """

    data: np.ndarray
    spacing: Triple = (1e-3, 1e-3, 1e-3)
    origin: Triple = (0.0, 0.0, 0.0)
    regions: dict[str, Region] = field(default_factory=dict)
    source: str = "<array>"
    direction: tuple = IDENTITY
    #: the iso-level the volume itself states (a tissue-probability map: 0.5), or None
    level: float | None = None

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 3:
            raise VoxmodalError(f"{self.source}: expected 3-D data, got shape {data.shape}")
        if data.size == 0:
            raise VoxmodalError(f"{self.source}: the volume is empty (shape {data.shape})")
        if data.dtype.kind not in "biuf":
            raise VoxmodalError(f"{self.source}: unsupported data type {data.dtype}")
        if data.dtype.kind == "f" and not np.all(np.isfinite(data)):
            bad = int(np.count_nonzero(~np.isfinite(data)))
            raise VoxmodalError(f"{self.source}: {bad} voxel(s) are NaN or infinite")
        spacing = _triple(self.spacing, "spacing", self.source)
        if min(spacing) <= 0:
            raise VoxmodalError(f"{self.source}: spacing must be positive, got {spacing}")
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "spacing", spacing)
        object.__setattr__(self, "origin", _triple(self.origin, "origin", self.source))
        object.__setattr__(self, "regions", dict(self.regions))
        object.__setattr__(self, "direction", orthonormal_direction(self.direction,
                                                                    self.source))

    @property
    def affine(self) -> np.ndarray:
        """(4, 4) voxel index → world position (metres) of the voxel's centre."""
        out = np.eye(4)
        out[:3, :3] = np.asarray(self.direction) * np.asarray(self.spacing)
        out[:3, 3] = self.origin
        return out

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.data.shape)


def on_grid_of(other: Volume, volume: Volume) -> np.ndarray:
    """``other``'s data on ``volume``'s voxel grid, matched by world position (the affines),
    not by array shape: a mask written flipped, with its axes in another order, or cropped to
    a box of the volume lands on the voxels it covers in the world (0 elsewhere). Refused in
    one line when ``other``'s voxel centres do not lie on ``volume``'s (another spacing, a
    rotation, an offset that is not a whole number of voxels).

    >>> import numpy as np
    >>> v = Volume(np.zeros((4, 2, 2)), spacing=1e-3)
    >>> flipped = Volume(np.arange(4.0)[:, None, None] * np.ones((1, 2, 2)), spacing=1e-3,
    ...                  origin=(3e-3, 0, 0), direction=((-1, 0, 0), (0, 1, 0), (0, 0, 1)))
    >>> on_grid_of(flipped, v)[:, 0, 0].tolist()      # its first voxel is the volume's last
    [3.0, 2.0, 1.0, 0.0]
    """
    a, b = volume.affine, other.affine
    index = np.linalg.solve(a, b)            # other's voxel index → volume's voxel index
    M, t = index[:3, :3], index[:3, 3]
    P = np.round(M)
    signed_permutation = ((np.abs(P).sum(axis=0) == 1).all()
                          and (np.abs(P).sum(axis=1) == 1).all())
    if not signed_permutation or np.abs(M - P).max() > GRID_TOLERANCE:
        raise VoxmodalError(f"{other.source}: its grid does not lie on the volume's (spacing "
                            f"{_mm(other.spacing)} mm, axes {_axes(other)} against "
                            f"{_mm(volume.spacing)} mm, {_axes(volume)}); resample it onto "
                            "the volume's grid")
    shift = np.abs(t - np.round(t)).max()
    if shift > GRID_TOLERANCE:
        raise VoxmodalError(f"{other.source}: its voxel centres lie {shift:.3g} of a voxel off "
                            "the volume's: resample it onto the volume's grid")
    P, t = P.astype(int), np.round(t).astype(int)
    axis_of = np.abs(P).argmax(axis=1)        # volume axis a takes other's axis axis_of[a]
    data = np.transpose(np.asarray(other.data), axis_of)
    start = []
    for a in range(3):
        if P[a, axis_of[a]] < 0:
            data = np.flip(data, axis=a)
            start.append(t[a] - (data.shape[a] - 1))
        else:
            start.append(t[a])
    out = np.zeros(volume.shape, dtype=data.dtype)
    dst = tuple(slice(max(0, s0), min(n, s0 + m)) for s0, m, n in
                zip(start, data.shape, volume.shape))
    src = tuple(slice(d.start - s0, d.stop - s0) for d, s0 in zip(dst, start))
    if all(d.stop > d.start for d in dst):
        out[dst] = data[src]
    outside = int(np.count_nonzero(data)) - int(np.count_nonzero(out))
    if outside:
        import logging

        logging.getLogger(__name__).warning("%s: %d of its nonzero voxels lie outside the "
                                            "volume (dropped)", other.source, outside)
    return out


def _mm(spacing) -> str:
    return ", ".join(f"{1e3 * v:.4g}" for v in spacing)


def _axes(volume: Volume) -> list:
    return np.round(np.asarray(volume.direction), 3).tolist()
