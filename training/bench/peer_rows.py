"""The peers' rows of ``hfm bench compare``: both families and Ruckig / TOPP-RA on the same requests.

For each request of a set (the paper set, or the re-planning set while approaching), every
method plans once at beta = 1 (time-optimal) and, for the planner's families, once at the
set's own beta. Every motion goes through the planner's verifier
(:class:`planners.verify.Verifier`, with the request's keep-out where it has one). Methods:

* the quintic, global solve (the reference of the relative F; its F is the set's Fa);
* the quintic B-spline family, global solve (from the quintic optimum and more starts);
* Ruckig unscaled, and Ruckig with one common scale of its limits bisected until verified
  (:func:`training.bench.peers.ruckig_scaled`);
* TOPP-RA along the straight joint path and along the quintic optimum's path (rest-to-rest
  requests only, the first ``toppra_inputs`` of the requests given).

``hfm bench compare`` gives every request of a set, or an evenly spaced sample of it
(``--peer-inputs``); :func:`markdown`'s header says which.

Columns (:func:`markdown`): the verified motion time at beta = 1 against the per-joint
bang-bang bound (:func:`training.bench.peers.lower_bound`; median, p90), F at the set's beta
against Fa (signed, %: negative is better than the quintic's global optimum; for a peer, F of
its time-optimal motion, since it has no power objective), the verified share and the
planning time (ms, median / p99, one request at a time, failures included).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.trajectory import cost
from planners.optimal import OptimalPlanner
from planners.problem import Problem
from training.bench import peers
from training.bench.peers import JERK_MAX

QUINTIC = "quintic, global"
SPLINE = "spline, global"
RUCKIG, RUCKIG_SCALED, TOPPRA_STRAIGHT = peers.RUCKIG, peers.RUCKIG_SCALED, peers.TOPPRA_STRAIGHT
TOPPRA_QUINTIC = peers.TOPPRA_OPTIMUM
METHODS = (QUINTIC, SPLINE, RUCKIG, RUCKIG_SCALED, TOPPRA_STRAIGHT, TOPPRA_QUINTIC)


def _timed(fn: Callable[..., Any], *args: Any) -> tuple[Any, float]:
    """``fn(*args)`` and its wall time (ms)."""
    t0 = time.perf_counter()
    out = fn(*args)
    return out, 1e3 * (time.perf_counter() - t0)


def score(
    set_name: str,
    problems: list[Problem],
    fa: np.ndarray,
    quintic: OptimalPlanner,
    spline: OptimalPlanner,
    toppra_inputs: int = 100,
) -> list[dict[str, Any]]:
    """One row per method on ``problems``, as :func:`markdown` prints them.

    Parameters
    ----------
    set_name : str
        Name of the request set (the table's first column).
    problems : list of Problem
        The requests (at the set's beta).
    fa : numpy.ndarray
        The quintic global optimum's F of each request (NaN where none verified), shape (n,).
    quintic, spline : OptimalPlanner
        The two families' planners, with the same model, limits and tf_min; ``quintic`` also
        supplies the verifier of the peers.
    toppra_inputs : int
        TOPP-RA runs on the first this many rest-to-rest requests.

    Returns
    -------
    list of dict
        Keys ``set``, ``method``, ``ratio`` (tf / bound of the verified beta-1 motions),
        ``rel_f`` (F / Fa - 1 in %, where both exist), ``verified`` (bool per attempt),
        ``ms`` (planning times), ``n`` (requests attempted), ``vm`` (True for a planner family
        whose NLP ran in casadi's virtual machine, not compiled: its times are the VM's).
    """
    rows: dict[str, dict[str, Any]] = {
        m: {"set": set_name, "method": m, "ratio": [], "rel_f": [], "verified": [], "ms": [], "vm": False}
        for m in METHODS
    }
    rows[QUINTIC]["vm"], rows[SPLINE]["vm"] = not quintic.nlp.compiled, not spline.nlp.compiled
    verifier = quintic.verifier
    rest = 0
    for i, pb in enumerate(tqdm(problems, desc=f"peers ({set_name})", leave=False)):
        one = pb.replace(beta=1.0)
        lb = peers.lower_bound(one)
        rq1 = quintic.solve(one)
        for method, planner in ((QUINTIC, quintic), (SPLINE, spline)):
            res1 = rq1 if planner is quintic else planner.solve(one)
            res, ms = _timed(planner.solve, pb)
            row = rows[method]
            row["ms"].append(ms)
            row["verified"].append(bool(res1.feasible))
            if res1.feasible:
                row["ratio"].append(res1.trajectory.tf / lb)
            if res.feasible and np.isfinite(fa[i]):
                row["rel_f"].append(100.0 * (res.cost / fa[i] - 1.0))
        toppra = not np.any(pb.qd0 != 0) and rest < toppra_inputs  # TOPP-RA: rest-to-rest requests only
        rest += toppra
        optimum = rq1.trajectory if rq1.feasible else None
        for method, traj, ms in peers.run_peers(one, quintic, optimum, toppra=toppra):
            ver = peers.record(rows[method], verifier, traj, ms, one, lb)  # the beta-1 motion, priced at pb's beta
            if ver is not None and np.isfinite(fa[i]):
                rows[method]["rel_f"].append(100.0 * (cost(pb.beta, pb.alpha, traj.tf, ver.power) / float(fa[i]) - 1.0))
    out = []
    for r in rows.values():
        r["n"] = len(r["verified"])
        if r["n"]:
            out.append(r)
    return out


def _q(values: list[float], q: float, fmt: str = ".3f") -> str:
    return format(float(np.percentile(values, q)), fmt) if values else "-"


def _sample_text(counts: dict[str, tuple[int, int]] | None) -> str:
    """The header's sentence on which requests of each set the peers ran."""
    if not counts:
        return ""
    if all(used == total for used, total in counts.values()):
        return "Every request of each set. "
    parts = [f"{used} of the {total} {name} requests" for name, (used, total) in counts.items()]
    return (
        "A small sample: "
        + " and ".join(parts)
        + ", evenly spaced over each set (request i (n - 1) // (N - 1) of n for i = 0 .. N - 1, the first and the "
        "last included); the full comparison runs them on every request. "
    )


def markdown(rows: list[dict[str, Any]], toppra_inputs: int, counts: dict[str, tuple[int, int]] | None = None) -> str:
    """The peers' table, with its header.

    Parameters
    ----------
    rows : list of dict
        :func:`score`'s rows.
    toppra_inputs : int
        TOPP-RA's share of the requests (as given to :func:`score`).
    counts : dict, optional
        Set name -> (requests the peers ran on, requests of the set), stated in the header.
    """
    vm = sorted({r["method"] for r in rows if r.get("vm")})
    vm_text = (
        f"Planning times marked (VM): {', '.join(repr(m) for m in vm)} ran in casadi's virtual machine (its C "
        "library not compiled yet, and this run did not compile it: `--no-spline-compile`, part of `--quick`; "
        "compiled, it plans a few times faster). "
        if vm
        else ""
    )
    lines = [
        "Peers, on the same requests and through the same verifier (its keep-out included where the request "
        f"has one). {_sample_text(counts)}'tf / bound': each method's verified motion at beta = 1 (the same "
        "request, time-optimal) against the per-joint bang-bang bound under speed and acceleration alone, which "
        "nothing beats. "
        "'F vs Fa': F at the set's own beta against the quintic's global optimum Fa, signed (negative: better "
        "than the quintic); the planner's families solve at that beta, the peers have no power objective and "
        "are priced by their time-optimal motion. Ruckig's jerk limit is its own setting, "
        f"{JERK_MAX:g} rad/s^3. TOPP-RA: rest-to-rest requests only, the first {toppra_inputs} such requests of "
        "those above in each set. "
        "'verified': share of the attempts whose beta-1 motion passes; planning time: ms, one request at a "
        "time, failures included (the planner's families at the set's beta; Ruckig scaled includes its "
        "verifications, TOPP-RA its conversion). " + vm_text + "\n",
        "| requests | method | tf / bound, median | p90 | F vs Fa (%), median | max | verified | planning ms, "
        "median / p99 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ver = f"{100 * np.mean(r['verified']):.1f} % of {r['n']}"
        ms = f"{np.median(r['ms']):.2f} / {np.percentile(r['ms'], 99):.2f}" + (" (VM)" if r.get("vm") else "")
        rel = "reference" if r["method"] == QUINTIC else f"{_q(r['rel_f'], 50, '+.2f')} | {_q(r['rel_f'], 100, '+.2f')}"
        if r["method"] == QUINTIC:
            rel += " | reference"
        lines.append(
            f"| {r['set']} | {r['method']} | {_q(r['ratio'], 50)} | {_q(r['ratio'], 90)} | {rel} | {ver} | {ms} |"
        )
    return "\n".join(lines)
