"""``hfm bench time``: how close to time-optimal is each method, verified in continuous time?

Every row runs on the same rest-to-rest requests (q0 from SE, qc from SC, seeded by
:data:`training.seeds.TIME_SEED`) and every motion goes through the same verifier
(:class:`planners.verify.Verifier`): a motion counts only when it passes every limit
(joint range, speed, acceleration, torque, ISO tip speed, |qdd(tf)| <= a_s). Rows:

* the lower bound: the per-joint bang-bang time under the speed and acceleration limits
  alone (:func:`planners.problem.min_time_bound`); nothing can beat it;
* our planner, the quintic and the quintic B-spline family (global solve at beta = 1; the
  spline's also from a single start besides the quintic optimum, and as a warm full refine
  of the quintic optimum);
* Ruckig, unscaled, and with its speed, acceleration and jerk limits scaled by one common
  factor until our verifier passes (:mod:`training.bench.peers`);
* TOPP-RA along the straight joint-space path and along the quintic optimum's path (on the
  first ``toppra_inputs`` requests: its verification takes 0.1-0.8 s a motion).

Columns: the motion time against the lower bound (median, p90, over the verified motions),
F at beta = 0.5 for the planner's families, planning time (median, p99 ms, failures
included) and the verified share.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.trajectory import SPLINE_SEGMENTS, PolynomialTrajectory
from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.optimal import OptimalPlanner, default_planner
from planners.problem import PlannerConfig, Problem
from training.bench import peers
from training.config import Checked, option
from training.seeds import TIME_SEED

#: the motion-time bound of the requests (s): long enough for every time-optimal motion
T_MAX = 3.0


def _row(name: str) -> dict[str, Any]:
    return {"name": name, "ratio": [], "ms": [], "verified": [], "F": []}


@dataclass(frozen=True)
class TimeConfig(Checked):
    """``hfm bench time``'s settings.

    Attributes
    ----------
    seed : int
        Seed of q0 (``seed``) and qc (``seed + 1``).
    """

    inputs: int = option(500, "rest-to-rest SE -> SC requests (default %(default)s)", lo=1)
    seed: int = option(TIME_SEED, "seed of the requests (default %(default)s)")
    toppra_inputs: int = option(100, "TOPP-RA on the first N (default %(default)s)")


def bench_time(config: TimeConfig) -> dict[str, Any]:
    """Measure and print the table of ``config`` (see the module docstring).

    Returns
    -------
    dict
        Row name -> lists ``ratio``, ``ms``, ``verified``, ``F`` per request; plus ``"spline_vs_quintic_F"``.
    """
    inputs, seed, toppra_inputs = config.inputs, config.seed, config.toppra_inputs
    quintic = default_planner()
    spline = OptimalPlanner(config=PlannerConfig(family="spline"))
    verifier = quintic.verifier
    q0s, qcs = sample_initial_configurations(inputs, seed), sample_objective_configurations(inputs, seed + 1)
    names = [
        "quintic, global (4 starts)",
        "spline, global (quintic optimum + 3 starts)",
        "spline, from the quintic optimum only (1 start)",
        "spline, warm full refine of the quintic optimum",
        peers.RUCKIG,
        peers.RUCKIG_SCALED,
        peers.TOPPRA_STRAIGHT,
        peers.TOPPRA_OPTIMUM,
    ]
    rows = {n: _row(n) for n in names}
    lbs: list[float] = []
    f_pairs: list[tuple[float, float]] = []

    def record(name: str, traj: PolynomialTrajectory | None, ms: float, pb: Problem, lb: float) -> None:
        peers.record(rows[name], verifier, traj, ms, pb, lb)

    for i, (q0, qc) in enumerate(tqdm(list(zip(q0s, qcs, strict=True)), desc="bench time", leave=False)):
        pb = Problem.make(q0, qc, beta=1.0, t_max=T_MAX)
        lb = peers.lower_bound(pb)
        lbs.append(lb)
        t0 = time.perf_counter()
        rq = quintic.solve(pb)
        record(names[0], rq.trajectory if rq.feasible else None, 1e3 * (time.perf_counter() - t0), pb, lb)
        for name, starts in ((names[1], None), (names[2], 1)):
            t0 = time.perf_counter()
            rs = spline.solve(pb, starts=starts)
            record(name, rs.trajectory if rs.feasible else None, 1e3 * (time.perf_counter() - t0), pb, lb)
        if rq.feasible:
            t0 = time.perf_counter()
            c = spline.family.adopt(rq.params, pb.q0, pb.qd0, pb.qc)  # the quintic optimum as a spline
            warm = spline.refine(pb, c, mode="full")
            record(names[3], warm.trajectory if warm.feasible else None, 1e3 * (time.perf_counter() - t0), pb, lb)
        optimum = rq.trajectory if rq.feasible else None
        for name, traj, ms in peers.run_peers(pb, quintic, optimum, toppra=i < toppra_inputs):
            record(name, traj, ms, pb, lb)
        # F at beta = 0.5 (the planner's families only: the peers have no power objective)
        half = pb.replace(beta=0.5)
        fq, fs = quintic.solve(half), spline.solve(half)
        rows[names[0]]["F"].append(fq.cost if fq.feasible else np.nan)
        rows[names[1]]["F"].append(fs.cost if fs.feasible else np.nan)
        f_pairs.append((fq.cost if fq.feasible else np.nan, fs.cost if fs.feasible else np.nan))
    _print(rows, names, config, np.array(lbs), np.array(f_pairs))
    return {**rows, "spline_vs_quintic_F": f_pairs}


def _stat(values: list[float], q: float) -> str:
    return f"{np.percentile(values, q):.3f}" if values else "-"


def _print(
    rows: dict[str, dict[str, Any]], names: list[str], config: TimeConfig, lbs: np.ndarray, f_pairs: np.ndarray
) -> None:
    n, seed, toppra_n = config.inputs, config.seed, config.toppra_inputs
    print(
        f"Requests: {n} rest-to-rest pairs, q0 from SE (seed {seed}), qc from SC (seed {seed + 1}), beta = 1 "
        f"(time-optimal), t_max {T_MAX:g} s; the TOPP-RA rows on the first {min(toppra_n, n)}. Every motion is "
        "checked by the same continuous-time verifier (joint range, speed, acceleration, torque, tip speed, "
        f"|qdd(tf)| <= a_s); ratios over the verified motions. Spline: {SPLINE_SEGMENTS} quintic pieces (C4). "
        f"Lower bound: per-joint bang-bang time under speed and acceleration alone (median {np.median(lbs):.3f} s)."
    )
    print()
    print("| method | tf / lower bound, median | p90 | verified | planning ms, median | p99 | F at beta 0.5, median |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        r = rows[name]
        if not r["ms"]:
            continue
        f = f"{np.nanmedian(r['F']):.3f}" if r["F"] else "-"
        ver = f"{100 * np.mean(r['verified']):.1f} % of {len(r['verified'])}"
        ms = np.array(r["ms"])
        print(
            f"| {name} | {_stat(r['ratio'], 50)} | {_stat(r['ratio'], 90)} | {ver} | "
            f"{np.median(ms):.2f} | {np.percentile(ms, 99):.2f} | {f} |"
        )
    ok = np.all(np.isfinite(f_pairs), axis=1)
    worse = int(np.sum(f_pairs[ok, 1] > f_pairs[ok, 0] * (1 + 1e-9)))
    print()
    print(
        f"F at beta = 0.5, spline against quintic on the {int(ok.sum())} requests both solve: spline worse on "
        f"{worse}; median relative improvement {100 * np.median(1 - f_pairs[ok, 1] / f_pairs[ok, 0]):.2f} %."
    )
