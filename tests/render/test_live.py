"""The live session without a display: clock-tied stepping, the Stern load, the level policy."""

import numpy as np
import pytest

from voxmodal import fem, modal
from voxmodal.fem import VoxmodalError
from voxmodal.render.live import ANGLE_TIME_CONSTANT_S, STEP_S, LiveModel, LiveSession, LodPolicy


def play(session, seconds, frame_s, level=None):
    """Run frames of ``frame_s`` wall seconds for ``seconds``; the shown points at the end."""
    lvl = session.level if level is None else level
    points = np.empty((lvl.n_points, 3), np.float32)
    mags = np.empty(lvl.n_points, np.float32)
    for _ in range(int(round(seconds / frame_s))):
        session.clock.now += frame_s
        session.frame(points, mags)
    return points, mags


def modal_static(model: LiveModel, force: float, level) -> np.ndarray:
    """The kept modes' static displacement of the shown points under ``force`` (N)."""
    q = force * model.model.modal_patterns[:, 0] / model.basis.eigenvalues
    return (level.Phi @ q).reshape(-1, 3)


def test_simulated_time_follows_the_clock_not_the_frame_count(live_model, clock):
    fast, slow = LiveSession(live_model, clock=clock), None
    fast.controls.external_n = 20.0
    play(fast, 12.0, 1 / 60)
    clock2 = type(clock)()
    slow = LiveSession(live_model, clock=clock2)
    slow.controls.external_n = 20.0
    play(slow, 12.0, 0.25)
    assert fast.sim_time == pytest.approx(12.0, abs=STEP_S)
    assert slow.sim_time == pytest.approx(12.0, abs=STEP_S)
    # 720 frames or 48: the same physical state (the first step's ramp differs by < 1 frame)
    np.testing.assert_allclose(fast.stepper.q, slow.stepper.q,
                               atol=2e-3 * np.abs(slow.stepper.q).max())


def test_a_held_force_settles_at_the_static_shape_and_releases_to_rest(live_parts, live_model,
                                                                      clock):
    _, _, _, _, direction = live_parts
    session = LiveSession(live_model, clock=clock)
    session.policy.auto = False
    lvl = session.level
    session.controls.external_n = 30.0
    points, mags = play(session, 15.0, 0.1)
    u = (points - lvl.rest) / live_model.scale
    static = modal_static(live_model, 30.0, lvl)
    np.testing.assert_allclose(u, static, atol=2e-3 * np.abs(static).max())
    np.testing.assert_allclose(mags, np.linalg.norm(u, axis=1), rtol=1e-4,
                               atol=1e-6 * mags.max())
    assert float((u @ direction).mean()) > 0   # the body moves where the force points
    session.controls.external_n = 0.0
    points, _ = play(session, 15.0, 0.1)
    assert np.abs(points - lvl.rest).max() < 2e-3 * np.abs(static).max() * live_model.scale
    session.controls.external_n = -30.0   # a push moves it the other way
    points, _ = play(session, 15.0, 0.1)
    assert float(((points - lvl.rest) @ direction).mean()) < 0


def test_pause_stops_simulated_time_and_reset_returns_to_rest(live_model, clock):
    session = LiveSession(live_model, clock=clock)
    session.controls.external_n = 10.0
    play(session, 1.0, 0.1)
    q, t = session.stepper.q.copy(), session.sim_time
    session.controls.paused = True
    play(session, 1.0, 0.1)
    assert session.sim_time == t and np.array_equal(session.stepper.q, q)
    session.reset()
    assert session.sim_time == 0 and not session.stepper.q.any()


def test_stern_sliders_give_the_isometric_force_and_hills_velocity_effect(live_model, clock):
    session = LiveSession(live_model, clock=clock)
    muscle = live_model.muscle
    rest = np.rad2deg(muscle.rest_angle)
    session.controls.angle_deg = rest
    session.reset()
    session.controls.activation = 0.5
    play(session, 1.0, 0.05)
    assert session.muscle_force == pytest.approx(0.5 * muscle.max_isometric_force, rel=1e-9)
    assert "muscle 30.0" in session.readout()
    # the joint follows the slider with a lag, so the muscle moves at a finite speed
    for target, compare in ((rest - 30, np.less), (rest + 30, np.greater)):
        session.controls.angle_deg = target
        play(session, 0.5 * ANGLE_TIME_CONSTANT_S, 0.01)
        assert session.angle_rate != 0
        isometric = muscle.isometric_force(session.angle, 0.5)
        # closing the joint shortens the muscle (less force than isometric); opening it
        # lengthens it (more)
        assert compare(session.muscle_force, isometric)
        play(session, 20 * ANGLE_TIME_CONSTANT_S, 0.05)
        assert np.rad2deg(session.angle) == pytest.approx(target, abs=1e-3)


def test_frame_writes_the_given_arrays_in_place(live_model, clock):
    session = LiveSession(live_model, clock=clock)
    lvl = session.level
    points = np.zeros((lvl.n_points, 3), np.float32)
    keep = points
    session.controls.external_n = 5.0
    clock.now += 0.3
    session.frame(points)
    assert points is keep and np.abs(points - lvl.rest).max() > 0


def test_volume_displacement_agrees_with_the_surface(live_model, clock):
    session = LiveSession(live_model, clock=clock)
    session.controls.external_n = 5.0
    play(session, 0.5, 0.1)
    for lvl in live_model.levels:
        nodes = live_model.node_displacement(lvl.size, session.stepper.q)
        surface = (lvl.Phi @ session.stepper.q.astype(np.float32)).reshape(-1, 3)
        np.testing.assert_allclose(nodes[lvl.surface.nodes], surface,
                                   atol=1e-4 * np.abs(surface).max())


def test_sixteen_bit_modes_stay_within_half_a_code(live_parts):
    from voxmodal.fem import prolongation_matrix
    from voxmodal.render.shown import ShownLevel
    from voxmodal.render.surface import Surface

    h, basis = live_parts[0], live_parts[1]
    surface = Surface.of(h[4])
    P = prolongation_matrix(h, 8, 4)[0][surface.nodes]
    Phi = np.stack([P @ basis.vectors.reshape(-1, 3, basis.n_modes)[:, a] for a in range(3)],
                   axis=1).reshape(-1, basis.n_modes)
    lvl = ShownLevel.of(4, surface, Phi)
    assert lvl.codes.dtype == np.int16 and lvl.codes.nbytes == Phi.size * 2
    err = np.abs(lvl.codes * lvl.unit.astype(float) - Phi).max(axis=0) / np.abs(Phi).max(axis=0)
    assert err.max() <= 0.5 / 32767 * 1.01   # half a code (and the unit's float32 rounding)


def test_level_policy_goes_coarser_on_missed_budgets_and_back_when_there_is_room():
    policy = LodPolicy([40000, 10000, 2500], budget_s=0.02, patience=3, probe=5)
    assert [policy.observe(0.05) for _ in range(3)] == [0, 0, 1]   # patience, then coarser
    assert [policy.observe(0.006) for _ in range(3)] == [1, 1, 1]
    # its finer level was measured slow (0.05 → its average): it stays coarse
    assert [policy.observe(0.006) for _ in range(5)][-1] == 1
    fresh = LodPolicy([40000, 10000], budget_s=0.02, patience=3, probe=5)
    fresh.choose(1)
    # never measured: predicted from the point counts, 4 × 0.003 = 0.012 < 0.7 × 0.02
    assert [fresh.observe(0.003) for _ in range(5)][-1] == 0
    fixed = LodPolicy([40000, 10000], budget_s=0.02, patience=1)
    fixed.auto = False
    assert fixed.observe(1.0) == 0    # a level the person chose stays


def test_on_the_coarsest_level_a_slow_drawing_draws_fewer_modes_then_all_again(live_model,
                                                                               clock):
    from voxmodal.render.lod import MIN_DRAWN_MODES

    session, n = LiveSession(live_model, clock=clock), live_model.basis.n_modes
    session.controls.external_n = 30.0

    def frames(count, draw_s):
        for _ in range(count):
            points = np.empty((session.level.n_points, 3), np.float32)
            clock.now += 1 / 60
            session.frame(points)
            session.finish(0.0, draw_s)
        return points

    frames(20, 0.1)           # every frame's drawing misses the budget six-fold
    assert session.policy.index == len(live_model.levels) - 1     # the coarsest first
    k = session.policy.drawn
    assert MIN_DRAWN_MODES <= k < n and f"{k} of {n} modes drawn" in session.readout()
    lvl, points = session.level, frames(1, 0.1)
    # the frame is exactly the lowest k modes' displacement, at the display scale
    u = (lvl.Phi[:, :k].astype(float) @ session.stepper.q[:k]).reshape(-1, 3)
    assert np.abs(u).max() > 0
    np.testing.assert_allclose(points, lvl.rest + live_model.scale * u,
                               atol=1e-4 * live_model.scale * np.abs(u).max() + 1e-7)
    frames(400, 0.0)          # cheap frames again: the modes come back
    assert session.policy.drawn == n and "modes drawn" not in session.readout()
    # a page's session (its frames drawn by the browser) keeps every mode
    assert LiveSession(live_model, clock=clock, shed_modes=False).policy.modes is None


def test_a_tissue_is_driven_by_one_force_whose_range_fits_the_body(live_parts, clock):
    from voxmodal.fem.post import principal_strain_max, voxel_strains
    from voxmodal.render.live import TISSUE_STRAIN
    from voxmodal.render.wire import model_info

    h, basis, pattern, _, direction = live_parts
    model = LiveModel(h, 8, [8], basis, pattern, 1.0, 1e-4, tissue=True)
    # the slider's end: the modes' static shape under it strains the body by TISSUE_STRAIN
    q = model.max_external * model.model.modal_patterns[:, 0] / basis.eigenvalues
    strain = principal_strain_max(voxel_strains(h[8], basis.vectors @ q)).max()
    assert strain == pytest.approx(TISSUE_STRAIN, rel=1e-9)
    assert model.max_external != pytest.approx(LiveModel(h, 8, [8], basis, pattern, 1.0,
                                                         1e-4).max_external, rel=0.1)
    session = LiveSession(model, clock=clock)
    session.controls.activation, session.controls.external_n = 1.0, 0.5 * model.max_external
    play(session, 2.0, 1 / 30)
    assert session.muscle_force == 0.0 and session.force == 0.5 * model.max_external
    text = session.readout()
    assert "muscle" not in text and "joint" not in text and "activation" not in text
    assert set(model_info(model, "iso", 1 / 60)["sliders"]) == {"external_n"}
    loaded = np.abs(pattern.reshape(-1, 3)).sum(axis=1) > 0
    u = (basis.vectors @ session.stepper.q).reshape(-1, 3)[loaded]
    assert float((u @ direction).mean()) > 0       # the loaded nodes move along the force


def test_live_model_refuses_a_free_body_or_a_finer_simulated_level(live_parts):
    h, basis, pattern, _, _ = live_parts
    with pytest.raises(VoxmodalError, match=r"shown levels \[4, 16\]: each must be ≤ the "
                                            r"simulated 8x"):
        LiveModel(h, 8, [4, 16], basis, pattern, 1.0, 1e-4)
    K, M = fem.assemble(h[8], fem.Material())
    free = modal.eigenmodes(K, M, 10)              # nothing held: six rigid modes first
    assert free.n_rigid == 6
    with pytest.raises(VoxmodalError, match=r"needs a held body \(the basis has rigid modes"):
        LiveModel(h, 8, [8], free, pattern, 1.0, 1e-4)


def test_the_reduced_stvk_live_view_settles_at_its_true_scale_static_shape(live_parts, clock):
    """Played with the nonlinear model, a held pull settles at the reduced static solution
    (another solver: load stepping + Newton), shown at scale 1 — far from the linear shape."""
    from voxmodal.modal import SternMuscle
    from voxmodal.modal.nonlinear import ReducedModels, solve_reduced_static

    h, basis, pattern, _, _ = live_parts
    bc = fem.attachment_conditions(h[8], h.region_nodes("origin", 8),
                                   h.region_nodes("insertion", 8), 1.0)
    stvk = ReducedModels.build(h[8], fem.Material(), bc, basis, 4).stvk
    model = LiveModel(h, 8, [8], basis, pattern, 5.0, 0.0,
                      SternMuscle(max_isometric_force=0.005), max_external=0.05,
                      nonlinear=stvk)
    assert model.scale == 1.0 and "reduced StVK" in LiveSession(model, clock=clock).readout()
    session = LiveSession(model, clock=clock)
    session.controls.external_n = -0.05                 # a pull of 50 mN
    points, _ = play(session, 8.0, 0.1)
    lvl = session.level
    q = solve_reduced_static(stvk, -0.05 * model.reduced_load).q
    static = (lvl.Phi @ q).reshape(-1, 3)
    np.testing.assert_allclose(points - lvl.rest, static, atol=2e-3 * np.abs(static).max())
    linear = (LiveModel(h, 8, [8], basis, pattern, 5.0, 0.0).levels[0].Phi
              @ (-0.05 * basis.vectors.T @ pattern / basis.eigenvalues)).reshape(-1, 3)
    assert np.linalg.norm(linear - static) > 0.5 * np.linalg.norm(static)
    with pytest.raises(VoxmodalError, match="give no valid static shape"):
        LiveModel(h, 8, [8], basis, pattern, 5.0, 0.0, nonlinear=stvk)   # 60 N muscle


def test_a_model_slower_than_real_time_drops_time_instead_of_spiralling(live_model, clock):
    """A frame of 2 s of wall time simulates at most MAX_FRAME_S; the rest is dropped and
    said, so a slow model cannot owe more time every frame."""
    from voxmodal.render.live import MAX_FRAME_S

    session = LiveSession(live_model, clock=clock)
    play(session, 10.0, 2.0)                       # five frames of two seconds each
    assert session.sim_time == pytest.approx(5 * MAX_FRAME_S)
    assert session.sim_time + session.dropped == pytest.approx(10.0, abs=STEP_S)
    assert "behind the clock" in session.readout()


def test_the_warped_live_view_settles_at_the_warped_static_shape(live_parts, clock):
    """Played warped, a held pull settles at the modal static shape turned by modal warping
    (the float64 node kernel of modal.nonlinear, interpolated onto the points), at scale 1;
    the float32 point kernel matches it to the codes' resolution."""
    from voxmodal.modal import SternMuscle
    from voxmodal.modal.nonlinear import ModalWarping
    from voxmodal.render.shown import carry

    h, basis, pattern, _, _ = live_parts
    model = LiveModel(h, 8, [8], basis, pattern, 5.0, 0.0,
                      SternMuscle(max_isometric_force=0.005), max_external=0.05, warped=True)
    session = LiveSession(model, clock=clock)
    assert model.scale == 1.0 and "warped" in session.readout()
    session.controls.external_n = -0.05
    points, _ = play(session, 8.0, 0.1)
    lvl = session.level
    q = -0.05 * basis.vectors.T @ pattern / basis.eigenvalues
    nodes = ModalWarping.of(h[8], basis.vectors).displacement(q)
    expected = carry(h, 8, lvl.surface, 8, nodes.reshape(-1, 1)).reshape(-1, 3)
    np.testing.assert_allclose(points - lvl.rest, expected, atol=2e-3 * np.abs(expected).max())
    # the same formula summed in another order: equal to rounding on the field's scale
    np.testing.assert_allclose(model.static_displacement(-0.05), nodes, rtol=1e-12,
                               atol=1e-12 * np.abs(nodes).max())
    linear = (lvl.Phi @ q).reshape(-1, 3)
    # the turn is what the test sees: ten times the tolerance above
    assert np.abs(linear - expected).max() > 10 * 2e-3 * np.abs(expected).max()
    with pytest.raises(VoxmodalError, match="warped modes .* give no valid static shape"):
        LiveModel(h, 8, [8], basis, pattern, 5.0, 0.0, warped=True)        # 60 N muscle
