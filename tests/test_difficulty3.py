"""Difficulty 3: human-speed reaches, their duration by Fitts' law, with difficulty 2's target switch."""

from __future__ import annotations

import math
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import HFMEnv
from hfm_env.reach import (
    BUTTON_WIDTH,
    DIFFICULTIES,
    FITTS_A,
    FITTS_B,
    FITTS_DURATION_RANGE,
    fitts_duration,
    sample_reach,
)

REACHES = 200


def _reaches(difficulty: int) -> list:
    return [sample_reach(np.random.default_rng(seed), difficulty) for seed in range(REACHES)]


def test_fitts_law_closed_form():
    # Shannon form, MacKenzie, Sellen and Buxton's (1991) stylus constants: 16 = 0.30 / 0.02 + 1, 4 bits
    assert (FITTS_A, FITTS_B, BUTTON_WIDTH) == (-0.055, 0.204, 0.02)
    assert fitts_duration(0.30) == pytest.approx(-0.055 + 0.204 * 4.0, abs=1e-15)
    assert fitts_duration(0.62) == pytest.approx(-0.055 + 0.204 * 5.0, abs=1e-15)
    for r in _reaches(3):
        d = float(np.linalg.norm(r.target - r.start))  # the hand's distance from its start to the target
        assert r.duration == pytest.approx(FITTS_A + FITTS_B * math.log2(d / BUTTON_WIDTH + 1.0), rel=1e-12)


def test_durations_lie_in_the_documented_range():
    durations = np.array([r.duration for r in _reaches(3)])
    lo, hi = FITTS_DURATION_RANGE
    assert lo <= durations.min() and durations.max() <= hi
    # human speed, well below the deliberate reaches of difficulties 0-2 (1.8-2.6 s)
    assert 0.6 < durations.min() and durations.max() < 1.2
    assert np.ptp(durations) > 0.1  # the duration follows the distance


def test_switch_as_at_difficulty_2():
    """Every reach switches target; a seed gives difficulty 2's start, targets and switch
    fractions (the uniform duration is drawn and dropped), only the time scale differs."""
    for r2, r3 in zip(_reaches(2), _reaches(3), strict=True):
        assert r3.new_target is not None and math.isfinite(r3.switch_time)
        np.testing.assert_array_equal(r3.start, r2.start)
        np.testing.assert_array_equal(r3.target, r2.target)
        np.testing.assert_array_equal(r3.new_target, r2.new_target)
        assert 0.3 * r3.duration <= r3.switch_time <= 0.55 * r3.duration
        assert r3.switch_time / r3.duration == pytest.approx(r2.switch_time / r2.duration, rel=1e-12)
        left2, left3 = r2.duration - r2.switch_time, r3.duration - r3.switch_time
        assert r3.switch_duration / left3 == pytest.approx(r2.switch_duration / left2, rel=1e-12)
        tc = r3.contact_time
        np.testing.assert_allclose(r3.position(tc), r3.new_target, atol=1e-12)
        np.testing.assert_allclose(r3.velocity(tc), 0.0, atol=1e-12)


def test_env_episode_ends_at_the_switched_target():
    env = gym.make("hfm_env/HFM-v0", difficulty=3)
    env.reset(seed=3)
    reach = env.unwrapped.reach
    assert reach.new_target is not None and reach.contact_time < 1.2
    np.testing.assert_array_equal(reach.contact_point, reach.new_target)
    periods, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(7, np.float32))
        done, periods = terminated or truncated, periods + 1
    assert terminated and periods == math.ceil(reach.contact_time / env.unwrapped.period - 1e-9)
    env.close()


def test_gymnasium_checker_at_difficulty_3():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("hfm_env/HFM-v0", difficulty=3).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert not caught, [str(w.message) for w in caught]
    env.close()


def test_difficulty_4_is_refused_naming_the_allowed_values():
    assert DIFFICULTIES == (0, 1, 2, 3)
    message = re.escape("difficulty must be one of [0, 1, 2, 3]; got 4")
    with pytest.raises(ValueError, match=message):
        HFMEnv(difficulty=4)
    with pytest.raises(ValueError, match=message):
        sample_reach(np.random.default_rng(0), 4)


def test_cli_accepts_difficulty_3(capsys):
    from training.cli import build_parser, main

    assert main(["rollout", "--policy", "random", "--episodes", "1", "--difficulty", "3"]) == 0
    assert "difficulty 3" in capsys.readouterr().out

    for argv in (["rollout", "--difficulty", "3"], ["build-replan-db", "--out", "x.npz", "--difficulty", "3"]):
        assert build_parser().parse_args(argv).difficulty == 3
    with pytest.raises(SystemExit):
        build_parser().parse_args(["rollout", "--difficulty", "4"])


def test_the_tracker_runs_on_the_reaches_time_scale():
    """At difficulty 3 the env's tracker has every time scaled to the Fitts reaches. Measured on 300
    reaches (seeds 0-299): the contact-point error 0.3 s before contact drops from 47 to 31 mm
    (median), the contact-time error from 31 to 12 ms."""
    from hfm_env.tracker import Tracker, tracker_time_scale

    k = tracker_time_scale(3)
    assert [tracker_time_scale(d) for d in (0, 1, 2)] == [1.0, 1.0, 1.0]
    assert k == pytest.approx(np.mean(FITTS_DURATION_RANGE) / 2.2, rel=1e-12)
    for difficulty, scale in ((3, k), (2, 1.0)):  # the core's trackers (one TrackerBatch for all arms)
        batch = gym.make("hfm_env/HFM-v0", difficulty=difficulty).unwrapped.core.trackers
        assert batch.settings["time_scale"] == scale
    panel = HFMEnv().params.panel
    errors: dict[float, list[float]] = {1.0: [], k: []}
    tc_errors: dict[float, list[float]] = {1.0: [], k: []}
    for seed in range(30):
        r = sample_reach(np.random.default_rng(seed), 3)
        for scale, errs in errors.items():
            noise = np.random.default_rng(10_000 + seed)
            tr = Tracker(panel, time_scale=scale)
            for t in np.arange(0.0, r.contact_time - 0.3, 0.02):
                tr.observe(t, r.position(t) + noise.normal(0, 0.002, 3))
            pc, tc = tr.predict()
            errs.append(float(np.linalg.norm(pc - r.contact_point)))
            tc_errors[scale].append(abs(tc - r.contact_time))
    # here (30 reaches): mean point error 0.61 x, median time error 0.30 x the unscaled tracker's
    assert np.mean(errors[k]) < 0.75 * np.mean(errors[1.0])
    assert np.median(tc_errors[k]) < 0.5 * np.median(tc_errors[1.0])
    with pytest.raises(ValueError, match="time_scale must be > 0"):
        Tracker(panel, time_scale=0.0)
    with pytest.raises(ValueError, match="difficulty must be one of"):
        tracker_time_scale(4)
