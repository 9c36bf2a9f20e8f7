"""Resample the deformed density onto a regular grid (the paper's volume-rendering route).

After deformation the voxels lie on a curvilinear grid. For each point y of a regular grid the
undeformed position x with x + u(x) = y is found by fixed-point iteration x ← y − u(x) (a
contraction while the displacement gradient is small, which linear theory assumes), and the
original density is sampled at x. u(x) is trilinear inside each brick: on the finest level the
mesh nodes are the corners of the image voxels, so u is a lattice field and map_coordinates with
order 1 evaluates exactly the FE interpolation. Outside the mesh u is the nearest node's value.

Cost: a few trilinear interpolations of a 3-vector field over the output grid (about a second
for the 2.2 M voxels of the phantom); it runs only for volume renderings.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import ndimage

from voxmodal.fem import VoxelMesh


def lattice_field(mesh: VoxelMesh, displacement: np.ndarray) -> np.ndarray:
    """(3, nx+1, ny+1, nz+1) displacement on the node lattice, nearest value off the mesh."""
    lat = mesh.lattice
    shape = tuple(int(n) + 1 for n in lat.max(axis=0) + 1)
    field = np.zeros((3, *shape))
    have = np.zeros(shape, bool)
    have[tuple(lat.T)] = True
    u = np.asarray(displacement).reshape(-1, 3)
    for a in range(3):
        field[a][tuple(lat.T)] = u[:, a]
    _, nearest = ndimage.distance_transform_edt(~have, return_indices=True)
    return field[(slice(None), *nearest)]


def resample_deformed(density: np.ndarray, mesh: VoxelMesh, displacement: np.ndarray,
                      iterations: int = 4, pad: int = 4):
    """Deformed ``density`` (defined on the voxel centres of the finest grid) on a regular grid.

    Returns ``(image, origin, seconds)``; the grid has ``mesh``'s spacing and covers the
    deformed body plus ``pad`` voxels. ``mesh`` is any level of the hierarchy (a coarser one
    gives a coarser, cheaper image: the live view's volume style); ``displacement`` is per node
    of ``mesh``.
    """
    t0 = time.perf_counter()
    h = np.asarray(mesh.h)
    fine = h / mesh.voxel_size   # the density's voxel
    # work in the grid's own axes (a rotated grid's picture is drawn in its frame)
    corner = np.zeros(3) if not mesh.axis_aligned else np.asarray(mesh.corner)
    u = mesh.to_grid(np.asarray(displacement).reshape(-1, 3))
    nodes = mesh.grid_positions(mesh.nodes) + corner
    field = lattice_field(mesh, u)
    deformed = nodes + u
    lo = np.minimum(deformed.min(axis=0), nodes.min(axis=0)) - pad * h
    hi = np.maximum(deformed.max(axis=0), nodes.max(axis=0)) + pad * h
    shape = np.ceil((hi - lo) / h).astype(int)
    origin = lo + 0.5 * h  # voxel centres of the output grid
    axes = [origin[a] + h[a] * np.arange(shape[a]) for a in range(3)]
    y = np.stack(np.meshgrid(*axes, indexing="ij"))            # (3, nx, ny, nz)
    x = y.copy()
    for _ in range(iterations):
        idx = (x - corner[:, None, None, None]) / h[:, None, None, None]
        ux = np.stack([ndimage.map_coordinates(field[a], idx, order=1, mode="nearest")
                       for a in range(3)])
        x = y - ux
    # density[i] sits at the centre of fine voxel i: corner + (i + ½) h_fine
    idx = (x - corner[:, None, None, None]) / fine[:, None, None, None] - 0.5
    image = ndimage.map_coordinates(density.astype(np.float32), idx, order=1, mode="constant",
                                    cval=0.0)
    return image, origin, time.perf_counter() - t0
