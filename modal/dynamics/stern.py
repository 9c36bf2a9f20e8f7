"""The Stern muscle-force model (paper Eq. 1): Hill's force–velocity law on a one-joint muscle.

Geometry (paper Fig. 2): the joint sits at distances B and C from the two attachments and α is
the angle between the bones, so the attachment distance is A = √(B² + C² − 2BC cos α) and the
paper's K_i = A/(B + C). Its rate is

    dK_i/dt = (1/K_i) · 1/(B/C + 2 + C/B) · sin α · α̇ ,

and a fraction Y of A_l (the distance when the contractile tissue has its rest length L0, i.e.
K_i = K_l) is contractile, so the contraction speed in muscle lengths per second is
−(dK_i/dt)/(Y K_l) (positive while shortening). Hill's relation (P + a)(v + b) = (P0l + a) b,
with b = j muscle lengths/s, then gives

    P = a · [(P0l/a + 1)/(v/b + 1) − 1],

where P0l is the isometric force at the current length (a Gaussian length–tension curve around
L0 times the activation). While lengthening (v < 0) the hyperbola would grow without bound as
v → −b; the eccentric force is capped at ``eccentric_max`` × P0l (≈ 1.8 in muscle physiology).

Anconeus defaults (order of magnitude, for the bundled phantom): B = 2 cm (epicondyle to joint
axis), C = 5 cm (joint axis to the ulnar insertion), rest angle 100°, maximum isometric force
60 N (physiological cross-section ≈ 2 cm² × 30 N/cm²), a/P0 = 0.25, j = 2.5 lengths/s (so the
maximum shortening speed b·P0/a is 10 lengths/s), Y = 0.8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voxmodal.fem.muscle import TENSION_WIDTH, force_velocity, length_tension


@dataclass(frozen=True)
class SternMuscle:
    B: float = 0.02
    C: float = 0.05
    rest_angle: float = np.deg2rad(100.0)
    max_isometric_force: float = 60.0
    a_ratio: float = 0.25          # a / P0l
    j: float = 2.5                 # b in muscle lengths per second
    Y: float = 0.8                 # contractile fraction of the attachment distance at L0
    tension_width: float = TENSION_WIDTH   # of the length–tension curve, in rest lengths
    eccentric_max: float = 1.8

    def K_i(self, alpha):
        B, C = self.B, self.C
        return np.sqrt(B**2 + C**2 - 2 * B * C * np.cos(alpha)) / (B + C)

    @property
    def K_l(self) -> float:
        return float(self.K_i(self.rest_angle))

    def K_i_rate(self, alpha, alpha_dot):
        B, C = self.B, self.C
        return np.sin(alpha) * alpha_dot / (self.K_i(alpha) * (B / C + 2 + C / B))

    def shortening_speed(self, alpha, alpha_dot):
        """Contractile speed in muscle (rest) lengths per second, positive when shortening."""
        return -self.K_i_rate(alpha, alpha_dot) / (self.Y * self.K_l)

    def isometric_force(self, alpha, activation=1.0):
        """P0l: activation × P0 × length–tension factor at angle α."""
        A, A_l = self.K_i(alpha), self.K_l
        contractile = (A - (1 - self.Y) * A_l) / (self.Y * A_l)   # current/rest length
        return activation * self.max_isometric_force * length_tension(contractile,
                                                                      self.tension_width)

    @property
    def max_shortening_speed(self) -> float:
        """The speed (lengths/s) at which P falls to zero: v_max = b P0l / a = j / a_ratio."""
        return self.j / self.a_ratio

    def force(self, alpha, alpha_dot, activation=1.0):
        """Muscle force P (N) from Eq. 1; zero beyond the maximum shortening speed."""
        v_over_b = self.shortening_speed(alpha, alpha_dot) / self.j
        return self.isometric_force(alpha, activation) * force_velocity(
            v_over_b, self.a_ratio, self.eccentric_max)


def stern_force(alpha, alpha_dot, activation=1.0, muscle: SternMuscle | None = None):
    """Force (N) of the Stern/Hill model for joint angle α (rad) and angular velocity α̇ (rad/s).

    >>> m = SternMuscle()
    >>> bool(np.isclose(stern_force(m.rest_angle, 0.0), m.max_isometric_force))
    True
    """
    return (muscle or SternMuscle()).force(alpha, alpha_dot, activation)


@dataclass(frozen=True)
class SternHistory:
    """A load amplitude history (N): the Stern force along a joint-angle history α(t).

    ``angle(t)`` gives α in radians; α̇ is taken by central differences of step ``h``.
    """

    angle: object
    activation: float = 1.0
    muscle: SternMuscle = SternMuscle()
    h: float = 1e-5

    def __call__(self, t):
        t = np.asarray(t, float)
        alpha = self.angle(t)
        alpha_dot = (self.angle(t + self.h) - self.angle(t - self.h)) / (2 * self.h)
        return self.muscle.force(alpha, alpha_dot, self.activation)
