"""The reference policy drives HFM-v0 to a successful contact on an easy seed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import hfm_env  # noqa: F401  (registers the env)
import planners
from planners.optimal import OptimalPlanner


def test_reference_policy_succeeds_on_an_easy_seed():
    env = gym.make("hfm_env/HFM-v0", difficulty=0)
    policy = planners.ReferencePolicy(env, planner=OptimalPlanner())  # a fresh solver: reproducible
    obs, _ = env.reset(seed=1)
    done = False
    while not done:
        action, state = policy.predict(obs, deterministic=True)
        assert state is None and action.dtype == np.float32 and env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    assert terminated and info["is_success"], info
    assert info["contact_error"] < 0.01
    assert all(v == 0 for v in info["violations"].values())
    assert len(policy.latencies) > 50 and np.median(policy.latencies) < 50.0
    env.close()
