"""Load time histories: f(t) = Σ_j P_j a_j(t), spatial patterns P_j times scalar amplitudes.

Every history is evaluated at sample times and taken as piecewise linear between them, which is
exactly the load class the modal integrator of :mod:`modal.superpose` integrates without error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voxmodal.fem import VoxmodalError


@dataclass(frozen=True)
class Step:
    """``value`` from ``t0`` on (a "sudden external force", paper Fig. 9)."""

    value: float = 1.0
    t0: float = 0.0

    def __call__(self, t):
        return np.where(np.asarray(t) >= self.t0, self.value, 0.0)


@dataclass(frozen=True)
class Ramp:
    """0 before ``t0``, linear to ``value`` at ``t1``, constant after."""

    value: float = 1.0
    t0: float = 0.0
    t1: float = 0.1

    def __call__(self, t):
        s = np.clip((np.asarray(t, float) - self.t0) / (self.t1 - self.t0), 0.0, 1.0)
        return self.value * s


@dataclass(frozen=True)
class Sinusoid:
    """``amplitude · sin(2π f t + phase)`` (+ ``offset``)."""

    amplitude: float = 1.0
    freq_hz: float = 1.0
    phase: float = 0.0
    offset: float = 0.0

    def __call__(self, t):
        return self.offset + self.amplitude * np.sin(2 * np.pi * self.freq_hz * np.asarray(t)
                                                     + self.phase)


@dataclass(frozen=True)
class Sampled:
    """An arbitrary history, linear between samples and held constant past the ends."""

    times: tuple
    values: tuple

    def __post_init__(self):
        t = np.asarray(self.times, float)
        if t.ndim != 1 or len(t) != len(self.values) or len(t) < 2 or np.any(np.diff(t) <= 0):
            raise VoxmodalError("sampled history needs ≥ 2 strictly increasing times, one "
                                "value each")

    def __call__(self, t):
        return np.interp(np.asarray(t, float), self.times, self.values)


@dataclass(frozen=True, eq=False)
class Excitation:
    """Spatial load patterns (n_dofs, p) and one amplitude history per pattern."""

    patterns: np.ndarray
    histories: tuple

    def __post_init__(self):
        P = np.asarray(self.patterns, float)
        P = P[:, None] if P.ndim == 1 else P
        if P.shape[1] != len(self.histories):
            raise VoxmodalError(f"{P.shape[1]} load patterns but {len(self.histories)} histories")
        object.__setattr__(self, "patterns", P)

    def amplitudes(self, times: np.ndarray) -> np.ndarray:
        """(T, p) amplitudes at ``times``."""
        return np.stack([np.broadcast_to(h(times), np.shape(times)) for h in self.histories],
                        axis=-1).astype(float)

    def forces(self, times: np.ndarray) -> np.ndarray:
        """(T, n_dofs) nodal force vectors."""
        return self.amplitudes(times) @ self.patterns.T
