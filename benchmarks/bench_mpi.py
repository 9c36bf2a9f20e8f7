"""1 against 2 MPI ranks: distributed assembly and the 50-mode eigen-solve (MUMPS).

Run: ``.venv/bin/python benchmarks/bench_mpi.py [--lod 1] [--modes 50]``. Each rank reports
its own peak memory. The serial CHOLMOD path is the faster one on one rank; MUMPS is what
runs distributed, so the speed-up is measured MUMPS against MUMPS.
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

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402


def worker(lod: int, n_modes: int, out_dir: str) -> None:
    import fem
    from fem.parallel import world
    from modal import distributed_eigenmodes

    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(lod,))
    mesh = h[lod]
    fixed = fem.BoundaryConditions.empty(mesh).fix(h.region_nodes("origin", lod)).fixed_dofs
    t0 = time.perf_counter()
    basis = distributed_eigenmodes(mesh, fem.Material(), fixed, n_modes)
    total = time.perf_counter() - t0
    rank = world().getRank()
    record = {"rank": rank, "ranks": world().getSize(),
              "assemble_s": basis.meta["assemble_seconds"], "eigen_total_s": total,
              "iterations": basis.meta["iterations"],
              "max_residual": float(basis.residuals.max()),
              "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2}
    (Path(out_dir) / f"rank{rank}.json").write_text(json.dumps(record))  # one file per rank


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--lod", type=int, default=1)
    p.add_argument("--modes", type=int, default=50)
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    args = p.parse_args(argv)
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    rows = []
    for n in args.ranks:
        with tempfile.TemporaryDirectory() as tmp:
            out = subprocess.run(["mpirun", "-n", str(n), sys.executable, __file__, "--worker",
                                  str(args.lod), str(args.modes), tmp], capture_output=True,
                                 text=True, env=env, timeout=3600)
            ranks = [json.loads(p.read_text()) for p in Path(tmp).glob("rank*.json")]
        if len(ranks) != n:
            raise SystemExit(out.stderr[-2000:])
        row = {"ranks": n, "lod": args.lod,
               "assemble_s": max(r["assemble_s"] for r in ranks),
               "eigen_total_s": max(r["eigen_total_s"] for r in ranks),
               "iterations": ranks[0]["iterations"], "max_residual": ranks[0]["max_residual"],
               "peak_rss_gb_per_rank": [r["peak_rss_gb"] for r in sorted(ranks,
                                                                         key=lambda r: r["rank"])]}
        rows.append(row)
        print(json.dumps(row), flush=True)
    for r in rows:
        r["speedup_vs_1"] = rows[0]["eigen_total_s"] / r["eigen_total_s"]
    save("mpi", rows)
    return rows


if __name__ == "__main__":
    if sys.argv[1:2] == ["--worker"]:
        worker(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
    else:
        main()
