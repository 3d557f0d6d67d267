"""The paper's Table 5: motion time and power against beta, paper vs ours.

Also answers, with numbers, why the paper's tf = 1.33 s at beta = 0.8 and 1.0
is out of reach of a verified trajectory under its own limits: the minimum
motion time is computed under the full constraint set and under relaxed ones.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hfm_env.dynamics import dynamics
from hfm_env.kinematics import jacobian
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
#: what ``hfm calibrate`` fitted to Table 5 (planners/calibrate.py): a_s to the minimum time
#: 1.33 s (beta 0.8, 1.0), the armature to P(1.56) / P(2) and P(1.33) / P(2) at those tf, the
#: mass scale to P(2 s) = 23.41 (beta 0-0.4). Per beta: (tf fitted, P fitted). Held out: the
#: tf the objective picks at beta = 0.6, and P at beta = 1 (the paper's 35.30 lies off its own
#: P(tf) curve, see the README).
FITTED = {
    0.0: (False, True),
    0.2: (False, True),
    0.4: (False, True),
    0.6: (False, True),
    0.8: (True, True),
    1.0: (True, False),
}
#: the case of the paper's Fig. 10 (rad); the paper shows its curves and states that every
#: limit holds and that "a phase with approximate uniform velocity takes up a large proportion"
FIG10_Q0 = (-0.53, -0.13, -1.71)
FIG10_QC = (-0.23, -0.40, -1.12)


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
    return [
        Row(beta, tf_p, p_p, pl.solve(Problem.make(Q0, QC, beta=beta, params=pl.params), starts=starts))
        for beta, (tf_p, p_p) in PAPER.items()
    ]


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
    print(
        "In-sample: a_s, the armature and the mass scale were fitted to this table (hfm calibrate); "
        "'fit' marks the cells the fit used, 'held out' the others."
    )
    head = (
        f"{'beta':>5} | {'tf paper':>8} {'tf ours':>8} {'tf is':>8} | {'P paper':>8} {'P ours':>8} {'dP':>7} "
        f"{'P is':>8} | {'F ours':>8} | active"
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
        tf_is, p_is = ("fit" if f else "held out" for f in FITTED[r.beta])
        print(
            f"{r.beta:5.1f} | {r.tf_paper:8.2f} {res.tf:8.4f} {tf_is:>8} | {r.p_paper:8.2f} {res.power:8.3f} "
            f"{dp:+6.1f}% {p_is:>8} | {res.cost:8.3f} | {', '.join(active_constraints(res, cfg.a_s)) or '-'}"
        )
    print()
    print_fig10(pl)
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


def fig10_case(planner: OptimalPlanner | None = None) -> dict[str, float]:
    """The paper's Fig. 10 case (beta = 0.5, t_max = 2 s), a case the calibration never saw.

    Returns
    -------
    dict
        ``feasible`` (0 or 1), ``tf`` (s), ``P``, the largest share of each limit used
        (``qd``, ``qdd``, ``tau``, ``v_ee``: peak / limit, on a 2,001-point grid), and
        ``cruise``: the share of tf during which the fastest joint moves at >= 90 % of its
        peak speed (the paper: a uniform-velocity phase "takes up a large proportion").
    """
    pl = planner or default_planner()
    res = pl.solve(Problem.make(FIG10_Q0, FIG10_QC, beta=0.5, params=pl.params))
    if not res.feasible:
        return {"feasible": 0.0}
    prm = pl.params
    t = np.linspace(0.0, res.tf, 2001)
    q, qd, qdd = res.trajectory.state(t)
    dyn = dynamics(prm)
    tau = np.array([np.ravel(dyn.inverse_dynamics(q[i], qd[i], qdd[i])) for i in range(0, len(t), 10)])
    v = np.array([np.linalg.norm(jacobian(q[i]) @ qd[i]) for i in range(0, len(t), 10)])
    j = int(np.argmax(np.abs(qd).max(axis=0)))
    peak = np.abs(qd[:, j]).max()
    return {
        "feasible": 1.0,
        "tf": float(res.tf),
        "P": float(res.power),
        "qd": float((np.abs(qd) / prm.qd_max).max()),
        "qdd": float((np.abs(qdd) / prm.qdd_max).max()),
        "tau": float((np.abs(tau) / prm.tau_max).max()),
        "v_ee": float(v.max() / prm.v_max_ee),
        "cruise": float(np.mean(np.abs(qd[:, j]) >= 0.9 * peak)),
        "joint": float(j + 1),
    }


def print_fig10(planner: OptimalPlanner | None = None) -> None:
    """Print the held-out Fig. 10 check."""
    r = fig10_case(planner)
    print(f"Held out, the paper's Fig. 10 case: q0 = {list(FIG10_Q0)}, qc = {list(FIG10_QC)} rad, beta 0.5, t_max 2 s")
    if not r["feasible"]:
        print("  no verified trajectory (the paper shows one)")
        return
    print(
        f"  tf {r['tf']:.4f} s, P {r['P']:.3f}; peak / limit: qd {r['qd']:.2f}, qdd {r['qdd']:.2f}, "
        f"tau {r['tau']:.2f}, tip speed {r['v_ee']:.2f} (every limit holds, as in the paper); joint "
        f"{r['joint']:.0f} moves at >= 90 % of its peak speed for {100 * r['cruise']:.0f} % of tf "
        "(the paper: a near-uniform-velocity phase takes up a large proportion)"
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
