"""Where the linear model stops being right: static linear solutions against the full
geometrically nonlinear reference (:mod:`fem.hyperelastic`, St. Venant–Kirchhoff and
neo-Hookean) on the phantom's 4x level, the force at the insertion along the line of action,
swept up from the small-strain regime to the largest amplitude the reference converges at.

Run: ``.venv/bin/python benchmarks/bench_nonlinear.py`` → ``results/nonlinear.json`` with rows
``amplitude_n, max_strain, model, rel_error, volume_change, seconds_per_step`` (rel_error: the
relative L2 displacement difference from the StVK reference; max_strain: the largest principal
Green–Lagrange strain of the reference). The reduced nonlinear models (modal warping, reduced
StVK) are not built yet; this is the reference they will be measured against.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

import fem  # noqa: E402
from fem.hyperelastic import (  # noqa: E402
    displacement_gradients,
    green_strain,
    solve_nonlinear,
    volume_change,
)

#: the default load, along the line of action (insertion → origin): it compresses the sheet
FORCES = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05)
#: the opposite direction, a pull on the insertion (tension), which stiffens instead
PULLS = (0.001, 0.01, 0.05, 0.25, 1.0)


def max_green_strain(mesh, u) -> float:
    E = green_strain(displacement_gradients(mesh, u))
    return float(np.abs(np.linalg.eigvalsh(E)).max())


def main():
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4,))
    mesh, mat = h[4], fem.Material()
    fixed, loaded = h.region_nodes("origin", 4), h.region_nodes("insertion", 4)
    rows = sweep(mesh, mat, fixed, loaded, FORCES, 1.0, "push")
    rows += sweep(mesh, mat, fixed, loaded, PULLS, -1.0, "pull")
    save("nonlinear", rows)
    return rows


def sweep(mesh, mat, fixed, loaded, forces, sign, direction):
    rows = []
    for force in forces:
        bc = fem.attachment_conditions(mesh, fixed, loaded, sign * force)
        t0 = time.perf_counter()
        linear = fem.solve_static(mesh, mat, bc).displacement
        lin_s = time.perf_counter() - t0
        refs = {}
        for model in ("stvk", "neo-hookean"):
            try:
                res = solve_nonlinear(mesh, mat, bc, model=model, steps=4)
            except fem.VoxmodalError as exc:
                rows.append({"amplitude_n": force, "direction": direction, "model": model,
                             "converged": False, "note": str(exc)})
                print(rows[-1], flush=True)
                continue
            refs[model] = res
        if "stvk" not in refs:
            break
        ref = refs["stvk"].displacement
        strain = max_green_strain(mesh, ref)
        for model, u, seconds, steps in [("linear", linear, lin_s, 1)] + [
                (m, r.displacement, r.seconds, sum(len(x) for x in r.increments))
                for m, r in refs.items()]:
            rows.append({"amplitude_n": force, "direction": direction, "max_strain": strain,
                         "model": model,
                         "rel_error": float(np.linalg.norm(u - ref) / np.linalg.norm(ref)),
                         "volume_change": volume_change(mesh, u),
                         "seconds_per_step": seconds / steps, "newton_iterations": steps,
                         "converged": True})
            print(rows[-1], flush=True)
    return rows


if __name__ == "__main__":
    main()
