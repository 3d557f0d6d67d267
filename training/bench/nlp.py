"""``hfm bench nlp``: speed, reliability and optimality of the trajectory planner.

Over ``n`` seeded random feasible requests (q0 from SE, qc from SC, beta
uniform in [0, 1], t_max = 2 s) it measures, in one run on this machine:

* cold single-start and multi-start (global) solve time, success, optimality gap;
* how often the best of k deterministic starts misses the best of all starts;
* warm-start and feasibility-only refinement from a neighbouring optimum;
* the share of feasible results that also pass an independent verifier ten times
  denser than the planner's;
* a paper-like baseline on the same problems: scipy SLSQP with finite-difference
  gradients on the same objective and constraints (the same NLP functions,
  evaluated by casadi's virtual machine), with the speed-up and the cost gap.

Times are wall-clock medians and tails, not asserted anywhere: the machines are
shared and noisy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import minimize
from tqdm import tqdm

from hfm_env.trajectory import QUINTIC, cost
from planners.nlp import TrajectoryNLP
from planners.optimal import DEFAULT_STARTS, OptimalPlanner, PlanResult
from planners.problem import PlannerConfig, Problem
from planners.verify import Verifier
from training.config import Checked, option
from training.requests import random_problems
from training.seeds import NLP_SEED

GAP_TOL = 1e-4  # relative cost gap counted as "missed the global optimum"


@dataclass
class Stats:
    """Summary of a list of times (ms)."""

    median: float
    p90: float
    p99: float

    @classmethod
    def of(cls, xs: list[float]) -> Stats:
        a = np.asarray(xs, dtype=float)
        if a.size == 0:
            return cls(float("nan"), float("nan"), float("nan"))
        return cls(float(np.median(a)), float(np.percentile(a, 90)), float(np.percentile(a, 99)))


class SLSQPBaseline:
    """The paper-like baseline: SLSQP with finite differences on the same NLP.

    Objective and constraints are the planner's own (same grid, same tightened
    bounds), evaluated numerically by casadi's virtual machine; gradients and
    Jacobians by scipy's 2-point finite differences.
    """

    def __init__(self, nlp: TrajectoryNLP) -> None:
        self.nlp = nlp
        sx = nlp._nlp()
        self.fg = ca.Function("fg", [sx["x"], sx["p"]], [sx["f"], sx["g"]])

    def solve(self, problem: Problem, z0: np.ndarray) -> tuple[np.ndarray, bool, float, int]:
        """(z, success, time ms, function evaluations) from the start ``z0``."""
        b = self.nlp.bounds(problem)
        p = self.nlp.param_vector(problem)
        lo_i = np.isfinite(b["lbg"])
        hi_i = np.isfinite(b["ubg"])
        cache: dict[bytes, tuple[float, np.ndarray]] = {}
        nfev = [0]

        def fg(z: np.ndarray) -> tuple[float, np.ndarray]:
            key = z.tobytes()
            if key not in cache:
                f, g = self.fg(z, p)
                cache.clear()
                cache[key] = (float(f), np.asarray(g).ravel())
                nfev[0] += 1
            return cache[key]

        cons = [
            {
                "type": "ineq",
                "fun": lambda z: np.concatenate([fg(z)[1][lo_i] - b["lbg"][lo_i], b["ubg"][hi_i] - fg(z)[1][hi_i]]),
            }
        ]
        bounds = [
            (None if not np.isfinite(lo) else lo, None if not np.isfinite(hi) else hi)
            for lo, hi in zip(b["lbx"], b["ubx"], strict=True)
        ]
        z0 = np.array(z0, dtype=float)
        z0[-1] = np.clip(z0[-1], b["lbx"][-1], b["ubx"][-1])
        t0 = time.perf_counter()
        res = minimize(
            lambda z: fg(z)[0],
            z0,
            method="SLSQP",
            bounds=bounds,
            constraints=cons,
            options={"maxiter": 300, "ftol": 1e-9},
        )
        return res.x, bool(res.success), 1e3 * (time.perf_counter() - t0), nfev[0]


def _cost(pb: Problem, z: np.ndarray, ver: Any) -> float:
    return cost(pb.beta, pb.alpha, float(z[-1]), ver.power)


def _neighbour(problem: Problem, rng: np.random.Generator, scale: float = 0.05) -> Problem:
    prm = problem.params
    qc = np.clip(problem.qc + rng.normal(0.0, scale, 3), prm.q_min + 1e-3, prm.q_max - 1e-3)
    return problem.replace(qc=qc)


def _draw(planner: OptimalPlanner, n: int, seed: int) -> tuple[list[Problem], list[PlanResult]]:
    """``n`` seeded requests, every one kept, and the global solve of each (timed, failures included)."""
    problems = random_problems(n, seed)
    return problems, [planner.solve(pb) for pb in tqdm(problems, desc="global solves", leave=False)]


def _start_study(
    planner: OptimalPlanner, problems: list[Problem], glob: list[PlanResult], max_starts: int, n_random: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Verified cost of each deterministic start (n, max_starts) and the best of all starts (n,)."""
    costs = np.full((len(problems), max_starts), np.inf)
    ref = np.array([g.cost for g in glob])
    rng = np.random.default_rng(seed + 5)

    def verified_cost(pb: Problem, z0: np.ndarray) -> float:
        raw = planner.nlp.solve(pb, z0)
        if not raw.success:
            return np.inf
        ver = planner.verify(pb, raw.z)
        return _cost(pb, raw.z, ver) if ver.feasible else np.inf

    for i, pb in enumerate(tqdm(problems, desc="start study", leave=False)):
        for k, z0 in enumerate(planner.start_guesses(pb, max_starts)):
            costs[i, k] = verified_cost(pb, z0)
        # random starts for the reference: tf ~ U[0.5, t_max], a2, a3 ~ N(0, (3 D)^2)
        d = pb.qc - pb.q0
        for _ in range(n_random):
            tf = rng.uniform(0.5, pb.t_max)
            a2 = rng.normal(0.0, 3.0, 3) * d
            z0 = QUINTIC.join(a2, rng.normal(0.0, 3.0, 3) * d, tf)  # the scaled vector has C's layout
            ref[i] = min(ref[i], verified_cost(pb, z0))
    return costs, np.minimum(ref, costs.min(axis=1))


def _refinements(
    planner: OptimalPlanner, problems: list[Problem], seed: int
) -> tuple[list[PlanResult | None], list[PlanResult | None]]:
    """Warm and feasibility-only refinements of each problem from a neighbour's optimum."""
    rng = np.random.default_rng(seed + 7)
    warm: list[PlanResult | None] = []
    feas: list[PlanResult | None] = []
    for pb in tqdm(problems, desc="refine", leave=False):
        nb = None
        for _ in range(5):
            try:
                cand = _neighbour(pb, rng)
            except ValueError:
                continue
            r = planner.solve(cand)
            if r.feasible:
                nb = r
                break
        if nb is None:
            warm.append(None)
            feas.append(None)
            continue
        warm.append(planner.refine(pb, nb.params, mode="full", lam_g=nb.lam_g, lam_x=nb.lam_x))
        feas.append(planner.refine(pb, nb.params, mode="feasibility", lam_g=nb.lam_g, lam_x=nb.lam_x))
    return warm, feas


def _print_row(name: str, results: list[PlanResult | None], ref_cost: np.ndarray) -> None:
    """One row: times over every attempt (failures included), success over every problem."""
    ok = [r for r in results if r is not None and r.feasible]
    st = Stats.of([r.timing_ms["total"] for r in results if r is not None])
    it = np.mean([r.iterations for r in ok]) if ok else float("nan")
    nlp_ms = np.median([r.timing_ms["nlp"] for r in ok]) if ok else float("nan")
    ver_ms = np.median([r.timing_ms["verify"] for r in ok]) if ok else float("nan")
    gaps = np.array(
        [(r.cost - c) / c if (r is not None and r.feasible) else np.nan for r, c in zip(results, ref_cost, strict=True)]
    )
    fin = np.isfinite(gaps)  # feasible results of problems with a reference optimum
    miss = 100.0 * float(np.mean(gaps[fin] > GAP_TOL)) if fin.any() else float("nan")
    gap_med = 100.0 * float(np.median(gaps[fin])) if fin.any() else float("nan")
    print(
        f"{name:<34} {st.median:8.3f} {st.p90:8.3f} {st.p99:8.3f} {nlp_ms:7.3f} {ver_ms:7.3f} "
        f"{100 * len(ok) / len(results):7.1f} % {it:6.1f} {miss:7.1f} % {gap_med:9.4f} %"
    )


def _slsqp_section(planner: OptimalPlanner, problems: list[Problem], single: list[PlanResult]) -> dict[str, float]:
    base = SLSQPBaseline(planner.nlp)
    t_sl, t_us, dcost, nfevs = [], [], [], []
    ok_sl = ver_sl = 0
    for pb, r1 in tqdm(list(zip(problems, single, strict=True)), desc="SLSQP", leave=False):
        z, success, t_ms, nfev = base.solve(pb, planner.start_guesses(pb, 1)[0])
        t_sl.append(t_ms)
        nfevs.append(nfev)
        t_us.append(r1.timing_ms["total"])
        if success:
            ok_sl += 1
            ver_sl += planner.verify(pb, z).feasible
            f_sl, _ = planner.nlp.objective(pb, z)
            if r1.feasible:
                dcost.append((f_sl - r1.cost) / r1.cost)
    n = len(problems)
    s_sl, s_us = Stats.of(t_sl), Stats.of(t_us)
    ratio = np.array(t_sl) / np.array(t_us)
    print(f"\npaper-like baseline on the same {n} problems, from the same single start:")
    print(f"{'method (ms)':<34} {'median':>8} {'p90':>8} {'p99':>8} {'success':>9}")
    print(
        f"{'SLSQP + finite differences':<34} {s_sl.median:8.2f} {s_sl.p90:8.2f} {s_sl.p99:8.2f} "
        f"{100 * ok_sl / n:7.1f} %"
    )
    print(f"{'ours, cold single start':<34} {s_us.median:8.3f} {s_us.p90:8.3f} {s_us.p99:8.3f}")
    print(
        f"speed-up: ratio of medians {s_sl.median / s_us.median:.0f}x, median per-problem ratio "
        f"{np.median(ratio):.0f}x; SLSQP function evaluations per problem: median {np.median(nfevs):.0f}"
    )
    if dcost:
        d = np.array(dcost) * 100
        print(
            f"SLSQP cost minus ours (relative): median {np.median(d):+.4f} %, p90 {np.percentile(d, 90):+.4f} %, "
            f"max {d.max():+.4f} %; SLSQP results passing continuous-time verification: {ver_sl} / {ok_sl}"
        )
    return {"median_ms": s_sl.median, "ratio": s_sl.median / s_us.median}


@dataclass(frozen=True)
class NLPConfig(Checked):
    """``hfm bench nlp``'s settings.

    Attributes
    ----------
    max_starts : int
        Deterministic starts in the miss-rate study (16 random starts are added to
        its reference "best of all").
    """

    n: int = option(200, "problems drawn, every one kept (default %(default)s)", lo=1)
    seed: int = option(NLP_SEED, "seed of the problems (default %(default)s)")
    slsqp: bool = option(True, "skip the SLSQP baseline")
    max_starts: int = 14
    qpsol: str = option(PlannerConfig().qpsol, "QP solver inside the SQP (default %(default)s; e.g. qpoases)")


def bench_nlp(config: NLPConfig) -> dict[str, Any]:
    """Run the benchmark of ``config`` and print its tables; returns the figures.

    Returns
    -------
    dict
        The results behind the tables.
    """
    n, seed, max_starts, qpsol = config.n, config.seed, config.max_starts, config.qpsol
    t0 = time.perf_counter()
    planner = OptimalPlanner(config=PlannerConfig(qpsol=qpsol))
    build_s = time.perf_counter() - t0
    cfg = planner.config
    print(
        f"planner: sqpmethod + {qpsol}, {'compiled C' if planner.nlp.compiled else 'casadi VM'}; "
        f"grid {cfg.n_grid}, quadrature {cfg.n_quad}, margin {cfg.margin:g}; set-up {build_s:.2f} s"
    )
    problems, glob = _draw(planner, n, seed)
    single = [planner.solve(pb, starts=1) for pb in tqdm(problems, desc="single start", leave=False)]
    n_random = 16
    # the start study needs a reference optimum: the problems the global solve solved
    solved = [i for i, g in enumerate(glob) if g.feasible]
    costs, ref_solved = _start_study(
        planner, [problems[i] for i in solved], [glob[i] for i in solved], max_starts, n_random, seed
    )
    ref = np.full(n, np.nan)
    ref[solved] = ref_solved
    warm, feas = _refinements(planner, problems, seed)
    dense = Verifier(planner.params, planner.config, n_dense=20001)
    marked = [r for r in glob + single + warm + feas if r is not None and r.feasible]
    dense_ok = sum(dense.check(r.trajectory, r.problem).feasible for r in marked)

    moving = sum(bool(np.any(pb.qd0 != 0)) for pb in problems)
    no_nb = sum(r is None for r in warm)
    print(
        f"\nproblems: {n} drawn (seed {seed}; q0 from SE, qc from SC, beta ~ U[0, 1], t_max 2 s, alpha 10; "
        "each starts in motion with probability 0.5, qd0 ~ U[-0.5, 0.5] x the speed limit, scaled down if the tip "
        "would pass Vs), every one in every "
        "row; the global solve finds a verified optimum "
        f"for {len(solved)} ({n - len(solved)} without); {moving} start in motion (qd0 != 0). Times over every "
        f"attempt, failures included; success over all {n}. Refinements start from a solved neighbour "
        f"(qc + N(0, 0.05 rad)); {no_nb} problems had none in 5 tries and count as failures."
    )
    print(
        f"{'method (ms, verification included)':<34} {'median':>8} {'p90':>8} {'p99':>8} {'nlp':>7} {'verify':>7} "
        f"{'success':>9} {'iters':>6} {'missed':>9} {'median gap':>11}"
    )
    _print_row("cold single start", single, ref)
    _print_row(f"multi-start x{DEFAULT_STARTS} (global)", glob, ref)
    _print_row("warm refine (full objective)", warm, ref)
    _print_row("feasibility-only refine (Eq. 27)", feas, ref)
    print(
        f"(missed / gap: cost above the best of all starts by more than 1e-4, relative; over the {len(solved)} "
        "problems with a global optimum)"
    )
    print(
        f"\nresults marked feasible that pass a 20,001-point verifier: {dense_ok} / {len(marked)} "
        f"({100.0 * dense_ok / max(len(marked), 1):.1f} %)"
    )
    print(
        f"\nstarts k | best of the first k deterministic starts misses the best of {max_starts} deterministic"
        f" + {n_random} random starts by > {GAP_TOL:g} (share of the {len(solved)} problems with a global optimum)"
    )
    miss_rates = {}
    for k in range(1, min(max_starts, 8) + 1):
        best_k = costs[:, :k].min(axis=1)
        miss_rates[k] = float(np.mean(~(best_k <= ref_solved * (1 + GAP_TOL))) * 100)
        print(f"{k:8d} | {miss_rates[k]:6.1f} %")
    out: dict[str, Any] = {"single": single, "global": glob, "warm": warm, "feas": feas, "miss": miss_rates}
    if config.slsqp:
        out["slsqp"] = _slsqp_section(planner, problems, single)
    print(f"\nbenchmark wall time {time.perf_counter() - t0:.1f} s")
    return out
