"""What keeps the reduced active muscle off the activation ramp (#37): each suspect measured.

Run: ``.venv/bin/python benchmarks/bench_active_ramp.py [--level 8] [--element q1-sri]
[--nu 0.49]`` → ``results/active_ramp.json``. The ramp of :mod:`bench_active` (a rising to 1
in 50 ms, 100 ms in 1 ms steps, α = 20/s) on the phantom, every reduced model on every Gauss
point (no cubature). Rows (``rel_error``: the largest ‖u − u_ref‖ over time against the
reference's largest ‖u_ref‖; ``projection_error``: the reference's states' distance from the
basis's span, the same way):

* ``reference``: the full reference against itself with 0.5 ms steps (``dt``) and with a ramp
  1% longer (``ramp``): how much the reference moves;
* ``trained``: the basis of :func:`modal.nonlinear.train_active` as ``bench_active`` trains it
  (30 columns), stepped at 1 ms and at 0.25 ms: whether the reduced stepping is converged;
* ``own states``: a basis spanning the reference ramp's own states exactly (every other one,
  50 columns, Gram–Schmidt on the vectors): the Galerkin error with the trajectory in the span;
* ``cut steps``: how many of the reference's 1 ms steps were halved (Newton diverged there).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_active import ALPHA, DT, DURATION, RAMP, TRAINING, problem, training_ramp  # noqa: E402
from common import save  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.continuum import points_per_brick  # noqa: E402
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear  # noqa: E402
from voxmodal.modal.nonlinear import integrate_reduced, train_active  # noqa: E402
from voxmodal.modal.nonlinear.basis import exact_pca  # noqa: E402
from voxmodal.modal.nonlinear.cubature import ReducedActive, brick_points  # noqa: E402


def run(level: int, element: str, nu: float) -> list[dict]:
    mesh, material, bc, muscle, _, _ = problem(level, element, nu)
    m = fem.lumped_mass_vector(mesh, material)
    n = int(round(DURATION / DT))

    def full(dt, ramp_s):
        k = int(round(DURATION / dt))
        res = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, dt, k,
                                  model=muscle.with_activation(1.0), alpha=ALPHA,
                                  activation=lambda t: min(t / ramp_s, 1.0))
        return res.displacement.reshape(k + 1, -1)[::k // n], res

    u_ref, ref = full(DT, RAMP)
    scale = np.linalg.norm(u_ref, axis=1).max()

    def error(u):
        return float(np.linalg.norm(u - u_ref, axis=1).max() / scale)

    def every_point(U, dt=DT):
        nq = points_per_brick(material)
        model = ReducedActive.from_cubature(mesh, material, muscle.with_activation(1.0), U,
                                            brick_points(np.arange(mesh.n_elements), nq),
                                            np.ones(nq * mesh.n_elements))
        sub = int(round(DT / dt))
        red = integrate_reduced(model, np.zeros(model.size), lambda t: 0.0, dt, n * sub,
                                alpha=ALPHA, activation=lambda t: min(t / RAMP, 1.0))
        projected = (u_ref @ (m[:, None] * U)) @ U.T
        return {"rel_error": error(red.q[::sub] @ U.T), "columns": U.shape[1],
                "projection_error": error(projected)}

    rows = [{"case": "reference", "variant": "dt", "dt": DT / 2,
             "rel_error": error(full(DT / 2, RAMP)[0])},
            {"case": "reference", "variant": "ramp", "ramp_s": RAMP * 1.01,
             "rel_error": error(full(DT, RAMP * 1.01)[0])},
            {"case": "cut steps", "steps": n, "cut": int((ref.substeps > 1).sum()),
             "most_substeps": int(ref.substeps.max())}]
    K, M = fem.assemble(mesh, material)
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    states, activations = training_ramp(mesh, material, bc, muscle, 1.0)
    trained = train_active(mesh, material, bc, muscle, modes.vectors, modes.omega,
                           activations=TRAINING, size=30, states=states,
                           state_activations=activations).basis
    for dt in (DT, DT / 4):
        rows.append({"case": "trained", "dt": dt, **every_point(trained, dt)})
    own = u_ref[2::2].T.copy()
    own[bc.fixed_dofs] = 0.0
    rows.append({"case": "own states", "dt": DT,
                 **every_point(own @ exact_pca(own, m, range(own.shape[1]), own.shape[1]))})
    return [{"level": level, "element": element, "nu": nu, **r} for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=8, choices=(16, 8, 4))
    parser.add_argument("--element", default="q1-sri", choices=fem.element.ELEMENTS)
    parser.add_argument("--nu", type=float, default=0.49)
    args = parser.parse_args()
    rows = run(args.level, args.element, args.nu)
    save("active_ramp", rows)
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
