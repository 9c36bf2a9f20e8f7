"""ModalBasis: verified eigenpairs of K φ = ω² M φ, with the metadata to reproduce them."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class ModalBasis:
    """Mass-normalized modes (Φᵀ M Φ = I), ascending.

    Attributes
    ----------
    omega : (k,) rad/s (rigid-body modes are reported as 0)
    vectors : (n_dofs, k), zeros on fixed DOFs
    residuals : (k,) relative residual ‖Kφ − λMφ‖ / (|λ|‖Mφ‖), or ‖Kφ‖/(‖K‖‖φ‖) for rigid modes
    n_rigid : number of leading rigid-body (ω ≈ 0) modes
    meta : solver, options, tolerances, timings, converged count, ...
    """

    omega: np.ndarray
    vectors: np.ndarray
    residuals: np.ndarray
    n_rigid: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def freq_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)

    @property
    def eigenvalues(self) -> np.ndarray:
        return self.omega**2

    @property
    def n_modes(self) -> int:
        return len(self.omega)

    def truncated(self, k: int) -> ModalBasis:
        """The first ``k`` modes."""
        return ModalBasis(self.omega[:k], self.vectors[:, :k], self.residuals[:k],
                          min(self.n_rigid, k), {**self.meta, "truncated_from": self.n_modes})

    def arrays(self) -> dict[str, np.ndarray]:
        return {"omega": self.omega, "vectors": self.vectors, "residuals": self.residuals,
                "n_rigid": np.array(self.n_rigid), "meta": np.array(json.dumps(self.meta))}

    @classmethod
    def from_arrays(cls, arrays) -> ModalBasis:
        return cls(np.asarray(arrays["omega"]), np.asarray(arrays["vectors"]),
                   np.asarray(arrays["residuals"]), int(arrays["n_rigid"]),
                   json.loads(str(arrays["meta"])))
