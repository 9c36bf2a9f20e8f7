"""Beyond the factor (#16), what is measured so far: the matrix-free K·X against the assembled
SpMV, the block width of block Lanczos against one CHOLMOD factorization of the same K, and
LOBPCG with geometric multigrid against LOBPCG with GAMG and block Lanczos — time and peak
memory, each case in its own process (so each peak is its own).

Run: ``.venv/bin/python benchmarks/bench_gmg.py [--fine 1]`` → ``results/gmg_<fine>x.json``;
``--operator`` reruns just the K·X timings (double and float32 blocks);
``--static`` adds (or reruns) just the static solves to rtol 1e-10 — CHOLMOD, CG + GAMG and
CG + PETSc PCMG over the hierarchy (:mod:`fem.pcmg`, matrix-free finest level), with the
nodal block-Jacobi and the point-diagonal smoother; ``--eigen block16,gmg8s`` reruns just
those 50-mode cases at the fine level and merges them in (``gmg<coarsest>[s][j][a]``: ``s``
the cycle in float32, ``j`` the point-diagonal smoother, ``a`` the cycle's finest level on the
assembled K, ``k`` the assembled K in LOBPCG's products as well (the multigrid's
``matrix_free=False``); the K given to :func:`modal.eigenmodes` is matrix-free, as it allows
for this path: it serves the norms only).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import load, peak_rss_gb, save  # noqa: E402


def problem(size: int, matrix_free: bool = False):
    """(hierarchy, held nodes per level, K, M, fixed DOFs); ``matrix_free``: K as a
    :class:`fem.ElasticOperator` and M from the lumped masses — nothing assembled."""
    import scipy.sparse as sp

    from voxmodal import fem

    sizes = tuple(s for s in (16, 8, 4, 2, 1) if s >= size)
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=sizes)
    held = {s: h.region_nodes("origin", s) for s in h.sizes}
    if matrix_free:
        K = fem.ElasticOperator.of(h[size], fem.Material())
        M = sp.diags(fem.lumped_mass_vector(h[size], fem.Material()), format="csr")
    else:
        K, M = fem.assemble(h[size], fem.Material())
    fixed = np.flatnonzero(np.repeat(np.isin(np.arange(h[size].n_nodes), held[size]), 3))
    return h, held, K, M, fixed


def one_case(size: int, k: int, method: str) -> dict:
    """Run in a child process: one eigen-solve, its time and the process's peak memory."""
    from voxmodal import fem, modal
    from voxmodal.modal.eigen import BlockLanczos, GmgLobpcg

    # the GMG path needs no assembled K: its child never forms one (each peak is its own)
    h, held, K, M, fixed = problem(size, matrix_free=method.startswith("gmg"))
    base = peak_rss_gb()
    from voxmodal.fem.petsc import petsc_modules

    petsc_modules()   # start-up before the clock, as bench_eigen.py
    t0 = time.perf_counter()
    if method.startswith("static-"):
        seconds, meta = static_case(h, held, K, fixed, size, method[7:])
    elif method == "factor":   # one CHOLMOD factorization of the free K, the physical limit
        from voxmodal.fem.petsc import cholesky_solver
        from voxmodal.fem.sparse import submatrix

        free = np.setdiff1d(np.arange(K.shape[0]), fixed)
        ksp, kind = cholesky_solver(submatrix(K, free), prefix="bench_")
        b, x = ksp.getOperators()[0].createVecs()
        ksp.solve(b, x)   # the factorization happens at the first solve
        seconds, meta = time.perf_counter() - t0, {"factor": kind}
    else:
        if method.startswith("block"):
            solver = BlockLanczos(block=int(method[5:] or 16))
        elif method.startswith("gmg"):   # gmg<coarsest>[s][j][a]: see the module's docstring
            coarsest, flags = int(method[3:].rstrip("sjak")), method[3:]
            solver = GmgLobpcg(fem.Multigrid.of(h, fem.Material(), held,
                                                sizes=[s for s in h.sizes if s <= coarsest],
                                                single="s" in flags,
                                                smoother="jacobi" if "j" in flags
                                                else "block-jacobi",
                                                assembled_cycle="a" in flags,
                                                matrix_free="k" not in flags))
        else:
            solver = method
        basis = modal.eigenmodes(K, M, k, fixed_dofs=fixed, method=solver)
        seconds = time.perf_counter() - t0
        meta = {"solver": modal.eigen.solvers.describe_solver(basis.meta),
                "iterations": basis.meta.get("iterations"),
                "residual_max": float(basis.residuals.max()),   # the verified ones
                "lambda": basis.eigenvalues.tolist()}
    return {"size": size, "free_dofs": int(K.shape[0] - len(fixed)), "modes": k,
            "method": method, "seconds": seconds, "peak_gb": peak_rss_gb(),
            "peak_over_problem_gb": peak_rss_gb() - base, **meta}


def static_case(h, held, K, fixed, size, how) -> tuple[float, dict]:
    """One static solve K_ff x = b (the unit insertion load) to rtol 1e-10: CHOLMOD, CG +
    GAMG, or CG + PETSc PCMG over the hierarchy (matrix-free finest level); the residual
    checked against the assembled K_ff."""
    from voxmodal import fem
    from voxmodal.fem.pcmg import pcmg_solver
    from voxmodal.fem.petsc import cg_gamg_solver, cholesky_solver, solve_with
    from voxmodal.fem.sparse import submatrix

    mesh = h[size]
    bc = fem.attachment_conditions(mesh, held[size], h.region_nodes("insertion", size), 1.0)
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    b = bc.forces.ravel()[free]
    t0 = time.perf_counter()
    if how.startswith("gmg"):     # gmg: nodal block-Jacobi smoothing; gmg-jacobi: diagonal
        coarsest = max(s for s in h.sizes if s <= 8 * size)
        mg = fem.Multigrid.of(h, fem.Material(), held,
                              sizes=[s for s in h.sizes if size <= s <= coarsest],
                              smoother="jacobi" if how == "gmg-jacobi" else "block-jacobi")
        ksp = pcmg_solver(mg)
        Kff = None
    else:
        Kff = submatrix(K, free)
        coords = mesh.nodes[np.setdiff1d(np.arange(mesh.n_nodes), held[size])]
        ksp, _ = (cholesky_solver(Kff, prefix="bench_") if how == "cholmod"
                  else cg_gamg_solver(Kff, coords, prefix="bench_"))
    x = solve_with(ksp, b)
    seconds, its = time.perf_counter() - t0, ksp.getIterationNumber()
    ksp.destroy()
    Kff = submatrix(K, free) if Kff is None else Kff
    return seconds, {"iterations": its,
                     "residual": float(np.linalg.norm(Kff @ x - b) / np.linalg.norm(b))}


def operator_rows(size: int) -> list[dict]:
    """K·X for blocks of 1, 16, 64 columns: matrix-free against the assembled K (scipy's
    serial CSR product, and :func:`fem.sparse.block_product` on both cores on the CSR and on
    3×3 node blocks, :func:`fem.multigrid.nodal`), in double and, as the float32 cycle runs
    it, in single precision; best of three each."""
    from voxmodal import fem
    from voxmodal.fem.operator import ElasticOperator
    from voxmodal.fem.sparse import block_product

    h, _, K, _, _ = problem(size)
    op = ElasticOperator.of(h[size], fem.Material())
    op32, K32 = op.single(), K.astype(np.float32)
    B, B32 = fem.multigrid.nodal(K), fem.multigrid.nodal(K, np.float32)
    rows = []
    for m in (1, 16, 64):
        X = np.random.default_rng(0).standard_normal((K.shape[0], m))
        X32 = X.astype(np.float32)
        cases = (("matrix_free", lambda X=X: op @ X), ("assembled", lambda X=X: K @ X),
                 ("assembled_parallel", lambda X=X: block_product(K, X)),
                 ("matrix_free_single", lambda X=X32: op32 @ X),
                 ("assembled_parallel_single", lambda X=X32: block_product(K32, X)),
                 ("nodal", lambda X=X: block_product(B, X)),
                 ("nodal_single", lambda X=X32: block_product(B32, X)))
        times = {}
        for name, f in cases:
            f()   # compiled and warm
            best = np.inf
            for _ in range(3):
                t0 = time.perf_counter()
                f()
                best = min(best, time.perf_counter() - t0)
            times[name] = best
        rows.append({"size": size, "columns": m, **{f"{k}_s": v for k, v in times.items()},
                     "ratio": times["assembled"] / times["matrix_free"],
                     "ratio_parallel": times["assembled_parallel"] / times["matrix_free"],
                     "ratio_nodal": times["nodal"] / times["matrix_free"],
                     "operator_mb": op.nbytes / 1e6,
                     "assembled_mb": (K.data.nbytes + K.indices.nbytes) / 1e6,
                     "nodal_mb": (B.data.nbytes + B.indices.nbytes) / 1e6,
                     "nodal_single_mb": (B32.data.nbytes + B32.indices.nbytes) / 1e6})
        print(rows[-1], flush=True)
    return rows


def child(size: int, k: int, method: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--case", str(size), str(k), method],
                         capture_output=True, text=True, check=True)
    row = json.loads(out.stdout.strip().splitlines()[-1])
    print({key: v for key, v in row.items() if key != "lambda"}, flush=True)
    return row


def main():
    if "--case" in sys.argv:
        i = sys.argv.index("--case")
        print(json.dumps(one_case(int(sys.argv[i + 1]), int(sys.argv[i + 2]), sys.argv[i + 3])))
        return None
    fine = int(sys.argv[sys.argv.index("--fine") + 1]) if "--fine" in sys.argv else 2
    if "--operator" in sys.argv:   # the K·X timings alone, kept beside the other rows
        rows = load(f"gmg_{fine}x")
        rows["operator"] = operator_rows(fine)
        save(f"gmg_{fine}x", rows, merged=True)
        return rows
    if "--static" in sys.argv:     # the static solves alone, kept beside the other rows
        rows = load(f"gmg_{fine}x")
        rows["static"] = [child(fine, 0, f"static-{m}")
                          for m in ("cholmod", "gamg", "gmg-jacobi", "gmg")]
        save(f"gmg_{fine}x", rows, merged=True)
        return rows
    if "--eigen" in sys.argv:      # just these eigen cases at the fine level, rerun and merged
        methods = sys.argv[sys.argv.index("--eigen") + 1].split(",")
        rows = load(f"gmg_{fine}x")
        new = [child(fine, 50, m) for m in methods]
        rows["eigen"] = [r for r in rows["eigen"] if (r["size"], r["method"]) not in
                         {(fine, m) for m in methods}] + new
        _lambda_diffs(rows["eigen"])
        save(f"gmg_{fine}x", rows, merged=True)
        return rows
    rows = {"operator": operator_rows(fine), "eigen": []}
    cases = [(4, 20, m) for m in ("block", "lobpcg", "gmg8", "gmg16")]
    cases += [(fine, 50, m) for m in ("factor", "block16", "block32", "block64")]
    if fine >= 2:
        cases += [(fine, 50, "gmg4"), (fine, 50, "gmg8")]
    for size, k, method in cases:
        rows["eigen"].append(child(size, k, method))
    _lambda_diffs(rows["eigen"])
    save(f"gmg_{fine}x", rows)
    return rows


def _lambda_diffs(rows: list[dict]) -> None:
    """Each row's largest relative eigenvalue difference from block Lanczos's (the factor
    path) at its size."""
    for size in {r["size"] for r in rows}:
        same = [r for r in rows if r["size"] == size and "lambda" in r]
        ref = np.array(min(same, key=lambda r: r["method"] not in ("block", "block16"))["lambda"])
        for r in same:
            r["max_rel_lambda_diff"] = float(np.abs(np.array(r["lambda"]) / ref - 1).max())


if __name__ == "__main__":
    main()
