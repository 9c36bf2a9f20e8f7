"""fem.halo: this rank's rows of a distributed product equal the serial product's, on 1–3
ranks, and the PETSc matrices they were made from are left intact; the block V-cycle over the
distributed levels converges as the serial one does."""

import numpy as np
import pytest
from mpi import needs_mpirun, run_snippet

PRODUCTS = """
import json
from voxmodal.fem.halo import HaloOperator
from voxmodal.fem.parallel import allreduce_sum, dense_product, world
from voxmodal.fem.pcmg import DistributedMultigrid, owned_span
h = fem.build_hierarchy(np.ones((12, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
levels = DistributedMultigrid(h, mat, held)
serial = fem.Multigrid.of(h, mat, held, matrix_free=False)
comm, rank, size = world(), world().getRank(), world().getSize()
rng = np.random.default_rng(7)
errors = []
for i in range(2):
    fine = owned_span(levels.free[i], h[levels.sizes[i]].n_nodes, size, rank)
    coarse = owned_span(levels.free[i + 1], h[levels.sizes[i + 1]].n_nodes, size, rank)
    X = rng.standard_normal((len(levels.free[i]), 5))      # the same full block on each rank
    Xc = rng.standard_normal((len(levels.free[i + 1]), 5))
    A, P = HaloOperator(levels.levels[i], transpose=False), HaloOperator(levels.transfers[i])
    A_ref = serial.levels[i].A @ X
    P_ref, PT_ref = serial.levels[i].P @ Xc, serial.levels[i].P.T @ X
    for got, ref, span in ((A @ X[slice(*fine)], A_ref, fine),
                           (P @ Xc[slice(*coarse)], P_ref, fine),
                           # the PETSc transfer itself is left as it was (not transposed)
                           (dense_product(levels.transfers[i], Xc[slice(*coarse)]), P_ref,
                            fine),
                           (P.T @ X[slice(*fine)], PT_ref, coarse)):
        errors.append(np.abs(got - ref[slice(*span)]).max() / np.abs(ref).max())
    ghosts = len(A.ghosts)
    A.close(), P.close()
worst = allreduce_sum(comm, np.eye(size)[rank] * max(errors)).max()
levels.close()
if rank == 0:
    print(json.dumps({"worst": float(worst), "ghosts": ghosts}))
"""


@needs_mpirun
@pytest.mark.parametrize("ranks", [1, 2, 3])
def test_halo_products_equal_the_serial_ones(ranks):
    # operators, prolongations and their transposes, on this rank's rows of a block; under
    # 2 and 3 ranks the slabs have ghost nodes (none on one rank)
    got = run_snippet(ranks, PRODUCTS)
    assert got["worst"] < 1e-13
    assert (got["ghosts"] > 0) == (ranks > 1)


CYCLE = """
import json
from voxmodal.fem.halo import block_multigrid
from voxmodal.fem.parallel import allreduce_sum, world
from voxmodal.fem.pcmg import DistributedMultigrid
h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
levels = DistributedMultigrid(h, mat, held)
mg = block_multigrid(levels)
comm, s = world(), levels.system
b = np.random.default_rng(3).standard_normal((s.n_global, 2))[s.first:s.first + s.n_local]
norm = lambda r: float(np.sqrt(allreduce_sum(comm, np.array([np.sum(r * r)]))[0]))
x, history = np.zeros_like(b), []
for _ in range(30):      # V-cycles as a stationary iteration, the norms over all ranks
    r = b - mg.operator @ x
    history.append(norm(r) / norm(b))
    x += mg(r)
levels.close()
if comm.getRank() == 0:
    print(json.dumps({"history": history}))
"""


@needs_mpirun
@pytest.mark.parametrize("ranks", [1, 2])
def test_the_distributed_block_cycle_converges_at_the_serial_cycles_rate(ranks):
    from voxmodal import fem

    got = np.asarray(run_snippet(ranks, CYCLE)["history"])
    h = fem.build_hierarchy(np.ones((16, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
    held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    mat = fem.Material(E=1e6, nu=0.3, rho=1000.0)
    _, serial = fem.Multigrid.of(h, mat, held, matrix_free=False).solve(
        np.random.default_rng(3).standard_normal((3 * (h[1].n_nodes - len(held[1])), 2)),
        rtol=1e-12)
    rate = (got[7] / got[1]) ** (1 / 6)          # the mean factor per cycle
    serial_rate = (serial[7] / serial[1]) ** (1 / 6)
    assert got[-1] < 1e-10
    assert rate < 0.5 and abs(np.log(rate / serial_rate)) < np.log(1.2), (rate, serial_rate)
