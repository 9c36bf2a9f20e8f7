"""modal.eigen.parallel: the distributed eigen-solve equals the serial one on 1–3 ranks."""

import numpy as np
import pytest
from mpi import BAR, needs_mpirun, run_snippet

import fem
import modal

SNIPPET = """
import json, modal
b = modal.distributed_eigenmodes(mesh, mat, bc.fixed_dofs, 6)
if fem.parallel.world().getRank() == 0:
    print(json.dumps({"omega": b.omega.tolist(), "ranks": b.meta["ranks"],
                      "residuals": b.residuals.tolist(), "vectors": b.vectors[:, 0].tolist()}))
"""


@needs_mpirun
@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_distributed_modes_equal_serial(ranks):
    got = run_snippet(ranks, SNIPPET)
    scope: dict = {}
    exec(BAR, scope)
    K, M = fem.assemble(scope["mesh"], scope["mat"])
    basis = modal.eigenmodes(K, M, 6, fixed_dofs=scope["bc"].fixed_dofs)
    assert got["ranks"] == ranks
    np.testing.assert_allclose(got["omega"], basis.omega, rtol=1e-9)
    assert max(got["residuals"]) < 1e-8
    # the gathered mode is the serial one up to sign
    phi, ref = np.asarray(got["vectors"]), basis.vectors[:, 0]
    assert abs(abs(phi @ (M @ ref)) - 1.0) < 1e-8


FREE = """
import json, modal
b = modal.distributed_eigenmodes(mesh, mat, [], 8)
if fem.parallel.world().getRank() == 0:
    print(json.dumps({"omega": b.omega.tolist(), "n_rigid": b.n_rigid}))
"""


@needs_mpirun
def test_a_free_body_under_mpi_has_its_six_rigid_modes():
    got = run_snippet(2, FREE)
    scope: dict = {}
    exec(BAR, scope)
    K, M = fem.assemble(scope["mesh"], scope["mat"])
    serial = modal.eigenmodes(K, M, 8)
    assert got["n_rigid"] == serial.n_rigid == 6
    np.testing.assert_allclose(got["omega"][6:], serial.omega[6:], rtol=1e-9)

