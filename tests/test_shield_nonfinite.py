"""The safety shield replaces a non-finite action like any unsafe one, counts it, and names its own space.

Before: a NaN through ``SafetyShield.make`` reached the env, whose ValueError named 10 numbers (the
env's action, end included) although the agent's action space has 7.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hfm_env  # noqa: F401  (registers the env)
from training.shield import INTERVENTIONS, NONFINITE, InterventionPenalty, SafetyShield

#: development seed (training.seeds)
SEED = 781_003


@pytest.fixture(scope="module")
def shield() -> SafetyShield:
    return SafetyShield.make(difficulty=1)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_is_replaced_by_a_verified_motion_and_counted(shield, bad):
    obs, info = shield.reset(seed=SEED)
    assert info["shield"][NONFINITE] == 0
    a = np.zeros(shield.action_space.shape, np.float32)
    a[1] = bad
    obs, reward, _, _, info = shield.step(a)  # no ValueError from the env
    assert info["shield"]["intervention"] in ("fallback", "unverified")
    assert info["shield"][NONFINITE] == 1
    executed = shield.last_executed
    assert executed.shape == shield.env.unwrapped.action_space.shape and np.all(np.isfinite(executed))
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)
    # the replacement is the fallback's verified motion: the reference policy finds one from this state
    assert info["shield"]["intervention"] == "fallback"
    # a finite action does not count as non-finite; the count is the episode's
    _, _, _, _, info = shield.step(np.zeros(shield.action_space.shape, np.float32))
    assert info["shield"][NONFINITE] == 1
    a = np.full(shield.action_space.shape, bad, np.float32)
    _, _, _, _, info = shield.step(a)
    assert info["shield"][NONFINITE] == 2
    _, info = shield.reset(seed=SEED)
    assert info["shield"][NONFINITE] == 0 and set(info["shield"]) == {"intervention", *INTERVENTIONS, NONFINITE}


def test_the_intervention_penalty_charges_a_non_finite_action(shield):
    env = InterventionPenalty(shield, penalty=3.0)
    env.reset(seed=SEED)
    a = np.zeros(shield.action_space.shape, np.float32)
    a[0] = np.nan
    _, _, _, _, info = env.step(a)
    assert info["intervention_penalty"] == 3.0 and info["shield"][NONFINITE] == 1


def test_a_huge_finite_action_is_clipped_not_taken_for_non_finite(shield):
    shield.reset(seed=SEED)
    a = np.zeros(shield.action_space.shape)
    a[6] = 1e39  # finite as float64, infinite as float32
    _, _, _, _, info = shield.step(a)
    assert info["shield"][NONFINITE] == 0


def test_a_non_finite_action_with_the_default_env_is_replaced_too():
    shield = SafetyShield(gym.make("hfm_env/HFM-v0", difficulty=0))
    shield.reset(seed=SEED)
    a = np.full(7, np.nan, np.float32)
    _, _, _, _, info = shield.step(a)
    assert info["shield"]["intervention"] in ("fallback", "unverified") and info["shield"][NONFINITE] == 1
    assert np.all(np.isfinite(shield.last_executed))


@pytest.mark.parametrize(
    "action",
    [np.zeros(5), np.zeros(11), "fast", [[0.0, 1.0], [2.0]]],
)
def test_an_action_of_the_wrong_length_or_not_numbers_names_the_shields_space(shield, action):
    shield.reset(seed=SEED)
    with pytest.raises(ValueError, match=r"^action must be 7 numbers in \[-1, 1\] \(the shield's action space\)"):
        shield.step(action)
    assert shield.nonfinite == 0  # a refused action is not counted


def test_the_env_action_with_its_end_is_still_accepted(shield):
    """With ``agent_end="target"`` a full env action (10 numbers, end included) is taken as it is (the
    reference policy's, through the shield's fallback and DAgger)."""
    shield.reset(seed=SEED)
    u = shield.env.unwrapped
    full = u.to_action(u.to_params(np.zeros(7, np.float32)))
    assert full.shape == (10,)
    _, _, _, _, info = shield.step(full)
    assert info["shield"][NONFINITE] == 0


def test_step_before_reset_is_refused():
    shield = SafetyShield.make(difficulty=0)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        shield.step(np.full(7, np.nan))
