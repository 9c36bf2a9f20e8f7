"""The benchmarks, then the report plots: ``make bench`` the quick set (minutes),
``make bench-all`` every run whose numbers the docs quote (the 2.8 M-DOF, multigrid, MPI
and nonlinear ones too: about an hour and a half on 2 cores).

Writes ``benchmarks/results/*.json`` and ``scaling.png`` (time against DOF per stage, log-log,
with fitted exponents), ``memory.png`` (peak memory against DOF), ``gmg_scaling.png`` (the
factor against the matrix-free multigrid up to 2.9 M DOF) and ``compare.png`` (error against
run time). Timings are from this machine (2 cores, shared): read them as ratios
between runs made side by side in one process, not as absolute numbers.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from common import load

HERE = Path(__file__).parent
RESULTS = HERE / "results"
#: (script, arguments) of ``make bench``
QUICK = [("bench_mesh.py",), ("bench_assembly.py",), ("bench_eigen.py",), ("bench_dynamics.py",),
         ("bench_playback.py",), ("bench_mpi.py",), ("bench_mapping.py",), ("bench_large.py",),
         ("bench_element.py",), ("bench_active.py", "--element", "q1"),
         ("bench_live_active.py",)]
#: and of ``make bench-all``: QUICK and everything else a results file holds
ALL = QUICK + [("bench_gmg.py",), ("bench_gmg.py", "--fine", "1"),
               ("bench_mpi.py", "--methods", "block"),
               ("bench_mpi.py", "--methods", "lobpcg-gmg"),
               ("bench_nonlinear.py",), ("bench_nonlinear.py", "--basis"),
               ("bench_nonlinear.py", "--snapshots"), ("bench_nonlinear.py", "--live-snapshots"),
               ("bench_large.py", "--modes", "5"), ("bench_large.py", "--modes", "10"),
               ("bench_large.py", "--gmg", "50", "--assembled-cycle"),
               ("bench_large.py", "--gmg", "50", "--ranks", "2"), ("snap_through.py",),
               ("bench_active.py", "--element", "q1-incompatible", "--top", "0.85")]


def fit_exponent(x, y) -> float:
    import numpy as np

    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def plots() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    asm = load("assembly")
    eig = [r for r in load("eigen") if "seconds" in r]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), dpi=120)
    series = {"assembly (K, M)": [(r["dofs"], r["assemble_s"]) for r in asm],
              "scikit-fem assembly": [(r["dofs"], r["skfem_s"]) for r in asm if "skfem_s" in r],
              "Cholesky factor (static)": [(r["dofs"], r["factor_s"]) for r in asm
                                           if "factor_s" in r and r["dofs"] > 2000],
              "static solve": [(r["dofs"], r["solve_s"]) for r in asm
                               if "solve_s" in r and r["dofs"] > 2000]}
    for name in sorted({r["solver"] for r in eig}):
        series[f"50 modes: {name}"] = [(r["dofs"], r["seconds"]) for r in eig
                                       if r["solver"] == name]
    for name, pts in series.items():
        pts = sorted(p for p in pts if p[1] > 0)
        if len(pts) < 2:
            continue
        x, y = zip(*pts)
        ax.loglog(x, y, marker="o", label=f"{name} (∝ n^{fit_exponent(x[-2:], y[-2:]):.2f})")
    finish(fig, ax, "seconds", "Cost against problem size (exponent fitted on the two largest)",
           6, "scaling.png")

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for name in sorted({r["solver"] for r in eig}):
        pts = sorted((r["dofs"], r["peak_rss_gb"]) for r in eig if r["solver"] == name)
        x, y = zip(*pts)
        ax.loglog(x, y, marker="o", label=name)
    finish(fig, ax, "peak memory of the process (GB)", "Eigen-solve memory, 50 modes", 7,
           "memory.png")
    gmg_plot()


def gmg_plot() -> None:
    """``gmg_scaling.png``: 50 modes, time and peak memory against free DOF for block Lanczos
    (CHOLMOD) and LOBPCG + GMG (float32 cycle, the fastest fine storage per size) — the 2×
    and 1× phantom rows of bench_gmg and the upsampled 2.9 M DOF row of ``bench_large.py
    --gmg 50`` — with the exponents fitted on the two largest points of each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for f in ("gmg_2x", "gmg_1x") if (RESULTS / f"{f}.json").exists()
            for r in load(f)["eigen"]
            if r["modes"] == 50]
    series = {"block Lanczos (CHOLMOD)": [r for r in rows if r["method"] == "block16"],
              "LOBPCG + GMG (float32 cycle)": [r for r in rows if r["method"].startswith("gmg")
                                               and "s" in r["method"][3:]]}
    if (RESULTS / "large_gmg_50.json").exists():
        series["LOBPCG + GMG (float32 cycle)"].append(
            load("large_gmg_50")["gmg_large"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=120)
    for name, found in series.items():
        best = {}   # the fastest row per size
        for r in found:
            if r["free_dofs"] not in best or r["seconds"] < best[r["free_dofs"]]["seconds"]:
                best[r["free_dofs"]] = r
        pts = sorted((n, r["seconds"], r["peak_gb"]) for n, r in best.items())
        if len(pts) < 2:
            continue
        x, t, m = zip(*pts)
        for ax, y in zip(axes, (t, m)):
            ax.loglog(x, y, marker="o",
                      label=f"{name} (∝ n^{fit_exponent(x[-2:], y[-2:]):.2f})")
    for ax, label in zip(axes, ("seconds", "peak memory of the process (GB)")):
        ax.set_xlabel("free degrees of freedom")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.suptitle("50 modes of the phantom: the factor against the multigrid (its fastest run "
                 "per size)")
    fig.tight_layout()
    fig.savefig(RESULTS / "gmg_scaling.png")
    plt.close(fig)


def finish(fig, ax, ylabel: str, title: str, legend_size: int, name: str) -> None:
    """Label a log-log plot against DOF count and write it to results/."""
    import matplotlib.pyplot as plt

    ax.set_xlabel("degrees of freedom")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=legend_size)
    fig.tight_layout()
    fig.savefig(RESULTS / name)
    plt.close(fig)


def main(runs) -> None:
    for script, *args in runs:
        print(f"== {script} {' '.join(args)}", flush=True)
        subprocess.run([sys.executable, str(HERE / script), *args], check=True)
    plots()
    print(f"wrote {RESULTS}/*.json, scaling.png, memory.png, compare.png")


if __name__ == "__main__":
    if sys.argv[1:] == ["--plots"]:
        plots()
    else:
        main(ALL if sys.argv[1:] == ["--all"] else QUICK)
