"""The active muscle's cubature: Gauss points against whole bricks' worth, forces alone against
forces and tangent probes, and what a reduced force costs (#37).

Run: ``.venv/bin/python benchmarks/bench_cubature.py`` → ``results/cubature.json``.

A cantilevered bar of 6 × 2 × 2 bricks (1 cm, the plain brick, E = 100 kPa, ν = 0.45), its
fibres tilted in the x–z plane so that activation both shortens and bends it (σ_max = 20 kPa),
trained on static equilibria at a ∈ {0.3, 0.6, 1} (20 columns, 3 modal derivatives; seven are
the equilibria and the contracted tangent's four lowest modes, spanned exactly), then
compared with the full reference along a ramp it was not trained on: a rising to 1 over 50 ms,
100 ms in 2.5 ms steps, α = 20/s. Rows per (``probes``, ``rtol``): the cubature's ``points``
and ``bricks``, ``ramp_error`` (the largest ‖u − u_ref‖ over the ramp against the reference's
largest ‖u_ref‖), ``static_error`` at a = 0.45 (between the training activations). The row
``model = "all points"``: every Gauss point at its own weight, the basis's own error (the floor
the cubature can reach). ``force_us``: a reduced force evaluation, best of 200, one thread.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.hyperelastic import solve_nonlinear  # noqa: E402
from voxmodal.fem.muscle import ActiveMuscle  # noqa: E402
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear  # noqa: E402
from voxmodal.fem.threads import blas_threads  # noqa: E402
from voxmodal.modal.nonlinear import integrate_reduced, solve_reduced_static  # noqa: E402
from voxmodal.modal.nonlinear.cubature import ReducedActive, brick_points, train_active  # noqa: E402,E501

DT, STEPS, ALPHA = 2.5e-3, 40, 20.0


def ramp(t: float) -> float:
    return min(t / 0.05, 1.0)


def tilted_bar():
    mesh = fem.VoxelMesh.from_mask(np.ones((6, 2, 2), bool), 0.01)
    material = fem.Material(E=1e5, nu=0.45, rho=1060.0, element="q1")
    bc = fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
    fibre = np.array([1.0, 0.0, 0.3]) / np.linalg.norm([1.0, 0.0, 0.3])
    return mesh, material, bc, ActiveMuscle(np.tile(fibre, (mesh.n_elements, 1)), 0.0,
                                            sigma_max=2e4)


def force_microseconds(model: ReducedActive) -> float:
    q = np.full(model.size, 1e-3)
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        with blas_threads(1):
            model.force(q)
            best = np.inf
            for _ in range(20):
                t0 = time.perf_counter()
                for _ in range(10):
                    model.force(q)
                best = min(best, (time.perf_counter() - t0) / 10)
    finally:
        numba.set_num_threads(threads)
    return best * 1e6


def errors(model, mesh, u_ramp, u_static) -> dict:
    red = integrate_reduced(model, np.zeros(model.size), lambda t: 0.0, DT, STEPS,
                            alpha=ALPHA, activation=ramp)
    u = red.q @ model.basis.T
    q = solve_reduced_static(model.with_activation(0.45), np.zeros(model.size)).q
    return {"ramp_error": float(np.linalg.norm(u - u_ramp, axis=1).max()
                                / np.linalg.norm(u_ramp, axis=1).max()),
            "static_error": float(np.linalg.norm(model.basis @ q - u_static)
                                  / np.linalg.norm(u_static)),
            "force_us": force_microseconds(model)}


def main() -> None:
    mesh, material, bc, muscle = tilted_bar()
    K, M = fem.assemble(mesh, material)
    modes = modal.eigenmodes(K, M, 8, fixed_dofs=bc.fixed_dofs)
    full = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, DT, STEPS,
                               model=muscle.with_activation(1.0), alpha=ALPHA, activation=ramp)
    u_ramp = full.displacement.reshape(STEPS + 1, -1)
    u_static = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(0.45),
                               steps=2).displacement.ravel()
    rows = []
    for probes in (0, 1, 3):
        for rtol in (2e-3, 5e-4):
            model = train_active(mesh, material, bc, muscle, modes.vectors, modes.omega,
                                 activations=(0.3, 0.6, 1.0), size=20, derivative_modes=3,
                                 rtol=rtol, probes=probes)
            rows.append({"model": "cubature", "probes": probes, "rtol": rtol,
                         "points": model.n_points, "bricks": model.n_bricks,
                         "seconds": model.seconds.get("cubature"),
                         **errors(model, mesh, u_ramp, u_static)})
    every = ReducedActive.from_cubature(mesh, material, muscle.with_activation(1.0), model.basis,
                                        brick_points(np.arange(mesh.n_elements)),
                                        np.ones(8 * mesh.n_elements))
    rows.append({"model": "all points", "points": every.n_points, "bricks": every.n_bricks,
                 **errors(every, mesh, u_ramp, u_static)})
    save("cubature", rows)
    for r in rows:
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()})


if __name__ == "__main__":
    main()
