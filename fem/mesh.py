"""Voxel meshes: one 8-node brick per voxel, nodes shared between neighbouring voxels.

Node order of each brick is VTK's hexahedron (local coordinates ξ, η, ζ in [0, 1])::

        7 -------- 6
       /|         /|        ζ
      4 -------- 5 |        |  η
      | |        | |        | /
      | 3 -------|-2        |/
      |/         |/         +---- ξ
      0 -------- 1

    0 (0,0,0)  1 (1,0,0)  2 (1,1,0)  3 (0,1,0)
    4 (0,0,1)  5 (1,0,1)  6 (1,1,1)  7 (0,1,1)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import VoxmodalError

#: Corner offsets of the brick in VTK order (row a = node a).
HEX_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                        [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=np.int64)


@dataclass(frozen=True, eq=False)
class VoxelMesh:
    """An immutable voxel mesh.

    Attributes
    ----------
    nodes : (N, 3) float, metres
    elements : (E, 8) int, VTK hexahedron order (see module docstring)
    voxel_index : (E, 3) int, each element's voxel in this level's grid
    voxel_size : int, edge of a voxel in finest-grid voxels (16, 8, 4, 2, 1)
    h : (3,) float, brick edge lengths in metres
    corner : (3,) float, world position of lattice node (0, 0, 0)
    direction : (3, 3), columns the world directions of the grid's axes (identity: axis-aligned)

    >>> m = VoxelMesh.from_mask(np.ones((2, 2, 2), bool), spacing=1.0)
    >>> m.n_elements, m.n_nodes
    (8, 27)
    """

    nodes: np.ndarray
    elements: np.ndarray
    voxel_index: np.ndarray
    voxel_size: int
    h: tuple[float, float, float]
    corner: tuple[float, float, float]
    direction: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def from_mask(cls, mask: np.ndarray, spacing=1.0, origin=(0.0, 0.0, 0.0),
                  voxel_size: int = 1, direction=None) -> VoxelMesh:
        """Build the mesh of the True voxels of ``mask``; ``origin`` is voxel (0,0,0)'s corner
        and ``direction`` (default: axis-aligned) turns the grid's axes into world axes."""
        mask = np.asarray(mask, dtype=bool)
        if mask.ndim != 3:
            raise VoxmodalError(f"mask must be 3-D, got shape {mask.shape}")
        if not mask.any():
            raise VoxmodalError("mask has no voxel")
        h = np.broadcast_to(np.asarray(spacing, dtype=float), (3,))
        if np.any(h <= 0):
            raise VoxmodalError(f"spacing must be positive, got {tuple(h)}")
        vox = np.argwhere(mask)
        lat = np.array(mask.shape) + 1
        corners = vox[:, None, :] + HEX_CORNERS[None, :, :]
        lin = (corners[..., 0] * lat[1] + corners[..., 1]) * lat[2] + corners[..., 2]
        used = np.zeros(int(np.prod(lat)), dtype=bool)
        used[lin.ravel()] = True
        new_id = np.cumsum(used) - 1
        lattice = np.stack(np.unravel_index(np.flatnonzero(used), tuple(lat)), axis=1)
        direction = np.eye(3) if direction is None else np.asarray(direction, dtype=float)
        nodes = lattice * h
        if not np.array_equal(direction, np.eye(3)):
            nodes = nodes @ direction.T
        nodes = np.asarray(origin, dtype=float) + nodes
        return cls(nodes, new_id[lin], vox, int(voxel_size), tuple(h), tuple(map(float, origin)),
                   tuple(tuple(float(v) for v in row) for row in direction))

    @property
    def axis_aligned(self) -> bool:
        """Whether the grid's axes are the world axes (no rotation or flip)."""
        return np.array_equal(np.asarray(self.direction), np.eye(3))

    def to_grid(self, vectors: np.ndarray) -> np.ndarray:
        """World vectors (rows) in the grid's own axes (vᵀ times ``direction``)."""
        v = np.asarray(vectors, dtype=float)
        return v if self.axis_aligned else v @ np.asarray(self.direction)

    def grid_positions(self, points: np.ndarray) -> np.ndarray:
        """World points in the grid frame, relative to ``corner``, in metres."""
        return self.to_grid(np.asarray(points, dtype=float) - np.asarray(self.corner))

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_elements(self) -> int:
        return len(self.elements)

    @property
    def n_dofs(self) -> int:
        return 3 * len(self.nodes)

    @property
    def voxel_volume(self) -> float:
        return float(np.prod(self.h))

    @cached_property
    def lattice(self) -> np.ndarray:
        """(N, 3) integer lattice coordinates of the nodes."""
        return np.rint(self.grid_positions(self.nodes) / np.asarray(self.h)).astype(np.int64)

    @cached_property
    def grid_shape(self) -> tuple[int, int, int]:
        return tuple(int(n) for n in self.voxel_index.max(axis=0) + 1)

    @cached_property
    def element_grid(self) -> np.ndarray:
        """Dense grid (``grid_shape``) holding each voxel's element index, -1 where empty."""
        grid = np.full(self.grid_shape, -1, dtype=np.int64)
        grid[tuple(self.voxel_index.T)] = np.arange(self.n_elements)
        return grid

    def mask(self, shape: tuple[int, int, int] | None = None) -> np.ndarray:
        """The boolean voxel mask of this mesh (on ``shape``, default the tight grid)."""
        out = np.zeros(shape or self.grid_shape, dtype=bool)
        out[tuple(self.voxel_index.T)] = True
        return out

    def element_centers(self) -> np.ndarray:
        """(E, 3) world positions of the bricks' centres."""
        local = (self.voxel_index + 0.5) * np.asarray(self.h)
        if not self.axis_aligned:
            local = local @ np.asarray(self.direction).T
        return np.asarray(self.corner) + local

    def to_pyvista(self, **point_data):
        """An ``UnstructuredGrid`` of VTK hexahedra (pyvista is imported only here)."""
        import pyvista as pv

        grid = pv.UnstructuredGrid({pv.CellType.HEXAHEDRON: self.elements}, self.nodes)
        for name, values in point_data.items():
            grid.point_data[name] = values
        return grid
