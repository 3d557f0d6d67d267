"""The paper's Table 5: motion time and power against beta, paper vs ours.

Also answers, with numbers, why the paper's tf = 1.33 s at beta = 0.8 and 1.0
is out of reach of a verified trajectory under its own limits: the minimum
motion time is computed under the full constraint set and under relaxed ones.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from planners.optimal import OptimalPlanner, PlanResult, default_planner
from planners.problem import Problem
from planners.verify import limit_scales

#: the case of Table 5 (rad)
Q0 = (-0.3, -0.2, -1.7)
QC = (1.3, 0.5, -0.9)
#: the paper's Table 5, quoted: beta -> (tf in s, P)
PAPER = {
    0.0: (2.0, 23.41),
    0.2: (2.0, 23.41),
    0.4: (2.0, 23.41),
    0.6: (1.56, 27.82),
    0.8: (1.33, 32.80),
    1.0: (1.33, 35.30),
}
#: a constraint is reported active when within this fraction of its limit
ACTIVE = 0.015


@dataclass
class Row:
    """One line of the comparison."""

    beta: float
    tf_paper: float
    p_paper: float
    result: PlanResult


def active_constraints(res: PlanResult, a_s: float) -> list[str]:
    """Constraints within 1.5 % of their limit at the result (q: within 0.05 rad)."""
    scale = limit_scales(res.problem.params, res.problem.t_max, a_s, q_scale=0.05 / ACTIVE)
    return [key for key, v in res.violations.items() if v > -ACTIVE * scale[key]]


def table5(planner: OptimalPlanner | None = None, starts: int | None = None) -> list[Row]:
    """Solve the Table 5 case for each beta of the paper.

    Parameters
    ----------
    planner : OptimalPlanner, optional
        Default: the shared planner of the shipped model.
    starts : int, optional
        Multi-start size.

    Returns
    -------
    list of Row
    """
    pl = planner or default_planner()
    rows = []
    for beta, (tf_p, p_p) in PAPER.items():
        res = pl.solve(Problem.make(Q0, QC, beta=beta, params=pl.params), starts=starts)
        rows.append(Row(beta, tf_p, p_p, res))
    return rows


def min_time(planner: OptimalPlanner, t_max: float = 2.0) -> PlanResult:
    """Minimum-time (beta = 1) verified solution of the Table 5 case."""
    return planner.solve(Problem.make(Q0, QC, beta=1.0, t_max=t_max, params=planner.params))


def relaxed_min_times(base: OptimalPlanner | None = None) -> list[tuple[str, PlanResult, float]]:
    """Minimum motion time of the Table 5 case under the full and under relaxed limit sets.

    Returns
    -------
    list of (name, result, a_s)
    """
    pl = base or default_planner()
    prm, cfg = pl.params, pl.config
    big = 1e3
    variants = [
        ("all limits (ours)", prm, cfg),
        ("a_s = 0.5 rad/s^2", prm, cfg.replace(a_s=0.5)),
        ("a_s = 1 rad/s^2", prm, cfg.replace(a_s=1.0)),
        ("a_s = 3 rad/s^2", prm, cfg.replace(a_s=3.0)),
        ("a_s relaxed to qdd_max", prm, cfg.replace(a_s=float(prm.qdd_max.max()))),
        ("tip speed Vs relaxed", dataclasses.replace(prm, v_max_ee=big), cfg),
        ("a_s and Vs relaxed", dataclasses.replace(prm, v_max_ee=big), cfg.replace(a_s=float(prm.qdd_max.max()))),
        ("joint speed limit x 1.2", dataclasses.replace(prm, qd_max=prm.qd_max * 1.2), cfg),
        ("joint speed limit removed", dataclasses.replace(prm, qd_max=prm.qd_max * big), cfg),
    ]
    out = []
    for name, p, c in variants:
        planner = pl if (p is prm and c is cfg) else OptimalPlanner(p, c)
        out.append((name, min_time(planner), c.a_s))
    return out


def print_table5(planner: OptimalPlanner | None = None, starts: int | None = None) -> None:
    """Print the Table 5 comparison and the minimum-time analysis."""
    pl = planner or default_planner()
    cfg = pl.config
    print(
        f"Table 5: q0 = {list(Q0)}, qc = {list(QC)} rad, alpha = 10, t_max = 2 s, "
        f"a_s = {cfg.a_s:g} rad/s^2, Vs = {pl.params.v_max_ee:.3f} m/s"
    )
    head = (
        f"{'beta':>5} | {'tf paper':>8} {'tf ours':>8} | {'P paper':>8} {'P ours':>8} {'dP':>7} | "
        f"{'F ours':>8} | active"
    )
    print(head)
    print("-" * len(head))
    for r in table5(pl, starts):
        res = r.result
        if not res.feasible:
            blank = f"{'-':>8}"
            print(f"{r.beta:5.1f} | {r.tf_paper:8.2f} {blank} | {r.p_paper:8.2f} {blank} {'-':>7} | {res.reason}")
            continue
        dp = 100.0 * (res.power - r.p_paper) / r.p_paper
        print(
            f"{r.beta:5.1f} | {r.tf_paper:8.2f} {res.tf:8.4f} | {r.p_paper:8.2f} {res.power:8.3f} {dp:+6.1f}% | "
            f"{res.cost:8.3f} | {', '.join(active_constraints(res, cfg.a_s)) or '-'}"
        )
    print()
    print("Minimum motion time (beta = 1) of the same case, verified in continuous time:")
    print(f"{'limit set':<28} | {'min tf (s)':>10} | active at the optimum")
    for name, res, a_s in relaxed_min_times(pl):
        tf = f"{res.tf:10.4f}" if res.feasible else f"{'infeasible':>10}"
        act = ", ".join(active_constraints(res, a_s))
        print(f"{name:<28} | {tf} | {act if res.feasible else res.reason}")
    at = pl.solve(Problem.make(Q0, QC, beta=1.0, t_max=1.33, params=pl.params))
    verdict = "feasible" if at.feasible else f"infeasible ({at.reason})"
    print(f"Requesting t_max = 1.33 s (the paper's beta = 1 time) under all limits: {verdict}")
    peak = None if at.feasible else _peak_speed_needed(pl, 1.33)
    if peak is not None:
        print(
            f"The slowest-peaked quintic reaching qc in 1.33 s (all other limits kept) needs "
            f"|qd| up to {np.degrees(peak):.1f} deg/s > {np.degrees(pl.params.qd_max.max()):.0f} deg/s."
        )


def _peak_speed_needed(pl: OptimalPlanner, tf: float, iters: int = 14) -> float | None:
    """Smallest joint speed limit (rad/s) for which the case is feasible within ``tf`` (bisection)."""
    prm = pl.params
    lo, hi = 1.0, 3.0
    pb = Problem.make(Q0, QC, beta=1.0, t_max=tf, params=prm)

    def feasible(scale: float) -> bool:
        p = dataclasses.replace(prm, qd_max=prm.qd_max * scale)
        planner = OptimalPlanner(p, pl.config)
        return planner.solve(pb.replace(params=p)).feasible

    if not feasible(hi):
        return None
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return float(hi * prm.qd_max.max())
