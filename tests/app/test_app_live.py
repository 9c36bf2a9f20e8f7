"""The live session a scene builds: a reduced StVK view trains its snapshots on the range its
sliders play (both directions), and the trained basis holds the full solution there."""

from dataclasses import replace

import numpy as np
import pytest

from voxmodal import fem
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


def active_session(damping=None):
    data = {"mesh": {"sizes": [16, 8], "simulate": 16, "show": 8}, "output": {"dir": ""},
            "damping": {"alpha": 20.0} if damping is None else damping,
            "analysis": {"playback": {"model": "active", "live": "web", "n_modes": 20}}}
    runner = Runner(Scene.from_dict(data), ArrayCache(None), None, lambda *_: None)
    return runner, live_session(runner)


@pytest.mark.slow   # ~10 s: a training on the full reference, 4 s of live stepping
def test_the_live_active_muscle_contracts_at_true_scale_to_its_reduced_equilibrium():
    from voxmodal.render.app.live import ACTIVE_EXTERNAL_FRACTION
    from voxmodal.render.live import LiveModel, LiveSession

    runner, session = active_session()
    model = session.model
    assert model.active and model.scale == 1.0 and "reduced active muscle" in model.description
    # the external slider: 2% of the muscle's own σ_max × mean cross-section, not Stern's 60 N
    seg, bc = runner.get("segmentation"), runner.unit_load(16)
    ends = [runner.get("hierarchy")[16].nodes[m].mean(axis=0)
            for m in (bc.fixed.any(axis=1), np.abs(bc.forces).sum(axis=1) > 0)]
    own = 0.3e6 * seg.tissue_volume / np.linalg.norm(ends[0] - ends[1])
    assert model.max_external == pytest.approx(ACTIVE_EXTERNAL_FRACTION * own)
    assert 20 < own < 200                      # tens of newtons: a small muscle's force

    class Clock:
        now = 0.0

        def __call__(self):
            return self.now

    clock = Clock()
    live = LiveSession(model, clock=clock)
    live.controls.activation = 1.0
    for _ in range(240):            # 4 s: the activation follows its slider, the motion dies
        clock.now += 1 / 60
        live.advance()
    assert not live.message and live.activation == pytest.approx(1.0, abs=1e-6)
    u = (model.nonlinear.basis @ live.stepper.q).reshape(-1, 3)
    static = model.static_displacement(0.0, 1.0)
    np.testing.assert_allclose(u, static, atol=2e-2 * np.abs(static).max())
    # it shortens: the insertion moves toward the held origin by millimetres, at scale 1
    mesh, bc = runner.get("hierarchy")[16], runner.unit_load(16)
    held, loaded = bc.fixed.any(axis=1), np.abs(bc.forces).sum(axis=1) > 0
    toward = mesh.nodes[held].mean(axis=0) - mesh.nodes[loaded].mean(axis=0)
    pull = u[loaded] @ (toward / np.linalg.norm(toward))
    assert pull.mean() > 1e-3
    with pytest.raises(fem.VoxmodalError, match=r"the reduced active muscle at the live view's "
                                                r"full activation and force"):
        LiveModel(runner.get("hierarchy"), 16, [8, 16], model.basis, bc.forces.ravel(), 20.0,
                  0.0, max_external=600.0, nonlinear=model.nonlinear)   # 600 N from outside


@pytest.mark.slow   # ~10 s: a training, 2 s of live stepping
def test_at_the_default_damping_the_live_muscle_contracts_without_pausing():
    """The scene's Rayleigh damping (α = 1/s, β = 1e-4 s on the rest tangent): full activation
    from rest plays on (without β the stiff columns rang, the muscle overshot its trained
    states and the view paused within a second), and the muscle has shortened."""
    from voxmodal.render.live import LiveSession

    runner, session = active_session(damping={})
    assert session.model.beta == 1e-4 and session.model.alpha == 1.0

    class Clock:
        now = 0.0

        def __call__(self):
            return self.now

    clock = Clock()
    live = LiveSession(session.model, clock=clock)
    live.controls.activation = 1.0
    for _ in range(120):
        clock.now += 1 / 60
        live.advance()
    assert not live.message and not live.controls.paused
    mesh, bc = runner.get("hierarchy")[16], runner.unit_load(16)
    u = (session.model.nonlinear.basis @ live.stepper.q).reshape(-1, 3)
    held, loaded = bc.fixed.any(axis=1), np.abs(bc.forces).sum(axis=1) > 0
    toward = mesh.nodes[held].mean(axis=0) - mesh.nodes[loaded].mean(axis=0)
    assert (u[loaded] @ (toward / np.linalg.norm(toward))).mean() > 1e-3


def test_the_live_sliders_drive_a_muscle_or_a_tissue_as_the_scene_says():
    from voxmodal.render.app.live import check_live, live_drive
    from voxmodal.render.app.schema import validate

    organ = {"volume": {"source": "inclusion"}, "boundary": {"fixed": ["base"],
                                                             "loaded": ["top"]}}
    assert live_drive(validate(organ)) == "tissue"
    assert live_drive(validate({**organ, "analysis": {"playback": {"drive": "muscle"}}})) == \
        "muscle"
    assert live_drive(validate({})) == "muscle"                 # the muscle phantom
    p = validate({"analysis": {"playback": {"model": "active", "drive": "tissue",
                                            "live": "web"}}})
    with pytest.raises(fem.VoxmodalError, match="model = 'active' is driven by the muscle's "
                                                "own activation: drive = 'tissue' has none"):
        check_live(p["analysis"]["playback"])
    # the scene's organ plays with one force slider, its range fitted to the body
    data = {**organ, "mesh": {"sizes": [4], "simulate": 4, "show": 4}, "output": {"dir": ""},
            "analysis": {"playback": {"live": "web", "n_modes": 6}}}
    runner = Runner(Scene.from_dict(data), ArrayCache(None), None, lambda *_: None)
    session = live_session(runner)
    assert session.model.tissue and session.model.max_external > 0
    assert "joint" not in session.readout() and "muscle" not in session.readout()
