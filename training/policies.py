"""The policies of ``hfm rollout`` and the benches: ``predict(obs) -> (action, state)``, ``reset()`` and
``latencies`` (ms per call): reference (one, or a batch), random, minimum-jerk, stable-baselines3.
"""

from __future__ import annotations

import functools
import pathlib
import time
from typing import Any

import gymnasium as gym
import numpy as np

from hfm_env.settings import replan_t_max
from training.agent_io import load_agent

POLICIES = ("reference", "random", "min-jerk", "sb3")


def make_policy(name: str, env: gym.Env, seed: int, model: str | pathlib.Path | None = None) -> Any:
    """A policy with ``predict(obs) -> (action, state)``, a ``reset()`` and ``latencies`` (ms).

    ``"sb3"`` needs ``model``, a saved stable-baselines3 agent (``hfm train-rl``).
    """
    if name == "reference":
        from planners.reference import ReferencePolicy

        u = env.unwrapped
        if hasattr(u, "buttons") and u.end == "action":  # a cockpit env whose motions end where the policy says
            from planners.cockpit_reference import CockpitReferencePolicy

            return CockpitReferencePolicy.for_env(env)
        return ReferencePolicy.for_env(env)
    if name == "random":
        return _RandomPolicy(env, seed)
    if name == "min-jerk":
        return MinJerkPolicy(env)
    if name == "sb3":
        if model is None:
            raise ValueError("policy 'sb3' needs --model FILE (a stable-baselines3 agent from hfm train-rl)")
        return SB3Policy(model)
    raise ValueError(f"policy must be one of {list(POLICIES)}; got {name!r}")


def reference_policy(env_kwargs: dict[str, Any] | None = None, **policy_kwargs: Any) -> Any:
    """A :class:`planners.reference.ReferencePolicy` on a new ``HFMEnv(**env_kwargs)``.

    A module-level factory, so that ``functools.partial(reference_policy, env_kwargs)`` is picklable:
    :class:`planners.batch_reference.BatchReferencePolicy` calls it in its worker processes.
    """
    from hfm_env.hfm_v0 import HFMEnv
    from planners.reference import ReferencePolicy

    return ReferencePolicy.for_env(HFMEnv(**(env_kwargs or {})), **policy_kwargs)


def batch_reference_policy(num: int, workers: int = 0, env_kwargs: dict[str, Any] | None = None) -> Any:
    """A :class:`planners.batch_reference.BatchReferencePolicy` of ``num`` reference policies for a
    vector env made with ``env_kwargs`` (``workers`` processes; 0: in this one)."""
    from planners.batch_reference import BatchReferencePolicy

    return BatchReferencePolicy(functools.partial(reference_policy, dict(env_kwargs or {})), num, workers=workers)


class SB3Policy:
    """A stable-baselines3 agent (a saved file, or the agent itself) with the rollout interface
    (deterministic actions)."""

    def __init__(self, path: str | pathlib.Path | Any) -> None:
        self.model = load_agent(path) if isinstance(path, (str, pathlib.Path)) else path
        self.latencies: list[float] = []

    def reset(self) -> None:
        """Nothing to forget (MLP policy)."""

    def predict(self, obs: np.ndarray, state: Any = None, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        t0 = time.perf_counter()
        action, state = self.model.predict(obs, state=state, deterministic=deterministic)
        self.latencies.append(1e3 * (time.perf_counter() - t0))
        return action, state


class MinJerkPolicy:
    """Naive baseline: every period the minimum-jerk quintic to IK(pc), timed to end Ts + ``TIME_MARGIN``
    before the predicted contact (:func:`hfm_env.settings.replan_t_max`; unverified: the limits are not checked)."""

    def __init__(self, env: gym.Env) -> None:
        from planners.predictors.min_jerk import MinJerkPredictor

        self.env = env.unwrapped
        self.predictor = MinJerkPredictor()
        self.latencies: list[float] = []

    def reset(self) -> None:
        """Nothing to forget."""

    def predict(self, obs: np.ndarray, state: Any = None, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        t0 = time.perf_counter()
        st = self.env.observation_structure
        o = np.asarray(obs, dtype=float)
        ttc = float(o[st["time_to_contact"]][0])
        t_max = replan_t_max(ttc, self.env.t_s)
        c = self.predictor.predict(o[st["q"]], o[st["q_target"]], t_max=t_max)
        action = self.env.action_from_params(c)
        self.latencies.append(1e3 * (time.perf_counter() - t0))
        return action, state


class _RandomPolicy:
    """Uniform actions in [-1, 1]^7 from a seeded numpy Generator (``Box.sample`` costs ~25 us)."""

    def __init__(self, env: gym.Env, seed: int) -> None:
        self.shape = env.action_space.shape
        self.rng = np.random.default_rng(seed)
        self.latencies: list[float] = []

    def reset(self) -> None:
        """Nothing to forget."""

    def predict(self, obs: np.ndarray, state: Any = None, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        t0 = time.perf_counter()
        action = self.rng.uniform(-1.0, 1.0, self.shape).astype(np.float32)
        self.latencies.append(1e3 * (time.perf_counter() - t0))
        return action, state
