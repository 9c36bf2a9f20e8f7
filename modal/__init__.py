"""voxmodal.modal — eigenmodes with SLEPc, modal superposition, direct-integration reference."""
