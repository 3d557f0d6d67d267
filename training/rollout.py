"""``hfm rollout`` and ``hfm bench env``: episodes of HFM-v0 under a policy, and env throughput."""

from __future__ import annotations

import pathlib
import time
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import PENALTY

POLICIES = ("reference", "random")


def make_policy(name: str, env: gym.Env, seed: int) -> Any:
    """A policy with ``predict(obs) -> (action, state)`` and a ``reset()``."""
    if name == "reference":
        from planners.reference import ReferencePolicy

        return ReferencePolicy(env)
    if name == "random":
        return _RandomPolicy(env, seed)
    raise ValueError(f"policy must be one of {list(POLICIES)}; got {name!r}")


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


def rollout(
    policy: str = "reference",
    episodes: int = 20,
    seed: int = 0,
    difficulty: int = 1,
    video: str | pathlib.Path | None = None,
) -> dict[str, Any]:
    """Run episodes and print the table; return the figures.

    Parameters
    ----------
    policy : {"reference", "random"}
        Which policy.
    episodes : int
        Number of episodes (seeds ``seed .. seed + episodes - 1``).
    seed : int
        First seed.
    difficulty : int
        Env difficulty (0, 1, 2).
    video : str or pathlib.Path, optional
        Write the first episode as an animated GIF (needs ``MUJOCO_GL=egl`` headless).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be an integer in [1, inf); got {episodes}")
    env = gym.make("hfm_env/HFM-v0", difficulty=difficulty, render_mode="rgb_array" if video else None)
    pol = make_policy(policy, env, seed)
    success, margins, costs, steps = [], [], [], 0
    violations = {k: [] for k in PENALTY}
    frames: list[np.ndarray] = []
    t_env = 0.0
    for ep in tqdm(range(episodes), desc=f"{policy} rollouts", leave=False):
        obs, _ = env.reset(seed=seed + ep)
        pol.reset()
        done, cost = False, 0.0
        counts = dict.fromkeys(PENALTY, 0)
        while not done:
            action, _ = pol.predict(obs, deterministic=True)
            t0 = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(action)
            t_env += time.perf_counter() - t0
            steps += 1
            done = terminated or truncated
            cost -= info["reward_time"] + info["reward_power"]
            for k, v in info["violations"].items():
                counts[k] += v
            if video and ep == 0:
                frames.append(env.render())
        success.append(bool(info["is_success"]))
        if info["arrived"]:
            margins.append(info["arrival_margin"])
        costs.append(cost)
        for k in PENALTY:
            violations[k].append(counts[k])
    env.close()
    lat = np.array(pol.latencies) if pol.latencies else np.array([np.nan])
    out = {
        "success": float(np.mean(success)),
        "violations": {k: float(np.mean(v)) for k, v in violations.items()},
        "arrival_margin": float(np.median(margins)) if margins else float("nan"),
        "cost": float(np.mean(costs)),
        "latency_ms": (float(np.median(lat)), float(np.percentile(lat, 99))),
        "env_steps_per_s": steps / max(t_env, 1e-9),
    }
    print(f"policy {policy}, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), difficulty {difficulty}")
    print("| figure | value |\n|---|---|")
    print(f"| success rate | {100 * out['success']:.1f} % |")
    for k, v in out["violations"].items():
        print(f"| {k} violations per episode (simulation steps) | {v:.2f} |")
    print(f"| arrival margin, median over arrivals (s) | {out['arrival_margin']:.3f} |")
    print(f"| mean cost F of the executed motion | {out['cost']:.3f} |")
    print(f"| planning latency median / p99 (ms) | {out['latency_ms'][0]:.3f} / {out['latency_ms'][1]:.3f} |")
    print(f"| env steps per second (env.step only) | {out['env_steps_per_s']:.0f} |")
    if video and frames:
        from PIL import Image

        images = [Image.fromarray(f) for f in frames[::2]]
        path = pathlib.Path(video)
        path.parent.mkdir(parents=True, exist_ok=True)
        images[0].save(path, save_all=True, append_images=images[1:], duration=40, loop=0)
        print(f"wrote {path} ({len(images)} frames)")
    return out


def bench_env(steps: int = 3000, seed: int = 0) -> dict[str, float]:
    """Env steps per second with random actions and with the reference policy (one process)."""
    out = {}
    for name, n in (("random", steps), ("reference", max(steps // 5, 1))):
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
        out[name] = n / (time.perf_counter() - t0)
        env.close()
    print("| policy | env steps per second (policy included) |\n|---|---|")
    for name, v in out.items():
        print(f"| {name} | {v:.0f} |")
    return out
