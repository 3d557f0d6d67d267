"""``hfm rollout``: episodes of HFM-v0 under a policy (reference, random, min-jerk, SB3), with their statistics."""

from __future__ import annotations

import pathlib
import sys
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hfm_env  # noqa: F401  (registers the env)
from hfm_env.action_map import END_MODES
from hfm_env.hands import FRAMES, HANDS
from hfm_env.hfm_v0 import PENALTY
from hfm_env.reach import DIFFICULTIES
from hfm_env.trajectory import FAMILIES, PAPER_FAMILY
from training.config import Checked, option
from training.episode import run_episode
from training.policies import POLICIES, make_policy
from training.seeds import ENV_DEV_SEED


#: the envs ``hfm rollout --env`` runs, and each one's default hand
ENVS = {"HFM-v0": "min-jerk", "HFMCockpit-v0": "human"}


def _make_env(
    difficulty: int,
    mode: str | None,
    trajectory: str,
    end: str,
    shield: bool,
    hand: dict[str, Any] | None = None,
    env: str = "HFM-v0",
) -> gym.Env:
    """HFM-v0 for a rollout; with ``shield`` through the safety shield, whose way out needs the motion's end
    in the action: an agent of the default env acts through ``SafetyShield.make`` (``end="action"`` below).
    ``hand``: the env's hand arguments (``hand``, ``reaches``, ``frame``). ``env="HFMCockpit-v0"``: a cockpit
    session per episode (its own difficulty, the human time scale)."""
    if env == "HFMCockpit-v0":
        return gym.make("hfm_env/HFMCockpit-v0", end=end, render_mode=mode, trajectory=trajectory, **(hand or {}))
    kwargs = {"difficulty": difficulty, "render_mode": mode, "trajectory": trajectory, **(hand or {})}
    if not shield:
        return gym.make("hfm_env/HFM-v0", end=end, **kwargs)
    from training.shield import SafetyShield

    if end == "action":
        return SafetyShield(gym.make("hfm_env/HFM-v0", end=end, **kwargs))
    return SafetyShield.make(**kwargs)


@dataclass(frozen=True)
class RolloutConfig(Checked):
    """``hfm rollout``'s settings.

    Attributes
    ----------
    policy : {"reference", "random", "min-jerk", "sb3"} or object
        Which policy (:data:`training.policies.POLICIES`), or a policy object (``predict``, ``reset``, ``latencies``).
    model : str or pathlib.Path or object, optional
        The agent file (or agent) of policy ``"sb3"``.
    episodes : int
        Number of episodes (seeds ``seed .. seed + episodes - 1``).
    difficulty : int
        Env difficulty (0-3, ``hfm_env.reach.DIFFICULTIES``).
    trajectory : {"quintic", "spline"}
        The env's trajectory family (the reference policy follows it; the other policies are quintic-only).
    end : {"target", "action"}
        Where the env's motions end (``HFMEnv(end=...)``): IK(pc), or an end the action carries
        (the reference policy only).
    hand : {"min-jerk", "human", "replay"}
        The env's hand (``hfm_env.hands``); ``reaches`` (a reach file) and ``frame`` are the replay
        hand's. A replayed file runs its reaches in order, one per episode (the seeds still seed the
        arm's start and the noise).
    shield : bool
        Run the policy through :class:`training.shield.SafetyShield`: every action verified, an
        unsafe one replaced; the figures add the interventions per episode.
    json : bool
        :func:`report` prints one strict JSON object (:func:`summary_json`) instead of the table.
    quiet : bool
        Do not print the table.
    """

    policy: Any = option("reference", choices=POLICIES)
    model: Any = option(
        None,
        "--policy sb3: agent file from hfm train-rl (e.g. checkpoints/ppo_hfm.zip), loaded without running "
        "code from it (a PPO or SAC agent rebuilt from its plain fields and weights)",
    )
    trust_model: bool = option(
        False,
        "load --model with stable-baselines3's plain load, which unpickles the file and so RUNS ANY CODE IN IT: "
        "only for a file from a source you trust that the safe loader refuses",
    )
    episodes: int = option(20, "number of episodes (default %(default)s)", lo=1)
    seed: int = option(
        ENV_DEV_SEED,
        help="first seed (default %(default)s: development episodes; the published figures use "
        "training.seeds.ROLLOUT_TEST_SEED)",
    )
    difficulty: int = option(1, "env difficulty (default 1; 3: human-speed reaches)", choices=list(DIFFICULTIES))
    video: str | pathlib.Path | None = option(
        None, "write the first episode as an animated GIF (headless: MUJOCO_GL=egl)"
    )
    trajectory: str = option("quintic", "the env's trajectory family", choices=list(FAMILIES))
    end: str = option(
        "target",
        "where the env's motions end: IK(pc) (default) or an end the action carries (reference policy)",
        choices=END_MODES,
    )
    env: str = option(
        "HFM-v0", "the env: HFM-v0 (default) or HFMCockpit-v0 (sessions of reaches to buttons)", choices=list(ENVS)
    )
    hand: str | None = option(
        None,
        "the env's hand (hfm_env.hands): min-jerk reaches (HFM-v0's default), the human-like model "
        "(HFMCockpit-v0's default), or a replayed file",
        choices=list(HANDS),
    )
    reaches: str | pathlib.Path | None = option(
        None, "--hand replay: the reach file (CSV reach,t,x,y,z[,button]; docs/env.md)"
    )
    frame: str = option(
        "world",
        "--hand replay: positions in the env's world frame (default) or each reach fitted onto HFM-v0's geometry",
        choices=list(FRAMES),
    )
    shield: bool = option(False, "run the policy through the safety shield (training/shield.py)")
    json: bool = option(False, "print one strict JSON object instead of the table")
    quiet: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.trust_model and not (self.policy == "sb3" and self.model):
            raise ValueError("--trust-model applies to --policy sb3 --model FILE only")
        if self.hand is None:
            object.__setattr__(self, "hand", ENVS[self.env])
        if self.env == "HFMCockpit-v0" and (self.shield or self.hand == "min-jerk" or self.video):
            raise ValueError("--env HFMCockpit-v0 runs --hand human or replay, without --shield or --video")
        if (self.trajectory != PAPER_FAMILY or self.end != "target") and self.policy != "reference":
            raise ValueError(
                f"policy {self.policy!r} acts with the quintic to IK(pc); with trajectory {self.trajectory!r} and "
                f"end {self.end!r} use 'reference'"
            )


def rollout(config: RolloutConfig) -> dict[str, Any]:
    """Run the episodes of ``config`` and print the table (unless ``quiet`` or ``json``); return the figures."""
    from training.agent_io import load_agent

    c, quiet = config, config.quiet or config.json
    policy, episodes, seed = c.policy, c.episodes, c.seed
    mode = "rgb_array" if c.video else None
    hand_kw: dict[str, Any] = {"hand": c.hand}
    if c.reaches is not None or c.hand == "replay":
        hand_kw.update(reaches=None if c.reaches is None else str(c.reaches), frame=c.frame)
    env = _make_env(c.difficulty, mode, c.trajectory, c.end, c.shield, hand_kw, c.env)
    # safe unless trust_model: the agent is rebuilt without unpickling anything from the file
    model = load_agent(c.model, trust_model=True) if c.trust_model else c.model
    pol = make_policy(policy, env, seed, model) if isinstance(policy, str) else policy
    label = policy if isinstance(policy, str) else getattr(policy, "name", type(policy).__name__)
    frames: list[np.ndarray] = []
    reaches: list[tuple[int, int]] = []  # a cockpit's reaches: (outcome, steps in violation)

    def callback(i: int) -> Any:
        def on_step(step: int, obs: Any, action: Any, reward: float, info: dict[str, Any]) -> None:
            if c.video and i == 0:
                frames.append(env.render())
            if info.get("reach_done"):
                reaches.append((int(info["outcome"]), int(info["reach_unsafe_steps"])))

        return on_step

    eps = [
        run_episode(env, pol, seed + i, callback(i))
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
    if c.env == "HFMCockpit-v0":  # success: the share of reaches (each session has several)
        out["per_reach"] = _reach_figures(reaches, out.get("paths") or {})
        out["success"] = out["per_reach"]["success_rate"]
    if c.shield:
        kinds = [k for k in eps[0].info["shield"] if k != "intervention"]
        out["interventions"] = {k: float(np.mean([e.info["shield"][k] for e in eps])) for k in kinds}
    if not quiet:
        _print_table(
            out,
            f"{c.env}, policy {label}, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), "
            + (f"difficulty {c.difficulty}, " if c.env == "HFM-v0" else "")
            + f"trajectory {c.trajectory}, end {c.end}, hand {c.hand}"
            + (f" ({c.reaches}, frame {c.frame})" if c.hand == "replay" else "")
            + (", through the safety shield" if c.shield else ""),
        )
    if c.video and frames:
        from PIL import Image

        images = [Image.fromarray(f) for f in frames[::2]]
        path = pathlib.Path(c.video)
        path.parent.mkdir(parents=True, exist_ok=True)
        images[0].save(path, save_all=True, append_images=images[1:], duration=40, loop=0)
        print(f"wrote {path} ({len(images)} frames)", file=sys.stderr if quiet else sys.stdout)
    return out


def _reach_figures(reaches: list[tuple[int, int]], paths: dict[str, int]) -> dict[str, Any]:
    """A cockpit rollout's per-reach figures: count, success share, the failure breakdown (``OUTCOMES``),
    the reaches with a step in violation, and the periods answered by an unverified motion."""
    from hfm_env.cockpit import OUTCOMES

    outcome = np.array([o for o, _ in reaches], dtype=int)
    return {
        "count": len(reaches),
        "success_rate": float(np.mean(outcome == 0)) if len(outcome) else float("nan"),
        "breakdown": {name: int(np.sum(outcome == k)) for k, name in enumerate(OUTCOMES)},
        "with_violations": int(sum(u > 0 for _, u in reaches)),
        "unverified_periods": int(sum(v for k, v in paths.items() if k.endswith("-unverified"))),
    }


def _print_table(out: dict[str, Any], title: str) -> None:
    """Print :func:`rollout`'s figures as a markdown table under ``title``."""
    print(title)
    print("| figure | value |\n|---|---|")
    print(f"| success rate{' (of the reaches)' if 'per_reach' in out else ''} | {100 * out['success']:.1f} % |")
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
    if "per_reach" in out:
        r = out["per_reach"]
        print(f"| reaches, their success rate | {r['count']}, {100 * r['success_rate']:.1f} % |")
        causes = ", ".join(f"{k} {v}" for k, v in r["breakdown"].items() if k != "success")
        print(f"| failed reaches by cause | {causes} |")
        print(f"| reaches with a violation; unverified periods | {r['with_violations']}; {r['unverified_periods']} |")
    print(f"failed seeds: {out['failed_seeds']}")


def summary_json(out: dict[str, Any], config: RolloutConfig) -> dict[str, Any]:
    """The JSON object of ``hfm rollout --json`` from :func:`rollout`'s figures.

    Keys: ``success_rate`` (0-1), ``violations`` (mean simulation steps per episode in violation
    of ``v_ee``, ``torque``, ``joint_limit``, ``prohibited``), ``unsafe_steps`` (of any kind, each
    step once), ``episodes_with_violations``, ``mean_cost``, ``arrival_margin_s`` (median over
    arrivals, null when none), ``latency_ms`` {``median``, ``p99``}, ``steps_per_s`` (env.step
    only), ``episodes``, ``seeds`` (the list), ``failed_seeds``, ``paths`` (the reference
    policy's periods by planning path, else null), ``interventions`` (with ``shield``: the
    shield's interventions per episode by kind, else null), ``per_reach`` (HFMCockpit-v0: the per-reach
    figures ``count``, ``success_rate``, ``breakdown`` by outcome, ``with_violations``,
    ``unverified_periods``; else null; ``success_rate`` is then the reaches') and the settings (``env``,
    ``policy``, ``difficulty``,
    ``trajectory``, ``end``, ``model``, ``shield``, ``hand``; ``reaches`` and ``frame`` for a replayed file).
    """
    c = config
    names = ("env", "difficulty", "model", "trajectory", "end", "shield", "hand")
    names = tuple(n for n in names if not (n == "difficulty" and c.env != "HFM-v0"))
    names += ("reaches", "frame") if c.hand == "replay" or c.reaches is not None else ()
    return {
        "success_rate": out["success"],
        "violations": out["violations"],
        "unsafe_steps": out["unsafe_steps"],
        "episodes_with_violations": out["episodes_with_violations"],
        "mean_cost": out["cost"],
        "arrival_margin_s": out["arrival_margin"],
        "latency_ms": {"median": out["latency_ms"][0], "p99": out["latency_ms"][1]},
        "steps_per_s": out["env_steps_per_s"],
        "episodes": c.episodes,
        "seeds": list(range(c.seed, c.seed + c.episodes)),
        "failed_seeds": out["failed_seeds"],
        "paths": out.get("paths"),
        "interventions": out.get("interventions"),
        "per_reach": out.get("per_reach"),
        "policy": c.policy,
        **{k: (str(v) if isinstance(v, pathlib.Path) else v) for k, v in ((k, getattr(c, k)) for k in names)},
    }


def run(config: RolloutConfig) -> None:
    """``hfm rollout``: :func:`rollout`, its table printed, or with ``json`` one strict JSON object."""
    out = rollout(config)
    if config.json:
        from hfm_env.strict_json import dumps

        print(dumps(summary_json(out, config)))
