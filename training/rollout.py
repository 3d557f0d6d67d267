"""``hfm rollout``: episodes of HFM-v0 under a policy (reference, random, min-jerk, SB3), with their statistics."""

from __future__ import annotations

import functools

import pathlib
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import PENALTY
from hfm_env.spec import replan_t_max
from training.seeds import ENV_DEV_SEED

POLICIES = ("reference", "random", "min-jerk", "sb3")


def make_policy(name: str, env: gym.Env, seed: int, model: str | pathlib.Path | None = None) -> Any:
    """A policy with ``predict(obs) -> (action, state)``, a ``reset()`` and ``latencies`` (ms).

    ``"sb3"`` needs ``model``, a saved stable-baselines3 agent (``hfm train-rl``).
    """
    if name == "reference":
        from planners.reference import ReferencePolicy

        return ReferencePolicy(env)
    if name == "random":
        return _RandomPolicy(env, seed)
    if name == "min-jerk":
        return MinJerkPolicy(env)
    if name == "sb3":
        if model is None:
            raise ValueError("policy 'sb3' needs --model FILE (a stable-baselines3 agent from hfm train-rl)")
        return SB3Policy(model)
    raise ValueError(f"policy must be one of {list(POLICIES)}; got {name!r}")


def _make_env(
    difficulty: int, mode: str | None, trajectory: str, end: str, shield: bool, hand: dict[str, Any] | None = None
) -> gym.Env:
    """HFM-v0 for a rollout; with ``shield`` through the safety shield, whose way out needs the motion's end
    in the action: an agent of the default env acts through ``SafetyShield.make`` (``end="action"`` below).
    ``hand``: the env's hand arguments (``hand``, ``reaches``, ``frame``)."""
    kwargs = {"difficulty": difficulty, "render_mode": mode, "trajectory": trajectory, **(hand or {})}
    if not shield:
        return gym.make("hfm_env/HFM-v0", end=end, **kwargs)
    from training.shield import SafetyShield

    if end == "action":
        return SafetyShield(gym.make("hfm_env/HFM-v0", end=end, **kwargs))
    return SafetyShield.make(**kwargs)


def reference_policy(env_kwargs: dict[str, Any] | None = None, **policy_kwargs: Any) -> Any:
    """A :class:`planners.reference.ReferencePolicy` on a new ``HFMEnv(**env_kwargs)``.

    A module-level factory, so that ``functools.partial(reference_policy, env_kwargs)`` is picklable:
    :class:`planners.batch_reference.BatchReferencePolicy` calls it in its worker processes.
    """
    from hfm_env.hfm_v0 import HFMEnv
    from planners.reference import ReferencePolicy

    return ReferencePolicy(HFMEnv(**(env_kwargs or {})), **policy_kwargs)


def batch_reference_policy(num: int, workers: int = 0, env_kwargs: dict[str, Any] | None = None) -> Any:
    """A :class:`planners.batch_reference.BatchReferencePolicy` of ``num`` reference policies for a
    vector env made with ``env_kwargs`` (``workers`` processes; 0: in this one)."""
    from planners.batch_reference import BatchReferencePolicy

    return BatchReferencePolicy(functools.partial(reference_policy, dict(env_kwargs or {})), num, workers=workers)


class SB3Policy:
    """A stable-baselines3 agent (a saved file, or the agent itself) with the rollout interface
    (deterministic actions)."""

    def __init__(self, path: str | pathlib.Path | Any) -> None:
        from training.agent_io import load_agent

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
    before the predicted contact (:func:`hfm_env.spec.replan_t_max`; unverified: the limits are not checked)."""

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


def rollout(
    policy: str = "reference",
    episodes: int = 20,
    seed: int = ENV_DEV_SEED,
    difficulty: int = 1,
    video: str | pathlib.Path | None = None,
    model: str | pathlib.Path | None = None,
    quiet: bool = False,
    trajectory: str = "quintic",
    end: str = "target",
    shield: bool = False,
    hand: str = "min-jerk",
    reaches: str | pathlib.Path | None = None,
    frame: str = "world",
) -> dict[str, Any]:
    """Run episodes and print the table; return the figures.

    Parameters
    ----------
    policy : {"reference", "random", "min-jerk", "sb3"} or object
        Which policy, or a policy object (``predict``, ``reset``, ``latencies``).
    episodes : int
        Number of episodes (seeds ``seed .. seed + episodes - 1``).
    seed : int
        First seed.
    difficulty : int
        Env difficulty (0-3, ``hfm_env.reach.DIFFICULTIES``).
    video : str or pathlib.Path, optional
        Write the first episode as an animated GIF (needs ``MUJOCO_GL=egl`` headless).
    model : str or pathlib.Path, optional
        The agent file of policy ``"sb3"``.
    quiet : bool
        Do not print the table.
    trajectory : {"quintic", "spline"}
        The env's trajectory family (the reference policy follows it; the other policies are quintic-only).
    end : {"target", "action"}
        Where the env's motions end (``HFMEnv(end=...)``): IK(pc), or an end the action carries
        (the reference policy only).
    shield : bool
        Run the policy through :class:`training.shield.SafetyShield`: every action verified, an
        unsafe one replaced; the figures add the interventions per episode.
    hand : {"min-jerk", "human", "replay"}
        The env's hand (``hfm_env.hands``); ``reaches`` (a reach file) and ``frame`` are the replay
        hand's. A replayed file runs its reaches in order, one per episode (the seeds still seed the
        arm's start and the noise).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be an integer in [1, inf); got {episodes}")
    if (trajectory != "quintic" or end != "target") and policy != "reference":
        raise ValueError(
            f"policy {policy!r} acts with the quintic to IK(pc); with trajectory {trajectory!r} and end {end!r} "
            "use 'reference'"
        )
    mode = "rgb_array" if video else None
    hand_kw: dict[str, Any] = {"hand": hand}
    if reaches is not None or hand == "replay":
        hand_kw.update(reaches=None if reaches is None else str(reaches), frame=frame)
    env = _make_env(difficulty, mode, trajectory, end, shield, hand_kw)
    interventions: list[dict[str, int]] = []
    pol = make_policy(policy, env, seed, model) if isinstance(policy, str) else policy
    label = policy if isinstance(policy, str) else getattr(policy, "name", type(policy).__name__)
    success, margins, costs, steps = [], [], [], 0
    # per kind (hfm_env.period.KINDS, the env's info['violations']: joint speed and acceleration included)
    violations = {k: [] for k in PENALTY}
    unsafe: list[int] = []  # per episode: simulation steps in violation of any kind
    frames: list[np.ndarray] = []
    t_env = 0.0
    for ep in tqdm(range(episodes), desc=f"{label} rollouts", leave=False, disable=quiet):
        obs, _ = env.reset(seed=seed + ep)
        pol.reset()
        done, cost = False, 0.0
        counts = dict.fromkeys(PENALTY, 0)
        n_unsafe = 0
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
            n_unsafe += info["unsafe_steps"]
            if video and ep == 0:
                frames.append(env.render())
        success.append(bool(info["is_success"]))
        if shield:
            interventions.append({k: v for k, v in info["shield"].items() if k != "intervention"})
        if info["arrived"]:
            margins.append(info["arrival_margin"])
        costs.append(cost)
        for k in PENALTY:
            violations[k].append(counts[k])
        unsafe.append(n_unsafe)
    env.close()
    lat = np.array(pol.latencies) if pol.latencies else np.array([np.nan])
    out = {
        "success": float(np.mean(success)),
        "violations": {k: float(np.mean(v)) for k, v in violations.items()},
        # mean simulation steps per episode in violation of any kind (each step once)
        "unsafe_steps": float(np.mean(unsafe)),
        "arrival_margin": float(np.median(margins)) if margins else float("nan"),
        "cost": float(np.mean(costs)),
        "latency_ms": (float(np.median(lat)), float(np.percentile(lat, 99))),
        "env_steps_per_s": steps / max(t_env, 1e-9),
        # episodes with a step in violation of any kind (a step breaking two limits counts once)
        "episodes_with_violations": int(np.count_nonzero(unsafe)),
        "failed_seeds": [seed + i for i, ok in enumerate(success) if not ok],
    }
    if hasattr(pol, "paths"):
        out["paths"] = dict(sorted(pol.paths.items()))
    if shield:
        out["interventions"] = {k: float(np.mean([i[k] for i in interventions])) for k in interventions[0]}
    if not quiet:
        _print_table(
            out,
            f"policy {label}, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), "
            f"difficulty {difficulty}, trajectory {trajectory}, end {end}, hand {hand}"
            + (f" ({reaches}, frame {frame})" if hand == "replay" else "")
            + (", through the safety shield" if shield else ""),
        )
    if video and frames:
        from PIL import Image

        images = [Image.fromarray(f) for f in frames[::2]]
        path = pathlib.Path(video)
        path.parent.mkdir(parents=True, exist_ok=True)
        images[0].save(path, save_all=True, append_images=images[1:], duration=40, loop=0)
        print(f"wrote {path} ({len(images)} frames)", file=sys.stderr if quiet else sys.stdout)
    return out


def _print_table(out: dict[str, Any], title: str) -> None:
    """Print :func:`rollout`'s figures as a markdown table under ``title``."""
    print(title)
    print("| figure | value |\n|---|---|")
    print(f"| success rate | {100 * out['success']:.1f} % |")
    for k, v in out["violations"].items():
        print(f"| {k} violations per episode (simulation steps) | {v:.2f} |")
    print(f"| steps in violation of any kind per episode (each step once) | {out['unsafe_steps']:.2f} |")
    print(f"| arrival margin, median over arrivals (s) | {out['arrival_margin']:.3f} |")
    print(f"| mean cost F of the executed motion | {out['cost']:.3f} |")
    print(f"| planning latency median / p99 (ms) | {out['latency_ms'][0]:.3f} / {out['latency_ms'][1]:.3f} |")
    print(f"| env steps per second (env.step only) | {out['env_steps_per_s']:.0f} |")
    print(f"| episodes with any violation | {out['episodes_with_violations']} |")
    if "interventions" in out:
        kinds = ", ".join(f"{k} {v:.2f}" for k, v in out["interventions"].items())
        print(f"| shield interventions per episode (periods) | {kinds} |")
    if "paths" in out:
        print(f"| planning paths (periods) | {', '.join(f'{k} {v}' for k, v in out['paths'].items())} |")
    print(f"failed seeds: {out['failed_seeds']}")
