"""How well a coarse simulation predicts the fine deformation (paper Section 4).

Run: ``.venv/bin/python benchmarks/bench_mapping.py``. The static case (origin fixed, 1 N at the
insertion along the line of action) is solved at 8×, 4× and 2×, mapped onto the 1× nodes by the
coarse bricks' shape functions, and compared with a direct 1× solve: relative L2 error over all
1× nodes, error of the peak displacement, and how many 1× nodes had to be extrapolated.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

from voxmodal import fem  # noqa: E402


def solve(h, size, material):
    mesh = h[size]
    fixed, loaded = h.region_nodes("origin", size), h.region_nodes("insertion", size)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fem.solve_static(mesh, material, bc).displacement


def main():
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4, 2, 1))
    material = fem.Material()
    fine = solve(h, 1, material)
    peak = np.linalg.norm(fine, axis=1).max()
    rows = []
    for size in (8, 4, 2):
        P, outside = fem.prolongation_matrix(h, size, 1)
        mapped = P @ solve(h, size, material)
        rows.append({"coarse": size, "relative_l2_error":
                     float(np.linalg.norm(mapped - fine) / np.linalg.norm(fine)),
                     "peak_error": float(abs(np.linalg.norm(mapped, axis=1).max() - peak) / peak),
                     "extrapolated_nodes": outside, "fine_nodes": h[1].n_nodes})
        print(rows[-1], flush=True)
    save("mapping", rows)
    return rows


if __name__ == "__main__":
    main()
