"""``hfm bench <name>``: the benchmarks, each a sub-command with only its own options.

Every benchmark prints markdown tables (median, p99, ratios against a peer measured in
the same run); ``--report FILE`` also writes what it prints to ``FILE`` (the tables of
``docs/results/`` are written this way).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from planners.problem import PlannerConfig
from training.cli.options import add_report, pick, positive
from training.seeds import (
    BENCH_ENV_SEED,
    BETA_TEST_SEED,
    HAND_TEST_REACHES,
    NLP_SEED,
    REACH_TEST_SEED,
    REPLAN_TEST_SEED,
    SOAK_POLICY_SEED_BASE,
    SOAK_SEED,
    TEST_SEED,
    TIME_SEED,
    VALIDATION_SEED,
)


def _cmd_nlp(args: argparse.Namespace) -> int:
    from training.bench.nlp import bench_nlp

    positive(args, "n")
    bench_nlp(**pick(args, "n", "seed", "qpsol"), slsqp=not args.no_slsqp)
    return 0


def _cmd_paper(args: argparse.Namespace) -> int:
    from training.bench.paper import bench_paper

    positive(args, "inputs")
    bench_paper(**pick(args, "inputs", "out", "seed", "k_max", "val_inputs"))
    return 0


class _Given(argparse.Action):
    """Store an option's value and note that it was given (``--quick`` leaves a given option as it is)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: object = None,
    ) -> None:
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)
        namespace.given = {*getattr(namespace, "given", ()), self.dest}


#: the options of ``bench compare`` that reach :func:`training.bench.compare.bench_compare`
COMPARE_OPTIONS = (
    "inputs",
    "episodes",
    "out",
    "seed",
    "replan_episodes",
    "toppra_inputs",
    "peer_inputs",
    "compile_spline",
)


def compare_kwargs(args: argparse.Namespace) -> dict:
    """``bench compare``'s keyword arguments: the options, with ``--quick``'s preset where none was given."""
    from training.bench.compare_presets import QUICK

    kwargs = pick(args, *COMPARE_OPTIONS)
    if args.quick:
        given = getattr(args, "given", set())
        kwargs.update({k: v for k, v in QUICK.items() if k not in given})
    for name in ("inputs", "episodes", "replan_episodes"):
        if kwargs[name] < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be an integer in [1, inf); got {kwargs[name]}")
    if kwargs["peer_inputs"] is not None and kwargs["peer_inputs"] < 1:
        raise ValueError(f"--peer-inputs must be an integer in [1, inf); got {kwargs['peer_inputs']}")
    return kwargs


def _cmd_compare(args: argparse.Namespace) -> int:
    kwargs = compare_kwargs(args)  # a bad size is refused before the planners load
    from training.bench.compare import bench_compare

    bench_compare(**kwargs)
    return 0


def _cmd_time(args: argparse.Namespace) -> int:
    from training.bench.time import bench_time

    positive(args, "inputs")
    bench_time(**pick(args, "inputs", "seed", "toppra_inputs"))
    return 0


def _cmd_reach(args: argparse.Namespace) -> int:
    from training.bench.reach import bench_reach

    positive(args, "episodes")
    bench_reach(**pick(args, "episodes", "seed"), difficulties=tuple(args.difficulties))
    return 0


def _cmd_hand(args: argparse.Namespace) -> int:
    from training.bench.hand import bench_hand

    positive(args, "reaches")
    bench_hand(**pick(args, "reaches", "seed"))
    return 0


def _cmd_env(args: argparse.Namespace) -> int:
    from training.bench.env import bench_env

    positive(args, "steps")
    positive(args, "num_envs", "blocks")
    if args.nthread < 0:
        raise ValueError(f"--nthread must be an integer in [0, inf); got {args.nthread}")
    positive(args, "policy_periods")
    bench_env(
        **pick(args, "steps", "seed", "num_envs", "nthread", "blocks", "policy_periods"),
        policy_sizes=tuple(args.policy_sizes),
        policy_workers=tuple(args.policy_workers),
    )
    return 0


def _cmd_beta(args: argparse.Namespace) -> int:
    from training.bench.beta_network import bench_beta

    if args.replan:
        from training.bench.beta_network import bench_beta_replan

        positive(args, "episodes")
        seed = REPLAN_TEST_SEED if args.seed is None else args.seed
        bench_beta_replan(
            args.episodes, seed, args.model, compare=not args.no_compare, output=args.output, peers=tuple(args.peer)
        )
        return 0
    positive(args, "inputs")
    seed = BETA_TEST_SEED if args.seed is None else args.seed
    bench_beta(args.inputs, seed, args.model, compare=not args.no_compare, output=args.output, peers=tuple(args.peer))
    return 0


def _cmd_soak(args: argparse.Namespace) -> int:
    from training.bench.soak import bench_soak

    res = bench_soak(**pick(args, "requests", "block", "seed", "fresh_blocks", "qpsol", "target", "episodes", "out"))
    return 130 if res["interrupted"] else 0


def _add(
    benches: argparse._SubParsersAction, name: str, help: str, run: Callable[[argparse.Namespace], int]
) -> argparse.ArgumentParser:
    p = benches.add_parser(name, help=help, description=help)
    add_report(p, run)
    return p


def _qpsol(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--qpsol", default=PlannerConfig().qpsol, help="QP solver inside the SQP (default %(default)s; e.g. qpoases)"
    )


def _compare_parser(p: argparse.ArgumentParser) -> None:
    """``bench compare``'s options; every default is :func:`training.bench.compare.bench_compare`'s (the full run)."""
    from training.bench.compare_presets import FULL_COMMAND, FULL_REPORT, quick_flags

    p.add_argument(
        "--inputs", type=int, default=500, action=_Given, help="requests of the paper set (default %(default)s)"
    )
    p.add_argument(
        "--seed", type=int, default=TEST_SEED, action=_Given, help="seed of the paper set (default %(default)s)"
    )
    p.add_argument(
        "--episodes", type=int, default=20, action=_Given, help="HFM-v0 episodes per policy (default %(default)s)"
    )
    p.add_argument(
        "--replan-episodes",
        dest="replan_episodes",
        type=int,
        default=20,
        action=_Given,
        help="held-out episodes whose re-planning requests are evaluated (default %(default)s)",
    )
    p.add_argument("--out", default="bench_compare", action=_Given, help="output folder (default %(default)s)")
    p.add_argument(
        "--toppra-inputs",
        dest="toppra_inputs",
        type=int,
        default=100,
        action=_Given,
        help="peers' table: TOPP-RA on the first N rest-to-rest requests of each set's peer requests; -1 drops the "
        "table (default %(default)s)",
    )
    p.add_argument(
        "--peer-inputs",
        dest="peer_inputs",
        type=int,
        default=None,
        action=_Given,
        metavar="N",
        help="peers' table on N requests of each set, evenly spaced, the first included (default %(default)s: every "
        "request)",
    )
    p.add_argument(
        "--no-spline-compile",
        dest="compile_spline",
        default=True,
        const=False,
        nargs=0,
        action=_Given,
        help="peers' table: run the spline family in casadi's VM unless its C library is already cached, instead of "
        "compiling it (about 2 min of one core, once per machine; default: compile)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"the README's main job: every method and table on a small sample, {quick_flags()} (an option given "
        f"beside it wins); the defaults are the full comparison, `{FULL_COMMAND}` ({FULL_REPORT})",
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` and its sub-commands to the ``hfm`` sub-parsers."""
    bench = sub.add_parser(
        "bench", help="benchmarks that print tables: nlp, paper, compare, time, reach, hand, env, soak, beta"
    )
    benches = bench.add_subparsers(dest="what", metavar="BENCH", required=True)

    p = _add(benches, "nlp", "planner speed and optimality: compiled SQP, multi-start, SLSQP peer", _cmd_nlp)
    p.add_argument("--n", type=int, default=200, help="problems drawn, every one kept (default 200)")
    p.add_argument("--seed", type=int, default=NLP_SEED, help=f"seed of the problems (default {NLP_SEED})")
    p.add_argument("--no-slsqp", action="store_true", help="skip the SLSQP baseline")
    _qpsol(p)

    p = _add(benches, "paper", "the paper's Tables 6-8 and Figs 12-14: CM-k-NN, CM-LWR, neural, eF", _cmd_paper)
    p.add_argument("--inputs", type=int, default=500, help="fresh test inputs (default 500)")
    p.add_argument("--seed", type=int, default=TEST_SEED, help=f"seed of the test draw (default {TEST_SEED})")
    p.add_argument("--k-max", dest="k_max", type=int, default=25, help="largest k (default 25)")
    p.add_argument(
        "--val-inputs",
        dest="val_inputs",
        type=int,
        default=200,
        help=f"inputs of the tuning draw, seed {VALIDATION_SEED} (default 200)",
    )
    p.add_argument("--out", default="bench_paper", help="output folder (default bench_paper)")

    _compare_parser(
        _add(benches, "compare", "every method side by side: eF, feasibility, latency, env safety", _cmd_compare)
    )

    p = _add(benches, "time", "time-optimal motions: quintic, spline, Ruckig, TOPP-RA, the lower bound", _cmd_time)
    p.add_argument("--inputs", type=int, default=500, help="rest-to-rest SE -> SC requests (default 500)")
    p.add_argument("--seed", type=int, default=TIME_SEED, help=f"seed of the requests (default {TIME_SEED})")
    p.add_argument(
        "--toppra-inputs", dest="toppra_inputs", type=int, default=100, help="TOPP-RA on the first N (default 100)"
    )

    p = _add(
        benches,
        "reach",
        "an upper bound on HFM-v0 success (the tolerance ball by tc - t_s, any chain of motions within the limits) "
        "and what one rest-to-rest motion to IK(pc) can do",
        _cmd_reach,
    )
    p.add_argument("--episodes", type=int, default=200, help="episodes per difficulty (default 200)")
    p.add_argument(
        "--seed", type=int, default=REACH_TEST_SEED, help=f"first seed (default {REACH_TEST_SEED}: test episodes)"
    )
    p.add_argument(
        "--difficulties", type=int, nargs="+", choices=[0, 1, 2, 3], default=[2, 3], help="difficulties (default 2 3)"
    )

    p = _add(benches, "hand", "the human-like hand model's reach statistics beside the recorded reaches'", _cmd_hand)
    p.add_argument("--reaches", type=int, default=1000, help="reaches per column (default 1000)")
    p.add_argument(
        "--seed",
        type=int,
        default=HAND_TEST_REACHES.start,
        help=f"first seed (default {HAND_TEST_REACHES.start}: test reaches)",
    )

    p = _add(benches, "env", "HFM-v0 steps per second, random actions and the reference policy", _cmd_env)
    p.add_argument("--steps", type=int, default=3000, help="steps with random actions (reference: a fifth)")
    p.add_argument("--seed", type=int, default=BENCH_ENV_SEED, help=f"env seed (default {BENCH_ENV_SEED})")
    p.add_argument("--num-envs", dest="num_envs", type=int, default=64, help="arms of the vector env (default 64)")
    p.add_argument("--nthread", type=int, default=0, help="threads of the batched rollout (default 0: the caller's)")
    p.add_argument("--blocks", type=int, default=5, help="alternating blocks of vector env and bare physics (5)")
    p.add_argument(
        "--policy-sizes",
        dest="policy_sizes",
        type=int,
        nargs="*",
        default=[8, 64],
        help="arms of the batched reference policy rows (8 64; none: no rows)",
    )
    p.add_argument(
        "--policy-workers",
        dest="policy_workers",
        type=int,
        nargs="+",
        default=[0, 2],
        help="worker processes of those rows (0 2)",
    )
    p.add_argument("--policy-periods", dest="policy_periods", type=int, default=20, help="periods of those rows (20)")

    p = _add(benches, "beta", "one neural regressor for every beta: eF against the global optimum by beta", _cmd_beta)
    p.add_argument("--inputs", type=int, default=200, help="fresh inputs, the same at every beta (default 200)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"seed of the inputs (default {BETA_TEST_SEED}: held out); --replan: first episode seed "
        f"(default {REPLAN_TEST_SEED}: held out)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="checkpoint (default: checkpoints/neural_beta.safetensors; --replan: neural_replan_beta.safetensors)",
    )
    p.add_argument(
        "--replan",
        action="store_true",
        help="the re-planning network for every beta on the reference policy's requests in held-out HFM-v0 "
        "episodes, compared with neural_replan.safetensors at beta 0.5",
    )
    p.add_argument(
        "--episodes", type=int, default=20, help="--replan: held-out episodes whose requests are scored (default 20)"
    )
    p.add_argument(
        "--no-compare",
        dest="no_compare",
        action="store_true",
        help="leave out the rows at beta 0.5, t_max 2 s with neural_100x25 and CM-k-NN (--replan: with neural_replan)",
    )
    p.add_argument(
        "--output",
        choices=("conservative", "plain", "both"),
        default="conservative",
        help="the predictions scored: the checkpoint's conservative output (default), the network's plain "
        "predictions (conservative output off), or both on the same requests",
    )
    p.add_argument(
        "--peer",
        action="append",
        default=[],
        metavar="FILE",
        help="another checkpoint of the same kind, scored on the same requests (repeatable)",
    )

    p = _add(
        benches,
        "soak",
        "long runs in one process: feasibility, latency, memory, history independence",
        _cmd_soak,
    )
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
    _qpsol(p)
