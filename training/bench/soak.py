"""``hfm bench soak``: does the planner stay correct, fast and lean over a long run?

One process serves many requests in order, as a deployed planner does, and the bench
watches what changes with the history of that process:

* ``planner``: one :class:`planners.optimal.OptimalPlanner` solves ``n`` requests of
  :func:`training.requests.soak_requests` (the distribution of the reported qpOASES failure) in order;
* ``online``: one :class:`planners.online.OnlinePlanner` (CM-k-NN on the shipped
  100 x 25 database, feasibility refinement, global fallback) plans the same requests;
* ``policy``: one :class:`planners.reference.ReferencePolicy` drives ``HFM-v0``
  episodes with consecutive seeds.

Per block it reports the feasible count (success rate), the median and p99 latency and
the resident memory at the block end. Some blocks spread over the run (first, last and
evenly between) are then run again in a fresh process (``python -m training.bench.soak
--fresh-block ...``, a new planner that has seen nothing but that block): a long-run
feasible count far below the fresh one means the process's history degrades the planner,
and every request (episode) of those blocks whose long-run result differs from the fresh
one (status, or the parameters C beyond :data:`PARAMS_TOL`) is a history-independence
failure. Latencies are wall-clock times on a shared machine and are not asserted anywhere.

Resident memory (``VmRSS``) is read at each block end; everything the bench itself keeps
for the whole run is allocated before the first block, so the growth reported (last block
end minus first block end) is the planner's. Ctrl-C stops at the next request (episode)
and prints what was finished (see :class:`_CtrlC`). Usage::

    hfm bench soak                                     # 100,000 requests, blocks of 1,000
    hfm bench soak --qpsol qpoases --requests 3000 --block 300   # the old collapse
    hfm bench soak --target policy --episodes 2000 --out soak_policy.json
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import os
import pathlib
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.strict_json import dumps as strict_dumps
from planners.problem import PlannerConfig, Problem
from training.episode import run_episode
from training.requests import MOVING_SHARE, ON_LIMIT_SHARE, soak_requests
from training.seeds import SOAK_POLICY_SEED_BASE, SOAK_SEED

TARGETS = ("planner", "online", "policy", "all")
#: default requests per block (planner, online) and episodes per block (policy)
DEFAULT_BLOCK = {"planner": 1000, "online": 1000, "policy": 100}
#: policy episodes use env seeds POLICY_SEED_BASE + seed + i (test episodes: training.seeds.SOAK_POLICY_EPISODES)
POLICY_SEED_BASE = SOAK_POLICY_SEED_BASE
#: two parameter vectors C are "equal" when every entry agrees to this (absolute, or relative above 1)
PARAMS_TOL = 1e-9
#: cost of an episode: equal to this relative tolerance
COST_TOL = 1e-9
#: length of the paper's parameter vector C = (c2_1, c3_1, c2_2, c3_2, c2_3, c3_3, tf)
N_PARAMS = 7
#: fields of a request's record counted per block (JSON: ``statuses``, ``reasons``, ``paths``)
COUNTED = ("status", "reason", "path")
#: failures printed per target
SHOW_FAILURES = 10


# ------------------------------------------------------------------- helpers ---
def rss_mib() -> float:
    """Resident memory of this process (MiB): ``VmRSS`` of ``/proc/self/status``.

    Where ``/proc`` is missing, the peak resident size of :func:`resource.getrusage`.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def machine() -> dict[str, Any]:
    """Cores, CPU model, load and Python of this machine (for the headers)."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "cpu": model,
        "load_1min": load,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def _machine_line(m: dict[str, Any]) -> str:
    return (
        f"machine: {m['cores']} cores ({m['usable_cores']} usable, shared), {m['cpu']}, "
        f"1-min load {m['load_1min']:.2f} at start, Python {m['python']}"
    )


def _pct(a: Any, q: float) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.percentile(a, q)) if a.size else float("nan")


def _fresh_indices(n_blocks: int, k: int) -> list[int]:
    """``k`` block indices spread over ``n_blocks``: first, last and evenly between (k = 1: the last)."""
    if k <= 0 or n_blocks <= 0:
        return []
    if k == 1:
        return [n_blocks - 1]
    return sorted({round(float(x)) for x in np.linspace(0, n_blocks - 1, min(k, n_blocks))})


def _same_params(a: Any, b: Any, tol: float = PARAMS_TOL) -> tuple[bool, float]:
    """(equal within ``tol``, largest difference); both None counts as equal."""
    if a is None or b is None:
        return (a is None and b is None), (0.0 if a is None and b is None else float("inf"))
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        return False, float("inf")
    both_nan = np.isnan(x) & np.isnan(y)
    d = np.where(both_nan, 0.0, np.abs(x - y))
    d = np.where(np.isnan(d), np.inf, d)
    ok = bool(np.all(d <= tol * np.maximum(1.0, np.abs(np.nan_to_num(x)))))
    return ok, float(d.max()) if d.size else 0.0


class _CtrlC:
    """Within the block, Ctrl-C (SIGINT) only sets :attr:`requested`; the bench stops at the next request.

    casadi polls Python's signal handlers inside its solvers: the default handler's
    ``KeyboardInterrupt`` raised there is swallowed and just ends that solve early (a silently
    failed start), so the run went on with a corrupted result. With this handler the running
    solve finishes undisturbed and the bench stops between requests (episodes). A second Ctrl-C
    raises ``KeyboardInterrupt`` at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def __enter__(self) -> _CtrlC:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
            self._old = None

    def _handler(self, signum: int, frame: Any) -> None:
        if self.requested:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            raise KeyboardInterrupt
        self.requested = True


@dataclasses.dataclass
class _LongRun:
    """What every soak target measures: the settings, the machine, the memory, the block rows and the re-runs.

    :meth:`soak` runs the long run's blocks and then the fresh processes; :meth:`result` lays
    the measurements out around the target's own entries.

    Attributes
    ----------
    qpsol : str
        QP solver of the SQP.
    fresh_blocks : int
        Blocks asked to be re-run in a fresh process.
    machine : dict
        :func:`machine`, read before anything is built.
    rss_start_mib, rss_built_mib : float
        :func:`rss_mib` before and after the planner (env and policy) were built.
    blocks, fresh, failures : list of dict
        Rows of the block table and of the fresh table, and the history failures.
    seconds : float
        Wall time of the long run's blocks (s).
    interrupted : bool
        Whether Ctrl-C stopped the run.
    """

    qpsol: str
    fresh_blocks: int
    machine: dict[str, Any]
    rss_start_mib: float
    rss_built_mib: float
    blocks: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    fresh: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    failures: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    seconds: float = float("nan")
    interrupted: bool = False

    def soak(
        self,
        total: int,
        block: int,
        desc: str,
        unit: str,
        progress: bool,
        run_block: Callable[[int, int, int, _CtrlC, Any], None],
        rerun: Callable[[_CtrlC], tuple[list[dict[str, Any]], list[dict[str, Any]]]],
        close: Callable[[], None] | None = None,
    ) -> None:
        """Run the blocks of ``total`` items in order, then re-run some in fresh processes; Ctrl-C stops both.

        Parameters
        ----------
        total, block : int
            Items (requests or episodes) and items per block.
        desc, unit : str
            Label and unit of the tqdm progress bar.
        progress : bool
            Show the progress bar.
        run_block : callable
            ``run_block(b, first, end, stop, bar)`` runs the items ``first .. end - 1`` of
            block ``b``, appends the block's row to :attr:`blocks` and returns after the
            current item once ``stop.requested`` is set.
        rerun : callable
            ``rerun(stop) -> (fresh, failures)``: the fresh table and the history failures.
        close : callable, optional
            Called once the long run's blocks are done (or failed), after the progress bar closes.
        """
        t_start = time.perf_counter()
        with _CtrlC() as stop:
            bar = tqdm(total=total, desc=desc, unit=unit, disable=not progress, leave=False)
            try:
                for b in range(-(-total // block)):
                    run_block(b, b * block, min((b + 1) * block, total), stop, bar)
                    if stop.requested:
                        break
            finally:
                bar.close()
                if close is not None:
                    close()
            self.seconds = time.perf_counter() - t_start
            self.fresh, self.failures = rerun(stop)
            self.interrupted = stop.requested

    def result(self, head: dict[str, Any], totals: dict[str, Any], lat: Any) -> dict[str, Any]:
        """The result of a soak: ``head`` (target, counts, settings), the run, ``totals``, latency and history.

        Parameters
        ----------
        head : dict
            The target's first entries (target, sizes, seeds).
        totals : dict
            The target's totals (feasible count, or success and violations), after the tables.
        lat : array_like
            Every latency of the run (ms), for ``median_ms`` and ``p99_ms``.

        Returns
        -------
        dict
        """
        growth = (self.blocks[-1]["rss_mib"] - self.blocks[0]["rss_mib"]) if self.blocks else float("nan")
        return {
            **head,
            "qpsol": self.qpsol,
            "fresh_blocks": self.fresh_blocks,
            "machine": self.machine,
            "rss_start_mib": self.rss_start_mib,
            "rss_built_mib": self.rss_built_mib,
            "blocks": self.blocks,
            "fresh": self.fresh,
            **totals,
            "median_ms": _pct(lat, 50),
            "p99_ms": _pct(lat, 99),
            "memory_growth_mib": growth,
            "history_compared": int(sum(f["compared"] for f in self.fresh)),
            "history_failures": len(self.failures),
            "failures": self.failures,
            "seconds": self.seconds,
            "interrupted": self.interrupted,
        }


def _fresh_row(
    b: int,
    blocks: list[dict[str, Any]],
    count_key: str,
    ok_key: str,
    recs: list[dict[str, Any]],
    fresh_lat: Any,
    n_fail: int,
) -> dict[str, Any]:
    """The row of the fresh table of block ``b``: the long run's row ``blocks[b]`` next to the fresh ``recs``.

    ``count_key`` is ``"requests"`` or ``"episodes"``, ``ok_key`` the records' ``"feasible"`` or
    ``"success"``; ``fresh_lat`` are the fresh latencies (ms), ``n_fail`` the block's history failures.
    """
    return {
        "block": b,
        "first": blocks[b]["first"],
        count_key: blocks[b][count_key],
        f"long_{ok_key}": blocks[b][ok_key],
        f"fresh_{ok_key}": int(sum(r[ok_key] for r in recs)),
        "long_median_ms": blocks[b]["median_ms"],
        "fresh_median_ms": _pct(fresh_lat, 50),
        "compared": len(recs),
        "history_failures": n_fail,
    }


# ------------------------------------------------------------------ solvers ---
def _optimal_planner(qpsol: str, online_limits: bool = False) -> Any:
    from planners.optimal import OptimalPlanner

    if online_limits:  # the reference policy's own settings, with the chosen QP solver
        from hfm_env.settings import TF_RANGE
        from planners.reference import ONLINE_MAX_ITER

        return OptimalPlanner(config=PlannerConfig(max_iter=ONLINE_MAX_ITER, tf_min=TF_RANGE[0], qpsol=qpsol))
    return OptimalPlanner(config=PlannerConfig(qpsol=qpsol))


def _make_solver(target: str, qpsol: str) -> Any:
    """``problem -> PlanResult`` for ``target`` "planner" or "online", built afresh."""
    if target == "planner":
        return _optimal_planner(qpsol).solve
    if target == "online":
        from planners.online import OnlinePlanner

        # beta ~ U[0, 1] on purpose (the header states it): not the database's own beta
        online = OnlinePlanner.from_database(
            None, method="knn", refine="feasibility", planner=_optimal_planner(qpsol), strict=False
        )
        return online.plan
    raise ValueError(f"target must be 'planner' or 'online' here; got {target!r}")


def _reason_class(reason: str) -> str:
    """The request-independent part of a planner's reason (before ``;``, e.g. the solver's return statuses)."""
    return reason.split(";", 1)[0].strip()[:160]


def _record(res: Any, ms: float) -> dict[str, Any]:
    return {
        "status": res.status.value,
        "reason": _reason_class(res.reason),
        "feasible": bool(res.feasible),
        "params": None if res.params is None else [float(v) for v in res.params],
        "ms": ms,
        "path": res.path,
    }


def _keep(kept: dict[str, np.ndarray], j: int, rec: dict[str, Any]) -> None:
    """Store ``rec``'s status and C in row ``j`` of the preallocated arrays of a re-run block."""
    kept["status"][j] = rec["status"]
    kept["reason"][j] = rec["reason"]
    if rec["params"] is not None:
        if len(rec["params"]) != N_PARAMS:
            raise RuntimeError(f"expected {N_PARAMS} parameters C; got {len(rec['params'])}")
        kept["params"][j] = rec["params"]
        kept["has_params"][j] = True


def _compare_requests(
    kept: dict[str, np.ndarray], recs: list[dict[str, Any]], first: int
) -> tuple[list[dict[str, Any]], float]:
    """History failures of one re-run block (long-run ``kept`` against fresh ``recs``) and the largest C difference."""
    failures = []
    max_diff = 0.0
    for j, fr in enumerate(recs):
        long_params = kept["params"][j] if kept["has_params"][j] else None
        same, diff = _same_params(long_params, fr["params"])
        if np.isfinite(diff):
            max_diff = max(max_diff, diff)
        if kept["status"][j] != fr["status"] or not same:
            has = {(True, True): "both", (True, False): "long run only", (False, True): "fresh only"}
            failures.append(
                {
                    "request": first + j,
                    "long_status": kept["status"][j],
                    "fresh_status": fr["status"],
                    "C": has.get((long_params is not None, fr["params"] is not None), "neither"),
                    "max_C_diff": diff if np.isfinite(diff) else float("nan"),
                    "long_reason": kept["reason"][j],
                    "fresh_reason": fr["reason"],
                }
            )
    return failures, max_diff


def _timed(solve: Any, pb: Problem) -> dict[str, Any]:
    t0 = time.perf_counter()
    res = solve(pb)
    return _record(res, 1e3 * (time.perf_counter() - t0))


# ----------------------------------------------------------- fresh process ---
def fresh_block(target: str, seed: int, start: int, count: int, qpsol: str) -> list[dict[str, Any]]:
    """Run one block in this process with a new planner (policy) that has seen nothing else.

    Parameters
    ----------
    target : {"planner", "online", "policy"}
        What to run.
    seed : int
        Seed of the requests (planner, online) or first env seed (policy).
    start, count : int
        First request index and number of requests (policy: episode offset and number).
    qpsol : str
        QP solver of the SQP.

    Returns
    -------
    list of dict
        One record per request (``status``, ``feasible``, ``params``, ``ms``) or per
        episode (see :func:`_episode`).
    """
    if target == "policy":
        import gymnasium as gym

        import hfm_env  # noqa: F401  (registers the env)

        env = gym.make("hfm_env/HFM-v0")
        pol = _make_policy(env, qpsol)
        recs = [_episode(env, pol, seed + start + i) for i in range(count)]
        env.close()
        return recs
    solve = _make_solver(target, qpsol)
    return [_timed(solve, pb) for pb in soak_requests(count, seed, start)]


def _run_fresh(
    target: str, seed: int, start: int, count: int, qpsol: str, stop: _CtrlC | None = None
) -> list[dict[str, Any]] | None:
    """:func:`fresh_block` in a new Python process (``python -m training.bench.soak --fresh-block``).

    The child runs in its own session, so a Ctrl-C at the terminal reaches only this
    process; when ``stop`` is then set, the child is ended and None is returned.
    """
    with tempfile.TemporaryDirectory(prefix="hfm-soak-") as tmp:
        result = pathlib.Path(tmp) / "result.json"
        errlog = pathlib.Path(tmp) / "stderr.txt"
        cmd = [sys.executable, "-m", "training.bench.soak", "--fresh-block", "--target", target]
        cmd += ["--seed", str(seed), "--start", str(start), "--count", str(count), "--qpsol", qpsol]
        cmd += ["--result", str(result)]
        with open(errlog, "w") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
            try:
                while True:
                    try:
                        rc = proc.wait(timeout=0.2)
                        break
                    except subprocess.TimeoutExpired:
                        if stop is not None and stop.requested:
                            return None
            finally:
                if proc.poll() is None:
                    proc.terminate()
                    try:
                        proc.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
        if rc != 0 or not result.exists():
            tail = errlog.read_text()[-2000:]
            raise RuntimeError(f"fresh-block process failed (exit {rc}): {' '.join(cmd)}\n{tail}")
        return json.loads(result.read_text())


# ------------------------------------------------------------ request soak ---
def soak_planner(
    target: str = "planner",
    requests: int = 100_000,
    block: int = 1000,
    seed: int = SOAK_SEED,
    fresh_blocks: int = 5,
    qpsol: str | None = None,
    progress: bool = True,
    quiet: bool = False,
) -> dict[str, Any]:
    """Soak of the optimal (``target="planner"``) or online (``"online"``) planner; print the tables.

    Parameters
    ----------
    target : {"planner", "online"}
        Which planner serves the requests.
    requests : int
        Number of requests of :func:`soak_requests`, solved in order by one planner.
    block : int
        Requests per block of the table.
    seed : int
        Seed of the requests.
    fresh_blocks : int
        Blocks re-run in a fresh process (first, last, evenly between; 1: the last).
    qpsol : str, optional
        QP solver of the SQP (default the :class:`PlannerConfig` default).
    progress : bool
        Show a tqdm progress bar.
    quiet : bool
        Do not print.

    Returns
    -------
    dict
        ``blocks`` (per block: ``feasible``, ``median_ms``, ``p99_ms``, ``rss_mib``,
        ``statuses``, ...), ``fresh`` (per re-run block: both feasible counts,
        ``history_failures``), ``memory_growth_mib``, ``history_failures``,
        ``interrupted`` and the settings.
    """
    qpsol = qpsol or PlannerConfig().qpsol
    if target not in ("planner", "online"):
        raise ValueError(f"target must be 'planner' or 'online'; got {target!r}")
    if requests < 1 or block < 1 or fresh_blocks < 0:
        raise ValueError(
            f"requests and block must be integers in [1, inf), fresh_blocks in [0, inf); "
            f"got {requests}, {block}, {fresh_blocks}"
        )
    mach = machine()
    n_blocks = -(-requests // block)
    fresh_idx = _fresh_indices(n_blocks, fresh_blocks)
    rss0 = rss_mib()
    solve = _make_solver(target, qpsol)
    run = _LongRun(qpsol, fresh_blocks, mach, rss0, rss_mib())
    # everything the bench keeps is allocated before the first block, so RSS growth is the planner's
    ms = np.full(requests, np.nan)
    feasible = np.zeros(requests, dtype=bool)
    # status and C of the requests of the re-run blocks only (preallocated: no allocation grows with the run)
    kept = {
        b: {
            "status": np.empty(min(block, requests - b * block), dtype=object),
            "reason": np.empty(min(block, requests - b * block), dtype=object),
            "params": np.full((min(block, requests - b * block), N_PARAMS), np.nan),
            "has_params": np.zeros(min(block, requests - b * block), dtype=bool),
        }
        for b in fresh_idx
    }

    def request_block(b: int, i0: int, i1: int, stop: _CtrlC, bar: Any) -> None:
        counts: dict[str, collections.Counter[str]] = {k: collections.Counter() for k in COUNTED}
        end = i0
        for i, pb in enumerate(soak_requests(i1 - i0, seed, i0), start=i0):
            rec = _timed(solve, pb)
            ms[i], feasible[i], end = rec["ms"], rec["feasible"], i + 1
            for k in COUNTED:
                if rec[k]:
                    counts[k][rec[k]] += 1
            if b in kept:
                _keep(kept[b], i - i0, rec)
            bar.update(1)
            if stop.requested:
                break
        if end > i0:  # a block cut short by Ctrl-C is reported with its own count
            run.blocks.append(_request_block(b, i0, end, ms, feasible, counts))
            bar.set_postfix(
                feasible=f"{run.blocks[-1]['feasible']}/{end - i0}", rss=f"{run.blocks[-1]['rss_mib']:.0f}M"
            )

    def rerun(stop: _CtrlC) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        return _fresh_requests(target, seed, qpsol, fresh_idx, run.blocks, kept, stop, progress)

    run.soak(requests, block, f"soak {target} ({qpsol})", "req", progress, request_block, rerun)
    done = sum(bl["requests"] for bl in run.blocks)
    head = {"target": target, "requests": requests, "requests_done": done, "block": block, "seed": seed}
    out = run.result(head, {"feasible": int(feasible[:done].sum()) if run.blocks else 0}, ms[:done])
    if not quiet:
        _print_requests(out)
    return out


def _request_block(
    b: int,
    i0: int,
    i1: int,
    ms: np.ndarray,
    feasible: np.ndarray,
    counts: dict[str, collections.Counter[str]],
) -> dict[str, Any]:
    """The row of requests ``i0 .. i1 - 1`` (block ``b``); its RSS is read now."""
    lat = ms[i0:i1]
    return {
        "block": b,
        "first": i0,
        "requests": i1 - i0,
        "feasible": int(feasible[i0:i1].sum()),
        "median_ms": _pct(lat, 50),
        "p99_ms": _pct(lat, 99),
        "max_ms": float(np.max(lat)),
        "rss_mib": rss_mib(),
        "statuses": dict(counts["status"]),
        "reasons": dict(counts["reason"]),
        "paths": dict(counts["path"]),
    }


def _fresh_runs(
    target: str,
    seed: int,
    qpsol: str,
    fresh_idx: list[int],
    blocks: list[dict[str, Any]],
    count_key: str,
    stop: _CtrlC,
    progress: bool,
) -> Iterator[tuple[int, int, int, list[dict[str, Any]]]]:
    """Each block of ``fresh_idx`` that the long run finished, re-run in a fresh process:
    (block index, first request or episode, count, records); stops at Ctrl-C."""
    todo = [] if stop.requested else [b for b in fresh_idx if b < len(blocks)]
    for b in tqdm(todo, desc="fresh-process blocks", disable=not progress, leave=False):
        first, count = blocks[b]["first"], blocks[b][count_key]
        recs = _run_fresh(target, seed, first, count, qpsol, stop)
        if recs is None:  # Ctrl-C
            return
        yield b, first, count, recs


def _fresh_requests(
    target: str,
    seed: int,
    qpsol: str,
    fresh_idx: list[int],
    blocks: list[dict[str, Any]],
    kept: dict[int, dict[str, np.ndarray]],
    stop: _CtrlC,
    progress: bool,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Re-run the blocks ``fresh_idx`` in fresh processes: (rows of the fresh table, history failures)."""
    fresh: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    for b, i0, n_b, recs in _fresh_runs(target, seed, qpsol, fresh_idx, blocks, "requests", stop, progress):
        if len(recs) != n_b:
            raise RuntimeError(f"fresh block {b + 1}: {len(recs)} records for {n_b} requests")
        block_failures, max_diff = _compare_requests(kept[b], recs, i0)
        failures += block_failures
        row = _fresh_row(b, blocks, "requests", "feasible", recs, [r["ms"] for r in recs], len(block_failures))
        fresh.append({**row, "max_param_diff": max_diff})
    return fresh, failures


def _print_requests(r: dict[str, Any]) -> None:
    what = (
        "one OptimalPlanner (global multi-start solve, verified): latency = wall time of planner.solve"
        if r["target"] == "planner"
        else "one OnlinePlanner (CM-k-NN, k = 6, on checkpoints/db_100x25.npz, built for beta 0.5 and t_max 2 s; "
        "feasibility refinement, global fallback; each request's own beta and t_max bound the refinement, "
        "the verification and the fallback, the prediction ignores them): latency = wall time of plan"
    )
    print(
        f"\nhfm bench soak, target {r['target']}: {r['requests_done']} of {r['requests']} requests of "
        f"soak_requests(seed {r['seed']}) (q0, qc uniform in the joint box, {ON_LIMIT_SHARE:.0%} with a q0 joint on "
        f"its limit; beta ~ U[0, 1], t_max ~ U[0.3, 3] s; {MOVING_SHARE:.0%} start in motion), solved in order in "
        "one process by "
        f"{what}; blocks of {r['block']} requests; QP solver {r['qpsol']}; RSS = VmRSS at block end"
    )
    print(_machine_line(r["machine"]))
    if r["interrupted"]:
        print("interrupted (Ctrl-C): what was finished (the last block may be cut short; fresh runs stop too)")
    online = r["target"] == "online"
    head = "| block | requests | feasible | median ms | p99 ms | RSS MiB |" + (" global fallbacks |" if online else "")
    print(head + "\n|" + "---|" * (head.count("|") - 1))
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
    if r["fresh"]:
        print(
            f"\nfresh process: the same blocks re-solved by a new {'planner' if not online else 'online planner'} "
            f"in a new Python process (QP solver {r['qpsol']}); history failure = status differs, or C differs by "
            f"more than {PARAMS_TOL:g} (relative above 1; both None counts as equal)"
        )
        print(
            "| block | requests | long-run feasible | fresh feasible | long-run median ms | fresh median ms | "
            "compared | history failures | max abs C diff (where both have C) |\n|---|---|---|---|---|---|---|---|---|"
        )
        for f in r["fresh"]:
            print(
                f"| {f['block'] + 1} ({f['first'] + 1}-{f['first'] + f['requests']}) | {f['requests']} | "
                f"{f['long_feasible']} | {f['fresh_feasible']} | {f['long_median_ms']:.2f} | "
                f"{f['fresh_median_ms']:.2f} | {f['compared']} | {f['history_failures']} | {f['max_param_diff']:.3g} |"
            )
        print(f"history independence: {r['history_failures']} failures in {r['history_compared']} compared requests")
        _print_failures(r["failures"], "request")


def _print_failures(failures: list[dict[str, Any]], key: str) -> None:
    for f in failures[:SHOW_FAILURES]:
        if key == "request":
            long = f["long_status"] + (f" ({f['long_reason']})" if f["long_reason"] else "")
            fresh = f["fresh_status"] + (f" ({f['fresh_reason']})" if f["fresh_reason"] else "")
            diff = f", max |C diff| {f['max_C_diff']:.3g}" if f["C"] == "both" else ""
            print(f"  request {f['request'] + 1}: long run {long}; fresh {fresh}; C in {f['C']}{diff}")
        else:
            print(
                f"  env seed {f['seed']}: success {f['long_success']} / {f['fresh_success']}, steps "
                f"{f['long_steps']} / {f['fresh_steps']}, cost {f['long_cost']:.6g} / {f['fresh_cost']:.6g} "
                "(long run / fresh)"
            )
    if len(failures) > SHOW_FAILURES:
        print(f"  ... and {len(failures) - SHOW_FAILURES} more")


# ------------------------------------------------------------- policy soak ---
def _make_policy(env: Any, qpsol: str) -> Any:
    from planners.reference import ReferencePolicy

    if qpsol == PlannerConfig().qpsol:  # exactly the shipped policy
        return ReferencePolicy.for_env(env)
    return ReferencePolicy.for_env(env, planner=_optimal_planner(qpsol, online_limits=True))


def _episode(env: Any, pol: Any, env_seed: int) -> dict[str, Any]:
    """One HFM-v0 episode as in :func:`training.rollout.rollout`; its success, violations, cost, latencies."""
    n_lat = len(pol.latencies)
    ep = run_episode(env, pol, env_seed)
    lat = [float(x) for x in pol.latencies[n_lat:]]
    del pol.latencies[n_lat:]  # the bench keeps them itself (the policy's list grows without bound)
    return {
        "seed": env_seed,
        "success": ep.success,
        "violations": ep.violations,
        "steps": ep.length,
        "cost": float(ep.cost),
        "latencies": lat,
    }


def _same_episode(a: dict[str, Any], b: dict[str, Any]) -> bool:
    same_cost = a["cost"] == b["cost"] or abs(a["cost"] - b["cost"]) <= COST_TOL * max(1.0, abs(a["cost"]))
    same_counts = a["violations"] == b["violations"] and a["steps"] == b["steps"]
    return a["success"] == b["success"] and same_counts and same_cost


def soak_policy(
    episodes: int = 2000,
    block: int = 100,
    seed: int = SOAK_SEED,
    fresh_blocks: int = 5,
    qpsol: str | None = None,
    progress: bool = True,
    quiet: bool = False,
) -> dict[str, Any]:
    """Soak of the reference policy: ``episodes`` HFM-v0 episodes in one process; print the tables.

    Episode ``i`` uses env seed ``POLICY_SEED_BASE + seed + i`` (difficulty 1, the env's
    defaults); one :class:`planners.reference.ReferencePolicy` (its planner with ``qpsol``)
    and one env serve all episodes.

    Parameters
    ----------
    episodes : int
        Number of episodes.
    block : int
        Episodes per block of the table.
    seed : int
        Offset of the env seeds from :data:`POLICY_SEED_BASE`.
    fresh_blocks : int
        Blocks re-run in a fresh process; an episode whose success, violation counts,
        steps or cost differs from the long run is a history failure.
    qpsol : str, optional
        QP solver of the SQP.
    progress, quiet : bool
        Progress bar; no printing.

    Returns
    -------
    dict
        ``blocks`` (per block: ``success``, ``violations`` per episode by kind,
        ``median_ms``, ``p99_ms`` of the planning calls, ``rss_mib``), ``fresh``,
        ``memory_growth_mib``, ``history_failures`` and the settings.
    """
    import gymnasium as gym

    import hfm_env  # noqa: F401  (registers the env)
    from hfm_env.hfm_v0 import PENALTY

    qpsol = qpsol or PlannerConfig().qpsol
    if episodes < 1 or block < 1 or fresh_blocks < 0 or seed < 0:
        raise ValueError(
            f"episodes and block must be integers in [1, inf), fresh_blocks and seed in [0, inf); "
            f"got {episodes}, {block}, {fresh_blocks}, {seed}"
        )
    first_seed = POLICY_SEED_BASE + seed
    mach = machine()
    n_blocks = -(-episodes // block)
    fresh_idx = _fresh_indices(n_blocks, fresh_blocks)
    rss0 = rss_mib()
    env = gym.make("hfm_env/HFM-v0")
    pol = _make_policy(env, qpsol)
    run = _LongRun(qpsol, fresh_blocks, mach, rss0, rss_mib())
    kept: dict[int, list[dict[str, Any]]] = {b: [] for b in fresh_idx}
    # every planning latency (ms), preallocated (and touched) before the first block
    max_steps = (env.spec.max_episode_steps if env.spec is not None else None) or 1000
    lat_all = np.full(episodes * max_steps, np.nan, dtype=np.float32)
    n_lat = 0

    def episode_block(b: int, e0: int, e1: int, stop: _CtrlC, bar: Any) -> None:
        nonlocal n_lat
        recs = []
        for e in range(e0, e1):
            recs.append(_episode(env, pol, first_seed + e))
            bar.update(1)
            if stop.requested:
                break
        lat = np.concatenate([np.asarray(r["latencies"], float) for r in recs])
        lat_all[n_lat : n_lat + lat.size] = lat[: lat_all.size - n_lat]
        n_lat = min(n_lat + lat.size, lat_all.size)
        if b in kept:
            kept[b] = [{k: v for k, v in r.items() if k != "latencies"} for r in recs]
        run.blocks.append(_episode_block(b, e0, first_seed, recs, lat))
        bar.set_postfix(
            success=f"{run.blocks[-1]['success']}/{run.blocks[-1]['episodes']}",
            rss=f"{run.blocks[-1]['rss_mib']:.0f}M",
        )

    def rerun(stop: _CtrlC) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        return _fresh_episodes(first_seed, qpsol, fresh_idx, run.blocks, kept, stop, progress)

    run.soak(episodes, block, f"soak policy ({qpsol})", "ep", progress, episode_block, rerun, close=env.close)
    done = sum(bl["episodes"] for bl in run.blocks)
    head = {
        "target": "policy",
        "episodes": episodes,
        "episodes_done": done,
        "block": block,
        "seed": seed,
        "first_env_seed": first_seed,
    }
    totals = {
        "success": int(sum(bl["success"] for bl in run.blocks)),
        "violations": {
            k: (sum(bl["violations"][k] * bl["episodes"] for bl in run.blocks) / done if done else float("nan"))
            for k in PENALTY
        },
    }
    out = run.result(head, totals, lat_all[:n_lat].astype(float))
    if not quiet:
        _print_policy(out)
    return out


def _episode_block(b: int, e0: int, first_seed: int, recs: list[dict[str, Any]], lat: np.ndarray) -> dict[str, Any]:
    """The row of the episodes ``recs`` (block ``b``, from episode ``e0``); its RSS is read now."""
    from hfm_env.hfm_v0 import PENALTY

    return {
        "block": b,
        "first": e0,
        "episodes": len(recs),
        "seeds": [first_seed + e0, first_seed + e0 + len(recs) - 1],
        "success": int(sum(r["success"] for r in recs)),
        "success_rate": float(np.mean([r["success"] for r in recs])),
        "violations": {k: float(np.mean([r["violations"][k] for r in recs])) for k in PENALTY},
        "mean_cost": float(np.mean([r["cost"] for r in recs])),
        "planning_calls": int(lat.size),
        "median_ms": _pct(lat, 50),
        "p99_ms": _pct(lat, 99),
        "rss_mib": rss_mib(),
    }


def _fresh_episodes(
    first_seed: int,
    qpsol: str,
    fresh_idx: list[int],
    blocks: list[dict[str, Any]],
    kept: dict[int, list[dict[str, Any]]],
    stop: _CtrlC,
    progress: bool,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Re-run the episode blocks ``fresh_idx`` in fresh processes: (rows of the fresh table, history failures)."""
    fresh: list[dict[str, Any]] = []
    failures: list[dict[str, Any]] = []
    for b, _, _, recs in _fresh_runs("policy", first_seed, qpsol, fresh_idx, blocks, "episodes", stop, progress):
        n_fail = 0
        for lr, fr in zip(kept[b], recs, strict=True):
            if not _same_episode(lr, fr):
                n_fail += 1
                failures.append(
                    {
                        "seed": lr["seed"],
                        "long_success": lr["success"],
                        "fresh_success": fr["success"],
                        "long_cost": lr["cost"],
                        "fresh_cost": fr["cost"],
                        "long_steps": lr["steps"],
                        "fresh_steps": fr["steps"],
                    }
                )
        lat = np.concatenate([np.asarray(r["latencies"], float) for r in recs])
        fresh.append(_fresh_row(b, blocks, "episodes", "success", recs, lat, n_fail))
    return fresh, failures


def _print_policy(r: dict[str, Any]) -> None:
    from planners.reference import ONLINE_MAX_ITER

    kinds = list(r["violations"])
    print(
        f"\nhfm bench soak, target policy: {r['episodes_done']} of {r['episodes']} HFM-v0 episodes (difficulty 1, "
        f"env seeds {r['first_env_seed']}..{r['first_env_seed'] + r['episodes'] - 1}) in one process, one env and "
        f"one ReferencePolicy (CM-k-NN on checkpoints/db_100x25.npz, full refinement, max_iter {ONLINE_MAX_ITER}); "
        f"blocks of {r['block']} episodes; QP solver {r['qpsol']}; latency = wall time of policy.predict (one "
        f"planning call per 0.02 s period); violations = simulation steps per episode; RSS = VmRSS at block end"
    )
    print(_machine_line(r["machine"]))
    if r["interrupted"]:
        print("interrupted (Ctrl-C): what was finished (the last block may be cut short; fresh runs stop too)")
    head = "| block (env seeds) | episodes | success | " + " | ".join(f"{k} viol." for k in kinds)
    head += " | median ms | p99 ms | RSS MiB |"
    print(head + "\n|" + "---|" * (head.count("|") - 1))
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
    if r["fresh"]:
        print(
            f"\nfresh process: the same episodes re-run by a new env and policy in a new Python process (QP solver "
            f"{r['qpsol']}); history failure = success, violation counts, steps or cost (to {COST_TOL:g}) differ"
        )
        print(
            "| block | episodes | long-run success | fresh success | long-run median ms | fresh median ms | "
            "compared | history failures |\n|---|---|---|---|---|---|---|---|"
        )
        for f in r["fresh"]:
            s0 = r["first_env_seed"] + f["first"]
            print(
                f"| {f['block'] + 1} ({s0}-{s0 + f['episodes'] - 1}) | {f['episodes']} | {f['long_success']} | "
                f"{f['fresh_success']} | {f['long_median_ms']:.2f} | {f['fresh_median_ms']:.2f} | {f['compared']} | "
                f"{f['history_failures']} |"
            )
        print(f"history independence: {r['history_failures']} failures in {r['history_compared']} compared episodes")
        _print_failures(r["failures"], "seed")


# ------------------------------------------------------------------- driver ---
def bench_soak(
    requests: int = 100_000,
    block: int | None = None,
    seed: int = SOAK_SEED,
    fresh_blocks: int = 5,
    qpsol: str | None = None,
    target: str = "planner",
    episodes: int = 2000,
    out: str | pathlib.Path | None = None,
    progress: bool = True,
    quiet: bool = False,
) -> dict[str, Any]:
    """``hfm bench soak``: run the chosen targets, print their tables, optionally write JSON.

    Parameters
    ----------
    requests : int
        Requests of the planner and online targets.
    block : int, optional
        Requests per block (default 1000) and, for the policy, episodes per block (default 100).
    seed : int
        Seed of the requests; the policy's env seeds start at ``POLICY_SEED_BASE + seed``.
    fresh_blocks : int
        Blocks re-run in a fresh process, per target.
    qpsol : str, optional
        QP solver of the SQP (default the :class:`PlannerConfig` default).
    target : {"planner", "online", "policy", "all"}
        What to soak.
    episodes : int
        Episodes of the policy target.
    out : str or pathlib.Path, optional
        Write every number as strict JSON (non-finite numbers as null).
    progress, quiet : bool
        Progress bars; no printing.

    Returns
    -------
    dict
        Target name -> its result (see :func:`soak_planner`, :func:`soak_policy`), and
        ``interrupted``.
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {list(TARGETS)}; got {target!r}")
    for name, v, lo in (("requests", requests, 1), ("episodes", episodes, 1), ("fresh_blocks", fresh_blocks, 0)):
        if not (isinstance(v, int) and v >= lo):
            raise ValueError(f"{name} must be an integer in [{lo}, inf); got {v!r}")
    if block is not None and not (isinstance(block, int) and block >= 1):
        raise ValueError(f"block must be an integer in [1, inf); got {block!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be an integer in [0, inf); got {seed!r}")
    qpsol = qpsol or PlannerConfig().qpsol
    todo = ["planner", "online", "policy"] if target == "all" else [target]
    res: dict[str, Any] = {"qpsol": qpsol, "seed": seed, "interrupted": False}
    for t in todo:
        blk = block or DEFAULT_BLOCK[t]
        if t == "policy":
            r = soak_policy(episodes, blk, seed, fresh_blocks, qpsol, progress=progress, quiet=quiet)
        else:
            r = soak_planner(t, requests, blk, seed, fresh_blocks, qpsol, progress=progress, quiet=quiet)
        res[t] = r
        if r["interrupted"]:
            res["interrupted"] = True
            break
    if out is not None:
        path = pathlib.Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(strict_dumps(res, indent=1) + "\n")
        if not quiet:
            print(f"\nwrote {path}")
    return res


def main(argv: list[str] | None = None) -> int:
    """``python -m training.bench.soak --fresh-block ...``: one block in this (fresh) process, to a JSON file."""
    p = argparse.ArgumentParser(
        prog="python -m training.bench.soak",
        description="Internal worker of `hfm bench soak` (use that command): run one block in a fresh process.",
    )
    p.add_argument("--fresh-block", action="store_true", required=True, help="run one block and write its records")
    p.add_argument("--target", choices=["planner", "online", "policy"], required=True)
    p.add_argument("--seed", type=int, required=True, help="seed of the requests; policy: first env seed")
    p.add_argument("--start", type=int, required=True, help="first request index (policy: episode offset)")
    p.add_argument("--count", type=int, required=True, help="requests (episodes) in the block")
    p.add_argument("--qpsol", default=PlannerConfig().qpsol)
    p.add_argument("--result", required=True, help="JSON file to write the records to")
    args = p.parse_args(argv)
    recs = fresh_block(args.target, args.seed, args.start, args.count, args.qpsol)
    tmp = pathlib.Path(args.result + ".part")
    tmp.write_text(json.dumps(recs))  # floats round-trip exactly; NaN is allowed in this private file
    tmp.replace(args.result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
