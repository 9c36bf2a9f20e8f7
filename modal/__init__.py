"""voxmodal.modal — eigenmodes with SLEPc, modal superposition, direct-integration reference."""

from .basis import ModalBasis
from .eigen import eigenmodes

__all__ = ["ModalBasis", "eigenmodes"]
