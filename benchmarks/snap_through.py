"""Why reduced StVK misses the sheet's snap-through under compression, and how far residual
enrichment of its basis gets (issue 17's open goal; an experiment, not a feature).

On the phantom's 4x level pushed with 8–30 mN (the full reference snaps between 8 and 10 mN):
1. the default basis (20 modes, the load's shape, derivatives of 6 modes): the reduced static
   error, and how well the basis holds the reference — mass-norm and energy-norm projection;
2. residual enrichment: at each load, the full Newton correction K_t(Uq)⁻¹(f − f_int(Uq)) of
   the reduced solution joins the basis, for a few rounds; the reduced statics are solved by
   trust-region minimization of the reduced energy along the load path (load-stepped Newton
   does not pass the enriched model's limit point). Evaluated at the training loads — which
   flatters it.
What does fix it — full StVK snapshots at loads between the compared ones joining the basis —
is a feature now (``analysis.nonlinear.snapshots``; ``bench_nonlinear.py --snapshots``).

Run: ``.venv/bin/python benchmarks/snap_through.py`` (≈ 10 minutes) →
``results/snap_through.json``.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

from voxmodal import (
    fem,  # noqa: E402
    modal,  # noqa: E402
)
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear, tangent  # noqa: E402
from voxmodal.fem.sparse import submatrix  # noqa: E402
from voxmodal.modal.nonlinear.basis import mass_orthonormal, nonlinear_basis  # noqa: E402
from voxmodal.modal.nonlinear.stvk import ReducedStVK  # noqa: E402

PUSHES = (0.008, 0.01, 0.02, 0.03)
ROUNDS = 3


def energy_path(model, load, steps=20):
    """The reduced equilibrium by trust-region minimization of W(q) − s·loadᵀq, s → 1."""
    from scipy.optimize import minimize

    q = np.zeros(model.size)
    for s in np.linspace(0, 1, steps + 1)[1:]:
        q = minimize(lambda x, s=s: model.energy(x) - s * load @ x, q,
                     jac=lambda x, s=s: model.force(x) - s * load, hess=model.tangent,
                     method="trust-exact",
                     options={"gtol": 1e-12 * np.linalg.norm(load), "maxiter": 500}).x
    return q


def main():
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4,))
    mesh, mat = h[4], fem.Material()
    bc = fem.attachment_conditions(mesh, h.region_nodes("origin", 4),
                                   h.region_nodes("insertion", 4), 1.0)
    K, M = fem.assemble(mesh, mat)
    m = fem.lumped_mass_vector(mesh, mat)
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    refs = {F: solve_nonlinear(mesh, mat, replace(bc, forces=F * bc.forces)).displacement.ravel()
            for F in PUSHES}
    U = nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, 6).vectors
    rows = []
    for F, u in refs.items():
        d = u - U @ (U.T @ (m * u))
        rows.append({"case": "projection", "amplitude_n": F,
                     "mass_norm": float(np.sqrt(d @ (m * d) / (u @ (m * u)))),
                     "energy_norm": float(np.sqrt(d @ (K @ d) / (u @ (K @ u))))})
        print(rows[-1], flush=True)
    free = bc.free_dofs
    for rnd in range(ROUNDS + 1):
        model = ReducedStVK.from_basis(mesh, mat, U)
        new = []
        for F, ref in refs.items():
            f = F * bc.forces.ravel()
            u = U @ energy_path(model, U.T @ f)
            rows.append({"case": "enrichment", "round": rnd, "columns": U.shape[1],
                         "amplitude_n": F,
                         "rel_error": float(np.linalg.norm(u - ref) / np.linalg.norm(ref))})
            print(rows[-1], flush=True)
            r = (f - internal_force(mesh, mat, u.reshape(-1, 3)).ravel())[free]
            Kt = submatrix(tangent(mesh, mat, u.reshape(-1, 3)), free)
            step = np.zeros(mesh.n_dofs)
            step[free] = _solve(Kt, r)
            new.append(step / np.sqrt(step @ (m * step)))
        U = mass_orthonormal(np.column_stack([U] + new), m)
        U[bc.fixed_dofs] = 0.0
    save("snap_through", rows)
    return rows


def _solve(A, b):
    """A⁻¹b for a tangent that may be indefinite past the limit point (sparse LU), with its
    residual checked."""
    from scipy.sparse.linalg import spsolve

    x = spsolve(A.tocsc(), b)
    if not np.linalg.norm(A @ x - b) <= 1e-8 * np.linalg.norm(b):
        raise fem.VoxmodalError("the tangent solve did not reach 1e-8")
    return x


if __name__ == "__main__":
    main()
