"""The active muscle at true scale: the free phantom (origin held, ν = 0.49, the ``q1`` brick —
the incompatible brick's reference stops short of full activation here) at rest, half and full
activation, drawn at scale 1 and coloured by |u|: the full active reference and the reduced
active model (30 columns, cubature bricks), the reduced model's error against the reference
and the linear model's (the activation's rest force as a load on passive tissue: its shape,
metres long at a = 1, is not drawn, as it would shrink the others to dots).

Run: ``.venv/bin/python benchmarks/active_pictures.py [--level 4]`` (part of ``make figures``);
writes ``benchmarks/results/figures/active_<level>.png``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_active import TRAINING, problem  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear  # noqa: E402
from voxmodal.modal.nonlinear import solve_reduced_static, train_active  # noqa: E402
from voxmodal.render.draw import deformed_panels  # noqa: E402
from voxmodal.render.surface import Surface  # noqa: E402

FIGURES = Path(__file__).parent / "results" / "figures"
SHOWN = (0.0, 0.5, 1.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=4, choices=(16, 8, 4, 2))
    level = parser.parse_args().level
    mesh, material, bc, muscle, origin, insertion = problem(level, "q1")
    K, M = fem.assemble(mesh, material)
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    reduced = train_active(mesh, material, bc, muscle, modes.vectors, modes.omega,
                           activations=TRAINING, size=30)
    rest = -internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)),
                           muscle.with_activation(1.0))
    panels, titles = [], []
    for model in ("full active", "reduced active"):
        for a in SHOWN:
            if a == 0:
                panels.append(np.zeros((mesh.n_nodes, 3)))
                titles.append(f"{model}, rest")
                continue
            ref = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(a),
                                  steps=4).displacement
            u = shape(model, a, ref, reduced, mesh, material, bc, rest)
            lin = shape("linear", a, ref, reduced, mesh, material, bc, rest)
            off = [np.linalg.norm(v - ref) / np.linalg.norm(ref) for v in (u, lin)]
            panels.append(u)
            titles.append(f"{model}, a = {a:g}, scale 1" + ("" if model == "full active" else
                          f" ({off[0]:.1%} off; linear {off[1]:.0%})"))
    FIGURES.mkdir(parents=True, exist_ok=True)
    path = FIGURES / f"active_{level}.png"
    deformed_panels(Surface.of(mesh), panels, titles,
                    scalars=[np.linalg.norm(u, axis=1) for u in panels], fixed=origin,
                    loaded=insertion, path=path, window_size=(1500, 640), view="xy",
                    scale=1.0, columns=len(SHOWN))
    print(path)


def shape(model, a, ref, reduced, mesh, material, bc, rest):
    if model == "full active":
        return ref
    if model == "reduced active":
        q = solve_reduced_static(reduced.with_activation(a), np.zeros(reduced.size)).q
        return (reduced.basis @ q).reshape(-1, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)       # its strains: the point shown
        return fem.solve_static(mesh, material, replace(bc, forces=a * rest)).displacement


if __name__ == "__main__":
    main()
