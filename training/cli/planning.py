"""``hfm solve``, ``plan``, ``build-db``, ``build-replan-db``, ``build-beta-db``, ``table5``, ``calibrate``, ``curves``.

Planning requests on the command line (one from the options, or a JSON Lines batch),
the databases of optima, and the paper's experiments.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

from hfm_env import strict_json
from hfm_env.trajectory import FAMILIES, PAPER_FAMILY
from planners import problem as pdefs
from training.cli.options import add_report, pick
from training.config import command


def planner_info() -> dict[str, Any]:
    """The planner's fields of ``hfm info --json``: ``a_s`` (rad/s^2), ``Ts``, ``t_max`` (s), ``alpha``, ``beta``."""
    cfg = pdefs.PlannerConfig()
    return {"a_s": cfg.a_s, "Ts": cfg.t_s, "t_max": pdefs.T_MAX, "alpha": pdefs.ALPHA, "beta": pdefs.BETA}


def _vec(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}") from exc
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    return vals


def _request(fields: dict[str, Any]) -> pdefs.Problem:
    unknown = set(fields) - {"q0", "qc", "qd0", "beta", "t_max", "alpha"}
    if unknown:
        raise ValueError(f"unknown request keys {sorted(unknown)}; allowed: q0, qc, qd0, beta, t_max, alpha")
    for key in ("q0", "qc"):
        if key not in fields:
            raise ValueError(f"request needs {key!r} (3 joint angles, rad)")
    return pdefs.Problem.make(
        fields["q0"],
        fields["qc"],
        qd0=fields.get("qd0"),
        beta=fields.get("beta", pdefs.BETA),
        alpha=fields.get("alpha", pdefs.ALPHA),
        t_max=fields.get("t_max", pdefs.T_MAX),
    )


def _invalid(reason: str, fields: dict[str, Any] | None = None) -> dict[str, Any]:
    out = {k: (fields or {}).get(k) for k in ("q0", "qd0", "qc", "beta", "alpha", "t_max")}
    out.update({"feasible": False, "status": f"invalid: {reason}"})
    return out


def _summary(res: Any) -> str:
    from planners.optimal import violation_summary

    lines = [f"status     {res.status.value}{': ' + res.reason if res.reason else ''}"]
    if res.trajectory is not None:
        lines += [
            f"tf         {res.tf:.4f} s",
            f"P          {res.power:.4f}",
            f"F          {res.cost:.4f}  (alpha {res.problem.alpha:g}, beta {res.problem.beta:g})",
            "C          " + ", ".join(f"{v:.6g}" for v in res.params),
            f"violations {violation_summary(res.violations)}  (<= 0: satisfied)",
        ]
    lines.append(f"method     {res.method}, {res.iterations} SQP iterations, {res.timing_ms.get('total', 0):.2f} ms")
    return "\n".join(lines)


def _run_requests(args: argparse.Namespace, run: Any, stages: bool = False) -> int:
    """Shared body of ``hfm solve`` and ``hfm plan``: one request from the options, or a batch file."""
    if args.batch:
        return _batch(args.batch, run)
    fields = {"q0": args.q0, "qc": args.qc, "qd0": args.qd0, "beta": args.beta, "t_max": args.t_max}
    try:
        if args.q0 is None or args.qc is None:
            raise ValueError("--q0 and --qc are required (or --batch FILE)")
        pb = _request({k: v for k, v in fields.items() if v is not None})
    except ValueError as exc:
        if args.json:
            print(strict_json.dumps(_invalid(str(exc), fields)))
            return 2
        raise
    res = run(pb)
    if args.json:
        print(strict_json.dumps(res.to_json()))
    else:
        print(_summary(res))
        if stages:
            t = res.timing_ms
            print(f"timing     predict {t['predict']:.3f} ms, refine {t['refine']:.3f} ms, total {t['total']:.3f} ms")
    if not res.feasible:
        if not args.json:
            print(f"hfm {args.command}: infeasible: {res.reason}", file=sys.stderr)
        return 1
    return 0


def _cmd_solve(args: argparse.Namespace) -> int:
    if args.starts is not None:
        pdefs.check_starts(args.starts, "--starts")
    planner = _planner(args.family)
    return _run_requests(args, lambda pb: planner.solve(pb, starts=args.starts))


def _planner(family: str) -> Any:
    """The shared default planner for the quintic, a planner of ``family`` otherwise."""
    from planners.optimal import OptimalPlanner, default_planner

    return default_planner() if family == PAPER_FAMILY else OptimalPlanner(config=pdefs.PlannerConfig(family=family))


#: the longest reason a batch answer quotes (characters): a huge line must not give a huge answer
REASON_CHARS = 400
#: the longest flat list of numbers a batch answer echoes for a request field
ECHO_ITEMS = 16


def _echo(value: Any) -> Any:
    """A request field as an answer may echo it: a number or a short flat list of numbers, else None.

    The echo must stay small and shallow whatever the line held (a 500-deep list would
    overflow the JSON writer's recursion, a million numbers would make a huge answer).
    """

    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool)

    if number(value):
        if isinstance(value, float) or abs(value) < 2**53:
            return value
        return float(value) if abs(value) < 2**1023 else None  # float() of a larger int overflows
    if isinstance(value, list) and len(value) <= ECHO_ITEMS and all(number(v) for v in value):
        return [_echo(v) for v in value]
    return None


def _short_reason(text: str) -> str:
    return text if len(text) <= REASON_CHARS else text[: REASON_CHARS - 3] + "..."


def _open_batch(source: str) -> Any:
    """The text stream of ``--batch SOURCE``: a file, or standard input for ``-``.

    JSON Lines: UTF-8, split at ``\\n`` only (``newline="\\n"``: a JSON string may hold U+2028,
    U+0085, ... and a ``\\r`` before the newline is stripped with the line's blanks); undecodable
    bytes make that line invalid, not the whole batch.

    Raises
    ------
    ValueError
        The source is missing, a directory or unreadable (the CLI: exit 2).
    """
    import io
    import pathlib

    if source == "-":
        buf = getattr(sys.stdin, "buffer", None)
        if buf is None:  # a text stream without bytes underneath (tests, embedding): read it as it is
            return sys.stdin
        return io.TextIOWrapper(buf, encoding="utf-8", errors="replace", newline="\n")
    path = pathlib.Path(source)
    if path.is_dir():
        raise ValueError(
            f"--batch {source!r} is a directory; give a JSON Lines file (one request per line) or - for stdin"
        )
    try:
        return open(path, encoding="utf-8", errors="replace", newline="\n")
    except FileNotFoundError:
        raise ValueError(f"--batch file {source!r} does not exist") from None
    except OSError as exc:
        raise ValueError(f"--batch file {source!r} cannot be read ({exc.strerror or exc})") from None


def _answer(n: int, line: str, run: Any) -> dict[str, Any]:
    """The answer to line ``n`` of a batch: the result, or an invalid (or error) answer; never raises."""
    try:
        return _answer_line(n, line, run)
    except Exception as exc:  # a defect of the batch code itself: answered all the same
        return {**_invalid(""), "status": _short_reason(f"error: line {n}: {type(exc).__name__}: {exc}")}


def _answer_line(n: int, line: str, run: Any) -> dict[str, Any]:
    text = line.rstrip("\n")
    if not text.strip():
        return _invalid(f"line {n}: empty line; each line must be one JSON request object")
    try:
        fields = json.loads(text)
    except RecursionError:
        return _invalid(f"line {n}: JSON nested too deeply")
    except ValueError as exc:  # JSONDecodeError, and ints of more than 4300 digits
        return _invalid(_short_reason(f"line {n}: not JSON ({exc})"))
    if not isinstance(fields, dict):
        return _invalid(f"line {n}: each line must be a JSON object; got a JSON {type(fields).__name__}")
    echo = {k: _echo(v) for k, v in fields.items()}
    try:
        pb = _request(fields)
    except (ValueError, TypeError, RecursionError) as exc:
        return _invalid(_short_reason(f"line {n}: {exc}"), echo)
    try:
        return run(pb).to_json()
    except ValueError as exc:
        return _invalid(_short_reason(f"line {n}: {exc}"), echo)
    except Exception as exc:  # a failure of the planner: answer it and go on with the batch
        return {**_invalid("", echo), "status": _short_reason(f"error: line {n}: {type(exc).__name__}: {exc}")}


def _batch(source: str, run: Any) -> int:
    """One JSON request per line of ``source`` (a file, or ``-``: standard input); one JSON answer per line.

    Every input line gets exactly one answer line, in order (a blank or malformed line an
    ``invalid: line N: ...`` answer, a planner failure an ``error: line N: ...`` one), flushed
    as it is made; the answers are strict JSON.

    Returns
    -------
    int
        0 once every line is answered.

    Raises
    ------
    ValueError
        ``source`` is missing, a directory or unreadable (nothing is answered; the CLI: exit 2).
    """
    fh = _open_batch(source)
    try:
        for n, line in enumerate(fh, 1):
            print(strict_json.dumps(_answer(n, line, run)), flush=True)
    finally:
        if source != "-":
            fh.close()
        elif fh is not sys.stdin:
            fh.detach()  # leave standard input open
    return 0


def _cmd_build_db(args: argparse.Namespace) -> int:
    from training.data.grid import build

    keys = ("seed", "workers", "beta", "t_max", "executor", "address", "family")
    db = build(args.out, args.n0, args.nc, **pick(args, *keys))
    ok = int(db.valid.sum())
    family = "" if db.family == PAPER_FAMILY else f" of the {db.family} family"
    print(
        f"wrote {args.out}: {db.shape[0]} x {db.shape[1]} entries{family}, {ok} verified optima, "
        f"median solve {np.median(db.solve_ms):.2f} ms"
    )
    return 0


def _online(args: argparse.Namespace) -> Any:
    from planners.online import OnlinePlanner

    if args.method == "neural":
        from planners.predictors.neural import DEFAULT_MODEL, NeuralPredictor

        nn = NeuralPredictor.load(args.model or DEFAULT_MODEL)
        return OnlinePlanner(nn, refine=args.refine, planner=_planner(args.family))
    return OnlinePlanner.from_database(
        args.db,
        method=args.method,
        refine=args.refine,
        planner=_planner(args.family),
        **pick(args, "k", "k0", "kc", "lam"),
    )


def _cmd_plan(args: argparse.Namespace) -> int:

    if args.method != "nlp":
        return _run_requests(args, _online(args).plan, stages=True)
    planner = _planner(args.family)

    def run(pb: pdefs.Problem) -> Any:
        t0 = time.perf_counter()
        res = planner.solve(pb)
        total = 1e3 * (time.perf_counter() - t0)
        res.timing_ms = {"predict": 0.0, "refine": total, "total": total}
        res.path = "nlp"
        return res

    return _run_requests(args, run, stages=True)


def _cmd_table5(args: argparse.Namespace) -> int:
    from training.experiments.table5 import print_table5

    if args.starts is not None:
        pdefs.check_starts(args.starts, "--starts")
    print_table5(starts=args.starts)
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from training.experiments.calibrate import print_calibration

    print_calibration()
    return 0


def _cmd_curves(args: argparse.Namespace) -> int:
    from training.experiments.curves import plot_curves
    from planners.optimal import default_planner

    pb = _request({"q0": args.q0, "qc": args.qc, "beta": args.beta, "t_max": args.t_max})
    res = default_planner().solve(pb)
    if not res.feasible:
        raise ValueError(f"no feasible trajectory: {res.reason}")
    out = plot_curves({"NLP (global)": res}, args.out)
    print(f"wrote {out}: tf {res.tf:.4f} s, P {res.power:.4f}, F {res.cost:.4f}")
    return 0


def _family_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--family",
        choices=list(FAMILIES),
        default="quintic",
        help="trajectory family: the paper's quintic (default) or the quintic B-spline that contains it; "
        "the spline refines a quintic prediction as the same motion; a database (and its predictors) "
        "holds the optima of its family",
    )


def _request_options(p: argparse.ArgumentParser) -> None:
    """``solve``'s and ``plan``'s options of a request (or a batch file), and ``--json``."""
    p.add_argument("--q0", type=_vec, help="initial joint angles a,b,c (rad)")
    p.add_argument("--qc", type=_vec, help="objective joint angles a,b,c (rad)")
    p.add_argument("--qd0", type=_vec, help="initial joint speeds a,b,c (rad/s, default 0)")
    p.add_argument("--beta", type=float, help=f"time/power weight in [0, 1] (default {pdefs.BETA})")
    p.add_argument("--t-max", dest="t_max", type=float, help=f"bound on tf = tc - Ts (s, default {pdefs.T_MAX})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--batch",
        metavar="FILE",
        help="one JSON request per line (FILE, or - for standard input); exactly one JSON answer per line",
    )


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``solve``, ``plan``, ``build-db``, ``build-replan-db``, ``build-beta-db``, ``table5``, ``calibrate``,
    ``curves``."""
    p = sub.add_parser("solve", help="optimal verified trajectory for one request (or a batch file)")
    _request_options(p)
    p.add_argument(
        "--starts",
        type=int,
        default=None,
        help=f"multi-start size in [{pdefs.STARTS_RANGE[0]}, {pdefs.STARTS_RANGE[1]}] (default: the global "
        "setting; 1: single)",
    )
    _family_option(p)
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("build-db", help="database of optima: Np0 (SE) x Npc (SC) global solves, parallel, resumable")
    p.add_argument("--n0", type=int, default=100, help="initial configurations from SE (default 100)")
    p.add_argument("--nc", type=int, default=25, help="objective configurations from SC (default 25)")
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--seed", type=int, default=0, help="seed of the samplers (default 0)")
    p.add_argument("--beta", type=float, default=pdefs.BETA, help=f"beta of every entry (default {pdefs.BETA})")
    p.add_argument("--t-max", dest="t_max", type=float, default=pdefs.T_MAX, help="tf bound of every entry (s)")
    p.add_argument("--executor", choices=["process", "ray"], default="process", help="local processes or Ray")
    p.add_argument("--address", help="Ray cluster address (default: running or new local cluster)")
    _family_option(p)
    p.set_defaults(func=_cmd_build_db)

    command(
        sub,
        "build-replan-db",
        "database of the re-planning requests HFM-v0's reference policy makes (qd0 != 0, shrinking t_max)",
        "training.data.replan:ReplanDBConfig",
        "training.data.replan:run",
    )

    from training.data.beta_ranges import BETA_RANGE, T_MAX_RANGE

    command(
        sub,
        "build-beta-db",
        "database of optima over beta and t_max: one neural regressor for every beta (parallel, resumable)",
        "training.data.beta_db:BetaDBConfig",
        "training.data.beta_db:run",
        description=(
            f"N rest-to-rest requests, q0 from SE, qc from SC, beta uniform in [{BETA_RANGE[0]:g}, "
            f"{BETA_RANGE[1]:g}], t_max uniform in [{T_MAX_RANGE[0]:g}, {T_MAX_RANGE[1]:g}] s, each solved "
            "globally; train the network on it with hfm train-regressor"
        ),
    )

    p = sub.add_parser("plan", help="the online planner: predict from the database, refine, verify")
    p.add_argument("--method", choices=["knn", "k0kc", "lwr", "neural", "nlp"], default="knn")
    p.add_argument(
        "--model",
        help="--method neural: checkpoint (default: checkpoints/neural_100x25.safetensors, beta 0.5; "
        "checkpoints/neural_beta.safetensors: any --beta in [0, 1])",
    )
    p.add_argument("--k", type=int, default=6, help="CM-k-NN neighbours per class (default 6)")
    p.add_argument("--k0", type=int, help="k0-kc-NN initial neighbours")
    p.add_argument("--kc", type=int, help="k0-kc-NN objective neighbours")
    p.add_argument("--lam", type=float, default=0.5, help="CM-LWR bandwidth (default 0.5)")
    p.add_argument("--db", help="database file (default: checkpoints/db_100x25.npz)")
    p.add_argument("--refine", choices=["none", "feasibility", "full"], default="feasibility")
    _family_option(p)
    _request_options(p)
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser("table5", help="reproduce the paper's Table 5 (tf and P against beta)")
    p.add_argument(
        "--starts",
        type=int,
        default=None,
        help=f"multi-start size in [{pdefs.STARTS_RANGE[0]}, {pdefs.STARTS_RANGE[1]}]",
    )
    add_report(p, _cmd_table5)

    p = sub.add_parser("calibrate", help="re-run the fit of a_s, armature and mass scale to Table 5 (prints only)")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("curves", help="Fig. 10: joint speed, acceleration, torque and tip speed against time")
    p.add_argument("--q0", type=_vec, required=True, help="initial joint angles a,b,c (rad)")
    p.add_argument("--qc", type=_vec, required=True, help="objective joint angles a,b,c (rad)")
    p.add_argument("--beta", type=float, default=pdefs.BETA, help="time/power weight")
    p.add_argument("--t-max", dest="t_max", type=float, default=pdefs.T_MAX, help="bound on tf (s)")
    p.add_argument("--out", required=True, help="image file, e.g. curves.png")
    p.set_defaults(func=_cmd_curves)
