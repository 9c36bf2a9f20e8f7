"""Use the hierarchy: coarse modes, interpolated by the coarse bricks' shape functions, start
the eigen-solve of the next finer level."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fem import Hierarchy, prolongation_matrix

from ..basis import ModalBasis


def prolong_modes(hierarchy: Hierarchy, basis: ModalBasis, coarse: int, fine: int,
                  fixed_dofs=None) -> np.ndarray:
    """(n_fine_dofs, k) coarse mode shapes interpolated onto level ``fine``, zero where fixed."""
    P, _ = prolongation_matrix(hierarchy, coarse, fine)
    X = sp.kron(P, sp.identity(3), format="csr") @ basis.vectors
    if fixed_dofs is not None:
        X[np.asarray(fixed_dofs)] = 0.0
    return X
