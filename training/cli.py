"""The ``hfm`` console script: one parser gathering every layer's sub-commands."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from hfm_env import __version__
from hfm_env import cli as env_cli
from planners import cli as planner_cli


def info() -> dict[str, Any]:
    """All fields of ``hfm info --json``: the robot's, then the upper layers'."""
    return {**env_cli.robot_info(), **planner_cli.planner_info()}


def _cmd_rollout(args: argparse.Namespace) -> int:
    from training.rollout import rollout

    rollout(args.policy, episodes=args.episodes, seed=args.seed, difficulty=args.difficulty, video=args.video)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "env":
        from training.rollout import bench_env

        bench_env(steps=args.steps, seed=args.seed)
        return 0
    if args.what == "paper":
        from training.bench_paper import bench_paper

        if args.inputs < 1:
            raise ValueError(f"--inputs must be an integer in [1, inf); got {args.inputs}")
        bench_paper(inputs=args.inputs, out=args.out, seed=args.seed + 1000, k_max=args.k_max)
        return 0
    if args.what == "nlp":
        from training.bench_nlp import bench_nlp

        if args.n < 1:
            raise ValueError(f"--n must be an integer in [1, inf); got {args.n}")
        bench_nlp(n=args.n, seed=args.seed, slsqp=not args.no_slsqp, qpsol=args.qpsol)
    return 0


def _register_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks that print tables (nlp: planner speed and optimality)")
    p.add_argument(
        "what", choices=["nlp", "paper", "env"], help="nlp: planner; paper: Tables 6-8, Figs 12-14; env: HFM-v0 steps/s"
    )
    p.add_argument("--steps", type=int, default=3000, help="env: steps with random actions (reference: a fifth)")
    p.add_argument("--inputs", type=int, default=500, help="paper: fresh inputs (default 500)")
    p.add_argument("--out", default="bench_paper", help="paper: folder for tables.md and figures")
    p.add_argument("--k-max", dest="k_max", type=int, default=25, help="paper: largest k (default 25)")
    p.add_argument("--n", type=int, default=200, help="number of feasible problems (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the problems (default 0)")
    p.add_argument("--no-slsqp", action="store_true", help="skip the SLSQP baseline")
    p.add_argument("--qpsol", default="qpoases", help="QP solver inside the SQP (default qpoases; e.g. daqp)")
    p.set_defaults(func=_cmd_bench)


def _register_rollout(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rollout", help="HFM-v0 episodes under a policy: success, safety, cost, latency")
    p.add_argument("--policy", choices=["reference", "random"], default="reference")
    p.add_argument("--episodes", type=int, default=20, help="number of episodes (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--difficulty", type=int, choices=[0, 1, 2], default=1, help="env difficulty (default 1)")
    p.add_argument("--video", help="write the first episode as an animated GIF (headless: MUJOCO_GL=egl)")
    p.set_defaults(func=_cmd_rollout)


def build_parser() -> argparse.ArgumentParser:
    """The ``hfm`` argument parser with all sub-commands."""
    parser = argparse.ArgumentParser(
        prog="hfm",
        description="Real-time optimal trajectory generation for the haptic feedback manipulator (HFM).",
    )
    parser.add_argument("--version", action="version", version=f"hfm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    env_cli.register(sub, info_fn=info)
    planner_cli.register(sub)
    _register_bench(sub)
    _register_rollout(sub)
    return parser


#: options taking comma-separated numbers that may start with a minus sign
VECTOR_OPTIONS = ("--q0", "--qc", "--qd0")


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--q0 -0.3,0.2,-1`` -> ``--q0=-0.3,0.2,-1`` (argparse takes ``-0.3,...`` for an option)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if tok in VECTOR_OPTIONS and nxt is not None and nxt.startswith("-") and nxt[1:2] in set("0123456789."):
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hfm``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if hasattr(signal, "SIGPIPE"):  # `hfm table5 | head` ends quietly, like other command-line tools
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    args = build_parser().parse_args(_join_negative_values(argv))
    return env_cli.run(args)


if __name__ == "__main__":
    sys.exit(main())
