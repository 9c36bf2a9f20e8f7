"""Hierarchical voxel meshes (paper Section 4): one VoxelMesh per voxel size, octree maps.

Level ``s`` groups the finest voxels in s×s×s blocks; a block is a voxel of the level when the
mean filtered density over it reaches the segmentation threshold (for a 0/1 mask: when at least
half of it is muscle, so that every level keeps about the same volume). Coarse voxel ``I`` holds
fine voxels ``s*I .. s*I + s - 1``, so the octree relation between levels is integer division.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .checks import MeshCheck, check_mask
from .errors import VoxmodalError
from .locate import locate
from .mesh import HEX_CORNERS, VoxelMesh
from .regions import Region
from .segment import Segmentation, largest_component, segment
from .volume import Volume

#: a region's bounds are this fraction of a voxel edge wider than stated: a node layer exactly
#: on a bound stays in although the header rounded its spacing (NIfTI stores float32)
ROUND_OFF = 1e-3

log = logging.getLogger(__name__)

DEFAULT_SIZES = (16, 8, 4, 2, 1)


@dataclass(frozen=True, eq=False)
class Hierarchy:
    """Voxel meshes at several voxel sizes over one finest grid.

    ``levels[s]`` is the mesh at voxel size ``s``; ``checks[s]`` its mesh check;
    ``dropped[s]`` the sizes of parts dropped to keep it connected; ``build_seconds[s]`` timing.
    """

    levels: dict[int, VoxelMesh]
    checks: dict[int, MeshCheck]
    dropped: dict[int, tuple[int, ...]]
    build_seconds: dict[int, float]
    spacing: tuple[float, float, float]
    corner: tuple[float, float, float]
    regions: dict[str, Region] = field(default_factory=dict)

    @property
    def sizes(self) -> tuple[int, ...]:
        return tuple(sorted(self.levels, reverse=True))

    def __getitem__(self, size: int) -> VoxelMesh:
        try:
            return self.levels[size]
        except KeyError:
            raise VoxmodalError(f"no level of voxel size {size} (have {self.sizes})") from None

    def parents(self, fine: int, coarse: int) -> np.ndarray:
        """For each element of level ``fine``, its containing element of level ``coarse`` or -1."""
        ratio = _ratio(coarse, fine)
        cmesh = self[coarse]
        idx = self[fine].voxel_index // ratio
        inside = np.all(idx < np.array(cmesh.grid_shape), axis=1)
        out = np.full(len(idx), -1, dtype=np.int64)
        out[inside] = cmesh.element_grid[tuple(idx[inside].T)]
        return out

    def children(self, coarse: int, fine: int | None = None) -> np.ndarray:
        """(E_coarse, 8) element indices of each coarse voxel's octree children, -1 if empty.

        Children are listed in the brick's VTK corner order (child ``a`` sits at corner ``a``).
        ``fine`` defaults to ``coarse // 2``.
        """
        fine = coarse // 2 if fine is None else fine
        if _ratio(coarse, fine) != 2:
            raise VoxmodalError(f"children need levels a factor 2 apart, got {coarse} and {fine}")
        fmesh = self[fine]
        idx = 2 * self[coarse].voxel_index[:, None, :] + HEX_CORNERS[None]
        inside = np.all(idx < np.array(fmesh.grid_shape), axis=2)
        out = np.full(idx.shape[:2], -1, dtype=np.int64)
        out[inside] = fmesh.element_grid[tuple(idx[inside].T)]
        return out

    def region_nodes(self, name: str, size: int) -> np.ndarray:
        """Indices of the nodes of level ``size`` within one voxel edge of the named region.

        The tolerance lets a coarse level, whose blocky outline may stop short of a region at
        the muscle's tip, still find the nodes nearest to that attachment.
        """
        if name not in self.regions:
            raise VoxmodalError(f"no region {name!r} (have {sorted(self.regions)})")
        mesh = self[size]
        region = self.regions[name].grown(max(mesh.h)).tolerant(ROUND_OFF * min(mesh.h))
        return np.flatnonzero(region.contains(mesh.nodes))


def _ratio(coarse: int, fine: int) -> int:
    if coarse < fine or coarse % fine:
        raise VoxmodalError(f"voxel size {coarse} is not a multiple of {fine}")
    return coarse // fine


def block_mean(density: np.ndarray, size: int) -> np.ndarray:
    """Mean of ``density`` over size³ blocks, zero-padding the grid to a multiple of ``size``."""
    if size == 1:
        return density
    pad = [(0, (-n) % size) for n in density.shape]
    d = np.pad(density, pad)
    nx, ny, nz = (n // size for n in d.shape)
    return d.reshape(nx, size, ny, size, nz, size).mean(axis=(1, 3, 5))


def build_hierarchy(source: Volume | Segmentation | np.ndarray,
                    sizes: tuple[int, ...] = DEFAULT_SIZES, *, spacing=1e-3,
                    origin=(0.0, 0.0, 0.0), strict: bool = False) -> Hierarchy:
    """Build the voxel meshes of ``source`` at each voxel size in ``sizes``.

    ``source`` is a Volume (segmented with default settings), a Segmentation, or a boolean mask
    (then ``spacing``/``origin`` give its geometry, origin being voxel (0,0,0)'s centre). Each
    level keeps its largest face-connected part. With ``strict`` a level with voxels joined only
    by an edge or a vertex is refused.

    >>> h = build_hierarchy(np.ones((4, 4, 4), bool), sizes=(2, 1))
    >>> [h[s].n_elements for s in h.sizes], [h[s].n_nodes for s in h.sizes]
    ([8, 64], [27, 125])
    """
    if isinstance(source, Volume):
        source = segment(source)
    if isinstance(source, Segmentation):
        density, threshold = source.density, source.threshold
        spacing, origin, regions = source.spacing, source.origin, source.regions
        # The finest level is exactly the segmented mask (largest part already kept).
        finest = source.mask
    else:
        finest = np.asarray(source, dtype=bool)
        density, threshold, regions = finest.astype(np.float32), 0.5, {}
    if not sizes or any(int(s) != s or s < 1 for s in sizes):
        raise VoxmodalError(f"voxel sizes must be positive integers, got {sizes}")
    h = np.broadcast_to(np.asarray(spacing, dtype=float), (3,))
    direction = np.asarray(getattr(source, "direction", np.eye(3)), dtype=float)
    corner = np.asarray(origin, dtype=float) - direction @ (0.5 * h)
    levels, checks, dropped, seconds = {}, {}, {}, {}
    for s in sorted(set(int(s) for s in sizes), reverse=True):
        t0 = time.perf_counter()
        if s == 1:
            mask, lost = largest_component(finest)
        else:
            mask, lost = largest_component(block_mean(density, s) >= threshold)
        if not mask.any():
            raise VoxmodalError(f"voxel size {s}: no block reaches the threshold {threshold}")
        levels[s] = VoxelMesh.from_mask(mask, h * s, corner, voxel_size=s, direction=direction)
        seconds[s] = time.perf_counter() - t0
        checks[s] = check_mask(mask)
        dropped[s] = lost
        if len(checks[s].nonmanifold_nodes):
            msg = f"voxel size {s}: {checks[s].describe()}"
            if strict:
                raise VoxmodalError(msg)
            log.info(msg)
    return Hierarchy(levels, checks, dropped, seconds, tuple(h), tuple(corner), dict(regions))


def prolongation_matrix(hierarchy: Hierarchy, coarse: int, fine: int) -> tuple[sp.csr_matrix,
                                                                              int]:
    """Interpolation of nodal values from level ``coarse`` to level ``fine``.

    Each fine node takes the trilinear shape-function combination of the corner values of the
    coarse brick that contains it. Fine nodes in no coarse brick use the nearest brick's shape
    functions, extrapolated; their count is returned with the (N_fine, N_coarse) matrix.
    """
    cmesh, fmesh = hierarchy[coarse], hierarchy[fine]
    element, xi, outside = locate(cmesh, fmesh.nodes)
    weights = trilinear(xi)
    rows = np.repeat(np.arange(fmesh.n_nodes), 8)
    cols = cmesh.elements[element].ravel()
    P = sp.csr_matrix((weights.ravel(), (rows, cols)), shape=(fmesh.n_nodes, cmesh.n_nodes))
    return P, int(np.count_nonzero(outside))


def trilinear(xi: np.ndarray) -> np.ndarray:
    """(n, 8) trilinear shape functions at local coordinates ``xi`` (n, 3) in VTK node order."""
    c = HEX_CORNERS[None].astype(float)
    x = np.asarray(xi, dtype=float)[:, None, :]
    return np.prod(np.where(c == 1, x, 1.0 - x), axis=2)
