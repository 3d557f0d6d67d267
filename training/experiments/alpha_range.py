"""Where the NLP's scaling holds over alpha: the measurement behind :data:`planners.problem.ALPHA_RANGE`.

``python -m training.experiments.alpha_range [--out FILE]`` solves the same rest-to-rest
requests (q0 from SE, qc from SC, sampler seed :data:`training.seeds.NLP_SEED`) with the global
solve at several alpha (1/s) and betas, and counts the verified optima. At beta = 1 the cost is
alpha tf, so the optimum does not depend on alpha: the largest difference of tf from the one
at alpha = 10 shows where the solver stops at a non-optimal point (the time term's gradient
below its tolerance) although it still answers feasibly.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import time
from typing import Any

import numpy as np

from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.problem import ALPHA, Problem
from training.seeds import NLP_SEED

#: the alphas (1/s) of the scan and its betas
ALPHAS = (1e-6, 1e-4, 1e-3, 1e-2, 1.0, 10.0, 1e2, 1e3, 2e3, 5e3, 1e4, 1e5, 1e6)
BETAS = (0.5, 0.9, 1.0)


def scan(n0: int = 8, nc: int = 6, seed: int = NLP_SEED) -> list[dict[str, float]]:
    """One row per (beta, alpha): feasible count, tf difference from alpha = 10 (s) and solve time (ms)."""
    from planners.optimal import OptimalPlanner

    from planners import problem

    planner = OptimalPlanner()
    q0 = sample_initial_configurations(n0, seed)
    qc = sample_objective_configurations(nc, seed + 1)
    base = [Problem.make(a, b) for a in q0 for b in qc]
    # the scan probes the solver outside ALPHA_RANGE, which Problem.make (and every copy the planner
    # makes of a request) refuses: lift the check for the scan only
    kept, problem.ALPHA_RANGE = problem.ALPHA_RANGE, (0.0, math.inf)
    try:
        return _scan(planner, base)
    finally:
        problem.ALPHA_RANGE = kept


def _scan(planner: Any, base: list[Problem]) -> list[dict[str, float]]:
    rows = []
    for beta in BETAS:
        ref = None
        for alpha in sorted(ALPHAS, key=lambda a: a != ALPHA):  # alpha = 10 first: the reference tf
            t0 = time.perf_counter()
            res = [planner.solve(pb.replace(beta=float(beta), alpha=float(alpha))) for pb in base]
            ms = 1e3 * (time.perf_counter() - t0) / len(base)
            tf = np.array([r.tf if r.feasible else np.nan for r in res])
            ref = tf if ref is None else ref
            both = np.isfinite(tf) & np.isfinite(ref)
            dtf = float(np.max(np.abs(tf[both] - ref[both]))) if both.any() else float("nan")
            feasible = int(np.isfinite(tf).sum())
            rows.append({"beta": beta, "alpha": alpha, "feasible": feasible, "n": len(base), "dtf": dtf, "ms": ms})
    return sorted(rows, key=lambda r: (r["beta"], r["alpha"]))


def report(rows: list[dict[str, float]]) -> str:
    """The scan as a markdown table."""
    lines = [
        "| beta | alpha (1/s) | verified optima | beta = 1: max abs(tf - tf(alpha 10)) (s) | ms / solve |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        dtf = f"{r['dtf']:.1e}" if r["beta"] == 1.0 else "-"
        lines.append(f"| {r['beta']:g} | {r['alpha']:g} | {r['feasible']}/{r['n']} | {dtf} | {r['ms']:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the scan and print it (``--out FILE``: write it there too, markdown); returns 0."""
    from planners.problem import ALPHA_RANGE
    from training.cli.options import report_header

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the table to this markdown file too")
    args = ap.parse_args(argv)
    head = report_header() + " The counts near the edges may move by one on another CPU; the times are this machine's."
    foot = (
        f"planners.problem.ALPHA_RANGE = [{ALPHA_RANGE[0]:g}, {ALPHA_RANGE[1]:g}] 1/s: inside the alphas at which "
        "every request has its verified optimum (and at beta = 1 the same tf as at alpha = 10)"
    )
    text = head + "\n\n" + report(scan()) + "\n\n" + foot
    print(text)
    if args.out:
        pathlib.Path(args.out).write_text(
            "# alpha range of the global solve\n\n`python -m training.experiments.alpha_range --out "
            f"{args.out}`\n\n{text}\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
