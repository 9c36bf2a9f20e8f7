"""The README's true-scale pictures of large deformation: the phantom's 4x level pulled with
0.25 N and pushed with 5 mN at the insertion, drawn at scale 1 — the full StVK reference, the
reduced StVK model and the linear solution, coloured by |u| — and the paper's Fig. 9 case, a
sudden force, at true scale: a 10 mN push from rest, the full StVK Newmark reference, reduced
StVK and linear modal superposition at 0.1, 0.2, 0.3 and 0.4 s (the benchmark's step and
damping).

Run: ``.venv/bin/python benchmarks/nonlinear_pictures.py`` (part of ``make figures``); writes
``benchmarks/results/figures/nonlinear_pull.png``, ``nonlinear_push.png`` and
``nonlinear_sudden.png`` (each with its own colour range).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from bench_nonlinear import ALPHA, DT, N_STEPS

from voxmodal import fem, modal
from voxmodal.fem.hyperelastic import solve_nonlinear
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear
from voxmodal.modal.nonlinear import LinearModal, ReducedModels, integrate_reduced
from voxmodal.render.draw import deformed_panels
from voxmodal.render.surface import Surface

FIGURES = Path(__file__).parent / "results" / "figures"
CASES = ((-0.25, "pull 0.25 N", "nonlinear_pull.png"), (0.005, "push 5 mN", "nonlinear_push.png"))
SUDDEN_N, SUDDEN_FRAMES = 0.01, (20, 40, 60, 80)      # steps of DT: 0.1 … 0.4 s


def main() -> None:
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4,))
    mesh, mat = h[4], fem.Material()
    fixed, loaded = h.region_nodes("origin", 4), h.region_nodes("insertion", 4)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    models = ReducedModels.build(mesh, mat, bc, modes, 6)
    FIGURES.mkdir(parents=True, exist_ok=True)
    for force, label, name in CASES:
        panels, titles = [], []
        f = force * bc.forces.ravel()
        ref = solve_nonlinear(mesh, mat, replace(bc, forces=f.reshape(-1, 3))).displacement
        for model, u in (("full StVK", ref),
                          ("reduced StVK", models.solve("reduced-stvk", f)[0]),
                          ("linear", models.solve("linear", f)[0])):
            err = np.linalg.norm(u - ref) / np.linalg.norm(ref)
            panels.append(u)
            titles.append(f"{label}, scale 1: {model}" + (f" ({err:.1%} off)"
                                                          if model != "full StVK" else ""))
        deformed_panels(Surface.of(mesh), panels, titles,
                        scalars=[np.linalg.norm(u, axis=1) for u in panels], fixed=fixed,
                        loaded=loaded, path=FIGURES / name, window_size=(1500, 420),
                        view="iso", scale=1.0)
        print(FIGURES / name)
    sudden(models, fixed, loaded)


def sudden(models, fixed, loaded) -> None:
    """Fig. 9 at true scale: rows full StVK / reduced StVK / linear modal, columns the times."""
    mesh, mat, bc = models.mesh, models.material, models.bc
    f = SUDDEN_N * bc.forces.ravel()
    ref = integrate_nonlinear(mesh, mat, replace(bc, forces=f.reshape(-1, 3)), lambda t: 1.0,
                              DT, N_STEPS, alpha=ALPHA).displacement
    U, phi = models.stvk.basis, models.modes.vectors
    red = integrate_reduced(models.stvk, U.T @ f, lambda t: 1.0, DT, N_STEPS, alpha=ALPHA).q
    lin = integrate_reduced(LinearModal(models.modes.omega), phi.T @ f, lambda t: 1.0, DT,
                            N_STEPS, alpha=ALPHA).q
    panels, titles = [], []
    for model, shape_at in (("full StVK", lambda k: ref[k]),
                            ("reduced StVK", lambda k: (U @ red[k]).reshape(-1, 3)),
                            ("linear modal", lambda k: (phi @ lin[k]).reshape(-1, 3))):
        for k in SUDDEN_FRAMES:
            u = shape_at(k)
            err = np.linalg.norm(u - ref[k]) / np.linalg.norm(ref[k])
            panels.append(u)
            titles.append(f"{model}, t = {k * DT:.1f} s" + (f" ({err:.1%} off)"
                                                            if model != "full StVK" else ""))
    deformed_panels(Surface.of(mesh), panels, titles,
                    scalars=[np.linalg.norm(u, axis=1) for u in panels], fixed=fixed,
                    loaded=loaded, path=FIGURES / "nonlinear_sudden.png",
                    window_size=(1600, 900), view="iso", scale=1.0, columns=len(SUDDEN_FRAMES))
    print(FIGURES / "nonlinear_sudden.png")


if __name__ == "__main__":
    main()
