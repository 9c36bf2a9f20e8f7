"""The comparison's reduced models: full StVK snapshots at loads between the compared ones cut
the reduced StVK error at every compared load (a cantilever bent to 30% strain), and training
loads lie inside the compared range of each direction."""

from dataclasses import replace

import numpy as np
import pytest

from voxmodal import fem, modal
from voxmodal.modal.nonlinear import ReducedModels, compare_nonlinear, snapshot_loads


@pytest.fixture(scope="module")
def cantilever(beam):
    mesh, mat, bc = beam
    mat = replace(mat, element="q1")    # reduced StVK is the full brick's polynomial on q1
    K, M = fem.assemble(mesh, mat)
    return mesh, mat, bc, modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)


def reduced_errors(models, forces):
    rows = compare_nonlinear(models, forces, compared=("reduced-stvk",))
    assert all(r["converged"] for r in rows)
    return np.array([r["rel_error"] for r in rows if r["model"] == "reduced-stvk"])


def test_snapshots_between_the_compared_loads_cut_the_reduced_error(cantilever):
    mesh, mat, bc, modes = cantilever
    forces = [10.0, 30.0, 60.0, 100.0]                # × 1 mN: tip strain 7% … 31%
    loads = snapshot_loads(forces, 3)
    assert loads == (25.0, 50.0, 75.0) and not set(loads) & set(forces)
    plain = ReducedModels.build(mesh, mat, bc, modes, 3)
    trained = ReducedModels.build(mesh, mat, bc, modes, 3, loads)
    assert trained.stvk.size == plain.stvk.size + 3
    assert trained.seconds["snapshots"] > 0
    before, after = reduced_errors(plain, forces), reduced_errors(trained, forces)
    assert before.max() > 0.02                        # the plain basis drifts at 31% strain
    assert np.all(after < 0.1 * before), (before, after)


def test_training_loads_stay_inside_each_direction_and_a_failed_one_names_its_load(cantilever):
    assert snapshot_loads([-0.2, 0.01, -0.05], 1) == (0.005, -0.1)
    assert snapshot_loads([0.3], 2) == (0.1, 0.2)
    with pytest.raises(fem.VoxmodalError, match="snapshots = -1: need 0 or more"):
        snapshot_loads([0.3], -1)
    mesh, mat, _, modes = cantilever
    # a 10 N axial push crushes the soft bar: StVK's Newton stops early
    push = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
            .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.06), total=(-1e-3, 0, 0)))
    with pytest.raises(fem.VoxmodalError, match=r"snapshot at 1e\+04 × the load: Newton"):
        ReducedModels.build(mesh, mat, push, modes, 3, (1e4,))
