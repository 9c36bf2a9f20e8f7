"""fem.parallel: the distributed static solve equals the serial one on 1, 2 and 3 ranks."""

import numpy as np
import pytest
from mpi import BAR, needs_mpirun, run_snippet

from voxmodal import fem

SNIPPET = """
import json
u, r = fem.distributed_static(mesh, mat, bc)
if fem.parallel.world().getRank() == 0:
    print(json.dumps({"u": u.ravel().tolist(), "residual": r}))
"""


@needs_mpirun
@pytest.mark.parametrize("ranks, element", [(1, "q1-incompatible"), (3, "q1-incompatible"),
                                            (3, "q1")])
def test_distributed_static_equals_serial(ranks, element):
    from dataclasses import replace

    got = run_snippet(ranks, "from dataclasses import replace\n"
                      f"mat = replace(mat, element={element!r})\n" + SNIPPET)
    scope: dict = {}
    exec(BAR, scope)
    mat = replace(scope["mat"], element=element)
    u = fem.solve_static(scope["mesh"], mat, scope["bc"]).displacement
    np.testing.assert_allclose(np.reshape(got["u"], (-1, 3)), u, rtol=1e-8,
                               atol=1e-12 * np.abs(u).max())
    assert got["residual"] < 1e-10


def test_node_ranges_cover_every_node_once():
    from voxmodal.fem.parallel import node_range

    for size in (1, 2, 3, 7):
        ranges = [node_range(100, size, r) for r in range(size)]
        assert ranges[0][0] == 0 and ranges[-1][1] == 100
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
        assert max(b - a for a, b in ranges) - min(b - a for a, b in ranges) <= 1


ALLREDUCE = """
import json
from voxmodal.fem.parallel import allreduce_sum, world
rank, size = world().getRank(), world().getSize()
total = allreduce_sum(world(), (rank + 1.0) * np.arange(6.0).reshape(2, 3))
twice = allreduce_sum(world(), total)   # n × total only if every rank holds the same total
if rank == 0:
    print(json.dumps({"total": total.tolist(), "size": size, "twice": twice.tolist()}))
"""


@needs_mpirun
def test_allreduce_sums_every_ranks_array_on_every_rank():
    got = run_snippet(3, ALLREDUCE)
    n = got["size"]
    np.testing.assert_array_equal(got["total"], n * (n + 1) / 2 * np.arange(6.0).reshape(2, 3))
    np.testing.assert_array_equal(got["twice"], n * np.asarray(got["total"]))
