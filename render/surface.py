"""The shown surface: boundary quads of a voxel mesh, extracted once, with its point map."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voxmodal.fem import VoxelMesh
from voxmodal.fem.surface import boundary_faces


@dataclass(frozen=True, eq=False)
class Surface:
    """Boundary quads of ``mesh`` over its own compact point list.

    ``nodes[i]`` is the mesh node behind surface point i; ``faces`` index surface points.
    Deforming the surface only needs the displacements of ``nodes``.
    """

    mesh: VoxelMesh
    nodes: np.ndarray
    faces: np.ndarray

    @classmethod
    def of(cls, mesh: VoxelMesh) -> Surface:
        """The boundary quads of ``mesh`` and the nodes on them."""
        quads, _ = boundary_faces(mesh)
        nodes, inverse = np.unique(quads, return_inverse=True)
        return cls(mesh, nodes, inverse.reshape(-1, 4))

    @property
    def n_points(self) -> int:
        return len(self.nodes)

    def points(self, displacement: np.ndarray | None = None, scale: float = 1.0) -> np.ndarray:
        """Surface point positions; ``displacement`` is per mesh node (N, 3) or per point."""
        p = self.mesh.nodes[self.nodes]
        if displacement is None:
            return p.copy()
        u = np.asarray(displacement).reshape(-1, 3)
        u = u[self.nodes] if len(u) == self.mesh.n_nodes else u
        return p + scale * u

    def polydata(self, displacement=None, scale: float = 1.0, **point_data):
        """A ``pyvista.PolyData`` of the (displaced, scaled) surface with point arrays."""
        from .backend import pyvista

        pv = pyvista()
        cells = np.hstack([np.full((len(self.faces), 1), 4), self.faces]).ravel()
        poly = pv.PolyData(self.points(displacement, scale), cells)
        for name, values in point_data.items():
            v = np.asarray(values)
            poly.point_data[name] = v[self.nodes] if len(v) == self.mesh.n_nodes else v
        return poly
