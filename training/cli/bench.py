"""``hfm bench <name>``: the benchmarks, each a sub-command with only its own options.

Every benchmark prints markdown tables (median, p99, ratios against a peer measured in
the same run); ``--report FILE`` also writes what it prints to ``FILE`` (the tables of
``docs/results/`` are written this way).
"""

from __future__ import annotations

import argparse

from planners.problem import PlannerConfig
from training.cli.options import add_report, pick
from training.config import ConfigParser, command, from_args, load
from training.seeds import SOAK_POLICY_SEED_BASE, SOAK_SEED

#: ``hfm bench NAME``: its one-line help, its config (``module:Class``) and the function run on it
BENCHES = {
    "nlp": (
        "planner speed and optimality: compiled SQP, multi-start, SLSQP peer",
        "training.bench.nlp:NLPConfig",
        "training.bench.nlp:bench_nlp",
    ),
    "paper": (
        "the paper's Tables 6-8 and Figs 12-14: CM-k-NN, CM-LWR, neural, eF",
        "training.bench.paper:PaperConfig",
        "training.bench.paper:bench_paper",
    ),
    "compare": (
        "every method side by side: eF, feasibility, latency, env safety",
        "training.bench.compare:CompareConfig",
        None,
    ),
    "time": (
        "time-optimal motions: quintic, spline, Ruckig, TOPP-RA, the lower bound",
        "training.bench.time:TimeConfig",
        "training.bench.time:bench_time",
    ),
    "reach": (
        "an upper bound on HFM-v0 success (the tolerance ball by tc - t_s, any chain of motions within the limits) "
        "and what one rest-to-rest motion to IK(pc) can do",
        "training.bench.reach:ReachConfig",
        "training.bench.reach:bench_reach",
    ),
    "hand": (
        "the human-like hand model's reach statistics beside the recorded reaches'",
        "training.bench.hand:HandConfig",
        "training.bench.hand:bench_hand",
    ),
    "env": (
        "HFM-v0 steps per second, random actions and the reference policy",
        "training.bench.env:EnvConfig",
        "training.bench.env:bench_env",
    ),
    "beta": (
        "one neural regressor for every beta: eF against the global optimum by beta",
        "training.bench.beta_network:BetaConfig",
        "training.bench.beta_network:run",
    ),
}


def compare_config(args: argparse.Namespace) -> object:
    """``bench compare``'s :class:`~training.bench.compare.CompareConfig`: the options, ``--quick``'s preset where
    none was given."""
    from training.bench.compare_presets import QUICK

    quick = {k: v for k, v in QUICK.items() if k not in getattr(args, "given", set())} if args.quick else {}
    return from_args(load(BENCHES["compare"][1]), args, **quick)


def _cmd_compare(args: argparse.Namespace) -> int:
    load("training.bench.compare:bench_compare")(compare_config(args))
    return 0


def _cmd_soak(args: argparse.Namespace) -> int:
    from training.bench.soak import bench_soak

    res = bench_soak(**pick(args, "requests", "block", "seed", "fresh_blocks", "qpsol", "target", "episodes", "out"))
    return 130 if res["interrupted"] else 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` and its sub-commands to the ``hfm`` sub-parsers."""
    from training.bench.compare_presets import FULL_COMMAND, FULL_REPORT, quick_flags

    bench = sub.add_parser(
        "bench", help="benchmarks that print tables: nlp, paper, compare, time, reach, hand, env, soak, beta"
    )
    benches = bench.add_subparsers(dest="what", metavar="BENCH", required=True, parser_class=ConfigParser)
    for name, (help, config, run) in BENCHES.items():
        p = command(benches, name, help, config, run, track_given=name == "compare", description=help)
        add_report(p, p.get_default("func") or _cmd_compare)
    benches.choices["compare"].add_argument(
        "--quick",
        action="store_true",
        help=f"the README's main job: every method and table on a small sample, {quick_flags()} (an option given "
        f"beside it wins); the defaults are the full comparison, `{FULL_COMMAND}` ({FULL_REPORT})",
    )

    p = benches.add_parser(
        "soak",
        help="long runs in one process: feasibility, latency, memory, history independence",
        description="long runs in one process: feasibility, latency, memory, history independence",
    )
    add_report(p, _cmd_soak)
    p.add_argument("--requests", type=int, default=100_000, help="requests, in order (default 100000)")
    p.add_argument("--block", type=int, default=None, help="requests per block (default 1000; policy: episodes, 100)")
    p.add_argument(
        "--fresh-blocks",
        dest="fresh_blocks",
        type=int,
        default=5,
        help="blocks re-run in a fresh process (first, last, evenly between; default 5)",
    )
    p.add_argument(
        "--target",
        choices=["planner", "online", "policy", "all"],
        default="planner",
        help=f"OptimalPlanner, OnlinePlanner, ReferencePolicy on HFM-v0 (env seeds {SOAK_POLICY_SEED_BASE} + --seed "
        "on), or all",
    )
    p.add_argument("--episodes", type=int, default=2000, help="--target policy: episodes (default 2000)")
    p.add_argument("--seed", type=int, default=SOAK_SEED, help=f"seed of the request stream (default {SOAK_SEED})")
    p.add_argument("--out", default=None, help="JSON file of the results (optional)")
    p.add_argument(
        "--qpsol", default=PlannerConfig().qpsol, help="QP solver inside the SQP (default %(default)s; e.g. qpoases)"
    )
