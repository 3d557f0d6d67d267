"""Goal inference over a button layout (hfm_env.goal): calibrated posteriors from the tracked hand."""

from __future__ import annotations

import numpy as np
import pytest

from hfm_env.buttons import default_layout, sample_button_reach
from hfm_env.goal import GoalInference, progress_template
from hfm_env.human import human_reach
from hfm_env.model import default_params
from hfm_env.reach import min_jerk
from training.seeds import GOAL_DEV_REACHES

PANEL = default_params().panel
LAYOUT = default_layout(PANEL)
PERIOD, NOISE = 0.02, 0.002


def _observed(seed: int, late: float = 0.0):
    rng = np.random.default_rng(seed)
    button, reach = sample_button_reach(rng, LAYOUT, PANEL)
    t = np.arange(0.0, reach.contact_time + 1e-9, PERIOD)
    y = reach.position(t) + rng.normal(0.0, NOISE, (len(t), 3))
    keep = t >= (reach.onset + late * (reach.contact_time - reach.onset) - 1e-12 if late > 0 else 0.0)
    return button, reach, t[keep], y[keep]


def _run(goal: GoalInference, t, y, until: float) -> None:
    for ti, yi in zip(t, y, strict=True):
        if ti > until:
            break
        goal.observe(np.array([ti - t[0]]), yi[None])


def test_the_posterior_is_the_prior_until_the_hand_moves():
    goal = GoalInference(LAYOUT.positions)
    prior = np.zeros(len(LAYOUT))
    prior[[3, 7]] = (1.0, 3.0)
    goal.reset(prior=prior)
    rest = np.array([0.7, 0.0, 0.9])
    rng = np.random.default_rng(0)
    for k in range(20):
        goal.observe(np.array([k * PERIOD]), (rest + rng.normal(0.0, NOISE, 3))[None])
    np.testing.assert_allclose(goal.posterior[0], prior / 4.0, atol=1e-15)
    assert np.isnan(goal.moving_since[0])
    np.testing.assert_allclose(goal.pc[0], 0.25 * LAYOUT.positions[3] + 0.75 * LAYOUT.positions[7], atol=1e-15)
    # at rest the contact is expected a reaction time and a reach's duration from now
    assert 19 * PERIOD + 0.5 < goal.tc[0] < 19 * PERIOD + 2.5


def test_a_straight_reach_is_inferred_before_it_ends():
    """A noise-free straight minimum-jerk reach (not the model's path) to each of several buttons."""
    start = PANEL.center + 0.35 * PANEL.normal
    for b in (0, 12, 25, 38):
        goal = GoalInference(LAYOUT.positions)
        for t in np.arange(0.0, 0.62, PERIOD):
            goal.observe(np.array([t]), (start + (LAYOUT.positions[b] - start) * min_jerk(t / 1.0))[None])
        assert np.argmax(goal.posterior[0]) == b and goal.posterior[0, b] > 0.5
        np.testing.assert_allclose(goal.posterior.sum(), 1.0, rtol=1e-12)


def test_human_reaches_are_inferred_at_mid_movement():
    """Development reaches: the right button is the most probable at 50 % of the movement in >= 90 %."""
    right = 0
    seeds = GOAL_DEV_REACHES[:60]
    for s in seeds:
        button, reach, t, y = _observed(s)
        goal = GoalInference(LAYOUT.positions)
        _run(goal, t, y, reach.onset + 0.5 * (reach.contact_time - reach.onset))
        right += np.argmax(goal.posterior[0]) == button
    assert right >= 0.9 * len(seeds)


def test_a_reach_seen_from_mid_flight_is_still_inferred():
    right = 0
    seeds = GOAL_DEV_REACHES[100:140]
    for s in seeds:
        button, reach, t, y = _observed(s, late=0.2)
        goal = GoalInference(LAYOUT.positions)
        _run(goal, t, y, reach.onset + 0.7 * (reach.contact_time - reach.onset))
        right += np.argmax(goal.posterior[0]) == button
    assert right >= 0.85 * len(seeds)


def test_the_contact_time_is_closer_than_the_reach_is_long():
    errors = []
    for s in GOAL_DEV_REACHES[200:230]:
        _, reach, t, y = _observed(s)
        goal = GoalInference(LAYOUT.positions)
        _run(goal, t, y, reach.onset + 0.5 * (reach.contact_time - reach.onset))
        errors.append(abs(goal.tc[0] + t[0] - reach.contact_time))
    # the prior alone (the law's duration) errs by the spread of the reach times: about 0.2 s
    assert np.median(errors) < 0.2 and np.max(errors) < 0.6


def test_a_target_switch_is_detected_and_a_plain_reach_is_not():
    rng = np.random.default_rng(GOAL_DEV_REACHES[300])
    start = PANEL.center + 0.35 * PANEL.normal
    reach = human_reach(rng, start, LAYOUT.positions[2], switch=(0.6, LAYOUT.positions[30], 1.0))
    t = np.arange(0.0, reach.contact_time + 1e-9, PERIOD)
    y = reach.position(t) + rng.normal(0.0, NOISE, (len(t), 3))
    goal = GoalInference(LAYOUT.positions)
    _run(goal, t, y, np.inf)
    # the switch is detected after it happened (the button committed to then is not yet reliable)
    assert goal.switched_at[0] > reach.switch_time
    plain = 0
    for s in GOAL_DEV_REACHES[400:440]:
        _, reach, t, y = _observed(s)
        goal = GoalInference(LAYOUT.positions)
        _run(goal, t, y, np.inf)
        plain += np.isfinite(goal.switched_at[0])
    assert plain <= 1


def test_rows_are_independent_and_equal_to_single_rows():
    data = [_observed(s) for s in GOAL_DEV_REACHES[500:503]]
    n = min(len(t) for _, _, t, _ in data)
    batch = GoalInference(LAYOUT.positions, size=3)
    singles = [GoalInference(LAYOUT.positions) for _ in data]
    for k in range(n):
        rows = np.array([0, 2]) if k % 3 == 1 else np.arange(3)  # row 1 misses some observations
        batch.observe(np.array([data[i][2][k] for i in rows]), np.array([data[i][3][k] for i in rows]), rows)
        for i in rows:
            singles[i].observe(data[i][2][k : k + 1], data[i][3][k][None])
    for i, g in enumerate(singles):
        np.testing.assert_allclose(batch.posterior[i], g.posterior[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.tc[i], g.tc[0], rtol=0, atol=1e-9)


def test_the_progress_template_runs_from_rest_to_the_button():
    u, s, scale = progress_template()
    assert s[0] == 0.0 and abs(s[-1] - 1.0) < 1e-9 and np.all(np.diff(s) >= 0) and 1.0 < scale < 2.0
    # the human profile is front-loaded: most of the distance in the first half of the time
    assert np.interp(0.5, u, s) > 0.8


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"buttons": np.zeros((3, 2))}, "shape"),
        ({"temperature": 0.0}, "temperature"),
        ({"noise": 0.0, "model_sd": 0.0}, "noise and model_sd"),
    ],
)
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GoalInference(**{"buttons": LAYOUT.positions, **kwargs})
