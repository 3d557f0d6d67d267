"""The human-like reach model and the reach statistics, against closed forms and finite differences."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hfm_env.human import HumanHandParams, Stroke, human_reach
from hfm_env.reach import min_jerk, min_jerk_rate
from hfm_env.reach_stats import reach_stats

RATE = 240.0


def _min_jerk_reach(t0: float, T: float, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    return d * min_jerk((t[:, None] - t0) / T)


def test_the_statistics_of_a_minimum_jerk_reach_are_its_closed_forms():
    d = np.array([0.3, -0.4, 0.2])
    L, t0, T = float(np.linalg.norm(d)), 0.25, 1.1
    t = np.arange(0.0, 2.0, 1.0 / RATE)
    s = reach_stats(t, _min_jerk_reach(t0, T, d, t))
    # speed 30 u^2 (1 - u)^2 L / T: peak 1.875 L / T; it exceeds 5 % of the peak for
    # u in (u5, 1 - u5) with 16 u^2 (1 - u)^2 = 0.05
    u5 = 0.5 - np.sqrt(0.25 - np.sqrt(0.05) / 4.0)
    assert s.peak_speed == pytest.approx(1.875 * L / T, rel=5e-3)
    assert s.duration == pytest.approx((1.0 - 2.0 * u5) * T, abs=2.5 / RATE)
    assert s.reaction_time == pytest.approx(t0 + u5 * T, abs=2.5 / RATE)
    assert s.r2_path > 0.9999 and s.r2_speed > 0.999
    assert s.path_ratio == pytest.approx(1.0, abs=1e-6)
    assert s.peaks == 1
    assert s.distance == pytest.approx(L * (1.0 - 2.0 * float(min_jerk(np.array([u5]))[0])), rel=5e-3)


def test_two_separated_movements_count_two_peaks_and_fit_worse():
    d = np.array([0.5, 0.0, 0.0])
    t = np.arange(0.0, 3.0, 1.0 / RATE)
    p = _min_jerk_reach(0.2, 0.8, d, t) + _min_jerk_reach(0.85, 0.6, 0.4 * d, t)
    s = reach_stats(t, p)
    assert s.peaks == 2
    assert s.r2_speed < 0.95


def test_a_minimum_jerk_stroke_is_the_minimum_jerk_profile():
    stroke = Stroke(0.3, 0.9, np.ones(3), 2.0, 2.0)
    t = np.linspace(0.0, 1.5, 301)
    u = (t - 0.3) / 0.9
    np.testing.assert_allclose(stroke.progress(t), min_jerk(u), atol=1e-12)
    np.testing.assert_allclose(stroke.rate(t), min_jerk_rate(u) / 0.9, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), switch=st.booleans())
def test_a_human_reach_ends_on_its_button_and_its_velocity_is_the_derivative(seed, switch):
    rng = np.random.default_rng(seed)
    start = np.array([0.0, -0.4, 0.3])
    button = np.array([0.1, 0.2, 0.1]) + rng.uniform(-0.1, 0.1, 3)
    other = button + np.array([0.05, -0.03, 0.0])
    reach = human_reach(rng, start, button, switch=(0.4, other, 1.0) if switch else None)
    assert np.allclose(reach.contact_point, other if switch else button)
    tc = reach.contact_time
    np.testing.assert_allclose(reach.position(tc), reach.contact_point, atol=1e-12)
    np.testing.assert_allclose(reach.position(tc + 0.5), reach.contact_point, atol=1e-12)
    np.testing.assert_allclose(reach.position(reach.onset - 1e-6), start, atol=1e-12)
    t = np.linspace(0.0, tc + 0.2, 400)
    h = 1e-6
    fd = (reach.position(t + h) - reach.position(t - h)) / (2 * h)
    np.testing.assert_allclose(reach.velocity(t), fd, atol=1e-5 * max(1.0, float(np.abs(fd).max())))
    assert reach.position(0.5).shape == (3,) and reach.position(t).shape == (len(t), 3)


def test_the_spread_and_the_law_move_the_duration_as_documented():
    hp = HumanHandParams()
    assert hp.duration(0.65) > hp.duration(0.30)  # Fitts: longer reaches last longer
    fast = dataclasses.replace(hp, spread_low=0.0, spread_high=0.0)
    times = [
        human_reach(np.random.default_rng(s), np.zeros(3), np.array([0.6, 0, 0]), fast).strokes[0].T for s in range(5)
    ]
    assert np.allclose(times, hp.primary_scale * hp.duration(0.6))


def test_a_reach_of_zero_length_is_refused():
    with pytest.raises(ValueError, match="distance"):
        human_reach(np.random.default_rng(0), np.zeros(3), np.zeros(3))
