"""Studies on the phantom's attachments that the CLI and the scene runner share: the static
force series simulated on one LOD and shown on another, and the coarse-to-fine mapping error."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

import fem


@dataclass(frozen=True, eq=False)
class StaticSeries:
    """Displacements (one per force) on the shown level, from a solve on the simulated level."""

    forces: tuple[float, ...]
    simulated: int
    shown: int
    displacements: list[np.ndarray]        # on the shown level's nodes
    results: list[fem.StaticResult]        # the solves on the simulated level
    extrapolated_nodes: int                # shown nodes outside every simulated brick


def attachments(h: fem.Hierarchy, size: int) -> tuple[np.ndarray, np.ndarray]:
    if not {"origin", "insertion"} <= set(h.regions):
        raise fem.VoxmodalError("this needs 'origin' and 'insertion' regions (the phantom has "
                                "them; other volumes name theirs in a scene file)")
    return h.region_nodes("origin", size), h.region_nodes("insertion", size)


def map_to(h: fem.Hierarchy, u: np.ndarray, simulated: int, shown: int):
    """Displacement on level ``shown`` by the simulated bricks' shape functions."""
    if simulated == shown:
        return u, 0
    P, outside = fem.prolongation_matrix(h, simulated, shown)
    return P @ u, outside


def static_series(h: fem.Hierarchy, forces, material: fem.Material, simulated: int,
                  shown: int, direction=None) -> StaticSeries:
    mesh = h[simulated]
    fixed, loaded = attachments(h, simulated)
    base = fem.attachment_conditions(mesh, fixed, loaded, 1.0, direction)
    out, results, outside = [], [], 0
    with fem.StaticSolver(mesh, material, base) as solver:
        for force in forces:
            bc = fem.attachment_conditions(mesh, fixed, loaded, force, direction)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # callers report the strain
                res = solver.solve(bc)
            u, outside = map_to(h, res.displacement, simulated, shown)
            out.append(u)
            results.append(res)
    return StaticSeries(tuple(forces), simulated, shown, out, results, outside)


def auto_scale(displacements, mesh: fem.VoxelMesh, fraction: float = 0.15) -> float:
    """Display factor making the largest displacement ``fraction`` of the body's size."""
    peak = max(float(np.abs(u).max()) for u in displacements)
    size = float(np.ptp(mesh.nodes, axis=0).max())
    return fraction * size / peak if peak > 0 else 1.0
