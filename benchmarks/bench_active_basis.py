"""What the reduced active muscle's basis holds, and what its ramp error is made of (#37).

Run: ``.venv/bin/python benchmarks/bench_active_basis.py [--level 8]`` →
``results/active_basis.json``.

The phantom, material, fibres, training and ramp of :mod:`bench_active` (the plain brick), the
reduced model on **every** Gauss point at its own weight (no cubature: the basis alone). Rows
``case = "basis"`` per construction and ``size``:

* ``mass-pca``: the candidates (rest modes, the rest force's shape, modal derivatives, the
  static equilibria and the training ramp's states) mass-PCA'd — :func:`train_active`'s basis
  before it spanned anything exactly;
* ``exact equilibria``: the static equilibria spanned exactly, the rest mass-PCA'd;
* ``exact equilibria + contracted modes``: also the four lowest modes of the tangent at full
  activation (:func:`modal.nonlinear.basis.deformed_modes`): :func:`train_active`'s default.

Fields: ``ramp_error`` (the largest ‖u − u_ref‖ over the 50 ms ramp against the reference's
largest ‖u_ref‖), ``projection_error`` (the reference's states' distance from the span, same
scale), ``static_error`` (the largest over a ∈ {0.1, 0.25, 0.5, 1} of ‖u − u_ref‖/‖u_ref‖),
``lowest_hz`` (the reduced tangent's lowest vibration at the full activation's equilibrium;
negative where that tangent is indefinite: an unstable direction, −√|ω²|/2π).
``size = null``: every independent candidate. The row ``case = "reference"``: the full
reference's own ``lowest_hz`` and ``dt_error``, its ramp at 1 ms against the same ramp at
0.25 ms steps (same scale): how far the reference itself is from converged in time.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).parent))
import bench_active as base  # noqa: E402
from common import save  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear, tangent  # noqa: E402
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear  # noqa: E402
from voxmodal.modal.nonlinear import integrate_reduced, solve_reduced_static  # noqa: E402
from voxmodal.modal.nonlinear.basis import deformed_modes, nonlinear_basis  # noqa: E402
from voxmodal.modal.nonlinear.cubature import (  # noqa: E402
    TANGENT_MODES,
    ReducedActive,
    brick_points,
)

SIZES = (30, 40, 60, None)
CONSTRUCTIONS = {"mass-pca": (False, 0), "exact equilibria": (True, 0),
                 "exact equilibria + contracted modes": (True, TANGENT_MODES)}


def ramp(t: float) -> float:
    return min(t / base.RAMP, 1.0)


def run(level: int) -> list[dict]:
    mesh, material, bc, muscle, _, _ = base.problem(level, "q1")
    full_muscle = muscle.with_activation(1.0)
    K, M = fem.assemble(mesh, material)
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    m = fem.lumped_mass_vector(mesh, material)
    sweep = solve_nonlinear(mesh, material, bc, model=full_muscle, steps=4,
                            stops=list(base.TRAINING[:-1]))
    equilibria = {a: sweep.displacements[int(np.argmin(abs(sweep.loads - a)))].ravel()
                  for a in base.TRAINING}
    tests = {a: equilibria[a] if a in equilibria else solve_nonlinear(
        mesh, material, bc, model=muscle.with_activation(a), steps=4).displacement.ravel()
        for a in base.ACTIVATIONS}
    states, _ = base.training_ramp(mesh, material, bc, muscle, 1.0)
    n = int(round(base.DURATION / base.DT))
    u_ref = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, base.DT, n, model=full_muscle,
                                alpha=base.ALPHA, activation=ramp).displacement.reshape(n + 1, -1)
    scale = np.linalg.norm(u_ref, axis=1).max()
    fine = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, base.DT / 4, 4 * n,
                               model=full_muscle, alpha=base.ALPHA, activation=ramp)
    Kt = tangent(mesh, material, equilibria[1.0].reshape(-1, 3), full_muscle)
    lowest = modal.eigenmodes(Kt, sp.diags(m), 1, fixed_dofs=bc.fixed_dofs).omega[0]
    rows = [{"case": "reference", "lowest_hz": float(lowest / (2 * np.pi)),
             "dt_error": float(np.linalg.norm(fine.displacement.reshape(4 * n + 1, -1)[::4]
                                              - u_ref, axis=1).max() / scale)}]
    rest = -internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)), full_muscle)
    drive = replace(bc, forces=bc.forces + rest)
    snapshots = np.column_stack([equilibria[a] for a in base.TRAINING] +
                                [s for s in states.T if np.abs(s).max() > 0])
    contracted = deformed_modes(mesh, material, bc, full_muscle, equilibria[1.0], TANGENT_MODES)
    for name, (exact, k) in CONSTRUCTIONS.items():
        for size in SIZES:
            U = nonlinear_basis(mesh, material, drive, modes.vectors, modes.omega, 4, size=size,
                                model=muscle.with_activation(0.0), snapshots=snapshots,
                                exact_snapshots=len(base.TRAINING) if exact else 0,
                                tangent_modes=contracted[:, :k]).vectors
            row = evaluate(mesh, material, full_muscle, U, m, u_ref, tests, equilibria[1.0])
            rows.append({"case": "basis", "construction": name, "size": size,
                         "columns": U.shape[1], **row})
            print(rows[-1], flush=True)
    return [{"level": level, "element": "q1", **r} for r in rows]


def evaluate(mesh, material, muscle, U, m, u_ref, tests, contracted_state) -> dict:
    """The basis ``U`` on every Gauss point: its ramp, equilibria and lowest vibration."""
    every = ReducedActive.from_cubature(mesh, material, muscle, U,
                                        brick_points(np.arange(mesh.n_elements)),
                                        np.ones(8 * mesh.n_elements))
    n = len(u_ref) - 1
    red = integrate_reduced(every, np.zeros(every.size), lambda t: 0.0, base.DT, n,
                            alpha=base.ALPHA, activation=ramp)
    scale = np.linalg.norm(u_ref, axis=1).max()
    projected = (u_ref @ (m[:, None] * U)) @ U.T
    static = []
    for a, u in tests.items():
        q = solve_reduced_static(every.with_activation(a), np.zeros(every.size)).q
        static.append(np.linalg.norm(U @ q - u) / np.linalg.norm(u))
    q1 = U.T @ (m * contracted_state)
    lowest = np.linalg.eigvalsh(every.tangent(q1))[0]
    return {"ramp_error": float(np.linalg.norm(red.q @ U.T - u_ref, axis=1).max() / scale),
            "projection_error": float(np.linalg.norm(u_ref - projected, axis=1).max() / scale),
            "static_error": float(max(static)),
            "lowest_hz": signed_hz(lowest)}


def signed_hz(eigenvalue: float) -> float:
    """ω/2π of an eigenvalue ω² of the tangent, negative where ω² < 0 (an unstable direction).

    >>> round(signed_hz(-(2 * np.pi) ** 2), 6)
    -1.0
    """
    return float(np.sign(eigenvalue) * np.sqrt(abs(eigenvalue)) / (2 * np.pi))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=8, choices=(16, 8))
    save("active_basis", run(parser.parse_args().level))


if __name__ == "__main__":
    main()
