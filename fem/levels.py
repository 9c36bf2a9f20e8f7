"""The multigrid's levels on the voxel hierarchy: which voxel sizes the cycle runs over, each
level's free DOFs, and the prolongations between them (the octree's exact trilinear
interpolation, restricted to the free DOFs of both levels) — shared by the serial cycle
(:class:`fem.multigrid.Multigrid`) and the distributed one (:class:`fem.pcmg.DistributedMultigrid`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.sparse as sp

from .hierarchy import Hierarchy, prolongation_matrix

#: the cycle descends until a level has at most this many free DOF (its factor is cheap,
#: and the coarse correction still resolves the thin sheet): on the phantom the levels
#: [1, 2, 4, 8] at 1x (8: 1,302 DOF). Level 16 (228 DOF) below them cost iterations (2x, 50
#: modes: 25 → 30 distributed, 4x: 31 → 44); stopping at 4 (8,274 DOF) took the same time at
#: 1x (83.9 against 84.0 s serially, 80.9 against 79.8 s on 2 ranks)
COARSEST_DOFS = 2000


def cycle_sizes(h: Hierarchy, fine: int, fixed_nodes) -> list[int]:
    """The multigrid's levels from ``fine`` down (at least two): each coarser level of
    ``h`` until one has at most :data:`COARSEST_DOFS` free DOF. ``fixed_nodes(size)`` gives
    a level's held nodes.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> h = fem.build_hierarchy(np.ones((32, 16, 16), bool), sizes=(8, 4, 2, 1), spacing=0.01)
    >>> cycle_sizes(h, 1, lambda s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9))   # 2: 3,888 DOF
    [1, 2, 4]
    """
    sizes = [s for s in sorted(h.sizes) if s >= fine]
    levels = sizes[:2]
    for s in sizes[2:]:
        coarsest = levels[-1]
        if 3 * (h[coarsest].n_nodes - len(np.unique(fixed_nodes(coarsest)))) <= COARSEST_DOFS:
            break
        levels.append(s)
    return levels


def free_dofs(n_nodes: int, fixed_nodes) -> np.ndarray:
    """The DOFs of the nodes not in ``fixed_nodes``."""
    held = np.zeros(n_nodes, bool)
    held[np.asarray(fixed_nodes, np.int64)] = True
    return np.flatnonzero(np.repeat(~held, 3))



def level_transfers(h: Hierarchy, sizes, fixed_nodes: Mapping[int, np.ndarray]):
    """(free DOFs per level, prolongations between them) over ``sizes`` (fine to coarse): a
    coarse DOF no free fine DOF interpolates from is dropped (held): it would make the
    Galerkin operator singular and take no residual.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> h = fem.build_hierarchy(np.ones((4, 2, 2), bool), sizes=(2, 1), spacing=0.01)
    >>> held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    >>> free, P = level_transfers(h, (1, 2), held)
    >>> [len(f) for f in free], P[0].shape   # 36 and 8 free nodes
    ([108, 24], (108, 24))
    """
    free = [free_dofs(h[sizes[0]].n_nodes, fixed_nodes[sizes[0]])]
    transfers = []
    for i in range(len(sizes) - 1):
        P3 = sp.kron(prolongation_matrix(h, sizes[i + 1], sizes[i])[0], sp.identity(3),
                     format="csr")
        candidates = free_dofs(h[sizes[i + 1]].n_nodes, fixed_nodes[sizes[i + 1]])
        P = P3[free[i]][:, candidates].tocsc()
        P.eliminate_zeros()
        used = np.diff(P.indptr) > 0
        free.append(candidates[used])
        transfers.append(P[:, used].tocsr())
    return free, transfers
