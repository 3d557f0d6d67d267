"""``hfm calibrate-stretch``: fit the conservative output of a network for every beta on a validation draw.

The optima of time-weighted objectives lie on the limits, so about half of a good network's
predictions land just outside them. The conservative output
(:data:`planners.predictors.neural.STRETCH_KEY`) runs each prediction k times slower on the same
normalised path (:meth:`hfm_env.trajectory.Quintic.stretched`), k the larger of

* the least k that brings the end acceleration |qdd(tf)| within a_s (closed form, per request:
  the limit the predictions miss most), and
* k(beta), piecewise linear on :data:`BETA_GRID`: at each grid beta, the ``level``-quantile over
  the validation requests of the least k that makes the (end-guarded) prediction pass the
  verifier (k = 1 where it passes as predicted; requests that no k up to :data:`K_MAX`
  makes feasible count as unreachable). The smallest k that reaches the level: the least
  cost for that feasibility.

The validation requests never include a benchmark's: at rest, :func:`training.requests.draw_rest_to_rest`
with :data:`training.seeds.BETA_CALIBRATION_SEED` (q0 from SE, qc from SC, t_max uniform in the
network's range); re-planning, the reference policy's requests in HFM-v0 episodes from
:data:`training.seeds.REPLAN_CALIBRATION_SEED` (approach and settle alike), each at every grid beta.
The calibration and how it was fitted go into the checkpoint's metadata; the weights are unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time
from typing import Any

import numpy as np

from hfm_env.trajectory import QUINTIC
from planners.optimal import OptimalPlanner
from planners.predictors.neural import END_DIRECTION, END_GUARDS, STRETCH_KEY, NeuralPredictor
from planners.problem import Problem
from training.config import check_range, option
from training.requests import validation_requests

#: the betas at which k is fitted (-)
BETA_GRID = tuple(i / 8 for i in range(9))
#: the default share of the validation requests whose prediction the calibration makes feasible
LEVEL = 0.8
#: the largest stretch searched
K_MAX = 2.0
#: the gain in the share feasible at k = 1 (of the validation requests at a grid beta) from which the
#: kinematic guard is applied (from the grid beta below on)
KIN_GAIN = 0.005
#: bisection steps of the least stretch (K_MAX - 1) / 2^steps: 0.0002 with 12
STEPS = 12


def _guarded(
    pred: NeuralPredictor, a_s: float | None, end: str | None, direction: Any, kinematic: dict | None
) -> NeuralPredictor:
    """``pred`` holding the guards only (k = 1 at every beta), not applied: the base the fit stretches."""
    cal = {"beta": [0.0, 1.0], "k": [1.0, 1.0], "a_s": a_s, "end": end, "direction": list(direction)}
    cal["kinematic"] = kinematic
    return dataclasses.replace(pred, meta={**pred.meta, STRETCH_KEY: cal}, stretch=False)


def least_stretch(
    planner: OptimalPlanner, pred: NeuralPredictor, problem: Problem, k_max: float = K_MAX, steps: int = STEPS
) -> float:
    """The least k in [1, ``k_max``] whose stretched prediction (end guard included) passes the verifier.

    ``pred``: the network holding the end guard only, not applied (:func:`_guarded`). 1 where the prediction
    passes as predicted, ``inf`` where none up to ``k_max`` (or t_max) does; bisection (feasibility
    is taken as monotone in k).
    """
    pb = problem
    x = pred._one_features(pb.q0, pb.qc, pb.qd0, pb.t_max, pb.beta)
    z = QUINTIC.from_params(pred.predict(pb.q0, pb.qc, qd0=pb.qd0, t_max=pb.t_max, beta=pb.beta))

    def ok(k: float) -> bool:
        zk = z.copy()
        pred._conserve(zk, x, k, pb.t_max, pred._kin)
        return planner.verify(pb, zk).feasible

    if ok(1.0):
        return 1.0
    hi = min(k_max, pb.t_max / z[-1])
    if hi <= 1.0 or not ok(hi):
        return float("inf")
    lo = 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def fit_k(ks: np.ndarray, level: float) -> float:
    """The least k that makes a share ``level`` of the requests feasible (their least stretches ``ks``).

    Where the unreachable requests (``inf``) leave the level out of reach, the ``level``-quantile of
    the reachable ones: stretching does not help the others.
    """
    ks = np.asarray(ks, dtype=float)
    fin = np.sort(ks[np.isfinite(ks)])
    if not len(fin):
        return 1.0
    pool = np.sort(ks) if np.mean(np.isfinite(ks)) >= level else fin
    i = max(math.ceil(level * len(pool) - 1e-9) - 1, 0)  # the least k with a share >= level of pool at most k
    return float(max(1.0, pool[i]))


@dataclasses.dataclass(frozen=True)
class CalibrateConfig:
    """``hfm calibrate-stretch``'s settings.

    Attributes
    ----------
    model : str or pathlib.Path
        A time-scaled quintic network with beta among its inputs.
    out : str or pathlib.Path, optional
        The checkpoint to write (the same weights, the calibration in its metadata; default: ``model``).
    replan : bool
        Fit on re-planning requests (the reference policy's, in HFM-v0 episodes; the planner of the
        re-planning databases, tf >= 0.1 s) instead of rest-to-rest draws.
    seed : int, optional
        Sampler seed (default :data:`training.seeds.BETA_CALIBRATION_SEED`) or first episode
        (default :data:`training.seeds.REPLAN_CALIBRATION_SEED`).
    level : float
        The share of the validation requests at each grid beta whose prediction must pass (in (0, 1]).
    end : {"project", "stretch", "none"}
        How each prediction's end acceleration is brought within a_s (closed form): its shape
        projected onto the bound (default), the prediction stretched until it is, or not at all
        (``"none"`` or None).
    kinematic : bool
        Also stretch each prediction until its sampled joint speed and acceleration peaks are
        within the model's limits (the kinematic guard).
    direction : (float, float)
        The direction (u2, u3) of the projection (6 u2 + 2 u3 = 1).
    grid : tuple of float
        The betas of the fit (from 0 to 1, increasing).
    """

    model: str | pathlib.Path = option(
        help="checkpoint of a time-scaled network with beta among its inputs", required=True
    )
    out: str | pathlib.Path | None = option(None, "checkpoint to write (default: --model itself)")
    replan: bool = option(False, "fit on the reference policy's re-planning requests (HFM-v0 episodes)")
    n: int | None = option(None, "rest-to-rest inputs (default 200) or --replan episodes (20)")
    seed: int | None = option(
        None, "sampler seed or first episode (default: training.seeds.BETA_CALIBRATION_SEED / REPLAN_CALIBRATION_SEED)"
    )
    level: float = option(LEVEL, "feasible share to reach at each beta (default %(default)s)")
    end: str | None = option(
        "project", "the end-acceleration guard (default %(default)s)", choices=[g or "none" for g in END_GUARDS]
    )
    kinematic: bool = option(True, "leave out the joint speed/acceleration guard")
    direction: Any = END_DIRECTION
    grid: tuple[float, ...] = BETA_GRID

    def __post_init__(self) -> None:
        if not 0.0 < self.level <= 1.0:
            raise ValueError(f"--level must be in (0, 1]; got {self.level!r}")
        check_range(self, "n")


def _setup(config: CalibrateConfig) -> dict[str, Any]:
    """Set-up: the planner, the network (its conservative output off), the guards and the validation requests."""
    from hfm_env.settings import TF_RANGE
    from planners.optimal import default_planner
    from planners.problem import PlannerConfig
    from training.seeds import BETA_CALIBRATION_SEED, REPLAN_CALIBRATION_SEED

    c = config
    planner = OptimalPlanner(config=PlannerConfig(tf_min=TF_RANGE[0])) if c.replan else default_planner()
    base = NeuralPredictor.load(pathlib.Path(c.model), planner.params, stretch=False)
    n = (20 if c.replan else 200) if c.n is None else int(c.n)
    seed = (REPLAN_CALIBRATION_SEED if c.replan else BETA_CALIBRATION_SEED) if c.seed is None else int(c.seed)
    end = None if c.end == "none" else c.end
    a_s = float(planner.config.a_s) if end is not None else None
    kin = None
    if c.kinematic:
        kin = {"qd_max": planner.params.qd_max.tolist(), "qdd_max": planner.params.qdd_max.tolist()}
    return {
        "planner": planner,
        "base": base,
        "n": n,
        "seed": seed,
        "end": end,
        "a_s": a_s,
        "kin": kin,
        "guarded": _guarded(base, a_s, end, c.direction, kin),
        "requests": validation_requests(base, n, seed, c.replan),
    }


def _least_stretches(config: CalibrateConfig, s: dict[str, Any]) -> dict[str, Any]:
    """Run: at each grid beta, each request's least stretch with the end guard alone and with the kinematic guard
    too, and the share feasible as predicted; where the kinematic guard starts (``s["kin"]``, None: nowhere)."""
    planner, base, kin = s["planner"], s["base"], s["kin"]
    plain = _guarded(base, s["a_s"], s["end"], config.direction, None)
    least_end, least_kin, raw_ok = [], [], []
    for b in config.grid:
        problems = [pb.replace(beta=float(b)) for pb in s["requests"]]
        least_end.append(np.array([least_stretch(planner, plain, pb) for pb in problems]))
        least_kin.append(
            np.array([least_stretch(planner, s["guarded"], pb) for pb in problems]) if kin else least_end[-1]
        )
        raw_ok.append(round(100.0 * _share_raw(planner, base, problems), 1))
    # the kinematic guard from the grid beta below the first one where it makes more requests feasible at k = 1
    # (it costs time; where the limits it guards are far, it does nothing)
    gains = [np.mean(least_kin[i] == 1.0) - np.mean(least_end[i] == 1.0) for i in range(len(config.grid))]
    first = next((i for i, g in enumerate(gains) if g > KIN_GAIN), None)
    if kin is not None:
        if first is None:  # it helps nowhere: left out
            s["kin"] = None
        else:
            kin["from_beta"] = float(config.grid[max(first - 1, 0)])
    return {"end": least_end, "kin": least_kin, "raw_ok": raw_ok}


def calibrate(config: CalibrateConfig) -> dict[str, Any]:
    """Fit ``meta["stretch"]`` of the checkpoint ``config.model``; write it to ``config.out`` (default: the model).

    Returns
    -------
    dict
        The calibration written (``beta``, ``k``, ``a_s``, ``fit``).
    """
    from training.train_regressor import SETTLE_DQ, SETTLE_T_MAX, settle_rows

    s = _setup(config)
    requests, base, grid, level = s["requests"], s["base"], config.grid, config.level
    t0 = time.perf_counter()
    least = _least_stretches(config, s)
    kin = s["kin"]
    x = np.array([s["guarded"]._one_features(pb.q0, pb.qc, pb.qd0, pb.t_max, 0.0) for pb in requests])
    settle = settle_rows(x, base.inputs)
    groups = {"other": ~settle, "settle": settle} if 10 <= settle.sum() < len(settle) else {"other": settle | ~settle}
    ks: dict[str, list[float]] = {g: [] for g in groups}
    guard_ok, fit_ok = [], []
    for i, b in enumerate(grid):
        chosen = least["kin"][i] if kin is not None and b >= kin["from_beta"] else least["end"][i]
        reach = np.zeros(len(chosen), dtype=bool)
        for g, rows in groups.items():
            ks[g].append(fit_k(chosen[rows], level))
            reach[rows] = chosen[rows] <= ks[g][-1]
        guard_ok.append(round(100.0 * float(np.mean(chosen == 1.0)), 1))
        fit_ok.append(round(100.0 * float(np.mean(reach)), 1))
        kk = ", ".join(f"{g} {v[-1]:.4f}" for g, v in ks.items())
        print(
            f"beta {b:g}: k {kk}; feasible raw {least['raw_ok'][i]:.1f} %, guarded {guard_ok[-1]:.1f} % "
            f"(end guard alone {100.0 * np.mean(least['end'][i] == 1.0):.1f} %), calibrated {fit_ok[-1]:.1f} % "
            f"({len(chosen)} requests, {int(settle.sum())} settle; {np.isinf(chosen).sum()} beyond k {K_MAX:g})",
            flush=True,
        )
    if kin is not None:
        print(f"kinematic guard from beta {kin['from_beta']:g}")
    fit = {
        "requests": "replanning episodes" if config.replan else "rest-to-rest draw",
        "n": len(requests),
        "seed": s["seed"],
        "episodes" if config.replan else "inputs": s["n"],
        "level": level,
        "k_max": K_MAX,
        "feasible_raw": least["raw_ok"],
        "feasible_guarded": guard_ok,
        "feasible_calibrated": fit_ok,
        "settle_requests": int(settle.sum()),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    cal = {
        "beta": [float(b) for b in grid],
        "k": [round(k, 6) for k in ks["other"]],
        "a_s": s["a_s"],
        "end": s["end"],
        "direction": [float(u) for u in config.direction],
        "kinematic": kin,
        "settle": None
        if "settle" not in ks
        else {"t_max": SETTLE_T_MAX, "dq": SETTLE_DQ, "k": [round(k, 6) for k in ks["settle"]]},
        "fit": fit,
    }
    out = pathlib.Path(config.model if config.out is None else config.out)
    dataclasses.replace(base, meta={**base.meta, STRETCH_KEY: cal}, stretch=True).save(out)
    print(f"wrote {out} (meta['{STRETCH_KEY}'])")
    return cal


def _share_raw(planner: OptimalPlanner, pred: NeuralPredictor, problems: list[Problem]) -> float:
    """The share of ``problems`` whose uncalibrated prediction passes the verifier."""
    ok = 0
    for pb in problems:
        c = pred.predict(pb.q0, pb.qc, qd0=pb.qd0, t_max=pb.t_max, beta=pb.beta)
        ok += planner.verify(pb, QUINTIC.from_params(c)).feasible
    return ok / len(problems)


def describe(cal: dict[str, Any] | None) -> str:
    """One sentence on a network's conservative output (its ``meta["stretch"]``), for a benchmark's header."""
    if cal is None:
        return "Predictions as the network gives them (no conservative output in the checkpoint). "
    fit = cal.get("fit", {})
    guards = []
    if cal.get("end") == "project":
        guards.append("the end acceleration projected onto |qdd(tf)| <= a_s")
    elif cal.get("end") == "stretch":
        guards.append("stretched until |qdd(tf)| <= a_s")
    if cal.get("kinematic") is not None:
        guards.append(
            "stretched until the sampled joint speed and acceleration peaks are within limits (at beta >= "
            f"{cal['kinematic'].get('from_beta', 0.0):g})"
        )
    ks = ", ".join(f"{b:g}: {k:.4g}" for b, k in zip(cal["beta"], cal["k"], strict=True))
    where = (
        f"{fit.get('n', '?')} {fit.get('requests', 'requests')} (seed {fit.get('seed', '?')})"
        if fit
        else "an unrecorded draw"
    )
    return (
        "Predictions: the checkpoint's conservative output (meta['stretch'], hfm calibrate-stretch): each prediction "
        f"{'; '.join(guards) or 'as given'}, and run k(beta) times slower on the same normalised path "
        f"(k at beta {ks}; piecewise linear), k fitted on {where}, disjoint from this benchmark's requests, "
        f"as the least k that makes {100 * fit.get('level', float('nan')):g} % of them feasible at each beta. "
    )
