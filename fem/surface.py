"""Boundary faces of a voxel mesh: the brick faces with no neighbouring voxel."""

from __future__ import annotations

import numpy as np

from .mesh import VoxelMesh

# The 6 faces of the VTK brick as corner indices, ordered so the normal points outward.
BRICK_FACES = {
    (-1, 0, 0): (0, 4, 7, 3), (1, 0, 0): (1, 2, 6, 5),
    (0, -1, 0): (0, 1, 5, 4), (0, 1, 0): (3, 7, 6, 2),
    (0, 0, -1): (0, 3, 2, 1), (0, 0, 1): (4, 5, 6, 7),
}


def boundary_faces(mesh: VoxelMesh) -> tuple[np.ndarray, np.ndarray]:
    """(F, 4) node indices of the boundary quads (outward, counter-clockwise) and their normals.

    >>> from voxmodal.fem import VoxelMesh
    >>> faces, normals = boundary_faces(VoxelMesh.from_mask(np.ones((2, 1, 1), bool)))
    >>> len(faces)
    10
    """
    grid = np.pad(mesh.element_grid, 1, constant_values=-1)
    idx = mesh.voxel_index + 1
    faces, normals = [], []
    for offset, corners in BRICK_FACES.items():
        nb = idx + np.array(offset)
        empty = grid[tuple(nb.T)] < 0
        faces.append(mesh.elements[empty][:, list(corners)])
        normals.append(np.broadcast_to(np.array(offset, float), (int(empty.sum()), 3)))
    return np.concatenate(faces), np.concatenate(normals)


def face_areas(mesh: VoxelMesh, normals: np.ndarray) -> np.ndarray:
    """Area of each boundary face from its axis-aligned normal."""
    h = np.asarray(mesh.h)
    face_area = np.array([h[1] * h[2], h[0] * h[2], h[0] * h[1]])
    return np.abs(normals) @ face_area
