"""The active study's joint (``analysis.active.joint_angles_deg``): the insertion on the forearm
segment, turning about the elbow axis (:func:`fem.joint.elbow_joint`, placed by the Stern
muscle's B and C of ``load.muscle``), the origin held on its bone.

The full reference holds the insertion at the rest shape's angle and sweeps the activation
(isometric: the moment the muscle exerts on the forearm at each asked activation), then, at the
largest activation, turns the joint from there to each asked angle, closing and opening (two
continuations at constant activation). Each row carries the moment about the axis, the Stern
model's (its isometric force times its moment arm: the paper's one-dimensional muscle, for
comparison), the belly's shortening and bulging and the volume change. A sweep that stops is a
row that says where and why (a passive muscle pushed shorter: its Newton fails, presumably
as the sheet buckles).
"""

from __future__ import annotations

import time

import numpy as np

from voxmodal import fem, modal

from .table import format_table


def stern_moment(stern, alpha: float, activation: float) -> float:
    """The Stern muscle's moment on the forearm (N·m, positive opening) at the joint angle
    ``alpha`` (rad): −P(α) · B C sin α / A(α), A the attachments' distance."""
    arm = stern.B * stern.C * np.sin(alpha) / np.sqrt(
        stern.B**2 + stern.C**2 - 2 * stern.B * stern.C * np.cos(alpha))
    return float(-stern.isometric_force(alpha, activation) * arm)


def joint_study(runner, mesh, material, free, muscle, origin, insertion, asked,
                angles_deg) -> dict:
    """The isometric moments at ``asked`` activations and the joint turned to ``angles_deg``
    at the largest, on the ``free`` conditions (origin held) with the insertion held by the
    joint: ``{"rest_angle_deg", "centre_m", "axis", "rows", "seconds"}``."""
    from voxmodal.fem.fibres import belly_measures
    from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear, volume_change
    from voxmodal.fem.joint import JointStopped, elbow_joint, joint_sides, turn_joint

    stern = modal.SternMuscle(**runner.spec["load"]["muscle"])
    try:
        joint = elbow_joint(mesh, origin, insertion, stern.B, stern.C)
    except fem.VoxmodalError as exc:
        raise fem.VoxmodalError(f"analysis.active.joint_angles_deg (load.muscle B, C): "
                                f"{exc}") from None
    held = free.fix(joint.nodes)
    top = max(asked)

    def row(u, a, angle_deg, **extra):
        model = muscle.with_activation(a)
        alpha = np.radians(angle_deg)
        return {"activation": a, "angle_deg": float(angle_deg),
                "moment": joint.moment(mesh, u, internal_force(mesh, material, u, model)),
                "stern_moment": stern_moment(stern, alpha, a),
                "volume_change": volume_change(mesh, u), "converged": True,
                **belly_measures(mesh, u, origin, insertion), **extra}

    t0 = time.perf_counter()
    iso = solve_nonlinear(mesh, material, held, model=muscle.with_activation(top), steps=4,
                          stops=[a / top for a in asked if a < top])
    rest = np.degrees(joint.rest_angle)
    rows = [row(iso.displacement_at(a / top), a, rest,
                case="isometric") for a in asked]
    for side in joint_sides(joint, angles_deg):
        try:
            shapes = turn_joint(mesh, material, held, muscle, joint, top, side, iso.displacement)
        except JointStopped as exc:
            rows.append({"case": "joint", "activation": top, "angle_deg": side[-1],
                         "converged": False, "stopped_at_deg": exc.angle_deg,
                         "note": str(exc)})
            continue
        rows += [row(u, top, x, case="joint") for x, u in zip(side, shapes)]
    return {"rest_angle_deg": float(rest), "centre_m": joint.centre.tolist(),
            "axis": joint.axis.tolist(), "rows": rows, "seconds": time.perf_counter() - t0}


def joint_table(value: dict) -> str:
    """One row per activation and angle."""
    rows = [[r["case"], f"{r['activation']:g}", f"{r['angle_deg']:.1f}",
             *((f"{r['moment']:+.4f}", f"{r['stern_moment']:+.4f}", f"{r['shortening']:.2%}",
                f"{r['volume_change']:+.2%}") if r["converged"] else
               (f"stopped at {r['stopped_at_deg']:.1f}", "", "", ""))]
            for r in value["rows"]]
    return (f"the joint: the insertion turning about the elbow axis (rest angle "
            f"{value['rest_angle_deg']:.1f} deg), moments on the forearm, positive opening\n"
            + format_table(["case", "activation", "angle deg", "moment N m",
                            "Stern N m", "shortening", "volume change"], rows))
