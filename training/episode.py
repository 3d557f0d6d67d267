"""The loop of every HFM-v0 rollout, demonstration, database and soak episode (:func:`run_episode`). Units: s."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

from hfm_env.hfm_v0 import PENALTY


@dataclasses.dataclass
class Episode:
    """What one episode of :func:`run_episode` did.

    Attributes
    ----------
    seed, length : int
        The reset's seed; the steps (periods) run.
    rewards, cost : list of float, float
        Every step's reward; the executed motion's cost F, ``-sum(reward_time + reward_power)``.
    violations, unsafe_steps : dict of str to int, int
        Simulation steps in violation per kind (:data:`hfm_env.hfm_v0.PENALTY`), and of any kind.
    info, terminated, truncated, success : dict, bool, bool, bool
        The last step's info; how the episode ended; its ``is_success``.
    step_seconds : float
        Wall time in ``env.step`` (s).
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
    success: bool = False
    step_seconds: float = 0.0


def run_episode(env: Any, policy: Any, seed: int, callback: Callable[..., Any] | None = None) -> Episode:
    """Reset ``env`` with ``seed``, then step ``policy``'s deterministic actions until the episode ends.

    Parameters
    ----------
    env : gymnasium.Env
        HFM-v0 or a wrapper of it (its infos carry the reward terms, ``violations``, ``unsafe_steps``).
    policy : object
        ``reset()`` (after the env's) and ``predict(obs, deterministic=True) -> (action, state)``.
        A callback reads the policy's extras (its request, stage, label): ``predict`` has just run.
    seed : int
        The reset's seed.
    callback : callable, optional
        ``callback(step, obs, action, reward, info)`` after every ``env.step``: the step's index (from
        0), the observation the action answered, the action, the reward and the step's info.

    Returns
    -------
    Episode
    """
    obs, _ = env.reset(seed=seed)
    policy.reset()
    ep = Episode(seed=seed)
    while not (ep.terminated or ep.truncated):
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
    ep.success = bool(ep.info.get("is_success", False))
    return ep
