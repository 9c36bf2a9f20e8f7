"""The same answers under MPI: eigenvalues and a static solve on 1, 2 and 3 ranks."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import fem
import modal

SCRIPT = """
import json, numpy as np, fem
from modal.parallel import distributed_eigenmodes, distributed_static, world
mesh = fem.VoxelMesh.from_mask(np.ones((12, 4, 3), bool), spacing=0.01)
mat = fem.Material(E=1e6, nu=0.3, rho=1000.0)
bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
      .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.12), total=(0, 0, -1e-3)))
b = distributed_eigenmodes(mesh, mat, bc.fixed_dofs, 6)
u, r = distributed_static(mesh, mat, bc)
if world().getRank() == 0:
    print(json.dumps({"omega": b.omega.tolist(), "ranks": b.meta["ranks"],
                      "u": u.ravel().tolist(), "residual": r,
                      "vectors": b.vectors[:, 0].tolist()}))
"""


def serial():
    mesh = fem.VoxelMesh.from_mask(np.ones((12, 4, 3), bool), spacing=0.01)
    mat = fem.Material(E=1e6, nu=0.3, rho=1000.0)
    bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0.0))
          .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.12), total=(0, 0, -1e-3)))
    K, M = fem.assemble(mesh, mat)
    return (modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs),
            fem.solve_static(mesh, mat, bc).displacement, M)


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_distributed_results_equal_serial(ranks):
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMPI_MCA_btl_vader_single_copy_mechanism":
           "none"}
    out = subprocess.run(["mpirun", "-n", str(ranks), sys.executable, "-c", SCRIPT],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    basis, u, M = serial()
    assert got["ranks"] == ranks
    np.testing.assert_allclose(got["omega"], basis.omega, rtol=1e-9)
    np.testing.assert_allclose(np.reshape(got["u"], (-1, 3)), u, rtol=1e-8,
                               atol=1e-12 * np.abs(u).max())
    assert got["residual"] < 1e-10
    # the gathered mode is the serial one up to sign
    phi, ref = np.asarray(got["vectors"]), basis.vectors[:, 0]
    assert abs(abs(phi @ (M @ ref)) - 1.0) < 1e-8


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
def test_scene_under_mpi_matches_serial(tmp_path):
    from render.pipeline import Scene

    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\nsizes = [8]\nsimulate = 8\nshow = 8\n'
                     '[analysis]\nstatic = { forces = [1.0] }\nmodes = { n = 6 }\n'
                     '[output]\nnpz = false\n')
    env = {**os.environ, "OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1"}
    out = subprocess.run(["mpirun", "-n", "2", sys.executable, "-m", "render.cli", "run",
                          str(scene), "--out", str(tmp_path / "mpi"), "--no-cache"],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    par = json.loads((tmp_path / "mpi" / "summary.json").read_text())
    ser = Scene.from_toml(scene).run(cache_dir=None, out_dir=tmp_path / "serial",
                                     echo=lambda *_: None)
    np.testing.assert_allclose(par["modes"]["freq_hz"], ser.modes.freq_hz, rtol=1e-9)
    np.testing.assert_allclose(par["static"]["max_displacement_m"],
                               [np.linalg.norm(ser.static["displacement"][0], axis=1).max()],
                               rtol=1e-8)
