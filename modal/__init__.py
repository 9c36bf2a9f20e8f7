"""voxmodal.modal — eigenmodes with SLEPc (:mod:`modal.eigen`) and the dynamic response by
modal superposition beside a direct-integration reference (:mod:`modal.dynamics`); the two
meet only in :class:`ModalBasis`.

A workflow (the README's, on a small bar):

>>> import numpy as np
>>> from voxmodal import fem, modal
>>> mesh = fem.VoxelMesh.from_mask(np.ones((10, 2, 2), bool), spacing=0.005)
>>> K, M = fem.assemble(mesh, fem.Material(E=20e3, nu=0.45, rho=1050.0))
>>> base = fem.select_nodes(mesh, plane_axis=0, at=0.0)
>>> bc = fem.BoundaryConditions.empty(mesh).fix(base)
>>> basis = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)
>>> bool(basis.freq_hz[0] > 0 and basis.residuals.max() < 1e-8)
True
"""

from .basis import ModalBasis
from .dynamics import (
    ComparisonRow,
    DirectSystem,
    Excitation,
    ModalModel,
    ModalStepper,
    Ramp,
    Response,
    Sampled,
    Sinusoid,
    Step,
    SternHistory,
    SternMuscle,
    central_difference_limit,
    compare,
    converged_reference,
    integrate_direct,
    max_error_at,
    modal_damping,
    omega_max_bound,
    relative_l2_error,
    static_capture,
    stern_force,
)
from .eigen import SOLVERS, distributed_eigenmodes, eigenmodes, prolong_modes

__all__ = [
    "ComparisonRow", "DirectSystem", "Excitation", "ModalBasis", "ModalModel", "ModalStepper",
    "Ramp", "Response", "SOLVERS", "Sampled", "Sinusoid", "Step", "SternHistory", "SternMuscle",
    "central_difference_limit", "compare", "converged_reference", "distributed_eigenmodes",
    "eigenmodes", "integrate_direct", "max_error_at", "modal_damping", "omega_max_bound",
    "prolong_modes", "relative_l2_error", "static_capture", "stern_force",
]
