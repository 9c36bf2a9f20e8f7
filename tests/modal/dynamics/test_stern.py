import numpy as np
import pytest

from voxmodal.modal.dynamics.stern import SternHistory, SternMuscle, stern_force

m = SternMuscle()


def test_isometric_gives_p0l():
    for alpha in np.deg2rad([60, 100, 140]):
        assert stern_force(alpha, 0.0, muscle=m) == pytest.approx(m.isometric_force(alpha))
    assert m.isometric_force(m.rest_angle) == pytest.approx(m.max_isometric_force)


def test_max_shortening_speed_gives_zero():
    alpha = m.rest_angle
    # shortening at speed v (lengths/s) means dK_i/dt = -v Y K_l
    v_max = m.max_shortening_speed
    rate = -v_max * m.Y * m.K_l
    alpha_dot = rate * m.K_i(alpha) * (m.B / m.C + 2 + m.C / m.B) / np.sin(alpha)
    assert m.shortening_speed(alpha, alpha_dot) == pytest.approx(v_max)
    assert stern_force(alpha, alpha_dot, muscle=m) == pytest.approx(0.0, abs=1e-9)
    assert stern_force(alpha, 1.2 * alpha_dot, muscle=m) == 0.0


def test_hill_hyperbola_between_limits():
    alpha = m.rest_angle
    P0 = m.isometric_force(alpha)
    for alpha_dot in (-0.5, -2.0):  # the angle closing shortens this muscle
        v = m.shortening_speed(alpha, alpha_dot)
        assert v > 0
        b, a = m.j, m.a_ratio * P0
        assert stern_force(alpha, alpha_dot, muscle=m) == pytest.approx((P0 + a) * b / (v + b) - a)
        assert 0 < stern_force(alpha, alpha_dot, muscle=m) < P0


def test_lengthening_exceeds_p0l_only_up_to_the_cap():
    alpha = m.rest_angle
    P0 = m.isometric_force(alpha)
    slow, fast = stern_force(alpha, 0.3, muscle=m), stern_force(alpha, 50.0, muscle=m)
    assert P0 < slow < m.eccentric_max * P0
    assert fast == pytest.approx(m.eccentric_max * P0)


def test_rate_formula_matches_numerical_derivative():
    alpha, alpha_dot, h = 1.3, 2.0, 1e-6
    numeric = (m.K_i(alpha + h * alpha_dot) - m.K_i(alpha - h * alpha_dot)) / (2 * h)
    assert m.K_i_rate(alpha, alpha_dot) == pytest.approx(numeric, rel=1e-8)


def test_history_is_isometric_at_constant_angle():
    hist = SternHistory(lambda t: np.full_like(t, m.rest_angle), activation=0.5)
    np.testing.assert_allclose(hist(np.linspace(0, 1, 5)), 0.5 * m.max_isometric_force)
