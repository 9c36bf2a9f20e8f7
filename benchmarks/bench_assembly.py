"""Assembly of K and M per LOD against scikit-fem, and the static solve per LOD.

Run: ``.venv/bin/python benchmarks/bench_assembly.py [--sizes 16 8 4 2 1]``. Both assemblies run
on the same mesh in the same process; the ratio is what counts on a shared machine.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import best_of, save  # noqa: E402
from skfem_reference import skfem_stiffness  # noqa: E402

from voxmodal import fem  # noqa: E402


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 8, 4, 2, 1])
    parser.add_argument("--skfem-sizes", type=int, nargs="+", default=[4, 2, 1])
    parser.add_argument("--static-sizes", type=int, nargs="+", default=[16, 8, 4, 2, 1])
    args = parser.parse_args(argv)
    h = fem.build_hierarchy(fem.anconeus_phantom())
    mat = fem.Material()
    lam, mu = (float(x) for x in mat.lame())
    fem.assemble(h[16], mat)  # compile the numba kernels outside the timings
    rows = []
    for s in args.sizes:
        mesh = h[s]
        row = {"size": s, "voxels": mesh.n_elements, "dofs": mesh.n_dofs}
        row["assemble_s"], (K, _) = best_of(lambda m=mesh: fem.assemble(m, mat))
        if s in args.skfem_sizes:
            row["skfem_s"], K_ref = best_of(lambda m=mesh: skfem_stiffness(m, lam, mu), 1)
            row["skfem_ratio"] = row["skfem_s"] / row["assemble_s"]
            row["max_rel_diff"] = float(abs(K - K_ref).max() / abs(K).max())
        if s in args.static_sizes:
            fixed, loaded = h.region_nodes("origin", s), h.region_nodes("insertion", s)
            bc = fem.attachment_conditions(mesh, fixed, loaded, 250.0)
            with np.errstate(all="ignore"), fem.StaticSolver(mesh, mat, bc, K) as solver:
                res = solver.solve()
            row.update(factor_s=res.seconds["factor"], solve_s=res.seconds["solve"],
                       residual=res.residual, solver=res.solver)
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in row.items()), flush=True)
        rows.append(row)
    save("assembly", rows)
    return rows


if __name__ == "__main__":
    import warnings

    warnings.simplefilter("ignore", UserWarning)  # the linear-theory strain warning
    main()
