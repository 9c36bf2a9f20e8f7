"""What a run costs in memory per voxel of its volume, measured: the floor that every run pays
before any level is solved (read, smooth, segment, the coarsest level), against which a header
is checked before its data are read (:data:`fem.io.FLOOR_BYTES_PER_VOXEL`), and what a
``mesh`` run of every level costs per voxel of tissue.

Run: ``.venv/bin/python benchmarks/bench_memory.py`` → ``results/memory.json``. Each case is
one fresh process (``voxmodal mesh FILE ...`` in-process, then its peak resident memory,
``ru_maxrss``); the cost per voxel is the slope of the peak over the volume's voxel count
between cube volumes of 96³ … 224³ voxels (the fixed cost of Python and its libraries
cancels in the slope). Cases:

* ``floor``: a uint8 volume whose tissue is a small ball (radius 12 voxels), ``--sizes 16``:
  what the reader, the filter and the segmentation cost per declared voxel, whatever the body;
* ``floor-float32``: the same in float32 (the input's own bytes on top);
* ``levels``: a float32 ball filling half the cube, ``mesh`` with the default levels (16 … 2):
  per voxel of the volume and per voxel of tissue.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

SIDES = (96, 160, 224)
PROBE = """
import json, resource, sys
from voxmodal.render.app.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "peak": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))
"""


def ball(side: int, radius: float, dtype) -> np.ndarray:
    """A ball of ``radius`` voxels about the centre of a 16³ block (so a small one still
    fills the coarsest level's block)."""
    c = (np.arange(side) + 0.5 - (16 * (side // 32) + 8)) ** 2
    r2 = c[:, None, None] + c[None, :, None] + c[None, None, :]
    return (r2 <= radius**2).astype(dtype) * (200 if dtype == np.uint8 else 1.0)


def peak(path: Path, out: Path, extra: list[str]) -> int:
    argv = ["mesh", str(path), "--spacing", "0.001", "--no-cache", "--out", str(out), *extra]
    done = subprocess.run([sys.executable, "-P", "-c", PROBE, *argv], capture_output=True,
                          text=True, check=True)
    record = json.loads(done.stdout.strip().splitlines()[-1])
    if record["rc"] != 0:
        raise RuntimeError(f"mesh failed on {path}: {done.stderr.strip()[-300:]}")
    return int(record["peak"])


def case(name: str, radius, dtype, extra: list[str], tmp: Path) -> dict:
    rows = []
    for side in SIDES:
        data = ball(side, radius(side), dtype)
        path = tmp / f"{name}_{side}.npy"
        np.save(path, data)
        rows.append({"side": side, "voxels": side**3, "tissue_voxels": int((data > 0).sum()),
                     "peak_bytes": peak(path, tmp / f"out_{name}_{side}", extra)})
        path.unlink()
    n = np.array([r["voxels"] for r in rows], float)
    p = np.array([r["peak_bytes"] for r in rows], float)
    slope, fixed = np.polyfit(n, p, 1)
    tissue = np.array([r["tissue_voxels"] for r in rows], float)
    out = {"case": name, "dtype": np.dtype(dtype).name, "args": extra, "rows": rows,
           "bytes_per_voxel": float(slope), "fixed_bytes": float(fixed)}
    if tissue.ptp() > 0.1 * tissue.max():
        out["bytes_per_tissue_voxel"] = float(np.polyfit(tissue, p, 1)[0])
    return out


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        results = [case("floor", lambda s: 12.0, np.uint8, ["--sizes", "16"], tmp),
                   case("floor-float32", lambda s: 12.0, np.float32, ["--sizes", "16"], tmp),
                   case("levels", lambda s: 0.39 * s, np.float32, [], tmp)]
    for r in results:
        print(f"{r['case']:>14}: {r['bytes_per_voxel']:.1f} bytes per voxel"
              + (f", {r['bytes_per_tissue_voxel']:.0f} per tissue voxel"
                 if "bytes_per_tissue_voxel" in r else ""))
    save("memory", results)


if __name__ == "__main__":
    main()
