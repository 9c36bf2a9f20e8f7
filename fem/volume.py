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


def orthonormal_direction(direction, source: str = "<array>") -> tuple:
    """``direction`` (3 × 3, columns = the grid axes in world) with unit columns, or an error
    naming the shear when the axes are not orthogonal."""
    d = np.asarray(direction, dtype=float).reshape(3, 3)
    if not np.all(np.isfinite(d)):
        raise VoxmodalError(f"{source}: the direction matrix is not finite")
    norms = np.linalg.norm(d, axis=0)
    if np.any(norms == 0):
        raise VoxmodalError(f"{source}: a grid axis has zero length in the direction matrix")
    d = d / norms
    gram = d.T @ d
    off = np.abs(gram - np.eye(3)).max()
    if off > 1e-6:
        angle = np.degrees(np.arcsin(min(1.0, off)))
        raise VoxmodalError(f"{source}: the grid's axes are not orthogonal (sheared by "
                            f"{angle:.3g}°): voxmodal needs a rectilinear grid; resample it")
    return tuple(tuple(float(v) for v in row) for row in d)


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
