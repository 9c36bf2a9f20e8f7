"""Skeletal muscle as a continuum: Hill's curves and the active, fibre-reinforced material law.

The curves are the ones the Stern model (:mod:`modal.dynamics.stern`) uses for the whole
muscle, here per fibre: the length–tension factor f_L(λ) = exp(−((λ − 1)/w)²) of the fibre
stretch λ (w = 0.5 rest lengths) and the force–velocity factor of Hill's hyperbola.

The material (:class:`ActiveMuscle`, the ``"active"`` model of :mod:`fem.hyperelastic`) is the
compressible neo-Hookean matrix of the :class:`~fem.Material` (μ, λ) plus a fibre term along
each brick's reference fibre direction a₀. Hill's curves act on the fibres' force, i.e. on
their nominal (first Piola–Kirchhoff) stress

    P_f(λ) = a · σ_max · f_L(λ) + σ_max · P₁ (exp(P₂(λ − 1)) − 1)   (the second for λ > 1 only),

and the Kirchhoff stress along the fibre is τ_f = λ P_f (Blemker, Pinsky & Delp 2005: the
Cauchy fibre stress σ_max f λ/λ_ofl at J = 1, λ_ofl = 1), so that S_f = τ_f(λ)/λ² · a₀ ⊗ a₀ with
λ² = a₀·C a₀: hyperelastic for a fixed activation a (W_f = ∫ P_f dλ), with a symmetric
tangent. At rest (λ = 1, J = 1) the fibres carry exactly a · σ_max, and f_L's flat top gives
the active fibre no stiffness there: with τ_f = a σ_max f_L instead (a Cauchy stress on the
Hill curve) the fibre force would fall as the fibre lengthens — a negative stiffness of
−a σ_max, three times the matrix's E, that made the fully activated muscle at rest unstable.
Parameters after Blemker et al. (J. Biomech. 38: 657): specific tension σ_max = 0.3 MPa,
passive fibre P₁ = 0.05, P₂ = 6.6; their matrix is nearly incompressible, which the ``nu`` of
the material sets (the default scene's 0.49).

>>> round(float(length_tension(1.0)), 6), round(float(length_tension(1.5)), 6)
(1.0, 0.367879)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import VoxmodalError

#: the width of the length–tension curve, in rest lengths (the Stern model's too)
TENSION_WIDTH = 0.5
SIGMA_MAX = 0.3e6
PASSIVE_P1 = 0.05
PASSIVE_P2 = 6.6


def length_tension(stretch, width: float = TENSION_WIDTH):
    """Hill's length–tension factor f_L = exp(−((λ − 1)/w)²): 1 at the rest length."""
    return np.exp(-(((np.asarray(stretch, float) - 1.0) / width) ** 2))


def force_velocity(v_over_b, a_ratio: float, eccentric_max: float):
    """Hill's force–velocity factor P/P0l = [(1/r + 1)/(v/b + 1) − 1] r for shortening speed
    v (in units of b, positive shortening; r = a/P0l), 0 beyond the maximum speed, capped at
    ``eccentric_max`` while lengthening (the hyperbola grows without bound as v → −b).

    >>> float(force_velocity(0.0, 0.25, 1.8)), float(force_velocity(4.0, 0.25, 1.8))
    (1.0, 0.0)
    """
    v = np.asarray(v_over_b, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        hill = a_ratio * ((1.0 / a_ratio + 1.0) / (v + 1.0) - 1.0)
    hill = np.where(v <= -1.0, np.inf, hill)
    return np.clip(hill, 0.0, eccentric_max)


@dataclass(frozen=True, eq=False)
class ActiveMuscle:
    """The fibre term of the active muscle: unit reference ``fibres`` (n_e, 3), one per brick
    (world axes) — a zero row for a brick without fibres, which stays the passive matrix (a
    tendon, say) — the ``activation`` a ∈ [0, 1] and the law's constants (module docstring).

    >>> m = ActiveMuscle(np.array([[1.0, 0, 0]]), activation=0.5)
    >>> m.params().tolist()
    [0.5, 300000.0, 0.5, 0.05, 6.6]
    """

    fibres: np.ndarray
    activation: float = 0.0
    sigma_max: float = SIGMA_MAX
    tension_width: float = TENSION_WIDTH
    passive_p1: float = PASSIVE_P1
    passive_p2: float = PASSIVE_P2

    def __post_init__(self) -> None:
        f = np.asarray(self.fibres, float)
        if f.ndim != 2 or f.shape[1] != 3:
            raise VoxmodalError(f"fibres: expected one 3-vector per brick, got shape {f.shape}")
        norm = np.linalg.norm(f, axis=1)
        wrong = ~np.isfinite(norm) | ((np.abs(norm - 1.0) > 1e-6) & (norm != 0.0))
        if np.any(wrong):
            bad = int(np.flatnonzero(wrong)[0])
            raise VoxmodalError(f"fibres[{bad}] = {f[bad].tolist()}: expected a unit vector "
                                "(or zeros: no fibres there)")
        if len(f) and not norm.any():
            raise VoxmodalError("fibres: every brick's is zero: no brick can contract")
        object.__setattr__(self, "fibres", np.ascontiguousarray(f))
        if not 0.0 <= float(self.activation) <= 1.0:
            raise VoxmodalError(f"activation = {self.activation}: allowed 0 … 1")
        for name, low, high in (("sigma_max", 0.0, 2e6), ("tension_width", 0.05, 5.0),
                                ("passive_p1", 0.0, 10.0), ("passive_p2", 0.0, 50.0)):
            value = float(getattr(self, name))
            if not low <= value <= high:
                raise VoxmodalError(f"active muscle {name} = {value:g}: allowed {low:g} … "
                                    f"{high:g}")

    def params(self) -> np.ndarray:
        """(a, σ_max, w, P₁, P₂) for the compiled stress."""
        return np.array([self.activation, self.sigma_max, self.tension_width, self.passive_p1,
                         self.passive_p2], float)

    def with_activation(self, activation: float) -> ActiveMuscle:
        """This muscle at another activation (validated alike)."""
        return replace(self, activation=float(activation))

    def fibre_stress(self, stretch):
        """τ_f(λ) = λ P_f(λ), Pa: the fibres' Kirchhoff stress at stretch ``stretch``."""
        lam = np.asarray(stretch, float)
        passive = np.where(lam > 1.0, self.passive_p1 * np.expm1(self.passive_p2 * (lam - 1.0)),
                           0.0)
        return lam * self.sigma_max * (self.activation * length_tension(lam, self.tension_width)
                                       + passive)
