"""``hfm bench env``: HFM-v0 steps per second, single and vectorised, against the bare physics.

Rows: the single env with random actions and with the reference policy (one process), and
the native vector env (:class:`hfm_env.vector.HFMVectorEnv`) with ``num_envs`` sub-envs and
random actions (sampled before the clock starts), beside the physics limit: a bare
``mujoco.rollout`` of the same ``num_envs`` arms for one period (10 simulation steps), its
states, controls and models prepared beforehand, in the same run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np

import hfm_env  # noqa: F401  (registers the env)
from training.config import Checked, option
from training.policies import make_policy
from training.seeds import BENCH_ENV_SEED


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


def _vector(num_envs: int, periods: int, seed: int, nthread: int, blocks: int) -> tuple[list[float], list[float]]:
    """Vector env steps/s and bare-rollout arm-periods/s for ``num_envs`` arms, one figure per block.

    The two alternate block by block (each block ``periods / blocks`` periods), so that both see
    the same load of a shared machine; the bare rollout steps the vector env's own models and
    buffers from its arms' current states, with zero controls.
    """
    vec = gym.make_vec("hfm_env/HFM-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", nthread=nthread)
    vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    core = vec.unwrapped.core
    n = core.frame_skip
    model = core.model  # the one model every arm's periods run on (gains as controls)
    ctrl = np.zeros((num_envs, n, model.nu))
    states = np.empty((num_envs, n, core.state.shape[1]))
    sensors = np.empty((num_envs, n, model.nsensordata))
    models = [model] * num_envs
    scratch = [mujoco.MjData(model) for _ in range(max(1, nthread))]
    roll = mujoco.rollout.Rollout(nthread=nthread)
    per_block = max(periods // blocks, 1)
    env_rates, physics_rates = [], []
    for _ in range(blocks):
        actions = rng.uniform(-1, 1, (per_block, *vec.action_space.shape)).astype(np.float32)
        t0 = time.perf_counter()
        for a in actions:
            vec.step(a)
        env_rates.append(num_envs * per_block / (time.perf_counter() - t0))
        state0 = core.state.copy()
        t0 = time.perf_counter()
        for _ in range(per_block):
            roll.rollout(
                models,
                scratch,
                state0,
                ctrl,
                control_spec=core.ctrl_spec,
                skip_checks=True,
                nstep=n,
                state=states,
                sensordata=sensors,
            )
        physics_rates.append(num_envs * per_block / (time.perf_counter() - t0))
    vec.close()
    return env_rates, physics_rates


def _batched_reference(num_envs: int, workers: int, periods: int, seed: int) -> float:
    """Env steps/s of the vector env driven by the batched reference policy (its start-up not timed)."""
    from training.policies import batch_reference_policy

    vec = gym.make_vec("hfm_env/HFM-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    policy = batch_reference_policy(num_envs, workers=workers)
    try:
        obs, _ = vec.reset(seed=seed)
        t0 = time.perf_counter()
        for _ in range(periods):
            actions, _ = policy.predict(obs)
            obs, *_ = vec.step(actions)
        return num_envs * periods / (time.perf_counter() - t0)
    finally:
        policy.close()
        vec.close()


def _one_at_a_time(num_envs: int, periods: int, seed: int) -> float:
    """The peer of :func:`_batched_reference`: the same episodes' periods, one single env and one
    reference policy after the other (env steps/s)."""
    from planners.reference import ReferencePolicy

    env = gym.make("hfm_env/HFM-v0")
    policy = ReferencePolicy.for_env(env)
    elapsed = 0.0
    for i in range(num_envs):
        obs, _ = env.reset(seed=seed + i)  # the vector env seeds sub-env i with seed + i
        policy.reset()
        t0 = time.perf_counter()
        for _ in range(periods):
            action, _ = policy.predict(obs)
            obs, *_ = env.step(action)
        elapsed += time.perf_counter() - t0
    env.close()
    return num_envs * periods / elapsed


@dataclass(frozen=True)
class EnvConfig(Checked):
    """``hfm bench env``'s settings."""

    steps: int = option(3000, "steps with random actions (reference: a fifth)", lo=1)
    seed: int = option(BENCH_ENV_SEED, "env seed (default %(default)s)")
    num_envs: int = option(64, "arms of the vector env (default %(default)s)", lo=1)
    nthread: int = option(0, "threads of the batched rollout (default %(default)s: the caller's)", lo=0)
    blocks: int = option(5, "alternating blocks of vector env and bare physics (%(default)s)", lo=1)
    policy_sizes: tuple[int, ...] = option(
        (8, 64), "arms of the batched reference policy rows (8 64; none: no rows)", nargs="*"
    )
    policy_workers: tuple[int, ...] = option((0, 2), "worker processes of those rows (0 2)")
    policy_periods: int = option(20, "periods of those rows (%(default)s)", lo=1)


def bench_env(config: EnvConfig) -> dict[str, float]:
    """Env steps per second of ``config``: single (random, reference), vector env and bare physics at ``num_envs``.

    Returns the single env's rates (``random``, ``reference``) and the medians over the blocks
    of the vector env's (``vector``), the bare physics' (``physics``) and their per-block ratio
    (``ratio``).
    """
    steps, seed, num_envs, nthread, blocks = config.steps, config.seed, config.num_envs, config.nthread, config.blocks
    policy_sizes, policy_workers, policy_periods = config.policy_sizes, config.policy_workers, config.policy_periods
    out = {name: _single(name, n, seed) for name, n in (("random", steps), ("reference", max(steps // 5, 1)))}
    periods = max(steps // num_envs, 10) * blocks
    env_rates, physics_rates = _vector(num_envs, periods, seed, nthread, blocks)
    ratios = np.array(env_rates) / np.array(physics_rates)
    out["vector"], out["physics"] = float(np.median(env_rates)), float(np.median(physics_rates))
    out["ratio"] = float(np.median(ratios))
    print(
        f"The single env, difficulty 1, env seed {seed} then its continuing stream over the episodes: "
        f"{steps} steps with random actions (uniform in [-1, 1]^7, seed {seed}), {max(steps // 5, 1)} with the "
        "reference policy.\n"
    )
    print("| policy | env steps per second (policy included) |\n|---|---|")
    for name in ("random", "reference"):
        print(f"| {name} | {out[name]:.0f} |")
    print()
    print(
        f"{num_envs} arms (difficulty 1, sub-env i seeded {seed} + i), random actions uniform in [-1, 1]^7 "
        f"(seed {seed}), {blocks} blocks of {periods // blocks} periods, the vector env and the "
        f"bare physics alternating block by block; rollout threads: {nthread or 'the calling thread'}. "
        "Medians over the blocks [min - max].\n"
    )
    print("| rows | steps per second | ratio to the bare physics |\n|---|---|---|")
    print(
        f"| native vector env (`make_vec`, vector_entry_point) | {out['vector']:.0f} "
        f"[{min(env_rates):.0f} - {max(env_rates):.0f}] | {out['ratio']:.3f} "
        f"[{ratios.min():.3f} - {ratios.max():.3f}] |"
    )
    print(
        f"| bare `mujoco.rollout` of the same arms, 10 simulation steps each | {out['physics']:.0f} "
        f"[{min(physics_rates):.0f} - {max(physics_rates):.0f}] | 1 |"
    )
    if policy_sizes:
        print(
            f"\nThe batched reference policy (`planners.batch_reference.BatchReferencePolicy`: one batched "
            f"prediction per step, refinements and verification per arm, arms spread over worker processes) "
            f"driving the vector env for the first {policy_periods} periods of its sub-envs' episodes (seeds "
            f"{seed} + i), the policy included; peer: the same periods of the same episodes, one single env and "
            "one reference policy after the other, in the same run.\n"
        )
        print(
            "| arms | worker processes | env steps per second | one at a time, steps per second | ratio |\n"
            "|---|---|---|---|---|"
        )
        for size in policy_sizes:
            peer = out[f"reference_one_at_a_time_{size}"] = _one_at_a_time(size, policy_periods, seed)
            for w in policy_workers:
                rate = out[f"reference_{size}_{w}"] = _batched_reference(size, w, policy_periods, seed)
                print(f"| {size} | {w or 'none (this process)'} | {rate:.0f} | {peer:.0f} | {rate / peer:.2f} |")
    return out
