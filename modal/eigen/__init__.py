"""modal.eigen — the lowest eigenmodes of K φ = ω² M φ, every pair residual-checked.

One front door, :func:`eigenmodes`; the solvers are values (:data:`SOLVERS`, or an instance
such as ``BlockLanczos(block=32)``) that share one set-up and one check; the same check accepts
the distributed solve (:func:`distributed_eigenmodes`, under ``mpirun``).

A workflow:

>>> import numpy as np
>>> from voxmodal import fem
>>> from voxmodal.modal.eigen import eigenmodes, BlockLanczos
>>> mesh = fem.VoxelMesh.from_mask(np.ones((8, 2, 2), bool), spacing=0.01)
>>> K, M = fem.assemble(mesh, fem.Material(E=1e6, nu=0.3, rho=1000.0))
>>> held = fem.select_nodes(mesh, plane_axis=0, at=0.0)
>>> fixed = fem.BoundaryConditions.empty(mesh).fix(held).fixed_dofs
>>> ks = eigenmodes(K, M, 5, fixed_dofs=fixed)
>>> bl = eigenmodes(K, M, 5, fixed_dofs=fixed, method=BlockLanczos(block=4))
>>> bool(np.allclose(ks.omega, bl.omega, rtol=1e-9))
True
"""

from .gmg import GmgLobpcg
from .modes import CHECK_TOL, DEFAULT_TOL, eigenmodes
from .parallel import distributed_eigenmodes
from .solvers import (
    SOLVERS,
    Auto,
    BlockLanczos,
    KrylovSchur,
    Lobpcg,
    Problem,
    ScipyEigsh,
    SinvertGamg,
    SlepcLobpcg,
    solver_for,
)
from .warmstart import prolong_modes

__all__ = [
    "CHECK_TOL", "DEFAULT_TOL", "SOLVERS", "Auto", "BlockLanczos", "GmgLobpcg", "KrylovSchur",
    "Lobpcg", "Problem",
    "ScipyEigsh", "SinvertGamg", "SlepcLobpcg", "distributed_eigenmodes", "eigenmodes",
    "prolong_modes", "solver_for",
]
