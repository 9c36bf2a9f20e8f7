"""Test problems for the eigen-solvers: clamped square beams, with a dense reference."""

import numpy as np
import scipy.linalg as la

from voxmodal.fem import BoundaryConditions, Material, VoxelMesh, assemble, select_nodes
from voxmodal.fem.sparse import submatrix


def beam(n: int, length_per_width: int = 6, width: float = 0.01, rho=1000.0, E=1e6, nu=0.3,
         element: str = "q1-incompatible"):
    h = width / n
    mesh = VoxelMesh.from_mask(np.ones((length_per_width * n, n, n), bool), spacing=h)
    K, M = assemble(mesh, Material(E=E, nu=nu, rho=rho, element=element))
    clamp = BoundaryConditions.empty(mesh).fix(select_nodes(mesh, plane_axis=0, at=0.0))
    return mesh, K, M, clamp.fixed_dofs


def dense_reference(K, M, fixed_dofs):
    free = np.setdiff1d(np.arange(K.shape[0]), fixed_dofs)
    return la.eigh(K[free][:, free].toarray(), M[free][:, free].toarray(), eigvals_only=True)


def free_system(K, M, fixed):
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    return free, submatrix(K, free), submatrix(M, free)


def gmg_box(n=8, mesh=False, material=None):
    """A box held at x = 0 with its multigrid: (K, M, multigrid, fixed DOFs[, finest mesh])."""
    from voxmodal import fem

    material = Material() if material is None else material
    h = fem.build_hierarchy(np.ones((2 * n, n // 2, n // 2), bool), sizes=(4, 2, 1),
                            spacing=0.005)
    held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    K, M = fem.assemble(h[1], material)
    mg = fem.Multigrid.of(h, material, held)
    fixed = np.setdiff1d(np.arange(h[1].n_dofs), mg.free[0])
    return (K, M, mg, fixed, h[1]) if mesh else (K, M, mg, fixed)
