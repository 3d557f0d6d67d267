"""``hfm bench env``: HFM-v0 steps per second, single and vectorised, against the bare physics.

Rows: the single env with random actions and with the reference policy (one process), and
the native vector env (:class:`hfm_env.vector.HFMVectorEnv`) with ``num_envs`` sub-envs and
random actions (sampled before the clock starts), beside the physics limit: a bare
``mujoco.rollout`` of the same ``num_envs`` arms for one period (10 simulation steps), its
states, controls and models prepared beforehand, in the same run.
"""

from __future__ import annotations

import time

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np

import hfm_env  # noqa: F401  (registers the env)
from training.rollout import make_policy


def _single(name: str, n: int, seed: int) -> float:
    env = gym.make("hfm_env/HFM-v0")
    pol = make_policy(name, env, seed)
    obs, _ = env.reset(seed=seed)
    pol.reset()
    t0 = time.perf_counter()
    for _ in range(n):
        action, _ = pol.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
            pol.reset()
    rate = n / (time.perf_counter() - t0)
    env.close()
    return rate


def _vector(num_envs: int, periods: int, seed: int) -> tuple[float, float]:
    """(vector env steps/s, bare rollout arm-periods/s) for ``num_envs`` arms."""
    vec = gym.make_vec("hfm_env/HFM-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (periods, *vec.action_space.shape)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        vec.step(a)
    env_rate = num_envs * periods / (time.perf_counter() - t0)
    u = vec.unwrapped
    envs = u.envs
    first = envs[0]
    n = first.frame_skip
    state0 = np.empty((num_envs, first._nstate))
    for i, e in enumerate(envs):
        mujoco.mj_getState(e.model, e.data, state0[i], first._state_spec)
    ctrl = np.zeros((num_envs, n, first.model.nu))
    states = np.empty((num_envs, n, first._nstate))
    sensors = np.empty((num_envs, n, first.model.nsensordata))
    models, scratch = [e.model for e in envs], [mujoco.MjData(first.model)]
    roll = mujoco.rollout.Rollout(nthread=0)
    t0 = time.perf_counter()
    for _ in range(periods):
        roll.rollout(
            models,
            scratch,
            state0,
            ctrl,
            control_spec=first._ctrl_spec,
            skip_checks=True,
            nstep=n,
            state=states,
            sensordata=sensors,
        )
    physics_rate = num_envs * periods / (time.perf_counter() - t0)
    vec.close()
    return env_rate, physics_rate


def bench_env(steps: int = 3000, seed: int = 0, num_envs: int = 64) -> dict[str, float]:
    """Env steps per second: single (random, reference), vector env and bare physics at ``num_envs``."""
    out = {name: _single(name, n, seed) for name, n in (("random", steps), ("reference", max(steps // 5, 1)))}
    periods = max(steps // num_envs, 10)
    out["vector"], out["physics"] = _vector(num_envs, periods, seed)
    print("| policy | env steps per second (policy included) |\n|---|---|")
    for name in ("random", "reference"):
        print(f"| {name} | {out[name]:.0f} |")
    print()
    print(
        f"| {num_envs} arms, random actions ({periods} periods) | steps per second | ratio to the bare physics |\n"
        "|---|---|---|"
    )
    print(
        f"| native vector env (`make_vec`, vector_entry_point) | {out['vector']:.0f} | "
        f"{out['vector'] / out['physics']:.3f} |"
    )
    print(f"| bare `mujoco.rollout` of the same arms, 10 simulation steps each | {out['physics']:.0f} | 1 |")
    return out
