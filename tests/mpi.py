"""Running a snippet under ``mpirun`` for the distributed tests."""

import json
import os
import shutil
import subprocess
import sys

import pytest

ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
       "OMPI_MCA_rmaps_base_oversubscribe": "1",
       "OMPI_MCA_btl_vader_single_copy_mechanism": "none"}
needs_mpirun = pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")

#: the problem every distributed test solves: a 12 × 4 × 3 bar, clamped at x = 0
BAR = """
import numpy as np
from voxmodal import fem
mesh = fem.VoxelMesh.from_mask(np.ones((12, 4, 3), bool), spacing=0.01)
mat = fem.Material(E=1e6, nu=0.3, rho=1000.0)
bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
      .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.12), total=(0, 0, -1e-3)))
"""


def mpirun(ranks: int, args: list[str], timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run(["mpirun", "-n", str(ranks), sys.executable, *args],
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **ENV})


def run_snippet(ranks: int, code: str) -> dict:
    """Run ``BAR + code`` on ``ranks`` ranks; rank 0 prints one JSON line, returned."""
    out = mpirun(ranks, ["-c", BAR + code])
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])
