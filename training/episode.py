"""One HFM-v0 episode under a policy: the loop every rollout, demonstration, database and soak runs.

Units: s (times), periods (steps).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hfm_env.hfm_v0 import PENALTY


@dataclasses.dataclass
class Episode:
    """What one episode of :func:`run_episode` did.

    Attributes
    ----------
    seed : int
        The reset's seed.
    length : int
        Steps (periods) run.
    rewards : list of float
        The reward of every step.
    cost : float
        The executed motion's cost F, ``-sum(reward_time + reward_power)`` over the steps.
    violations : dict of str to int
        Simulation steps in violation, per kind (:data:`hfm_env.hfm_v0.PENALTY`'s keys).
    unsafe_steps : int
        Simulation steps in violation of any kind (each step once).
    info : dict
        The last step's info.
    terminated, truncated : bool
        How the episode ended.
    step_seconds : float
        Wall time spent in ``env.step`` (s).
    """

    seed: int
    length: int = 0
    rewards: list[float] = dataclasses.field(default_factory=list)
    cost: float = 0.0
    violations: dict[str, int] = dataclasses.field(default_factory=lambda: dict.fromkeys(PENALTY, 0))
    unsafe_steps: int = 0
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    terminated: bool = False
    truncated: bool = False
    step_seconds: float = 0.0

    @property
    def success(self) -> bool:
        """The env's ``is_success`` at the end."""
        return bool(self.info.get("is_success", False))


def run_episode(
    env: Any,
    policy: Any,
    seed: int,
    callback: Callable[[int, np.ndarray, np.ndarray, float, dict[str, Any]], None] | None = None,
) -> Episode:
    """Reset ``env`` with ``seed`` and step ``policy`` (deterministic actions) until the episode ends.

    Parameters
    ----------
    env : gymnasium.Env
        HFM-v0, or a wrapper of it (its infos carry ``reward_time``, ``reward_power``,
        ``violations`` and ``unsafe_steps``).
    policy : object
        ``reset()`` (called after the env's reset) and ``predict(obs, deterministic=True) ->
        (action, state)``. A callback that needs the policy's per-step extras (its request, its
        stage, its label) reads them from the policy: ``predict`` has just run for this step.
    seed : int
        The reset's seed.
    callback : callable, optional
        ``callback(step, obs, action, reward, info)`` after every ``env.step``: the step's index
        (from 0), the observation the action answered, the action, the reward and the step's info.

    Returns
    -------
    Episode
    """
    obs, _ = env.reset(seed=seed)
    policy.reset()
    ep = Episode(seed=seed)
    done = False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        t0 = time.perf_counter()
        next_obs, reward, ep.terminated, ep.truncated, ep.info = env.step(action)
        ep.step_seconds += time.perf_counter() - t0
        ep.rewards.append(float(reward))
        ep.cost -= ep.info["reward_time"] + ep.info["reward_power"]
        for k, v in ep.info["violations"].items():
            ep.violations[k] += int(v)
        ep.unsafe_steps += int(ep.info["unsafe_steps"])
        if callback is not None:
            callback(ep.length, obs, action, reward, ep.info)
        ep.length += 1
        obs = next_obs
        done = ep.terminated or ep.truncated
    return ep
