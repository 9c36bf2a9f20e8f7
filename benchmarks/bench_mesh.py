"""Time VoxelMesh.from_mask and the hierarchy build on the phantom.

Run: ``.venv/bin/python benchmarks/bench_mesh.py``. The baseline in the same process is a
plain ``np.unique``-based node numbering, so the ratio is meaningful on a noisy machine.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from voxmodal import fem
from voxmodal.fem.mesh import HEX_CORNERS

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402


def best_of(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def unique_numbering(mask: np.ndarray):
    """Baseline: number the corner nodes by sorting all 8E corner ids."""
    vox = np.argwhere(mask)
    lat = np.array(mask.shape) + 1
    c = vox[:, None, :] + HEX_CORNERS[None]
    lin = (c[..., 0] * lat[1] + c[..., 1]) * lat[2] + c[..., 2]
    ids, inverse = np.unique(lin, return_inverse=True)
    return ids, inverse.reshape(-1, 8)


#: the paper's Table 1: voxel size → (voxels, nodes, fixed points, loaded points)
PAPER_TABLE_1 = {16: (28, 91, 4, 4), 8: (219, 450, 4, 4), 4: (1840, 2664, 9, 4),
                 2: (14578, 17723, 11, 9), 1: (116630, 128924, 31, 22)}


def level_table(h) -> list[dict]:
    """The phantom's levels next to the paper's Table 1."""
    return [{"size": s, "voxels": h[s].n_elements, "nodes": h[s].n_nodes,
             "fixed_nodes": len(h.region_nodes("origin", s)),
             "loaded_nodes": len(h.region_nodes("insertion", s)),
             "paper_voxels": PAPER_TABLE_1[s][0], "paper_nodes": PAPER_TABLE_1[s][1],
             "voxels_vs_paper": h[s].n_elements / PAPER_TABLE_1[s][0] - 1,
             "nodes_vs_paper": h[s].n_nodes / PAPER_TABLE_1[s][1] - 1} for s in h.sizes]


def main() -> dict:
    volume = fem.anconeus_phantom()
    seg = fem.segment(volume)
    h = seg.spacing
    results = {
        "voxels_1x": seg.n_voxels,
        "from_mask_s": best_of(lambda: fem.VoxelMesh.from_mask(seg.mask, h)),
        "np_unique_baseline_s": best_of(lambda: unique_numbering(seg.mask)),
        "segment_s": best_of(lambda: fem.segment(volume), 3),
        "hierarchy_s": best_of(lambda: fem.build_hierarchy(seg), 3),
    }
    results["from_mask_speedup_vs_unique"] = (results["np_unique_baseline_s"]
                                              / results["from_mask_s"])
    for k, v in results.items():
        print(f"{k:32s} {v:.4g}")
    results["levels"] = level_table(fem.build_hierarchy(seg))
    save("mesh", results)
    return results


if __name__ == "__main__":
    main()
