"""Use the hierarchy: coarse modes, interpolated by the coarse bricks' shape functions, start
the eigen-solve of the next finer level; the coarse pencil's lumped mass for such a start."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from voxmodal.fem import Hierarchy, prolongation_matrix

from ..basis import ModalBasis


def prolong_modes(hierarchy: Hierarchy, basis: ModalBasis, coarse: int, fine: int,
                  fixed_dofs=None) -> np.ndarray:
    """(n_fine_dofs, k) coarse mode shapes interpolated onto level ``fine``, zero where fixed."""
    P, _ = prolongation_matrix(hierarchy, coarse, fine)
    X = sp.kron(P, sp.identity(3), format="csr") @ basis.vectors
    if fixed_dofs is not None:
        X[np.asarray(fixed_dofs)] = 0.0
    return X


def lumped_galerkin_mass(P, mass: np.ndarray) -> np.ndarray:
    """The coarse start's lumped mass: the row sums of |P|ᵀM|P|, |P|ᵀ(M(|P|·1)) for the
    prolongation P and the fine level's lumped ``mass`` — the row sums of the Galerkin mass
    PᵀMP wherever P interpolates (P ≥ 0). The prolongation extrapolates where a thin sheet
    leaves a coarse voxel partly empty (weights down to −19 at 4× from 8×), and PᵀMP's own row
    sums went negative there; with |P| none can. (Its diagonal scaled to the total, HRZ, is
    positive too but a worse start: 21 fine iterations at 2× against 19.) Under MPI, this
    rank's rows of P (and of ``mass``) give this rank's share of every coarse row: the ranks'
    shares summed are the whole.

    >>> import scipy.sparse as sp
    >>> P = sp.csr_matrix(np.array([[1.0, 0.0], [0.5, 0.5], [-0.5, 1.5]]))
    >>> lumped_galerkin_mass(P, np.array([2.0, 2.0, 2.0]))
    array([5., 7.])
    """
    A = abs(P)
    return np.asarray(A.T @ (mass * np.asarray(A @ np.ones(A.shape[1])).ravel())).ravel()
