"""Post-processing: strains and von Mises stress at voxel centres, displacement magnitude."""

from __future__ import annotations

import numpy as np

from .element import strain_matrix
from .material import Material
from .mesh import VoxelMesh


def voxel_strains(mesh: VoxelMesh, displacement: np.ndarray) -> np.ndarray:
    """(E, 6) small strains (Voigt, engineering shear) at each brick's centre."""
    B0 = strain_matrix(np.full(3, 0.5), mesh.h)
    u = mesh.to_grid(np.asarray(displacement).reshape(-1, 3))  # strains in the grid's axes
    ue = u[mesh.elements].reshape(mesh.n_elements, 24)
    return ue @ B0.T


def principal_strain_max(strains: np.ndarray) -> np.ndarray:
    """Largest absolute principal strain per voxel."""
    e = strains
    tensor = np.empty((len(e), 3, 3))
    tensor[:, 0, 0], tensor[:, 1, 1], tensor[:, 2, 2] = e[:, 0], e[:, 1], e[:, 2]
    tensor[:, 1, 2] = tensor[:, 2, 1] = e[:, 3] / 2
    tensor[:, 0, 2] = tensor[:, 2, 0] = e[:, 4] / 2
    tensor[:, 0, 1] = tensor[:, 1, 0] = e[:, 5] / 2
    return np.abs(np.linalg.eigvalsh(tensor)).max(axis=1)


def von_mises(mesh: VoxelMesh, material: Material, displacement: np.ndarray) -> np.ndarray:
    """Per-voxel von Mises stress (Pa) at the brick centres."""
    lam, mu = material.lame(mesh.n_elements)
    e = voxel_strains(mesh, displacement)
    trace = e[:, :3].sum(axis=1)
    s = 2 * mu[:, None] * e[:, :3] + (lam * trace)[:, None]
    shear = mu[:, None] * e[:, 3:]
    return np.sqrt(0.5 * ((s[:, 0] - s[:, 1]) ** 2 + (s[:, 1] - s[:, 2]) ** 2
                          + (s[:, 2] - s[:, 0]) ** 2) + 3 * (shear ** 2).sum(axis=1))


def displacement_magnitude(displacement: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(displacement).reshape(-1, 3), axis=1)
