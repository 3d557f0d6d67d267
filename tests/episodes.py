"""Helpers the tests share for recording HFM-v0 episodes."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

import hfm_env  # noqa: F401  (registers the env)


def reference_episode(seed: int, **env_kwargs: Any) -> tuple[gym.Env, list, bool, dict]:
    """One HFM-v0 episode under the reference policy: the env (at its end), the actions, whether it
    terminated (rather than truncated) and the last step's info."""
    from planners.reference import ReferencePolicy
    from training.episode import run_episode

    env = gym.make("hfm_env/HFM-v0", **env_kwargs)
    actions: list = []
    ep = run_episode(env, ReferencePolicy.for_env(env), seed, lambda _, __, action, *___: actions.append(action))
    return env, actions, ep.terminated, ep.info
