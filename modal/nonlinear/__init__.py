"""modal.nonlinear — reduced models of large deformation, measured against the full
geometrically nonlinear reference of :mod:`fem.hyperelastic`.

* **reduced St. Venant–Kirchhoff** (Barbič & James 2005): a basis of linear modes, the load's
  static shape and their modal derivatives (:func:`nonlinear_basis`), on which the StVK energy
  is an exact quartic polynomial (:class:`ReducedStVK`), solved by Newton in r coordinates
  (:func:`solve_reduced_static`, :func:`integrate_reduced`);
* **the reduced active muscle** (:class:`ReducedActive`, :func:`train_active`): the active,
  fibre-reinforced neo-Hookean muscle of :mod:`fem.muscle` on a basis trained on the full
  reference's activation sweep, its force summed over a few hundred weighted bricks chosen by
  non-negative least squares (cubature, An, Kim & James 2008);
* **modal warping** (Choi & Ko 2005): the linear modal response, each node's displacement turned
  by the rotation its linearized rotation field implies (:class:`ModalWarping`).

A workflow on a soft cantilever under a large tip load:

>>> import numpy as np
>>> from voxmodal import fem, modal
>>> from voxmodal.fem.hyperelastic import solve_nonlinear
>>> mesh = fem.VoxelMesh.from_mask(np.ones((8, 1, 1), bool), 0.01)
>>> mat = fem.Material(E=1e5, nu=0.3, rho=1000.0)
>>> bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
...       .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.08), total=(0, 0, -0.02)))
>>> K, M = fem.assemble(mesh, mat)
>>> modes = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)
>>> basis = nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, derivative_modes=3)
>>> model = ReducedStVK.from_basis(mesh, mat, basis.vectors)
>>> q = solve_reduced_static(model, basis.vectors.T @ bc.forces.ravel()).q
>>> u = (basis.vectors @ q).reshape(-1, 3)
>>> ref = solve_nonlinear(mesh, mat, bc).displacement
>>> lin = fem.solve_static(mesh, mat, bc).displacement
>>> err = lambda v: np.linalg.norm(v - ref) / np.linalg.norm(ref)
>>> bool(err(u) < 0.05 < err(lin))      # reduced StVK within 5%, the linear model is not
True
"""

from .basis import (
    NonlinearBasis,
    mass_orthonormal,
    mass_pca,
    nonlinear_basis,
    quadratic_force,
    static_snapshots,
)
from .bubbles import bubble_basis
from .compare import MODELS, ReducedModels, compare_nonlinear, max_green_strain, snapshot_loads
from .cubature import ReducedActive, train_active
from .joint import ReducedJoint, train_joint
from .nnls import nnls_cubature
from .solve import (
    LinearModal,
    ReducedResponse,
    ReducedStatic,
    ReducedStepper,
    integrate_reduced,
    solve_reduced_static,
)
from .stvk import ReducedStVK
from .warping import ModalWarping, rotation_basis, warp

__all__ = [
    "MODELS", "LinearModal", "ModalWarping", "NonlinearBasis", "ReducedActive", "ReducedJoint",
    "ReducedModels",
    "ReducedResponse", "ReducedStVK", "ReducedStatic", "ReducedStepper", "bubble_basis",
    "compare_nonlinear", "nnls_cubature", "train_active", "train_joint",
    "integrate_reduced", "mass_orthonormal", "mass_pca", "max_green_strain", "nonlinear_basis",
    "quadratic_force", "rotation_basis", "snapshot_loads", "solve_reduced_static",
    "static_snapshots", "warp",
]
