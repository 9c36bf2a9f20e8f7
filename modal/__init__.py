"""voxmodal.modal — eigenmodes with SLEPc, modal superposition, direct-integration reference."""

from .basis import ModalBasis
from .direct import DirectSystem, integrate_direct, omega_max_bound
from .eigen import eigenmodes
from .loads import Excitation, Ramp, Sampled, Sinusoid, Step
from .response import Response, max_error_at, relative_l2_error
from .stern import SternHistory, SternMuscle, stern_force
from .superpose import ModalModel, ModalStepper, modal_damping, static_capture
from .warmstart import prolong_modes

__all__ = [
    "DirectSystem", "Excitation", "ModalBasis", "ModalModel", "ModalStepper", "Ramp",
    "Response", "Sampled", "Sinusoid", "Step", "SternHistory", "SternMuscle", "eigenmodes",
    "integrate_direct", "max_error_at", "modal_damping", "omega_max_bound", "prolong_modes",
    "relative_l2_error", "static_capture", "stern_force",
]
