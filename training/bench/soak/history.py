"""History independence: what the long run kept of a re-run block, and which of its items a fresh process changes."""

from __future__ import annotations

from typing import Any

import numpy as np

#: two parameter vectors C are "equal" when every entry agrees to this (absolute, or relative above 1)
PARAMS_TOL = 1e-9
#: cost of an episode: equal to this relative tolerance
COST_TOL = 1e-9
#: length of the paper's parameter vector C = (c2_1, c3_1, c2_2, c3_2, c2_3, c3_3, tf)
N_PARAMS = 7


def same_params(a: Any, b: Any, tol: float = PARAMS_TOL) -> tuple[bool, float]:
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


def kept_requests(n: int) -> dict[str, np.ndarray]:
    """Preallocated arrays for the status, reason and C of the ``n`` requests of a re-run block."""
    return {
        "status": np.empty(n, dtype=object),
        "reason": np.empty(n, dtype=object),
        "params": np.full((n, N_PARAMS), np.nan),
        "has_params": np.zeros(n, dtype=bool),
    }


def keep(kept: dict[str, np.ndarray], j: int, rec: dict[str, Any]) -> None:
    """Store ``rec``'s status and C in row ``j`` of the preallocated arrays of a re-run block."""
    kept["status"][j] = rec["status"]
    kept["reason"][j] = rec["reason"]
    if rec["params"] is not None:
        if len(rec["params"]) != N_PARAMS:
            raise RuntimeError(f"expected {N_PARAMS} parameters C; got {len(rec['params'])}")
        kept["params"][j] = rec["params"]
        kept["has_params"][j] = True


def compare_requests(
    kept: dict[str, np.ndarray], recs: list[dict[str, Any]], first: int
) -> tuple[list[dict[str, Any]], list[float], dict[str, Any]]:
    """One re-run block of requests from ``first``, long-run ``kept`` against fresh ``recs``: (the history failures,
    the fresh latencies (ms), ``{"max_param_diff": the largest C difference}`` for the fresh table)."""
    failures = []
    max_diff = 0.0
    for j, fr in enumerate(recs):
        long_params = kept["params"][j] if kept["has_params"][j] else None
        same, diff = same_params(long_params, fr["params"])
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
    return failures, [r["ms"] for r in recs], {"max_param_diff": max_diff}


def same_episode(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two episode records agree: success, violation counts, steps, and cost to :data:`COST_TOL`."""
    same_cost = a["cost"] == b["cost"] or abs(a["cost"] - b["cost"]) <= COST_TOL * max(1.0, abs(a["cost"]))
    same_counts = a["violations"] == b["violations"] and a["steps"] == b["steps"]
    return a["success"] == b["success"] and same_counts and same_cost


def compare_episodes(
    kept: list[dict[str, Any]], recs: list[dict[str, Any]], first: int
) -> tuple[list[dict[str, Any]], np.ndarray, dict[str, Any]]:
    """One re-run block of episodes; as :func:`compare_requests` (no entries for the fresh table)."""
    keys = ("success", "cost", "steps")  # each as long_KEY and fresh_KEY
    failures = [
        {"seed": lr["seed"], **{f"{run}_{k}": r[k] for k in keys for run, r in (("long", lr), ("fresh", fr))}}
        for lr, fr in zip(kept, recs, strict=True)
        if not same_episode(lr, fr)
    ]
    return failures, np.concatenate([np.asarray(r["latencies"], float) for r in recs]), {}
