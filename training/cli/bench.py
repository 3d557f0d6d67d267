"""``hfm bench <name>``: the benchmarks, each a sub-command with only its own options.

Every benchmark prints markdown tables (median, p99, ratios against a peer measured in
the same run); ``--report FILE`` also writes what it prints to ``FILE`` (the tables of
``docs/results/`` are written this way).
"""

from __future__ import annotations

import argparse

from training.cli.options import add_report
from training.config import ConfigParser, command, from_args, load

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
    "goal": (
        "goal inference over the button layout beside today's tracker: right button, contact point and time errors",
        "training.bench.goal:GoalConfig",
        "training.bench.goal:bench_goal",
    ),
    "cockpit": (
        "HFMCockpit-v0 sessions: the reference policy's ablation (tracker, goal inference, pre-positioning, cue, "
        "warp) beside an upper bound",
        "training.bench.cockpit:CockpitConfig",
        "training.bench.cockpit:bench_cockpit",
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
    "soak": (
        "long runs in one process: feasibility, latency, memory, history independence",
        "training.bench.soak:SoakConfig",
        None,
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
    res = load("training.bench.soak:bench_soak")(from_args(load(BENCHES["soak"][1]), args))
    return 130 if res["interrupted"] else 0  # Ctrl-C


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` and its sub-commands to the ``hfm`` sub-parsers."""
    from training.bench.compare_presets import FULL_COMMAND, FULL_REPORT, quick_flags

    bench = sub.add_parser(
        "bench", help="benchmarks that print tables: nlp, paper, compare, time, reach, hand, env, soak, beta"
    )
    benches = bench.add_subparsers(dest="what", metavar="BENCH", required=True, parser_class=ConfigParser)
    for name, (help, config, run) in BENCHES.items():
        p = command(benches, name, help, config, run, track_given=name == "compare", description=help)
        add_report(p, p.get_default("func") or {"compare": _cmd_compare, "soak": _cmd_soak}[name])
    benches.choices["compare"].add_argument(
        "--quick",
        action="store_true",
        help=f"the README's main job: every method and table on a small sample, {quick_flags()} (an option given "
        f"beside it wins); the defaults are the full comparison, `{FULL_COMMAND}` ({FULL_REPORT})",
    )
