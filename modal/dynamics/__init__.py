"""modal.dynamics — loads, the Stern muscle force, modal superposition and its reference.

Loads are spatial patterns times scalar histories (:class:`Excitation`); the Stern model
(paper Eq. 1) is one such history. :class:`ModalModel` integrates the modal equations exactly
for piecewise-linear loads (with an optional static correction) and streams frames through
:class:`ModalStepper`; :func:`integrate_direct` is the full-system reference (Newmark, central
difference, the paper's scheme) and :func:`compare` measures one against the other.

A workflow:

>>> import numpy as np
>>> from voxmodal import fem, modal
>>> mesh = fem.VoxelMesh.from_mask(np.ones((6, 2, 2), bool), spacing=0.01)
>>> mat = fem.Material(E=1e6, nu=0.3, rho=1000.0)
>>> K, M = fem.assemble(mesh, mat)
>>> bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
...       .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.06), total=(0, 0, -1e-3)))
>>> basis = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)
>>> load = Excitation(bc.forces.ravel(), (Step(1.0),))
>>> res = ModalModel(basis, load, alpha=50.0, K=K, fixed_dofs=bc.fixed_dofs,
...                  static_correction=True).simulate(np.linspace(0, 2.0, 201))
>>> static = fem.solve_static(mesh, mat, bc).displacement
>>> bool(np.allclose(res.displacement[-1], static, atol=1e-9 * np.abs(static).max()))
True
"""

from .compare import ComparisonRow, compare, converged_reference
from .direct import DirectSystem, central_difference_limit, integrate_direct, omega_max_bound
from .loads import Excitation, Ramp, Sampled, Sinusoid, Step
from .response import Response, max_error_at, relative_l2_error
from .stern import SternHistory, SternMuscle, stern_force
from .superpose import ModalModel, ModalStepper, modal_damping, static_capture

__all__ = [
    "ComparisonRow", "DirectSystem", "Excitation", "ModalModel", "ModalStepper", "Ramp",
    "Response", "Sampled", "Sinusoid", "Step", "SternHistory", "SternMuscle",
    "central_difference_limit", "compare", "converged_reference", "integrate_direct",
    "max_error_at", "modal_damping", "omega_max_bound", "relative_l2_error", "static_capture",
    "stern_force",
]
