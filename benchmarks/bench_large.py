"""Where the direct factorization stops fitting, and the iterative path takes over.

Run: ``.venv/bin/python benchmarks/bench_large.py``. The static case (origin fixed, 1 N at the
insertion) on the phantom's 4×, 2× and 1× levels with CHOLMOD — recording the factor's size —
and on the phantom upsampled 2× per axis (0.2 mm voxels, ~0.9 M voxels, ~2.9 M DOF) with CG +
GAMG. The factor size is fitted against DOF on log-log axes and extrapolated to the large mesh.
"""

from __future__ import annotations

import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

import fem  # noqa: E402
from fem.static import StaticSolver  # noqa: E402


def static_case(h, size, method):
    mesh = h[size]
    fixed, loaded = h.region_nodes("origin", size), h.region_nodes("insertion", size)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        with StaticSolver(mesh, fem.Material(), bc, method=method) as solver:
            res = solver.solve()
            factor_nnz = None
            if method == "cholesky":
                F = solver.ksp.getPC().getFactorMatrix()
                factor_nnz = float(F.getInfo()["nz_used"])
            its = solver.ksp.getIterationNumber()
    return {"size": size, "dofs": mesh.n_dofs, "method": method, "seconds": time.perf_counter()
            - t0, "setup_s": res.seconds["factor"], "solve_s": res.seconds["solve"],
            "residual": res.residual, "iterations": its, "factor_nnz": factor_nnz,
            "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2}


def main():
    rows = []
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4, 2, 1))
    for size in (4, 2, 1):
        rows.append(static_case(h, size, "cholesky"))
        print(rows[-1], flush=True)
    x = np.log([r["dofs"] for r in rows])
    y = np.log([r["factor_nnz"] for r in rows])
    slope, intercept = np.polyfit(x[-2:], y[-2:], 1)
    base = fem.anconeus_phantom()
    big = fem.Volume(np.repeat(np.repeat(np.repeat(base.data, 2, 0), 2, 1), 2, 2),
                     tuple(s / 2 for s in base.spacing), base.origin, base.regions, "upsampled")
    hb = fem.build_hierarchy(big, sizes=(1,))
    n_big = hb[1].n_dofs
    predicted_gb = float(np.exp(intercept + slope * np.log(n_big)) * 12 / 1024**3)
    rows.append({"size": "1 (upsampled 2x per axis)", "voxels": hb[1].n_elements,
                 "dofs": n_big, "predicted_factor_nnz_exponent": float(slope),
                 "predicted_factor_gb": predicted_gb})
    print(rows[-1], flush=True)
    rows.append({**static_case(hb, 1, "cg-gamg"), "size": "1 (upsampled 2x per axis)"})
    print(rows[-1], flush=True)
    save("large", rows)


if __name__ == "__main__":
    main()
