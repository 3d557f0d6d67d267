"""``hfm rollout``: episodes of HFM-v0 under a policy (reference, random, min-jerk, SB3), with their statistics."""

from __future__ import annotations

import pathlib
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.hfm_v0 import PENALTY
from hfm_env.trajectory import PAPER_FAMILY
from training.episode import run_episode
from training.policies import make_policy
from training.seeds import ENV_DEV_SEED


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
    if (trajectory != PAPER_FAMILY or end != "target") and policy != "reference":
        raise ValueError(
            f"policy {policy!r} acts with the quintic to IK(pc); with trajectory {trajectory!r} and end {end!r} "
            "use 'reference'"
        )
    mode = "rgb_array" if video else None
    hand_kw: dict[str, Any] = {"hand": hand}
    if reaches is not None or hand == "replay":
        hand_kw.update(reaches=None if reaches is None else str(reaches), frame=frame)
    env = _make_env(difficulty, mode, trajectory, end, shield, hand_kw)
    pol = make_policy(policy, env, seed, model) if isinstance(policy, str) else policy
    label = policy if isinstance(policy, str) else getattr(policy, "name", type(policy).__name__)
    frames: list[np.ndarray] = []
    eps = [
        run_episode(env, pol, seed + i, (lambda *_: frames.append(env.render())) if video and i == 0 else None)
        for i in tqdm(range(episodes), desc=f"{label} rollouts", leave=False, disable=quiet)
    ]
    env.close()
    margins = [e.info["arrival_margin"] for e in eps if e.info["arrived"]]
    unsafe = [e.unsafe_steps for e in eps]  # per episode: simulation steps in violation of any kind
    lat = np.array(pol.latencies) if pol.latencies else np.array([np.nan])
    out = {
        "success": float(np.mean([e.success for e in eps])),
        # per kind (hfm_env.batch_control.KINDS, the env's info['violations']: joint speed and acceleration included)
        "violations": {k: float(np.mean([e.violations[k] for e in eps])) for k in PENALTY},
        # mean simulation steps per episode in violation of any kind (each step once)
        "unsafe_steps": float(np.mean(unsafe)),
        "arrival_margin": float(np.median(margins)) if margins else float("nan"),
        "cost": float(np.mean([e.cost for e in eps])),
        "latency_ms": (float(np.median(lat)), float(np.percentile(lat, 99))),
        "env_steps_per_s": sum(e.length for e in eps) / max(sum(e.step_seconds for e in eps), 1e-9),
        # episodes with a step in violation of any kind (a step breaking two limits counts once)
        "episodes_with_violations": int(np.count_nonzero(unsafe)),
        "failed_seeds": [e.seed for e in eps if not e.success],
    }
    if hasattr(pol, "paths"):
        out["paths"] = dict(sorted(pol.paths.items()))
    if shield:
        kinds = [k for k in eps[0].info["shield"] if k != "intervention"]
        out["interventions"] = {k: float(np.mean([e.info["shield"][k] for e in eps])) for k in kinds}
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
