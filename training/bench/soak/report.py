"""The soak's printed tables: per block of the long run, the fresh-process re-runs and the history failures."""

from __future__ import annotations

import collections
from collections.abc import Callable
from typing import Any

from training.bench.soak.history import COST_TOL, PARAMS_TOL
from training.bench.soak.measure import machine_line
from training.requests import MOVING_SHARE, ON_LIMIT_SHARE

#: failures printed per target
SHOW_FAILURES = 10


def _print_head(title: str, r: dict[str, Any], columns: str) -> None:
    """The title, the machine line, the Ctrl-C note and the head of the block table (``columns``)."""
    print(title)
    print(machine_line(r["machine"]))
    if r["interrupted"]:
        print("interrupted (Ctrl-C): what was finished (the last block may be cut short; fresh runs stop too)")
    print(columns + "\n|" + "---|" * (columns.count("|") - 1))


def _print_fresh(r: dict[str, Any], intro: str, columns: str, rows: list[str], line: Callable[[dict], str]) -> None:
    """The fresh table (``intro``, its head ``columns`` and ``rows``), the history line and the first failures
    (each printed as ``line(failure)``)."""
    print(intro)
    print(columns + "\n|" + "---|" * (columns.count("|") - 1))
    print(*rows, sep="\n")
    unit = "requests" if r["target"] != "policy" else "episodes"
    print(f"history independence: {r['history_failures']} failures in {r['history_compared']} compared {unit}")
    for f in r["failures"][:SHOW_FAILURES]:
        print(line(f))
    if len(r["failures"]) > SHOW_FAILURES:
        print(f"  ... and {len(r['failures']) - SHOW_FAILURES} more")


def print_requests(r: dict[str, Any]) -> None:
    """Print the tables of a planner or online soak (:func:`training.bench.soak.planner_soak.soak_planner`)."""
    online = r["target"] == "online"
    what = (
        "one OnlinePlanner (CM-k-NN, k = 6, on checkpoints/db_100x25.npz, built for beta 0.5 and t_max 2 s; "
        "feasibility refinement, global fallback; each request's own beta and t_max bound the refinement, "
        "the verification and the fallback, the prediction ignores them): latency = wall time of plan"
        if online
        else "one OptimalPlanner (global multi-start solve, verified): latency = wall time of planner.solve"
    )
    title = (
        f"\nhfm bench soak, target {r['target']}: {r['requests_done']} of {r['requests']} requests of "
        f"soak_requests(seed {r['seed']}) (q0, qc uniform in the joint box, {ON_LIMIT_SHARE:.0%} with a q0 joint on "
        f"its limit; beta ~ U[0, 1], t_max ~ U[0.3, 3] s; {MOVING_SHARE:.0%} start in motion), solved in order in "
        "one process by "
        f"{what}; blocks of {r['block']} requests; QP solver {r['qpsol']}; RSS = VmRSS at block end"
    )
    columns = "| block | requests | feasible | median ms | p99 ms | RSS MiB |" + (
        " global fallbacks |" if online else ""
    )
    _print_head(title, r, columns)
    for b in r["blocks"]:
        i0 = b["first"]
        line = (
            f"| {b['block'] + 1} ({i0 + 1}-{i0 + b['requests']}) | {b['requests']} | {b['feasible']} | "
            f"{b['median_ms']:.2f} | {b['p99_ms']:.2f} | {b['rss_mib']:.1f} |"
        )
        if online:
            line += f" {b['paths'].get('fallback', 0) + b['paths'].get('none', 0)} |"
        print(line)
    n = r["requests_done"]
    print(
        f"total: {r['feasible']} of {n} feasible, median {r['median_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, "
        f"{r['seconds']:.1f} s; RSS {r['rss_start_mib']:.1f} MiB before, {r['rss_built_mib']:.1f} MiB with the "
        f"planner built; memory growth (last block end - first block end) {r['memory_growth_mib']:+.1f} MiB"
    )
    reasons: collections.Counter[str] = collections.Counter()
    for b in r["blocks"]:
        reasons.update(b["reasons"])
    for reason, count in reasons.most_common(3):
        print(f"  {count} infeasible: {reason}")
    if not r["fresh"]:
        return
    rows = [
        f"| {f['block'] + 1} ({f['first'] + 1}-{f['first'] + f['requests']}) | {f['requests']} | "
        f"{f['long_feasible']} | {f['fresh_feasible']} | {f['long_median_ms']:.2f} | "
        f"{f['fresh_median_ms']:.2f} | {f['compared']} | {f['history_failures']} | {f['max_param_diff']:.3g} |"
        for f in r["fresh"]
    ]

    def line(f: dict[str, Any]) -> str:
        long = f["long_status"] + (f" ({f['long_reason']})" if f["long_reason"] else "")
        fresh = f["fresh_status"] + (f" ({f['fresh_reason']})" if f["fresh_reason"] else "")
        diff = f", max |C diff| {f['max_C_diff']:.3g}" if f["C"] == "both" else ""
        return f"  request {f['request'] + 1}: long run {long}; fresh {fresh}; C in {f['C']}{diff}"

    _print_fresh(
        r,
        f"\nfresh process: the same blocks re-solved by a new {'online planner' if online else 'planner'} "
        f"in a new Python process (QP solver {r['qpsol']}); history failure = status differs, or C differs by "
        f"more than {PARAMS_TOL:g} (relative above 1; both None counts as equal)",
        "| block | requests | long-run feasible | fresh feasible | long-run median ms | fresh median ms | "
        "compared | history failures | max abs C diff (where both have C) |",
        rows,
        line,
    )


def print_policy(r: dict[str, Any]) -> None:
    """Print the tables of a policy soak (:func:`training.bench.soak.policy_soak.soak_policy`)."""
    from planners.reference import ONLINE_MAX_ITER

    kinds = list(r["violations"])
    title = (
        f"\nhfm bench soak, target policy: {r['episodes_done']} of {r['episodes']} HFM-v0 episodes (difficulty 1, "
        f"env seeds {r['first_env_seed']}..{r['first_env_seed'] + r['episodes'] - 1}) in one process, one env and "
        f"one ReferencePolicy (CM-k-NN on checkpoints/db_100x25.npz, full refinement, max_iter {ONLINE_MAX_ITER}); "
        f"blocks of {r['block']} episodes; QP solver {r['qpsol']}; latency = wall time of policy.predict (one "
        f"planning call per 0.02 s period); violations = simulation steps per episode; RSS = VmRSS at block end"
    )
    columns = "| block (env seeds) | episodes | success | " + " | ".join(f"{k} viol." for k in kinds)
    _print_head(title, r, columns + " | median ms | p99 ms | RSS MiB |")
    for b in r["blocks"]:
        viol = " | ".join(f"{b['violations'][k]:.2f}" for k in kinds)
        print(
            f"| {b['block'] + 1} ({b['seeds'][0]}-{b['seeds'][1]}) | {b['episodes']} | "
            f"{100 * b['success_rate']:.1f} % | {viol} | {b['median_ms']:.2f} | {b['p99_ms']:.2f} | "
            f"{b['rss_mib']:.1f} |"
        )
    n = r["episodes_done"]
    viol = ", ".join(f"{k} {v:.2f}" for k, v in r["violations"].items())
    print(
        f"total: {r['success']} of {n} successful, violation steps per episode {viol}; planning median "
        f"{r['median_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, {r['seconds']:.1f} s; RSS {r['rss_start_mib']:.1f} MiB "
        f"before, {r['rss_built_mib']:.1f} MiB with env and policy built; memory growth (last block end - first "
        f"block end) {r['memory_growth_mib']:+.1f} MiB"
    )
    if not r["fresh"]:
        return
    s0 = r["first_env_seed"]
    rows = [
        f"| {f['block'] + 1} ({s0 + f['first']}-{s0 + f['first'] + f['episodes'] - 1}) | {f['episodes']} | "
        f"{f['long_success']} | {f['fresh_success']} | {f['long_median_ms']:.2f} | {f['fresh_median_ms']:.2f} | "
        f"{f['compared']} | {f['history_failures']} |"
        for f in r["fresh"]
    ]
    _print_fresh(
        r,
        f"\nfresh process: the same episodes re-run by a new env and policy in a new Python process (QP solver "
        f"{r['qpsol']}); history failure = success, violation counts, steps or cost (to {COST_TOL:g}) differ",
        "| block | episodes | long-run success | fresh success | long-run median ms | fresh median ms | "
        "compared | history failures |",
        rows,
        lambda f: (
            f"  env seed {f['seed']}: success {f['long_success']} / {f['fresh_success']}, steps "
            f"{f['long_steps']} / {f['fresh_steps']}, cost {f['long_cost']:.6g} / {f['fresh_cost']:.6g} "
            "(long run / fresh)"
        ),
    )
