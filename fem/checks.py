"""Mesh checks: disconnected parts and voxels joined only by an edge or a vertex.

Such joints are mechanisms in FEM (a hinge with no bending stiffness). They are found from the
2×2×2 voxels around every lattice node: if the occupied ones are not face-connected among
themselves, the node is a non-manifold joint. A 256-entry table answers that per configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


def _connectivity_table() -> np.ndarray:
    """``table[c]`` is True when the occupied cells of 2×2×2 configuration ``c`` are split."""
    cells = [(a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1)]
    table = np.zeros(256, dtype=bool)
    for config in range(256):
        occupied = [i for i in range(8) if config >> i & 1]
        if not occupied:
            continue
        seen, stack = {occupied[0]}, [occupied[0]]
        while stack:
            i = stack.pop()
            for j in occupied:
                if j not in seen and sum(x != y for x, y in zip(cells[i], cells[j])) == 1:
                    seen.add(j)
                    stack.append(j)
        table[config] = len(seen) != len(occupied)
    return table


_SPLIT = _connectivity_table()


@dataclass(frozen=True)
class MeshCheck:
    """What :func:`check_mask` found: component sizes (largest first), non-manifold nodes."""

    component_sizes: tuple[int, ...]
    nonmanifold_nodes: np.ndarray  # (n, 3) lattice coordinates

    @property
    def ok(self) -> bool:
        return len(self.component_sizes) == 1 and len(self.nonmanifold_nodes) == 0

    def describe(self) -> str:
        parts = []
        if len(self.component_sizes) > 1:
            parts.append(f"{len(self.component_sizes)} disconnected parts of "
                         f"{list(self.component_sizes)} voxels")
        if len(self.nonmanifold_nodes):
            parts.append(f"{len(self.nonmanifold_nodes)} node(s) where voxels touch only by an "
                         f"edge or a vertex, e.g. lattice node {tuple(self.nonmanifold_nodes[0])}")
        return "; ".join(parts) or "ok"


def check_mask(mask: np.ndarray) -> MeshCheck:
    """Check a voxel mask for disconnected parts and edge/vertex-only joints.

    >>> m = np.zeros((2, 2, 1), bool); m[0, 0, 0] = m[1, 1, 0] = True
    >>> c = check_mask(m); c.component_sizes, len(c.nonmanifold_nodes)
    ((1, 1), 2)
    """
    mask = np.asarray(mask, dtype=bool)
    labels, n = ndimage.label(mask)
    sizes = tuple(sorted((int(s) for s in np.bincount(labels.ravel())[1:]), reverse=True))
    padded = np.pad(mask, 1).astype(np.uint8)
    nx, ny, nz = np.array(mask.shape) + 1
    config = np.zeros((nx, ny, nz), dtype=np.uint8)
    bit = 0
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                config |= padded[a:a + nx, b:b + ny, c:c + nz] << bit
                bit += 1
    return MeshCheck(sizes, np.argwhere(_SPLIT[config]))
