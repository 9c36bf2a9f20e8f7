"""Closed surfaces to voxels: the inclusion rule and its checks.

A voxel is tissue when its centre lies inside the surface (VTK's stencil, a parity test). The
grid puts voxel faces, never centres, on the surface's bounding box: centres on a face would
count that whole face layer in (+28% for a 10 × 6 × 4 mm box at 1 mm), so an axis-aligned box
whose sides are multiples of the spacing comes out exact, and elsewhere a voxel is wrong only
where the surface passes within half a diagonal of its centre. Refused: a spacing that leaves
the body fewer than :data:`MIN_SURFACE_VOXELS` voxels across, and voxels whose volume differs
from the volume the surface encloses by more than half a voxel layer along its faces (a box's
worst case is a quarter): a self-intersecting, nested or inconsistently oriented surface,
which the inside test and the enclosed volume read differently.
"""

from __future__ import annotations

import logging

import numpy as np

from .errors import VoxmodalError

#: fewest voxels a voxelized surface's body may span across its thinnest side
MIN_SURFACE_VOXELS = 4
log = logging.getLogger(__name__)


def read_closed_surface(src: str):
    """The surface in ``src`` as triangles (a ``pyvista.PolyData``), refused in one line when
    it cannot be read, has no faces or is not closed."""
    import pyvista as pv

    try:
        surf = pv.read(src)
    except Exception as exc:  # VTK reader errors
        raise VoxmodalError(f"{src}: cannot read surface ({exc})") from None
    if not isinstance(surf, pv.PolyData):
        surf = surf.extract_surface(algorithm="dataset_surface")
    surf = surf.triangulate().clean()
    if surf.n_cells == 0:
        raise VoxmodalError(f"{src}: the surface has no faces")
    if surf.n_open_edges:
        raise VoxmodalError(f"{src}: the surface is not closed ({surf.n_open_edges} open edges)")
    return surf


def voxel_grid(surf, spacing: float, pad: int, src: str) -> tuple[list[int], np.ndarray]:
    """The grid's voxel counts and its first voxel's centre (metres): ``pad`` voxels beyond the
    surface's bounding box on each side, voxel faces on the box.

    >>> import pyvista as pv
    >>> dims, centre = voxel_grid(pv.Box(bounds=(0, 4, 0, 4, 0, 8)), 1.0, 2, "box")
    >>> dims, centre.tolist()
    ([8, 8, 12], [-1.5, -1.5, -1.5])
    """
    lo, hi = np.asarray(surf.bounds[::2]), np.asarray(surf.bounds[1::2])
    thinnest = float((hi - lo).min())
    if thinnest < MIN_SURFACE_VOXELS * spacing:
        raise VoxmodalError(f"{src}: surface_spacing {spacing:g} m leaves the body "
                            f"{thinnest / spacing:.2g} voxels across its thinnest side "
                            f"({thinnest:.3g} m); need at least {MIN_SURFACE_VOXELS}: use at "
                            f"most {thinnest / MIN_SURFACE_VOXELS:.3g} m")
    dims = [int(np.ceil(x - 1e-9)) + 2 * pad for x in (hi - lo) / spacing]
    return dims, lo - (pad - 0.5) * spacing


def check_inside_volume(surf, data: np.ndarray, spacing: float, src: str) -> None:
    """Refuse voxels ``data`` whose volume the surface's enclosed volume cannot explain (more
    than half a voxel layer along its faces apart); log both."""
    voxels, own = float(data.sum()) * spacing**3, abs(float(surf.volume))
    if abs(voxels - own) > 0.5 * surf.area * spacing:
        raise VoxmodalError(f"{src}: voxelized to {voxels:.3g} m³ where the surface encloses "
                            f"{own:.3g} m³, more than half a voxel layer along its faces can "
                            "explain: is it self-intersecting, nested, or its faces "
                            "inconsistently oriented?")
    log.info("%s: %d voxels, %.4g m³ (the surface encloses %.4g m³)", src, int(data.sum()),
             voxels, own)
