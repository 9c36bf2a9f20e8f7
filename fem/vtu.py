"""Write voxel meshes as VTK ``.vtu`` files (ParaView / pyvista), atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .mesh import VoxelMesh


def write_vtu(mesh: VoxelMesh, path: str | os.PathLike, point_data: dict | None = None,
              cell_data: dict | None = None) -> Path:
    """Write ``mesh`` with optional point and cell arrays to ``path`` (.vtu)."""
    grid = mesh.to_pyvista()
    for name, values in (point_data or {}).items():
        grid.point_data[name] = np.asarray(values)
    for name, values in (cell_data or {}).items():
        grid.cell_data[name] = np.asarray(values)
    grid.cell_data["voxel_index"] = mesh.voxel_index.astype(np.int32)
    with atomic_path(path) as tmp:
        grid.save(str(tmp))
    return Path(path)
