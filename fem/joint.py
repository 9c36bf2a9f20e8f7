"""A joint for the muscle's insertion: a rigid bone segment turning about a fixed axis.

The origin stays on its bone (held); the insertion's nodes ride on the other segment, which
turns about the joint's axis (unit ``axis`` through ``centre``) by δ from the rest pose:

    x ↦ c + R(δ)(x − c),   u_D(δ) = (R(δ) − I)(x − c),

R the rotation by δ about the axis (Rodrigues). The joint angle α is the angle at the axis
between the two attachments' centroids, α = ``rest_angle`` + δ, so that δ > 0 opens the joint
and stretches a muscle spanning it. :func:`elbow_joint` places the axis as the Stern model
(:mod:`modal.dynamics.stern`) does: at distance B from the origin and C from the insertion, in
the body's plane.

The moment the muscle exerts on the segment about the axis (:meth:`Joint.moment`) comes from
the supports' reactions g (the force the segment applies to the insertion's nodes):
M = −n · Σᵢ (xᵢ + uᵢ − c) × gᵢ. By virtual work it is −dW/dδ for a hyperelastic body at
equilibrium, W its strain energy (tested): a passive muscle resists being stretched (M < 0 for
δ > 0), an activated one pulls the joint closed.

>>> import numpy as np
>>> R = rotation((0.0, 0.0, 1.0), np.pi / 2)
>>> np.round(R @ [1.0, 0.0, 0.0], 12).tolist()
[0.0, 1.0, 0.0]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bc import BoundaryConditions
from .errors import VoxmodalError
from .hyperelastic import solve_nonlinear
from .material import Material
from .mesh import VoxelMesh


def rotation(axis, angle: float) -> np.ndarray:
    """The 3 × 3 rotation by ``angle`` (rad, right-handed) about the direction ``axis``."""
    n = np.asarray(axis, float)
    n = n / np.linalg.norm(n)
    k = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


@dataclass(frozen=True, eq=False)
class Joint:
    """The insertion's ``nodes`` carried by a segment turning about ``axis`` (unit) through
    ``centre`` (m, world); ``rest_angle`` (rad) the joint angle of the rest shape.

    >>> mesh = VoxelMesh.from_mask(np.ones((2, 1, 1), bool), 0.01)
    >>> tip = np.flatnonzero(np.isclose(mesh.nodes[:, 0], 0.02))
    >>> j = Joint(np.zeros(3), np.array([0.0, 0.0, 1.0]), tip, np.pi)
    >>> np.round(j.displacement(mesh, np.pi)[0], 12).tolist()   # half a turn: x → −x
    [-0.04, 0.0, 0.0]
    """

    centre: np.ndarray
    axis: np.ndarray
    nodes: np.ndarray
    rest_angle: float

    def __post_init__(self):
        axis = np.asarray(self.axis, float)
        if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) == 0:
            raise VoxmodalError(f"joint axis {self.axis!r}: need three finite numbers, not "
                                "all zero")
        if np.asarray(self.centre, float).shape != (3,) or len(self.nodes) == 0:
            raise VoxmodalError("joint: need a centre (3 numbers) and at least one node")
        object.__setattr__(self, "axis", axis / np.linalg.norm(axis))
        object.__setattr__(self, "centre", np.asarray(self.centre, float))
        object.__setattr__(self, "nodes", np.asarray(self.nodes, np.int64))

    def displacement(self, mesh: VoxelMesh, delta: float) -> np.ndarray:
        """(len(nodes), 3): the insertion's displacement with the joint turned by ``delta``
        (rad) from the rest pose."""
        arm = mesh.nodes[self.nodes] - self.centre
        return arm @ (rotation(self.axis, delta) - np.eye(3)).T

    def conditions(self, mesh: VoxelMesh, bc: BoundaryConditions,
                   delta: float) -> BoundaryConditions:
        """``bc`` with the insertion's nodes held at :meth:`displacement` (``delta``)."""
        return bc.fix(self.nodes, values=self.displacement(mesh, delta))

    def prescribed(self, mesh: VoxelMesh, bc: BoundaryConditions, delta):
        """A function of the load factor (or time) s → the prescribed values (n_nodes, 3):
        ``bc``'s, with the insertion turned by ``delta(s)`` (a callable) or s · ``delta``."""
        turn = delta if callable(delta) else (lambda s: s * float(delta))

        def values(s):
            out = np.asarray(bc.values, float).copy()
            out[self.nodes] = self.displacement(mesh, turn(s))
            return out
        return values

    def moment(self, mesh: VoxelMesh, u, reactions) -> float:
        """The moment (N·m) the muscle exerts on the segment about the axis, positive opening
        the joint: −n · Σ (x + u − c) × g over the insertion's nodes, ``reactions`` g
        (n_nodes, 3) the supports' forces on the body (internal force less the load)."""
        u = np.asarray(u, float).reshape(-1, 3)
        arm = mesh.nodes[self.nodes] + u[self.nodes] - self.centre
        g = np.asarray(reactions, float).reshape(-1, 3)[self.nodes]
        return float(-self.axis @ np.cross(arm, g).sum(axis=0))


def elbow_joint(mesh: VoxelMesh, origin, insertion, to_origin: float, to_insertion: float,
                axis=None, side: int = 1) -> Joint:
    """The joint whose axis lies ``to_origin`` (B, m) from the origin's centroid and
    ``to_insertion`` (C, m) from the insertion's, perpendicular to ``axis`` (default: the
    body's thinnest principal direction, the normal of a sheet-like muscle), on the ``side``
    (±1) of the attachments' line, (centre − origin) along ``side`` · axis × (insertion −
    origin). The joint's own axis is oriented so that a positive turn opens it. Raises in one
    line when no triangle has those sides.

    >>> mesh = VoxelMesh.from_mask(np.ones((6, 2, 1), bool), 0.01)
    >>> o, i = (np.flatnonzero(np.isclose(mesh.nodes[:, 0], x)) for x in (0.0, 0.06))
    >>> j = elbow_joint(mesh, o, i, 0.03, 0.05)
    >>> round(float(np.degrees(j.rest_angle)), 3)          # the sides 3, 5, 6
    93.823
    """
    o, i = (mesh.nodes[np.asarray(n, np.int64)].mean(axis=0) for n in (origin, insertion))
    length = float(np.linalg.norm(i - o))
    b, c = float(to_origin), float(to_insertion)
    if not (b > 0 and c > 0 and abs(b - c) < length < b + c):
        raise VoxmodalError(f"joint: distances {b * 1e3:.4g} mm (origin) and {c * 1e3:.4g} mm "
                            f"(insertion) make no triangle with the attachments "
                            f"{length * 1e3:.4g} mm apart")
    if side not in (1, -1):
        raise VoxmodalError(f"joint side {side!r}: allowed 1 or -1")
    if axis is None:
        x = mesh.nodes - mesh.nodes.mean(axis=0)
        axis = np.linalg.eigh(x.T @ x)[1][:, 0]
    n = np.asarray(axis, float) / np.linalg.norm(axis)
    along = (i - o) - n * (n @ (i - o))
    if np.linalg.norm(along) < 1e-9 * length:
        raise VoxmodalError("joint: the axis is parallel to the line between the attachments")
    e1 = along / np.linalg.norm(along)
    e2 = side * np.cross(n, e1)
    x1 = (b**2 - c**2 + length**2) / (2 * length)       # the centre's foot along the line
    centre = o + x1 * e1 + np.sqrt(b**2 - x1**2) * e2
    arms = o - centre, i - centre
    turn = np.cross(*arms)               # the axis along which turning the insertion opens α
    rest = np.arctan2(np.linalg.norm(turn), arms[0] @ arms[1])
    return Joint(centre, turn / np.linalg.norm(turn), insertion, float(rest))


class JointStopped(VoxmodalError):
    """A turn of the joint the reference cannot follow: ``angle_deg``, the angle it reached."""

    def __init__(self, message: str, angle_deg: float):
        super().__init__(message)
        self.angle_deg = angle_deg


def joint_sides(joint: Joint, angles_deg) -> tuple[list[float], list[float]]:
    """``angles_deg`` split into the closing ones (below the rest angle, nearest first) and
    the opening ones (above it, nearest first); the rest angle itself is in neither.

    >>> joint_sides(Joint(np.zeros(3), np.array([0.0, 0, 1]), [0], np.radians(100)),
    ...             [60, 140, 90, 100])
    ([90.0, 60.0], [140.0])
    """
    rest = float(np.degrees(joint.rest_angle))
    closing = sorted((float(x) for x in angles_deg if x < rest - 1e-9), reverse=True)
    return closing, sorted(float(x) for x in angles_deg if x > rest + 1e-9)


def turn_joint(mesh: VoxelMesh, material: Material, bc: BoundaryConditions, muscle,
               joint: Joint, activation: float, angles_deg, start) -> list[np.ndarray]:
    """The equilibria (n_nodes, 3) with the joint turned from its rest angle to each of
    ``angles_deg`` (one side of it, nearest first: :func:`joint_sides`) at the constant
    ``activation`` of the :class:`~fem.muscle.ActiveMuscle` ``muscle``, by continuation
    (:func:`fem.hyperelastic.solve_nonlinear`) from ``start``, an equilibrium at the rest
    angle (``bc`` holding the joint's nodes). Raises :class:`JointStopped`, naming the angle
    reached, where the reference stops (a passive muscle pushed shorter, say)."""
    if not len(angles_deg):
        return []
    deltas = np.radians(np.asarray(angles_deg, float)) - joint.rest_angle
    last = float(deltas[-1])
    reached = [0.0]
    try:
        res = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(1.0), steps=4,
                              stops=[float(d / last) for d in deltas[:-1]],
                              prescribed=joint.prescribed(mesh, bc, last),
                              activation=lambda s: activation, start=start,
                              progress=lambda s: reached.__setitem__(0, s))
    except VoxmodalError as exc:
        angle = float(np.degrees(joint.rest_angle + reached[0] * last))
        raise JointStopped(f"the joint turned at activation {activation:g} toward "
                           f"{float(angles_deg[-1]):g}° stops at {angle:.1f}° ({exc})",
                           angle) from None
    return [res.displacement_at(d / last) for d in deltas]
