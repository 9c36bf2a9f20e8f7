"""Write voxel meshes as VTK ``.vtu`` files (ParaView / pyvista), atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .mesh import VoxelMesh


def write_vtu(mesh: VoxelMesh, path: str | os.PathLike, point_data: dict | None = None,
              cell_data: dict | None = None, field_data: dict | None = None) -> Path:
    """Write ``mesh`` with optional point, cell and field arrays to ``path`` (.vtu).

    Parameters
    ----------
    point_data : name → (n_nodes,) or (n_nodes, 3) values at the nodes
    cell_data : name → (n_voxels,) values per brick
    field_data : name → values for the whole mesh (e.g. frequencies, a stated normalization)
    """
    grid = mesh.to_pyvista()
    for name, values in (point_data or {}).items():
        grid.point_data[name] = np.asarray(values)
    for name, values in (cell_data or {}).items():
        grid.cell_data[name] = np.asarray(values)
    for name, values in (field_data or {}).items():
        grid.field_data[name] = np.atleast_1d(values)
    grid.cell_data["voxel_index"] = mesh.voxel_index.astype(np.int32)
    with atomic_path(path) as tmp:
        grid.save(str(tmp))
    return Path(path)


def write_pvd(path: str | os.PathLike, frames: list[tuple[float, str]]) -> Path:
    """A ParaView collection: one ``(time in s, relative .vtu path)`` per frame, atomically."""
    rows = "\n".join(f'    <DataSet timestep="{t:.9g}" part="0" file="{name}"/>'
                     for t, name in frames)
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
            f"  <Collection>\n{rows}\n  </Collection>\n</VTKFile>\n")
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)
