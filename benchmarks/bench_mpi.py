"""1 against 2 MPI ranks, and against the fastest serial path: distributed assembly and the
50-mode eigen-solve by block Lanczos and by Krylov–Schur (both on MUMPS) and by LOBPCG with
the distributed multigrid (no fine factor; the hierarchy down to 16), beside serial block
Lanczos on CHOLMOD (assembly included, its default threads) in the same run.

Run: ``.venv/bin/python benchmarks/bench_mpi.py [--lod 1] [--modes 50] [--methods block]``.
Each rank reports its own peak memory; ranks run one BLAS thread each. ``vs_serial`` is the
serial time over the row's (above 1: the distributed path is faster).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402


def problem(lod: int):
    from voxmodal import fem

    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(lod,))
    mesh = h[lod]
    return mesh, fem.BoundaryConditions.empty(mesh).fix(h.region_nodes("origin", lod)).fixed_dofs


def serial(lod: int, n_modes: int) -> dict:
    """The fastest serial path, from the mesh: assembly and block Lanczos on CHOLMOD."""
    from voxmodal import fem, modal

    mesh, fixed = problem(lod)
    t0 = time.perf_counter()
    K, M = fem.assemble(mesh, fem.Material())
    assemble_s = time.perf_counter() - t0
    basis = modal.eigenmodes(K, M, n_modes, fixed_dofs=fixed, method="block")
    return {"ranks": 0, "method": "serial block", "lod": lod, "assemble_s": assemble_s,
            "eigen_total_s": time.perf_counter() - t0, "iterations": basis.meta["iterations"],
            "max_residual": float(basis.residuals.max()),
            "peak_rss_gb_per_rank": [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2],
            "phases_s": basis.meta["seconds"], "freq_hz": basis.freq_hz.tolist()}


def worker(lod: int, n_modes: int, method: str, out_dir: str) -> None:
    from voxmodal import fem
    from voxmodal.fem.parallel import world
    from voxmodal.modal import distributed_eigenmodes
    from voxmodal.modal.eigen.parallel import distributed_gmg_eigenmodes

    t0 = time.perf_counter()
    if method == "lobpcg-gmg":   # the multigrid over this level and every coarser one
        h = fem.build_hierarchy(fem.anconeus_phantom(),
                                sizes=tuple(s for s in (1, 2, 4, 8, 16) if s >= lod))
        sizes = fem.levels.cycle_sizes(h, lod, lambda s: h.region_nodes("origin", s))
        held = {s: h.region_nodes("origin", s) for s in sizes}
        t0 = time.perf_counter()
        basis = distributed_gmg_eigenmodes(h, fem.Material(), held, n_modes, sizes=sizes)
    else:
        mesh, fixed = problem(lod)
        t0 = time.perf_counter()
        basis = distributed_eigenmodes(mesh, fem.Material(), fixed, n_modes, method=method)
    total = time.perf_counter() - t0
    rank = world().getRank()
    record = {"rank": rank, "ranks": world().getSize(),
              "assemble_s": basis.meta["assemble_seconds"], "eigen_total_s": total,
              "iterations": basis.meta["iterations"],
              "max_residual": float(basis.residuals.max()),
              "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2,
              "phases_s": ({"warm_start": basis.meta["warm_start_seconds"]}
                           if method == "lobpcg-gmg" else basis.meta.get("seconds")),
              "freq_hz": basis.freq_hz.tolist()}
    (Path(out_dir) / f"rank{rank}.json").write_text(json.dumps(record))  # one file per rank


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--lod", type=int, default=1)
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    p.add_argument("--methods", nargs="+", default=["block", "krylovschur", "lobpcg-gmg"])
    args = p.parse_args(argv)
    out = subprocess.run([sys.executable, __file__, "--serial", str(args.lod), str(args.modes)],
                         capture_output=True, text=True, timeout=3600)
    if out.returncode:
        raise SystemExit(out.stderr[-2000:])
    rows = [json.loads(out.stdout.strip().splitlines()[-1])]
    print(json.dumps({k: v for k, v in rows[0].items() if k != "freq_hz"}), flush=True)
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    for method in args.methods:
        for n in args.ranks:
            rows.append(distributed_row(n, method, args, env))
            print(json.dumps({k: v for k, v in rows[-1].items() if k != "freq_hz"}), flush=True)
    reference = np.asarray(rows[0]["freq_hz"])
    for r in rows:
        one = next(q for q in rows if q["method"] == r["method"])
        r["speedup_vs_1"] = one["eigen_total_s"] / r["eigen_total_s"]
        r["vs_serial"] = rows[0]["eigen_total_s"] / r["eigen_total_s"]
        r["max_rel_freq_diff"] = float(np.abs(np.asarray(r["freq_hz"]) / reference - 1).max())
    default = p.get_default("methods")
    save("mpi" if args.methods == default else "mpi_" + "_".join(args.methods), rows)
    return rows


def distributed_row(n: int, method: str, args, env) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(["mpirun", "-n", str(n), sys.executable, __file__, "--worker",
                              str(args.lod), str(args.modes), method, tmp],
                             capture_output=True, text=True, env=env, timeout=3600)
        ranks = sorted((json.loads(p.read_text()) for p in Path(tmp).glob("rank*.json")),
                       key=lambda r: r["rank"])
    if len(ranks) != n:
        raise SystemExit(out.stderr[-2000:])
    return {"ranks": n, "method": method, "lod": args.lod,
            "assemble_s": max(r["assemble_s"] for r in ranks),
            "eigen_total_s": max(r["eigen_total_s"] for r in ranks),
            "iterations": ranks[0]["iterations"], "max_residual": ranks[0]["max_residual"],
            "peak_rss_gb_per_rank": [r["peak_rss_gb"] for r in ranks],
            "phases_s": ranks[0]["phases_s"], "freq_hz": ranks[0]["freq_hz"]}


if __name__ == "__main__":
    if sys.argv[1:2] == ["--worker"]:
        worker(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5])
    elif sys.argv[1:2] == ["--serial"]:
        print(json.dumps(serial(int(sys.argv[2]), int(sys.argv[3]))))
    else:
        main()
