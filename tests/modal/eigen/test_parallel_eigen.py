"""modal.eigen.parallel: the distributed eigen-solve equals the serial one on 1–3 ranks, by
either method."""

import numpy as np
import pytest
from mpi import BAR, needs_mpirun, run_snippet

from voxmodal import fem, modal

SNIPPET = """
import json
from voxmodal import modal
b = modal.distributed_eigenmodes(mesh, mat, bc.fixed_dofs, 6, method=METHOD)
if fem.parallel.world().getRank() == 0:
    print(json.dumps({"omega": b.omega.tolist(), "ranks": b.meta["ranks"],
                      "method": b.meta["method"], "factor": b.meta["factor"],
                      "residuals": b.residuals.tolist(), "vectors": b.vectors[:, 0].tolist()}))
"""


@needs_mpirun
@pytest.mark.parametrize("method", ["block", "krylovschur"])
@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_distributed_modes_equal_serial(ranks, method):
    got = run_snippet(ranks, f"METHOD = {method!r}" + SNIPPET)
    scope: dict = {}
    exec(BAR, scope)
    K, M = fem.assemble(scope["mesh"], scope["mat"])
    basis = modal.eigenmodes(K, M, 6, fixed_dofs=scope["bc"].fixed_dofs)
    assert got["ranks"] == ranks and got["method"] == method and got["factor"] == "mumps"
    np.testing.assert_allclose(got["omega"], basis.omega, rtol=1e-9)
    assert max(got["residuals"]) < 1e-8
    # the gathered mode is the serial one up to sign
    phi, ref = np.asarray(got["vectors"]), basis.vectors[:, 0]
    assert abs(abs(phi @ (M @ ref)) - 1.0) < 1e-8


FREE = """
import json
from voxmodal import modal
b = modal.distributed_eigenmodes(mesh, mat, [], 8)   # the default method: block Lanczos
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



INVARIANT = """
import json, scipy.linalg as la
from voxmodal.fem.parallel import DistributedSystem, mumps_cholesky
from voxmodal.modal.eigen.block import BlockSolver, Rows, lanczos
s = DistributedSystem(mesh, mat, bc.fixed_dofs)
K, M = fem.assemble(mesh, mat)
Kf, Mf = (A[s.free][:, s.free].toarray() for A in (K, M))
ref, V = la.eigh(Kf, Mf, subset_by_index=[0, 5])
rows = Rows(s.n_global, s.first, s.n_local, s.comm)
lam, _, meta = lanczos(lambda: BlockSolver(mumps_cholesky(s.A, "t_"), rows), s.m_local, 6,
                       0.0, 1e-10, 4, 60, rows, rows.local(V[:, :4]))
if fem.parallel.world().getRank() == 0:
    print(json.dumps({"lam": lam.tolist(), "ref": ref.tolist()}))
"""


@needs_mpirun
def test_distributed_block_lanczos_survives_an_invariant_krylov_space():
    # started on 4 exact modes, the first block solve adds nothing new: each rank's rows of
    # the block vanish together, the Householder fallback runs on the gathered block, and the
    # refill is drawn for all rows alike
    got = run_snippet(2, INVARIANT)
    np.testing.assert_allclose(got["lam"], got["ref"], rtol=1e-10)


def test_an_unknown_distributed_method_is_refused_by_name():
    scope: dict = {}
    exec(BAR, scope)
    with pytest.raises(fem.VoxmodalError, match="'lobpcg'.*allowed"):
        modal.distributed_eigenmodes(scope["mesh"], scope["mat"], [], 4, method="lobpcg")


GMG = """
import json
from voxmodal import modal
from voxmodal.modal.eigen.parallel import distributed_gmg_eigenmodes
h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
b = distributed_gmg_eigenmodes(h, mat, held, 6)
if fem.parallel.world().getRank() == 0:
    print(json.dumps({"omega": b.omega.tolist(), "ranks": b.meta["ranks"],
                      "method": b.meta["method"], "levels": b.meta["levels"],
                      "residuals": b.residuals.tolist(), "vectors": b.vectors.tolist()}))
"""


@needs_mpirun
@pytest.mark.parametrize("ranks", [1, 2, pytest.param(3, marks=pytest.mark.slow)])  # 3: ~14 s
def test_distributed_lobpcg_gmg_equals_dense_eigh(ranks):
    # no factor of the fine level: LOBPCG on each rank's rows with the distributed block
    # V-cycle; the reference is LAPACK's dense generalized eigh on the whole level
    import scipy.linalg as la

    got = run_snippet(ranks, GMG)
    h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
    K, M = fem.assemble(h[1], fem.Material(E=1e6, nu=0.3, rho=1000.0))
    held = np.flatnonzero(h[1].nodes[:, 0] < 1e-9)
    free = np.setdiff1d(np.arange(h[1].n_dofs), 3 * held[:, None] + np.arange(3))
    Kf, Mf = K[free][:, free].toarray(), M[free][:, free].toarray()
    lam, V = la.eigh(Kf, Mf, subset_by_index=[0, 5])
    assert got["ranks"] == ranks and got["method"] == "lobpcg-gmg"
    assert got["levels"] == [1, 2, 4]
    np.testing.assert_allclose(got["omega"], np.sqrt(lam), rtol=1e-8)
    assert max(got["residuals"]) < 1e-8
    # the gathered modes span the dense ones' space (the pairs 0/1 and 3/4 are degenerate:
    # the square cross-section bends alike both ways)
    X = np.asarray(got["vectors"])[free]
    overlap = np.linalg.svd(V.T @ Mf @ X, compute_uv=False)
    assert overlap.min() > 1 - 1e-8


@needs_mpirun
@pytest.mark.parametrize("ranks", [1, 2])
def test_the_distributed_nested_coarse_start_gives_the_same_pairs(ranks):
    """With NESTED_FROM at 0 the distributed coarse start is LOBPCG on the coarser block
    cycle, started from the level below by block Lanczos on MUMPS: the fine pairs still
    equal those from the factor path's start to 1e-8, and are residual-checked."""
    nested = GMG.replace("b = distributed_gmg_eigenmodes", "import voxmodal.modal.eigen.gmg as g\n"
                         "g.NESTED_FROM = 0\nb = distributed_gmg_eigenmodes").replace(
        '"method": b.meta["method"],', '"method": b.meta["warm_start_method"], '
        '"below": b.meta["warm_start_below"], "inner": b.meta["warm_start_iterations"],')
    got, ref = run_snippet(ranks, nested), run_snippet(1, GMG)
    assert got["ranks"] == ranks and got["method"] == "lobpcg-gmg"
    assert got["below"] == [4, "block"] and got["inner"] >= 1
    np.testing.assert_allclose(got["omega"], ref["omega"], rtol=1e-8)
    assert max(got["residuals"]) < 1e-8


@pytest.mark.parametrize("change, message", [
    ({"n_modes": 0}, "n_modes = 0: expected a whole number"),
    ({"n_modes": 10_000}, "at most"),
    ({"sizes": [1]}, r"sizes = \[1\]: expected two or more"),
    ({"sizes": [1, 3]}, r"sizes = \[1, 3\]"),
    ({"fixed_nodes": "only-fine"}, r"no held nodes for level\(s\) \[2, 4\]"),
    ({"fixed_nodes": "none"}, "free body"),
])
def test_the_distributed_gmg_solve_refuses_bad_arguments_by_name(change, message):
    from voxmodal.modal.eigen.parallel import distributed_gmg_eigenmodes

    h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
    held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    args = {"n_modes": 4, "sizes": None, "fixed_nodes": held, **change}
    if args["fixed_nodes"] == "only-fine":
        args["fixed_nodes"] = {1: held[1]}
    elif args["fixed_nodes"] == "none":
        args["fixed_nodes"] = {s: np.zeros(0, int) for s in h.sizes}
    with pytest.raises(fem.VoxmodalError, match=message):
        distributed_gmg_eigenmodes(h, fem.Material(), args["fixed_nodes"], args["n_modes"],
                                   sizes=args["sizes"])
