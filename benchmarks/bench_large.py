"""Where the direct factorization stops fitting, and the iterative path takes over.

Run: ``.venv/bin/python benchmarks/bench_large.py``. The static case (origin fixed, 1 N at the
insertion) on the phantom's 4×, 2× and 1× levels with CHOLMOD — recording the factor's size —
and on the phantom upsampled 2× per axis (0.2 mm voxels, ~0.9 M voxels, ~2.9 M DOF) with CG +
GAMG. The factor size is fitted against DOF on log-log axes and extrapolated to the large mesh.
``--modes K [--budget S]``: the K lowest modes of the large mesh by LOBPCG + GAMG, warm-started
from its 2× level (results/large_modes_K.json). ``--gmg K``: the K lowest modes of the large
mesh by LOBPCG + GMG with a matrix-free K (``--assembled-cycle``: the cycle's finest level on
the assembled K in float32 node blocks), and in the same run (each in its own process, so
each peak is its own) block Lanczos on the 1× phantom, the goal's yardstick
(results/large_gmg_K.json); with ``--ranks N`` the GMG solve runs distributed under
``mpirun -n N`` instead (one BLAS and numba thread a rank; results/large_gmg_K_ranksN.json).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_gb, save  # noqa: E402

from voxmodal import fem  # noqa: E402
from voxmodal.fem.sparse import submatrix  # noqa: E402
from voxmodal.fem.static import StaticSolver  # noqa: E402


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


def upsampled(base: fem.Volume) -> fem.Segmentation:
    """The phantom's own body (segmented with the default settings) with every voxel split
    2×2×2: half the spacing, the origin (voxel 0's centre) moved a quarter voxel back along
    each axis so that the sub-voxels tile their parent — the same body, refined, so its
    meshes nest in the 1× ones. (Segmenting the repeated image instead smooths it over half
    the distance and, without its iso-level, thresholds it elsewhere: another body.)"""
    seg = fem.segment(base)

    def split(a):
        return np.repeat(np.repeat(np.repeat(a, 2, 0), 2, 1), 2, 2)

    spacing = np.asarray(seg.spacing, float)
    origin = np.asarray(seg.origin, float) - np.asarray(seg.direction, float) @ (spacing / 4)
    return fem.Segmentation(split(seg.mask), split(seg.density), seg.threshold,
                            tuple(spacing / 2), tuple(origin), (), seg.regions, seg.direction,
                            "the 1x segmentation, split 2x2x2")


def large_modes(n_modes: int, budget_s: float) -> dict:
    """LOBPCG + GAMG on the upsampled phantom, started from the modes of its 2× level (the
    phantom's own 1× grid, solved by block Lanczos) prolonged onto it; stops after
    ``budget_s`` seconds of iterating with what it reached."""
    from voxmodal import modal
    from voxmodal.fem.petsc import GamgPreconditioner
    from voxmodal.modal.eigen.checks import residuals, rigid_mask
    from voxmodal.modal.eigen.lobpcg import lobpcg_modes

    hb = fem.build_hierarchy(upsampled(fem.anconeus_phantom()), sizes=(2, 1))
    mat = fem.Material()

    def system(size):
        K, M = fem.assemble(hb[size], mat)
        fixed = fem.BoundaryConditions.empty(hb[size]).fix(hb.region_nodes("origin", size))
        return K, M, fixed.fixed_dofs

    Kc, Mc, fixed_c = system(2)
    t0 = time.perf_counter()
    coarse = modal.eigenmodes(Kc, Mc, n_modes + 4, fixed_dofs=fixed_c, method="block")
    coarse_s = time.perf_counter() - t0
    del Kc, Mc
    K, M, fixed = system(1)
    X0 = modal.prolong_modes(hb, coarse, 2, 1, fixed)
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    Kf, Mf = submatrix(K, free), submatrix(M, free)
    del K, M
    node_free = np.ones(hb[1].n_nodes, bool)
    node_free[fixed[::3] // 3] = False
    t0 = time.perf_counter()
    precondition = GamgPreconditioner(Kf, hb[1].nodes[node_free], prefix="large_")
    setup_s = time.perf_counter() - t0
    history, started = [], time.perf_counter()

    def stop_at_budget(_):
        if time.perf_counter() - started > budget_s:
            raise TimeoutError

    row = {"size": "1 (upsampled 2x per axis)", "method": "lobpcg-gamg, warm from 2x level",
           "free_dofs": int(len(free)), "n_modes": n_modes, "coarse_seconds": coarse_s,
           "gamg_setup_s": setup_s, "budget_s": budget_s}
    try:
        lam, X, meta = lobpcg_modes(Kf, Mf, n_modes, X0[free], precondition, 1e-8,
                                    progress=stop_at_budget, history=history)
        res = residuals(Kf, Mf, lam, X, rigid_mask(Kf, Mf, lam))
        row.update(converged=True, iterations=meta["iterations"],
                   max_residual=float(res.max()),
                   freq_hz=(np.sqrt(lam) / (2 * np.pi)).tolist(),
                   freq_hz_2x_level=coarse.freq_hz[:n_modes].tolist())
    except TimeoutError:
        row.update(converged=False, iterations=len(history))
    row.update(seconds=time.perf_counter() - started, history=history,
               preconditioner_columns=precondition.n_applied,
               peak_rss_gb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2)
    precondition.close()
    return row


def large_gmg(n_modes: int, assembled_cycle: bool = False) -> dict:
    """The ``n_modes`` lowest modes of the upsampled phantom by LOBPCG + GMG (float32 cycle)
    with the stiffness matrix-free — no fine K is kept (the Galerkin coarse operator is formed
    from it once, then it is freed; ``assembled_cycle``: the cycle keeps it, in float32 node
    blocks) — warm-started from the next level's Galerkin pencil;
    every pair residual-checked by :func:`modal.eigenmodes`. Phases and the process's peak
    memory (the whole process: set-up, multigrid, solve and check)."""
    from voxmodal import modal
    from voxmodal.modal.eigen import GmgLobpcg

    t0 = time.perf_counter()
    sizes = (1, 2, 4, 8, 16)
    hb = fem.build_hierarchy(upsampled(fem.anconeus_phantom()), sizes=sizes)
    mat, mesh = fem.Material(), hb[1]
    held = {s: hb.region_nodes("origin", s) for s in sizes}
    fixed = fem.BoundaryConditions.empty(mesh).fix(held[1]).fixed_dofs
    M = sp.diags(fem.lumped_mass_vector(mesh, mat), format="csr")
    op = fem.ElasticOperator.of(mesh, mat)
    hierarchy_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    mg = fem.Multigrid.of(hb, mat, held, single=True, assembled_cycle=assembled_cycle)
    multigrid_s, setup_peak = time.perf_counter() - t0, peak_rss_gb()
    started, seen = time.perf_counter(), [-1]

    def report(n_converged):   # a line per change, to follow a half-hour run
        if n_converged != seen[0]:
            seen[0] = n_converged
            print(f"{time.perf_counter() - started:8.1f} s: {n_converged} converged",
                  file=sys.stderr, flush=True)

    basis = modal.eigenmodes(op, M, n_modes, fixed_dofs=fixed, method=GmgLobpcg(mg),
                             progress=report)
    return {"size": "1 (upsampled 2x per axis)", "method": "gmg16s, matrix-free K"
            + (", assembled cycle" if assembled_cycle else ""),
            "free_dofs": int(mesh.n_dofs - len(fixed)), "modes": n_modes,
            "hierarchy_s": hierarchy_s, "multigrid_s": multigrid_s,
            "warm_start_s": basis.meta.get("warm_start_seconds"),
            "warm_start": {key: value for key, value in basis.meta.items()
                           if key.startswith("warm_start_") and key != "warm_start_seconds"},
            "solve_s": basis.meta["solve_seconds"], "total_s": basis.meta["total_seconds"],
            "seconds": hierarchy_s + multigrid_s + basis.meta["total_seconds"],
            "iterations": basis.meta["iterations"], "levels": basis.meta["levels"],
            "residual_max": float(basis.residuals.max()),
            "n_at_roundoff_floor": basis.meta["n_at_roundoff_floor"],
            "freq_hz": basis.freq_hz.tolist(), "setup_peak_gb": setup_peak,
            "peak_gb": peak_rss_gb()}


def large_gmg_distributed(n_modes: int) -> dict | None:
    """The ``n_modes`` lowest modes of the upsampled phantom under MPI by LOBPCG + the
    distributed GMG (:func:`modal.eigen.parallel.distributed_gmg_eigenmodes`: each rank its
    rows of the assembled K, the float32 block cycle); the row on rank 0 (None elsewhere),
    with every rank's peak memory."""
    from voxmodal.fem.parallel import allreduce_sum, world
    from voxmodal.modal.eigen.parallel import distributed_gmg_eigenmodes

    t0 = time.perf_counter()
    hb = fem.build_hierarchy(upsampled(fem.anconeus_phantom()), sizes=(1, 2, 4, 8, 16))
    sizes = fem.levels.cycle_sizes(hb, 1, lambda s: hb.region_nodes("origin", s))
    held = {s: hb.region_nodes("origin", s) for s in sizes}
    hierarchy_s = time.perf_counter() - t0
    basis = distributed_gmg_eigenmodes(hb, fem.Material(), held, n_modes, sizes=sizes)
    comm = world()
    peaks = np.zeros(comm.getSize())
    peaks[comm.getRank()] = peak_rss_gb()
    peaks = allreduce_sum(comm, peaks)
    if comm.getRank():
        return None
    m = basis.meta
    return {"size": "1 (upsampled 2x per axis)", "method": "distributed lobpcg-gmg",
            "ranks": m["ranks"], "free_dofs": m["n_free_dofs"], "modes": n_modes,
            "hierarchy_s": hierarchy_s, "warm_start_s": m["warm_start_seconds"],
            "total_s": m["total_seconds"], "seconds": hierarchy_s + m["total_seconds"],
            "iterations": m["iterations"], "levels": m["levels"],
            "residual_max": float(basis.residuals.max()), "freq_hz": basis.freq_hz.tolist(),
            "peak_gb_per_rank": peaks.tolist(), "peak_gb": float(peaks.sum())}


def main():
    if "--gmg" in sys.argv:   # 50 modes of the large mesh by GMG, against 1x block Lanczos
        n_modes = int(sys.argv[sys.argv.index("--gmg") + 1])
        cycle = ["--assembled-cycle"] if "--assembled-cycle" in sys.argv else []
        ranks = sys.argv[sys.argv.index("--ranks") + 1] if "--ranks" in sys.argv else None
        if "--child" in sys.argv:
            row = (large_gmg_distributed(n_modes) if ranks else
                   large_gmg(n_modes, assembled_cycle=bool(cycle)))
            if row is not None:
                print(json.dumps(row))
            return
        bench_gmg = Path(__file__).with_name("bench_gmg.py")
        launch = ["mpirun", "-n", ranks] if ranks else []
        spread = ["--ranks", ranks] if ranks else []
        env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
               **({"OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"} if ranks else {})}
        rows = {}
        for name, command in (
                ("block_1x", [sys.executable, bench_gmg, "--case", "1", str(n_modes),
                              "block16"]),
                ("gmg_large", [*launch, sys.executable, __file__, "--gmg", str(n_modes),
                               "--child", *cycle, *spread])):
            out = subprocess.run(list(map(str, command)), check=True, stdout=subprocess.PIPE,
                                 text=True, env=env if name == "gmg_large" else None)
            rows[name] = json.loads(out.stdout.strip().splitlines()[-1])
            rows[name].pop("lambda", None)
            print(name, {k: v for k, v in rows[name].items() if k != "freq_hz"}, flush=True)
        rows["time_vs_block_1x"] = rows["gmg_large"]["seconds"] / rows["block_1x"]["seconds"]
        print({k: v for k, v in rows.items() if k.startswith("time")}, flush=True)
        save(f"large_gmg_{n_modes}" + (f"_ranks{ranks}" if ranks else ""), rows)
        return
    if "--modes" in sys.argv:  # the eigen-solve on the large mesh only (tens of minutes)
        n_modes = int(sys.argv[sys.argv.index("--modes") + 1])
        row = large_modes(n_modes, float(sys.argv[sys.argv.index("--budget") + 1])
                          if "--budget" in sys.argv else 3600.0)
        print({k: v for k, v in row.items() if k != "history"}, flush=True)
        save(f"large_modes_{n_modes}", row)
        return
    rows = []
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4, 2, 1))
    for size in (4, 2, 1):
        rows.append(static_case(h, size, "cholesky"))
        print(rows[-1], flush=True)
    x = np.log([r["dofs"] for r in rows])
    y = np.log([r["factor_nnz"] for r in rows])
    slope, intercept = np.polyfit(x[-2:], y[-2:], 1)
    hb = fem.build_hierarchy(upsampled(fem.anconeus_phantom()), sizes=(1,))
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
