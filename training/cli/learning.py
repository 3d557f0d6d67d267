"""``hfm train-regressor``, ``hfm calibrate-stretch``, ``hfm train-rl``, ``hfm rollout``: learned predictors and
policies on HFM-v0."""

from __future__ import annotations

import argparse
import pathlib

from hfm_env.hands import FRAMES, HANDS
from hfm_env.reach import DIFFICULTIES
from training.cli.options import pick
from training.seeds import ENV_DEV_SEED, REGRESSOR_SEED, SB3_SEED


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


def _cmd_train_regressor(args: argparse.Namespace) -> int:
    from training.train_regressor import train

    hidden = tuple(int(h) for h in args.hidden.split(","))
    if not hidden or min(hidden) < 1:
        raise ValueError(f"--hidden must be comma-separated widths >= 1; got {args.hidden!r}")
    pred, rec = train(
        args.db, args.out, hidden=hidden, **pick(args, "epochs", "seed", "patience", "lr", "settle_weight")
    )
    size = pathlib.Path(args.out).stat().st_size
    print(
        f"wrote {args.out} ({size / 1024:.0f} KiB): inputs {pred.inputs}, hidden {list(hidden)}, "
        f"{rec['n_train']} train / {rec['n_val']} validation entries, best validation loss "
        f"{rec['best_val_loss']:.5f} at epoch {rec['best_epoch'] + 1} of {rec['epochs_run']}, {rec['seconds']:.1f} s"
    )
    return 0


def _cmd_calibrate_stretch(args: argparse.Namespace) -> int:
    from training.conservative_output import calibrate

    if not 0.0 < args.level <= 1.0:
        raise ValueError(f"--level must be in (0, 1]; got {args.level}")
    if args.n is not None and args.n < 1:
        raise ValueError(f"--n must be an integer in [1, inf); got {args.n}")
    end = None if args.end == "none" else args.end
    calibrate(
        args.model,
        args.out,
        replan=args.replan,
        end=end,
        kinematic=not args.no_kinematic,
        **pick(args, "n", "seed", "level"),
    )
    return 0


def _cmd_train_rl(args: argparse.Namespace) -> int:
    from training.train_rl import train_rl

    names = (
        "timesteps", "out", "seed", "n_envs", "eval_freq", "eval_episodes", "tensorboard", "bc_episodes", "shield",
        "vec", "intervention_penalty", "learning_rate", "bc_epochs", "demos",
        "dagger_iterations", "dagger_episodes",
    )  # fmt: skip
    net_arch = None
    if args.net_arch is not None:
        try:
            net_arch = tuple(int(h) for h in args.net_arch.split(","))
        except ValueError:
            net_arch = ()
        if not net_arch or min(net_arch) < 1:
            raise ValueError(f"--net-arch must be comma-separated widths >= 1; got {args.net_arch!r}")
    res = train_rl(args.algo, net_arch=net_arch, **pick(args, *names))
    print(f"wrote {res['out']} (best evaluated: {res['best']}), {res['seconds']:.0f} s")
    if res["bc_loss"] is not None:
        print(f"behaviour cloning loss (MSE of actions in [-1, 1]): {res['bc_loss']:.4f}")
    if res["dagger"]:
        print("| DAgger iteration | samples | BC loss | eval success | episodes with a violation | mean cost |")
        print("|---|---|---|---|---|---|")
        for r in res["dagger"]:
            loss = "-" if r["bc_loss"] is None else f"{r['bc_loss']:.4f}"
            mark = " (kept)" if r["best"] else ""
            print(
                f"| {r['iteration']}{mark} | {r['samples']} | {loss} | {100 * r['success']:.1f} % | "
                f"{r['episodes_with_violations']} | {r['cost']:.3f} |"
            )
    print("| timesteps | mean eval reward | eval success |\n|---|---|---|")
    for e in res["evaluations"]:
        succ = "-" if e["success"] is None else f"{100 * e['success']:.0f} %"
        print(f"| {e['timesteps']} | {e['mean_reward']:.2f} | {succ} |")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``train-regressor``, ``calibrate-stretch``, ``train-rl`` and ``rollout`` to the ``hfm`` sub-parsers."""
    p = sub.add_parser("train-regressor", help="fit the neural regressor (PyTorch MLP) to a database of optima")
    p.add_argument("--db", required=True, help="database (.npz from hfm build-db, build-replan-db or build-beta-db)")
    p.add_argument("--out", required=True, help="checkpoint to write (.safetensors)")
    p.add_argument("--epochs", type=int, default=3000, help="largest number of epochs (default 3000)")
    p.add_argument(
        "--seed",
        type=int,
        default=REGRESSOR_SEED,
        help=f"seed of the split, initialisation and batches (default {REGRESSOR_SEED})",
    )
    p.add_argument("--hidden", default="128,128", help="hidden widths (default 128,128)")
    p.add_argument("--patience", type=int, default=200, help="early-stopping patience in epochs (default 200)")
    p.add_argument("--lr", type=float, default=3e-3, help="Adam learning rate (default 3e-3)")
    p.add_argument(
        "--settle-weight",
        dest="settle_weight",
        type=float,
        default=1.0,
        help="loss weight of a re-planning database's settle requests (t_max 0.3 s, at the goal; default 1)",
    )
    p.set_defaults(func=_cmd_train_regressor)

    p = sub.add_parser(
        "calibrate-stretch",
        help="fit the conservative output of a network for every beta on a validation draw (checkpoint metadata)",
    )
    p.add_argument("--model", required=True, help="checkpoint of a time-scaled network with beta among its inputs")
    p.add_argument("--out", help="checkpoint to write (default: --model itself)")
    p.add_argument(
        "--replan", action="store_true", help="fit on the reference policy's re-planning requests (HFM-v0 episodes)"
    )
    p.add_argument("--n", type=int, default=None, help="rest-to-rest inputs (default 200) or --replan episodes (20)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="sampler seed or first episode (default: training.seeds.BETA_CALIBRATION_SEED / REPLAN_CALIBRATION_SEED)",
    )
    p.add_argument("--level", type=float, default=0.8, help="feasible share to reach at each beta (default 0.8)")
    p.add_argument(
        "--end",
        choices=["project", "stretch", "none"],
        default="project",
        help="the end-acceleration guard (default project)",
    )
    p.add_argument(
        "--no-kinematic", dest="no_kinematic", action="store_true", help="leave out the joint speed/acceleration guard"
    )
    p.set_defaults(func=_cmd_calibrate_stretch)

    p = sub.add_parser("train-rl", help="train a stable-baselines3 agent (PPO or SAC) on HFM-v0")
    p.add_argument("--algo", choices=["ppo", "sac"], default="ppo")
    p.add_argument("--timesteps", type=int, default=100_000, help="RL environment steps (default 100000; 0: none)")
    p.add_argument("--out", required=True, help="agent file to write (.zip)")
    p.add_argument("--seed", type=int, default=SB3_SEED, help=f"seed (default {SB3_SEED})")
    p.add_argument("--n-envs", dest="n_envs", type=int, default=4, help="vectorised envs (default 4)")
    p.add_argument("--eval-freq", dest="eval_freq", type=int, default=10_000, help="steps between evaluations")
    p.add_argument("--eval-episodes", dest="eval_episodes", type=int, default=10, help="episodes per evaluation")
    p.add_argument("--tensorboard", help="TensorBoard log folder (optional)")
    p.add_argument(
        "--bc-episodes", dest="bc_episodes", type=int, default=0, help="behaviour-clone the reference policy first"
    )
    p.add_argument("--bc-epochs", dest="bc_epochs", type=int, default=50, help="behaviour-cloning epochs (default 50)")
    p.add_argument("--demos", help="behaviour-cloning demonstrations cache (.npz; read when it matches, else written)")
    p.add_argument("--shield", action="store_true", help="train and evaluate through the safety shield")
    p.add_argument(
        "--dagger-iterations",
        dest="dagger_iterations",
        type=int,
        default=0,
        help="with --bc-episodes and --shield: DAgger iterations after the cloning (default 0)",
    )
    p.add_argument(
        "--dagger-episodes",
        dest="dagger_episodes",
        type=int,
        default=50,
        help="agent episodes through the shield labelled by the reference policy per DAgger iteration (default 50)",
    )
    p.add_argument(
        "--intervention-penalty",
        dest="intervention_penalty",
        type=float,
        default=0.0,
        help="with --shield: reward penalty per shield intervention in training (default 0)",
    )
    p.add_argument(
        "--vec",
        choices=["sb3", "native"],
        default="sb3",
        help="training envs: SB3's make_vec_env (default) or the native vector env (hfm_env/vector.py; no --shield)",
    )
    p.add_argument("--learning-rate", dest="learning_rate", type=float, help="learning rate (default: the algorithm's)")
    p.add_argument("--net-arch", dest="net_arch", help="hidden widths of the MLPs, e.g. 256,256 (default SB3's)")
    p.set_defaults(func=_cmd_train_rl)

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
