"""The live session a scene builds: a reduced StVK view trains its snapshots on the range its
sliders play (both directions), and the trained basis holds the full solution there."""

from dataclasses import replace

import numpy as np
import pytest

from voxmodal.fem import lumped_mass_vector
from voxmodal.fem.cache import ArrayCache
from voxmodal.fem.hyperelastic import solve_nonlinear
from voxmodal.render.app import Scene
from voxmodal.render.app.live import live_session
from voxmodal.render.app.stages import Runner
from voxmodal.render.live import force_range


def session_for(snapshots: int):
    data = {"mesh": {"sizes": [8], "simulate": 8, "show": 8}, "output": {"dir": ""},
            "load": {"muscle": {"max_isometric_force": 0.02}},
            "analysis": {"playback": {"model": "reduced-stvk", "live": "web", "n_modes": 6},
                         "nonlinear": {"n_modes": 6, "derivative_modes": 2,
                                       "snapshots": snapshots}}}
    runner = Runner(Scene.from_dict(data), ArrayCache(None), None, lambda *_: None)
    return runner, live_session(runner)


@pytest.mark.slow   # ~10 s: three full static solves
def test_live_snapshots_train_on_the_sliders_range():
    _, plain = session_for(0)
    runner, trained = session_for(1)
    model = trained.model
    low, high = force_range(model.muscle)
    assert (low, high) == (-model.max_external, model.max_force)
    assert np.allclose((low, high), (-0.02, 2.8 * 0.02))     # eccentric 1.8× + external
    assert trained.model.nonlinear.size == plain.model.nonlinear.size + 2
    # the full StVK shape halfway up the push range is in the trained basis, not the plain one
    mesh, bc = runner.get("hierarchy")[8], runner.unit_load(8)
    u = solve_nonlinear(mesh, runner.material(8),
                        replace(bc, forces=0.5 * high * bc.forces)).displacement.ravel()
    m = lumped_mass_vector(mesh, runner.material(8))

    def missed(U):
        return np.linalg.norm(U @ (U.T @ (m * u)) - u) / np.linalg.norm(u)

    assert missed(trained.model.nonlinear.basis) < 1e-6 < missed(plain.model.nonlinear.basis)
