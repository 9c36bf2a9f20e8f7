"""Locate points inside the bricks of a voxel mesh (for coarse→fine interpolation)."""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree

from .mesh import VoxelMesh


def locate(mesh: VoxelMesh, points: np.ndarray, tol: float = 1e-9):
    """Find, for each point, a brick of ``mesh`` containing it and the local coordinates.

    Returns ``(element, xi, outside)``: element index per point, local coordinates in the brick
    (in [0, 1]³ when inside; beyond it for points outside every brick, which get the nearest
    brick), and a boolean mask of those outside points.
    """
    t = mesh.grid_positions(points) / np.asarray(mesh.h)
    grid = mesh.element_grid
    shape = np.array(grid.shape)
    element = np.full(len(t), -1, dtype=np.int64)
    # A point on a brick face, edge or corner may belong to up to 8 bricks; try each.
    for shift in itertools.product((-tol, tol), repeat=3):
        todo = element < 0
        cell = np.floor(t[todo] + np.array(shift)).astype(np.int64)
        ok = np.all((cell >= 0) & (cell < shape), axis=1)
        found = np.full(len(cell), -1, dtype=np.int64)
        found[ok] = grid[tuple(cell[ok].T)]
        element[np.flatnonzero(todo)] = found
    outside = element < 0
    if outside.any():
        centers = (mesh.voxel_index + 0.5)
        _, nearest = cKDTree(centers).query(t[outside])
        element[outside] = nearest
    xi = t - mesh.voxel_index[element]
    inside = ~outside
    xi[inside] = np.clip(xi[inside], 0.0, 1.0)
    return element, xi, outside
