"""Eigen-solver paths per LOD on the same matrices: time, iterations, peak memory.

Run: ``.venv/bin/python benchmarks/bench_eigen.py [--sizes 4 2 1] [--modes 50]``. Each solver
runs in its own process (so its peak memory is its own), on the phantom with the origin fixed.
Paths: SLEPc Krylov–Schur + shift-invert + CHOLMOD (the default) or MUMPS, Krylov–Schur
warm-started from the coarser level's modes (EPSSetInitialSpace), block shift-invert Lanczos on
the same factor (cold, and with its first block seeded by the coarser level's modes), LOBPCG +
GAMG (voxmodal's, and SLEPc's EPSLOBPCG), and scipy ``eigsh`` (shift-invert, the baseline).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, load, save  # noqa: E402

SOLVERS = {
    # named, not the default: "auto" picks block Lanczos at these sizes
    "slepc-ks-cholmod": {"method": "krylovschur"},
    "slepc-ks-mumps": {"method": "krylovschur",
                       "options": {"st_pc_factor_mat_solver_type": "mumps"}},
    "slepc-ks-warm": {"method": "krylovschur", "warm": True},
    "block-lanczos": {"method": "block"},
    "block-lanczos-warm": {"method": "block", "warm": 16},
    "lobpcg-gamg": {"method": "lobpcg", "tol": 1e-9},
    "slepc-lobpcg-gamg": {"method": "slepc-lobpcg", "tol": 1e-9,
                          "options": {"eps_max_it": 400}},
    "scipy-eigsh": {"method": "scipy"},
}
BASELINE = "slepc-ks-cholmod"   # ratios against it and scipy, per size, from the same run


def worker(size: int, n_modes: int, name: str) -> dict:
    import numpy as np

    from voxmodal import fem, modal

    cfg = dict(SOLVERS[name])
    warm = cfg.pop("warm", False)
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(2 * size, size))
    mat = fem.Material()

    def problem(s):
        mesh = h[s]
        K, M = fem.assemble(mesh, mat)
        bc = fem.BoundaryConditions.empty(mesh).fix(h.region_nodes("origin", s))
        return mesh, K, M, bc.fixed_dofs

    mesh, K, M, fixed = problem(size)
    X0, coarse_s = None, 0.0
    if warm:
        _, Kc, Mc, fixed_c = problem(2 * size)
        t0 = time.perf_counter()
        coarse = modal.eigenmodes(Kc, Mc, n_modes + 10, fixed_dofs=fixed_c)
        coarse_s = time.perf_counter() - t0
        X0 = modal.prolong_modes(h, coarse, 2 * size, size, fixed)
        if warm is not True:
            X0 = X0[:, :warm]  # seed one block of the block solver
    # libraries loaded before the clock, PETSc's as scipy's (by fem and modal): 0.5-0.8 s
    # of start-up a process pays once, not the solve
    from voxmodal.fem.petsc import petsc_modules

    petsc_modules()
    t0 = time.perf_counter()
    basis = modal.eigenmodes(K, M, n_modes, fixed_dofs=fixed, initial_space=X0,
                             coordinates=mesh.nodes, **cfg)
    seconds = time.perf_counter() - t0
    return {"size": size, "solver": name, "dofs": int(len(K.indptr) - 1 - len(fixed)),
            "seconds": seconds, "coarse_seconds": coarse_s,
            "iterations": basis.meta.get("iterations", basis.meta.get("restarts")),
            "max_residual": float(basis.residuals.max()),
            "n_solves": basis.meta.get("n_solves"),
            "phase_seconds": basis.meta.get("seconds"),
            "freq_hz_first_last": [float(basis.freq_hz[0]), float(basis.freq_hz[-1])],
            "omega_checksum": float(np.sum(basis.omega)),
            "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2}


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--sizes", type=int, nargs="+", default=[4, 2, 1])
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--solvers", nargs="+", default=list(SOLVERS))
    p.add_argument("--timeout", type=float, default=900.0, help="seconds per solver run")
    p.add_argument("--skip", nargs="*",
                   default=["1:scipy-eigsh", "1:lobpcg-gamg", "1:slepc-lobpcg-gamg"],
                   help="size:solver pairs not to run (at 1x scipy runs out of memory after "
                        "~16 minutes, LOBPCG + GAMG takes about an hour, SLEPc's LOBPCG does "
                        "not converge)")
    p.add_argument("--merge", action="store_true",
                   help="replace only these (size, solver) rows in results/eigen.json")
    args = p.parse_args(argv)
    rows = []
    for size in args.sizes:
        for name in args.solvers:
            if f"{size}:{name}" in args.skip:
                rows.append({"size": size, "solver": name, "skipped": True})
                print(f"{size}x {name}: skipped", flush=True)
                continue
            cmd = [sys.executable, __file__, "--worker", str(size), str(args.modes), name]
            try:
                out = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
                row = json.loads(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 \
                    else {"size": size, "solver": name, "error": out.stderr.strip()[-300:]}
            except subprocess.TimeoutExpired:
                row = {"size": size, "solver": name, "timeout_s": args.timeout}
            rows.append(row)
            print(json.dumps(row), flush=True)
    for size in args.sizes:
        for base_name, key in (("scipy-eigsh", "speedup_vs_scipy"), (BASELINE, "speedup_vs_ks")):
            base = next((r for r in rows if r["size"] == size and r["solver"] == base_name
                         and "seconds" in r), None)
            for r in rows:
                if r["size"] == size and base and "seconds" in r:
                    r[key] = base["seconds"] / r["seconds"]
    merged = args.merge and (RESULTS / "eigen.json").exists()
    if merged:
        new = {(r["size"], r["solver"]) for r in rows}
        old = load("eigen")
        rows = [r for r in old if (r["size"], r["solver"]) not in new
                and r["solver"] in SOLVERS] + rows
        rows.sort(key=lambda r: (-r["size"], list(SOLVERS).index(r["solver"])
                                 if r["solver"] in SOLVERS else 99))
    save("eigen", rows, merged=merged)
    return rows


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        print(json.dumps(worker(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])))
    else:
        main()
