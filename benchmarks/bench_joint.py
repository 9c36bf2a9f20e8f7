"""The active muscle on a turning joint: the full reference over the activation and the joint
range (#37, item 3).

Run: ``.venv/bin/python benchmarks/bench_joint.py [--level 8] [--element q1-sri] [--nu 0.499]
[--dynamics]`` → rows merged into ``results/joint.json`` (one run per level, element and ν).
The bundled phantom at one level, its origin held on its bone, its insertion riding on the
forearm segment, which turns about the elbow axis (:func:`fem.joint.elbow_joint`: 2 cm from
the origin and 5 cm from the insertion, the Stern model's B and C, in the muscle's plane; the
rest shape's joint angle 110.3°), fibres the harmonic field from origin to insertion.

Rows:

* ``case = "isometric"``: the joint at its rest angle, the activation swept to 1
  (continuation and Newton, :func:`fem.hyperelastic.solve_nonlinear`), a row per
  a ∈ {0.25, 0.5, 1};
* ``case = "joint"``: at a ∈ {0, 1} (``--turned-at``), from that equilibrium, the joint
  turned to each angle of the default scene's range (60° … 140°, every 10°) at constant
  activation (two sweeps, closing and opening; a sweep that stops says at which angle);
* ``case = "elbow"`` (``--dynamics``): the full dynamics (implicit Newmark, Newton per step,
  1 ms steps, α = 20/s) of the activation rising to 1 in 50 ms at the rest angle, then the
  joint opening to 140° by 150 ms and closing to 60° by 300 ms (smooth profiles).

Fields: ``activation``, ``angle_deg``, ``moment`` (N·m, the muscle's on the forearm about the
axis, positive opening: :meth:`fem.joint.Joint.moment`), ``stern_moment`` (the Stern model's
isometric force at that angle times its moment arm, B C sin α / A, for comparison: a
one-dimensional muscle of 60 N), ``volume_change``, ``converged``, ``seconds``; the elbow row
``seconds_per_step``, ``steps_cut`` and the moment's range.

``--reduced`` adds ``case = "reduced-joint"`` rows: the reduced active muscle on the joint
(:func:`modal.nonlinear.joint.train_joint`, trained at a ∈ {0.25, 0.5, 1} × 60°, 80°, 100°,
120°, 140°) at untrained states (a ∈ {0.75, 1} at the rest angle, 70°, 90°, 130°):
``rel_error`` against the full equilibrium (‖·‖ over ‖u‖, and ``rel_error_beyond_lift`` over
the deformation beyond the lift), ``moment`` against ``full_moment``, ``seconds`` of the
reduced static solve; and a ``reduced-joint cost`` row.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_active import NU, problem  # noqa: E402
from common import save_run  # noqa: E402

from voxmodal import fem  # noqa: E402
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear, volume_change  # noqa: E402
from voxmodal.fem.joint import JointStopped, elbow_joint, joint_sides, turn_joint  # noqa: E402
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear  # noqa: E402
from voxmodal.modal.dynamics.stern import SternMuscle  # noqa: E402

ACTIVATIONS = (0.25, 0.5, 1.0)
ANGLES_DEG = tuple(range(60, 141, 10))
DT, ALPHA, RAMP, OPEN, CLOSE = 1e-3, 20.0, 0.05, 0.15, 0.30
#: the reduced joint model's training states and the untrained ones it is measured at
TRAIN_ACTIVATIONS, TRAIN_ANGLES_DEG = (0.25, 0.5, 1.0), (60, 80, 100, 120, 140)
TEST_ACTIVATIONS, TEST_ANGLES_DEG = (0.75, 1.0), (70, 90, 130)


def stern_moment(stern: SternMuscle, alpha: float, activation: float) -> float:
    arm = stern.B * stern.C * np.sin(alpha) / np.sqrt(stern.B**2 + stern.C**2
                                                      - 2 * stern.B * stern.C * np.cos(alpha))
    return float(-stern.isometric_force(alpha, activation) * arm)


def state_row(mesh, material, muscle, joint, stern, u, activation, angle_deg) -> dict:
    model = muscle.with_activation(activation)
    moment = joint.moment(mesh, u, internal_force(mesh, material, u, model))
    alpha = np.radians(angle_deg)
    return {"activation": activation, "angle_deg": float(angle_deg), "moment": moment,
            "stern_moment": stern_moment(stern, alpha, activation),
            "volume_change": volume_change(mesh, u), "converged": True}


def isometric(mesh, material, bc, muscle, joint, stern):
    t0 = time.perf_counter()
    res = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(1.0), steps=4,
                          stops=list(ACTIVATIONS[:-1]))
    seconds = time.perf_counter() - t0
    rows, shapes = [], {}
    for a in ACTIVATIONS:
        u = res.displacements[int(np.argmin(abs(res.loads - a)))]
        shapes[a] = u
        rows.append({"case": "isometric", **state_row(mesh, material, muscle, joint, stern, u,
                                                      a, np.degrees(joint.rest_angle)),
                     "seconds": seconds})
    return rows, shapes


def turned(mesh, material, bc, muscle, joint, stern, activation, start, angles_deg):
    """The joint turned from the rest angle through ``angles_deg`` (one side) at a constant
    activation, from the equilibrium ``start`` (:func:`fem.joint.turn_joint`)."""
    t0 = time.perf_counter()
    try:
        shapes = turn_joint(mesh, material, bc, muscle, joint, activation, angles_deg, start)
    except JointStopped as exc:
        return [{"case": "joint", "activation": activation, "converged": False,
                 "note": str(exc), "stopped_at_deg": exc.angle_deg,
                 "toward_deg": float(angles_deg[-1]), "seconds": time.perf_counter() - t0}]
    seconds = time.perf_counter() - t0
    return [{"case": "joint", **state_row(mesh, material, muscle, joint, stern, u, activation,
                                          angle), "seconds": seconds}
            for angle, u in zip(angles_deg, shapes)]


def smooth(t, t0, t1):
    """0 before t0, 1 after t1, a smooth step (zero rate at both ends) between."""
    x = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return x - np.sin(2 * np.pi * x) / (2 * np.pi)


def elbow(mesh, material, bc, muscle, joint, stern) -> dict:
    open_by = np.radians(max(ANGLES_DEG)) - joint.rest_angle
    close_by = np.radians(min(ANGLES_DEG)) - joint.rest_angle
    turn = lambda t: open_by * smooth(t, RAMP, OPEN) + (close_by - open_by) * smooth(  # noqa: E731
        t, OPEN, CLOSE)
    n = int(round(CLOSE / DT))
    try:
        res = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, DT, n,
                                  model=muscle.with_activation(1.0), alpha=ALPHA,
                                  activation=lambda t: min(t / RAMP, 1.0),
                                  prescribed=joint.prescribed(mesh, bc, turn))
    except fem.VoxmodalError as exc:
        return {"case": "elbow", "converged": False, "note": str(exc)}
    moments = [joint.moment(mesh, u, internal_force(mesh, material, u, muscle.with_activation(
        min(t / RAMP, 1.0)))) for t, u in zip(res.times, res.displacement)]
    return {"case": "elbow", "activation": 1.0, "converged": True,
            "seconds_per_step": res.seconds / n, "steps": n,
            "steps_cut": int((res.substeps > 1).sum()), "most_substeps": int(res.substeps.max()),
            "moment_min": float(min(moments)), "moment_max": float(max(moments)),
            "moment_end": float(moments[-1]),
            "volume_change_max": float(max(abs(volume_change(mesh, u))
                                           for u in res.displacement))}


def reduced_rows(mesh, material, bc, muscle, joint, origin, insertion) -> list[dict]:
    """The reduced active muscle on the joint (:func:`modal.nonlinear.joint.train_joint`),
    trained at a ∈ TRAIN_ACTIVATIONS × TRAIN_ANGLES_DEG, against the full reference at
    untrained activations and angles."""
    from voxmodal import modal
    from voxmodal.fem.fibres import harmonic_fibres
    from voxmodal.modal.nonlinear.joint import joint_equilibria, lift_fields, train_joint

    K, M = fem.assemble(mesh, material)
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs).vectors
    chi = harmonic_fibres(mesh, origin, insertion).potential
    t0 = time.perf_counter()
    reduced = train_joint(mesh, material, bc, muscle, joint, chi, modes,
                          activations=TRAIN_ACTIVATIONS, angles_deg=TRAIN_ANGLES_DEG)
    rows = [{"case": "reduced-joint cost", "seconds": time.perf_counter() - t0,
             "columns": reduced.size, "cubature_points": reduced.model.n_points,
             "fit_error": reduced.model.fit_error, **{f"{k}_seconds": v for k, v in
                                                      reduced.model.seconds.items()}}]
    V = lift_fields(mesh, joint, chi)
    for a, delta, u in joint_equilibria(mesh, material, bc, muscle, joint, TEST_ACTIVATIONS,
                                        TEST_ANGLES_DEG):
        res = reduced.solve(a, delta)
        at = reduced.with_activation(a).with_turn(delta)
        moved = at.displacement(res.q)
        beyond = u - (V @ at.coordinates(np.zeros(at.size))[at.size:]).reshape(-1, 3)
        full = joint.moment(mesh, u, internal_force(mesh, material, u,
                                                    muscle.with_activation(a)))
        rows.append({"case": "reduced-joint", "activation": a,
                     "angle_deg": float(np.degrees(joint.rest_angle + delta)),
                     "rel_error": float(np.linalg.norm(moved - u) / np.linalg.norm(u)),
                     "rel_error_beyond_lift": float(np.linalg.norm(moved - u)
                                                    / np.linalg.norm(beyond)),
                     "moment": at.moment(res.q), "full_moment": full,
                     "moment_error": abs(at.moment(res.q) - full) / abs(full),
                     "seconds": res.seconds, "newton_iterations": res.iterations,
                     "converged": True})
    return rows


def run(level: int, element: str, nu: float, dynamics: bool,
        turned_at=(0.0, 1.0), reduced: bool = False) -> list[dict]:
    mesh, material, bc, muscle, origin, insertion = problem(level, element, nu)
    stern = SternMuscle()
    joint = elbow_joint(mesh, origin, insertion, stern.B, stern.C)
    held = bc.fix(joint.nodes)
    rows, shapes = isometric(mesh, material, held, muscle, joint, stern)
    rest = np.degrees(joint.rest_angle)
    for a in turned_at:
        start = shapes.get(a, np.zeros((mesh.n_nodes, 3)))
        for side in joint_sides(joint, ANGLES_DEG):
            rows += turned(mesh, material, held, muscle, joint, stern, a, start, side)
    if dynamics:
        rows.append(elbow(mesh, material, held, muscle, joint, stern))
    if reduced:
        rows += reduced_rows(mesh, material, held, muscle, joint, origin, insertion)
    common = {"level": level, "element": element, "nu": nu, "n_bricks": mesh.n_elements,
              "n_dofs": mesh.n_dofs, "rest_angle_deg": float(rest)}
    return [{**common, **r} for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=8, choices=(16, 8, 4, 2))
    parser.add_argument("--element", default="q1-sri", choices=fem.element.ELEMENTS)
    parser.add_argument("--nu", type=float, default=0.499, help="Poisson ratio of the matrix")
    parser.add_argument("--dynamics", action="store_true", help="add the elbow dynamics row")
    parser.add_argument("--turned-at", type=float, nargs="+", default=[0.0, 1.0],
                        choices=[0.0, 1.0], help="activations the joint is turned at")
    parser.add_argument("--reduced", action="store_true",
                        help="add the reduced active muscle on the joint")
    args = parser.parse_args()
    new = run(args.level, args.element, args.nu, args.dynamics, args.turned_at, args.reduced)
    save_run("joint", new, lambda r: (r["level"], r["element"], r.get("nu", NU))
             == (args.level, args.element, args.nu))
    for r in new:
        print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()
               if k != "note"} | ({"note": r["note"][:120]} if "note" in r else {}))


if __name__ == "__main__":
    main()
