"""scikit-fem's hexahedral elasticity assembly on a voxel mesh (benchmark/test baseline only)."""

from __future__ import annotations

import numpy as np

# scikit-fem's MeshHex corner order, written as indices into the VTK order of fem.mesh
SKFEM_FROM_VTK = [0, 3, 1, 4, 2, 7, 5, 6]


def skfem_stiffness(mesh, lam: float, mu: float):
    """K of ``mesh`` assembled by scikit-fem (ElementHex1, 2×2×2 Gauss), DOFs interleaved."""
    from skfem import Basis, ElementHex1, ElementVector, MeshHex, asm
    from skfem.models.elasticity import linear_elasticity

    m = MeshHex(np.ascontiguousarray(mesh.nodes.T),
                np.ascontiguousarray(mesh.elements[:, SKFEM_FROM_VTK].T))
    basis = Basis(m, ElementVector(ElementHex1()), intorder=3)
    return asm(linear_elasticity(lam, mu), basis).tocsr()
