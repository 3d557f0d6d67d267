"""``hfm train-regressor``, ``hfm calibrate-stretch``, ``hfm train-rl``, ``hfm rollout``: learned predictors and
policies on HFM-v0."""

from __future__ import annotations

import argparse
import pathlib

from hfm_env.hands import FRAMES, HANDS
from hfm_env.reach import DIFFICULTIES
from training.cli.options import pick
from training.config import command
from training.seeds import ENV_DEV_SEED


def _cmd_rollout(args: argparse.Namespace) -> int:
    from training.rollout import rollout

    opts = pick(args, "episodes", "seed", "difficulty", "video", "model", "trajectory", "end", "shield", "hand")
    if args.hand == "replay" or args.reaches is not None:
        opts.update(reaches=args.reaches, frame=args.frame)
    run = dict(opts)
    if args.trust_model and not (args.policy == "sb3" and args.model):
        raise ValueError("--trust-model applies to --policy sb3 --model FILE only")
    if args.policy == "sb3" and args.model:
        from training.agent_io import load_agent

        # safe unless --trust-model: the agent is rebuilt without unpickling anything from the file
        run["model"] = load_agent(args.model, trust_model=args.trust_model)
    out = rollout(args.policy, quiet=args.json, **run)
    if args.json:
        from hfm_env.strict_json import dumps

        print(dumps(summary_json(out, args.policy, **opts)))
    return 0


def summary_json(out: dict, policy: str, episodes: int, seed: int, **settings: object) -> dict:
    """The JSON object of ``hfm rollout --json`` from :func:`training.rollout.rollout`'s figures.

    Keys: ``success_rate`` (0-1), ``violations`` (mean simulation steps per episode in violation
    of ``v_ee``, ``torque``, ``joint_limit``, ``prohibited``), ``unsafe_steps`` (of any kind, each
    step once), ``episodes_with_violations``, ``mean_cost``, ``arrival_margin_s`` (median over
    arrivals, null when none), ``latency_ms`` {``median``, ``p99``}, ``steps_per_s`` (env.step
    only), ``episodes``, ``seeds`` (the list), ``failed_seeds``, ``paths`` (the reference
    policy's periods by planning path, else null), ``interventions`` (with ``--shield``: the
    shield's interventions per episode by kind, else null) and the settings (``policy``, ``difficulty``,
    ``trajectory``, ``end``, ``model``).
    """
    return {
        "success_rate": out["success"],
        "violations": out["violations"],
        "unsafe_steps": out["unsafe_steps"],
        "episodes_with_violations": out["episodes_with_violations"],
        "mean_cost": out["cost"],
        "arrival_margin_s": out["arrival_margin"],
        "latency_ms": {"median": out["latency_ms"][0], "p99": out["latency_ms"][1]},
        "steps_per_s": out["env_steps_per_s"],
        "episodes": episodes,
        "seeds": list(range(seed, seed + episodes)),
        "failed_seeds": out["failed_seeds"],
        "paths": out.get("paths"),
        "interventions": out.get("interventions"),
        "policy": policy,
        **{k: (str(v) if isinstance(v, pathlib.Path) else v) for k, v in settings.items() if k != "video"},
    }


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``train-regressor``, ``calibrate-stretch``, ``train-rl`` and ``rollout`` to the ``hfm`` sub-parsers."""
    command(
        sub,
        "train-regressor",
        "fit the neural regressor (PyTorch MLP) to a database of optima",
        "training.train_regressor:RegressorConfig",
        "training.train_regressor:run",
    )
    command(
        sub,
        "calibrate-stretch",
        "fit the conservative output of a network for every beta on a validation draw (checkpoint metadata)",
        "training.conservative_output:CalibrateConfig",
        "training.conservative_output:calibrate",
    )
    command(
        sub,
        "train-rl",
        "train a stable-baselines3 agent (PPO or SAC) on HFM-v0",
        "training.train_rl:TrainRLConfig",
        "training.train_rl:run",
    )

    p = sub.add_parser("rollout", help="HFM-v0 episodes under a policy: success, safety, cost, latency")
    p.add_argument("--policy", choices=["reference", "random", "min-jerk", "sb3"], default="reference")
    p.add_argument(
        "--model",
        help="--policy sb3: agent file from hfm train-rl (e.g. checkpoints/ppo_hfm.zip), loaded without running "
        "code from it (a PPO or SAC agent rebuilt from its plain fields and weights)",
    )
    p.add_argument(
        "--trust-model",
        dest="trust_model",
        action="store_true",
        help="load --model with stable-baselines3's plain load, which unpickles the file and so RUNS ANY CODE IN IT: "
        "only for a file from a source you trust that the safe loader refuses",
    )
    p.add_argument("--episodes", type=int, default=20, help="number of episodes (default 20)")
    p.add_argument(
        "--seed",
        type=int,
        default=ENV_DEV_SEED,
        help=f"first seed (default {ENV_DEV_SEED}: development episodes; the published figures use "
        "training.seeds.ROLLOUT_TEST_SEED)",
    )
    p.add_argument(
        "--difficulty",
        type=int,
        choices=list(DIFFICULTIES),
        default=1,
        help="env difficulty (default 1; 3: human-speed reaches)",
    )
    p.add_argument("--video", help="write the first episode as an animated GIF (headless: MUJOCO_GL=egl)")
    p.add_argument("--trajectory", choices=["quintic", "spline"], default="quintic", help="the env's trajectory family")
    p.add_argument(
        "--end",
        choices=["target", "action"],
        default="target",
        help="where the env's motions end: IK(pc) (default) or an end the action carries (reference policy)",
    )
    p.add_argument(
        "--hand",
        choices=list(HANDS),
        default="min-jerk",
        help="the env's hand (hfm_env.hands): min-jerk reaches (default), the human-like model, or a replayed file",
    )
    p.add_argument("--reaches", help="--hand replay: the reach file (CSV reach,t,x,y,z[,button]; docs/env.md)")
    p.add_argument(
        "--frame",
        choices=list(FRAMES),
        default="world",
        help="--hand replay: positions in the env's world frame (default) or each reach fitted onto HFM-v0's geometry",
    )
    p.add_argument(
        "--shield", action="store_true", help="run the policy through the safety shield (training/shield.py)"
    )
    p.add_argument("--json", action="store_true", help="print one strict JSON object instead of the table")
    p.set_defaults(func=_cmd_rollout)
