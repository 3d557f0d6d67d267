"""The request targets of the soak: one optimal (``planner``) or online (``online``) planner serves the requests."""

from __future__ import annotations

import collections
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from planners.problem import PlannerConfig, Problem
from training.bench.soak import fresh, history
from training.bench.soak.long_run import CtrlC, LongRun
from training.bench.soak.measure import pct, rss_mib
from training.requests import soak_requests

if TYPE_CHECKING:
    from training.bench.soak.config import SoakConfig

#: fields of a request's record counted per block (JSON: ``statuses``, ``reasons``, ``paths``)
COUNTED = ("status", "reason", "path")


def optimal_planner(qpsol: str, online_limits: bool = False) -> Any:
    """An :class:`planners.optimal.OptimalPlanner` with QP solver ``qpsol`` (``online_limits``: the reference
    policy's own settings)."""
    from planners.optimal import OptimalPlanner

    if online_limits:
        from hfm_env.settings import TF_RANGE
        from planners.reference import ONLINE_MAX_ITER

        return OptimalPlanner(config=PlannerConfig(max_iter=ONLINE_MAX_ITER, tf_min=TF_RANGE[0], qpsol=qpsol))
    return OptimalPlanner(config=PlannerConfig(qpsol=qpsol))


def make_solver(target: str, qpsol: str) -> Any:
    """``problem -> PlanResult`` for ``target`` "planner" or "online", built afresh."""
    if target == "planner":
        return optimal_planner(qpsol).solve
    if target == "online":
        from planners.online import OnlinePlanner

        # beta ~ U[0, 1] on purpose (the header states it): not the database's own beta
        online = OnlinePlanner.from_database(
            None, method="knn", refine="feasibility", planner=optimal_planner(qpsol), strict=False
        )
        return online.plan
    raise ValueError(f"target must be 'planner' or 'online' here; got {target!r}")


def timed(solve: Any, pb: Problem) -> dict[str, Any]:
    """Solve ``pb``: the record of its status, reason class, feasibility, C, latency (ms) and path."""
    t0 = time.perf_counter()
    res = solve(pb)
    ms = 1e3 * (time.perf_counter() - t0)
    return {
        "status": res.status.value,
        # the request-independent part of the reason (before ";", e.g. the solver's return statuses)
        "reason": res.reason.split(";", 1)[0].strip()[:160],
        "feasible": bool(res.feasible),
        "params": None if res.params is None else [float(v) for v in res.params],
        "ms": ms,
        "path": res.path,
    }


def soak_planner(config: SoakConfig, target: str = "planner") -> dict[str, Any]:
    """Soak of the optimal (``target="planner"``) or online (``"online"``) planner (its tables:
    :func:`training.bench.soak.report.print_requests`).

    Parameters
    ----------
    config : SoakConfig
        Its ``requests`` (of :func:`soak_requests`, solved in order by one planner), block
        (:meth:`~.config.SoakConfig.block_of`), ``seed`` (of the requests), ``fresh_blocks``
        (re-run in a fresh process: first, last, evenly between; 1: the last), ``qpsol`` and
        ``progress``.
    target : {"planner", "online"}
        Which planner serves the requests.

    Returns
    -------
    dict
        ``blocks`` (per block: ``feasible``, ``median_ms``, ``p99_ms``, ``rss_mib``,
        ``statuses``, ...), ``fresh`` (per re-run block: both feasible counts,
        ``history_failures``), ``memory_growth_mib``, ``history_failures``,
        ``interrupted`` and the settings.
    """
    requests, block, seed, qpsol = config.requests, config.block_of(target), config.seed, config.qpsol
    run, solve = LongRun.begin(qpsol, config.fresh_blocks, requests, block, lambda: make_solver(target, qpsol))
    # everything the bench keeps is allocated before the first block, so RSS growth is the planner's
    ms = np.full(requests, np.nan)
    feasible = np.zeros(requests, dtype=bool)
    # status and C of the requests of the re-run blocks only (preallocated: no allocation grows with the run)
    kept = {b: history.kept_requests(min(block, requests - b * block)) for b in run.fresh_idx}

    def request_block(b: int, i0: int, i1: int, stop: CtrlC, bar: Any) -> None:
        counts: dict[str, collections.Counter[str]] = {k: collections.Counter() for k in COUNTED}
        end = i0
        for i, pb in enumerate(soak_requests(i1 - i0, seed, i0), start=i0):
            rec = timed(solve, pb)
            ms[i], feasible[i], end = rec["ms"], rec["feasible"], i + 1
            for k in COUNTED:
                if rec[k]:
                    counts[k][rec[k]] += 1
            if b in kept:
                history.keep(kept[b], i - i0, rec)
            bar.update(1)
            if stop.requested:
                break
        if end > i0:  # a block cut short by Ctrl-C is reported with its own count
            lat = ms[i0:end]
            row = {"block": b, "first": i0, "requests": end - i0, "feasible": int(feasible[i0:end].sum())}
            row |= {"median_ms": pct(lat, 50), "p99_ms": pct(lat, 99), "max_ms": float(np.max(lat))}
            row |= {"rss_mib": rss_mib(), "statuses": dict(counts["status"]), "reasons": dict(counts["reason"])}
            run.blocks.append({**row, "paths": dict(counts["path"])})
            bar.set_postfix(feasible=f"{row['feasible']}/{end - i0}", rss=f"{row['rss_mib']:.0f}M")

    def rerun(stop: CtrlC) -> None:
        fresh.rerun(run, target, seed, "requests", "feasible", kept, history.compare_requests, stop, config.progress)

    run.soak(requests, block, f"soak {target} ({qpsol})", "req", config.progress, request_block, rerun)
    done = sum(bl["requests"] for bl in run.blocks)
    head = {"target": target, "requests": requests, "requests_done": done, "block": block, "seed": seed}
    return run.result(head, {"feasible": int(feasible[:done].sum()) if run.blocks else 0}, ms[:done])
