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
evenly between) are then run again in a fresh process (``python -m training.bench.soak SPEC
RESULT``, a new planner that has seen nothing but that block): a long-run
feasible count far below the fresh one means the process's history degrades the planner,
and every request (episode) of those blocks whose long-run result differs from the fresh
one (status, or the parameters C beyond :data:`~.history.PARAMS_TOL`) is a history-independence
failure. Latencies are wall-clock times on a shared machine and are not asserted anywhere.

Resident memory (``VmRSS``) is read at each block end; everything the bench itself keeps
for the whole run is allocated before the first block, so the growth reported (last block
end minus first block end) is the planner's. Ctrl-C stops at the next request (episode)
and prints what was finished (see :class:`~.long_run.CtrlC`). Usage::

    hfm bench soak                                     # 100,000 requests, blocks of 1,000
    hfm bench soak --qpsol qpoases --requests 3000 --block 300   # the old collapse
    hfm bench soak --target policy --episodes 2000 --out soak_policy.json

Modules: :mod:`.config` (the settings), :mod:`.planner_soak` (the planner and online targets),
:mod:`.policy_soak` (the policy target), :mod:`.long_run` (blocks in order, Ctrl-C, the result),
:mod:`.fresh` (the fresh-process re-runs; the child is :mod:`.__main__`), :mod:`.history` (what
counts as the same result), :mod:`.measure` (memory, latency, machine) and :mod:`.report` (the
printed tables).
"""

from __future__ import annotations

import pathlib
from typing import Any

from hfm_env.strict_json import dumps as strict_dumps
from training.bench.soak import report
from training.bench.soak.config import DEFAULT_BLOCK, POLICY_SEED_BASE, TARGETS, SoakConfig
from training.bench.soak.planner_soak import soak_planner
from training.bench.soak.policy_soak import soak_policy

__all__ = ["DEFAULT_BLOCK", "POLICY_SEED_BASE", "TARGETS", "SoakConfig", "bench_soak", "soak_planner", "soak_policy"]


def bench_soak(config: SoakConfig) -> dict[str, Any]:
    """``hfm bench soak``: run the chosen targets of ``config``, print their tables, optionally write JSON.

    Returns
    -------
    dict
        Target name -> its result (see :func:`soak_planner`, :func:`soak_policy`), and
        ``interrupted``.
    """
    c = config
    todo = ["planner", "online", "policy"] if c.target == "all" else [c.target]
    res: dict[str, Any] = {"qpsol": c.qpsol, "seed": c.seed, "interrupted": False}
    for t in todo:
        r = soak_policy(c) if t == "policy" else soak_planner(c, t)
        if not c.quiet:
            (report.print_policy if t == "policy" else report.print_requests)(r)
        res[t] = r
        if r["interrupted"]:
            res["interrupted"] = True
            break
    if c.out is not None:
        path = pathlib.Path(c.out)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(strict_dumps(res, indent=1) + "\n")
        if not c.quiet:
            print(f"\nwrote {path}")
    return res
