"""The one loop of the project: predict, then verify or refine, then score.

:func:`refine_prediction` is the step every consumer shares (the online planner, the
benchmarks): a predicted C is verified as it is (``"none"``), or refined by the
feasibility problem (``"feasibility"``, the paper's Eq. 27) or by the warm-started full
problem (``"full"``); every returned trajectory has been through the verifier.
:func:`evaluate` runs it over a list of requests and returns, per request, the cost of
the verified result and the times of each stage, failures included.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.nlp import RawSolution
from planners.optimal import OptimalPlanner, PlanResult, Status
from planners.predictors.base import Predictor
from planners.problem import REFINE_MODES, Problem, stacked


def check_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`planners.problem.REFINE_MODES` (ValueError otherwise)."""
    if mode not in REFINE_MODES:
        raise ValueError(f"refine must be one of {list(REFINE_MODES)}; got {mode!r}")
    return mode


def is_trajectory(params: Any) -> bool:
    """Whether a predicted C can be a trajectory at all: finite, with tf > 0 (s)."""
    c = np.asarray(params, dtype=float)
    return bool(np.all(np.isfinite(c)) and c[-1] > 0)


def refine_prediction(planner: OptimalPlanner, problem: Problem, params: Any, mode: str) -> PlanResult | None:
    """The verified result of a predicted C: as predicted, or refined.

    Parameters
    ----------
    planner : OptimalPlanner
        Supplies the refinement and the verifier.
    problem : Problem
        The request.
    params : array_like
        The predicted parameters, SI: the planner's family's, or the paper's C (7,) for a
        family that contains the quintic (:meth:`hfm_env.trajectory.TrajectoryFamily.adopt`).
    mode : {"none", "feasibility", "full"}
        ``"none"``: verify the prediction as it is; ``"feasibility"``: the paper's
        feasibility refinement (Eq. 27); ``"full"``: the full objective, warm-started.

    Returns
    -------
    PlanResult or None
        None when ``params`` is not a trajectory (non-finite, or tf <= 0). Its
        ``feasible`` is the verifier's verdict.
    """
    if not is_trajectory(params):
        return None
    params = planner.family.adopt(params, problem.q0, problem.qd0, problem.qc)  # a quintic C into the family
    if mode == "none":
        z = planner.family.from_params(params)
        raw = RawSolution(z, float("nan"), np.zeros(0), np.zeros(0), True, "prediction", 0, 0.0)
        return planner.make_result(problem, raw, planner.verify(problem, z), Status.FEASIBLE, "prediction", {}, 0)
    return planner.refine(problem, params, mode=check_mode(mode))


@dataclass(frozen=True)
class Scores:
    """Per-request outcome of :func:`evaluate` (arrays of the requests' length).

    Attributes
    ----------
    cost : numpy.ndarray
        F of the verified result (NaN where none is verified).
    raw_feasible : numpy.ndarray
        Whether the prediction itself passes the verifier (False where not measured).
    predict_ms, refine_ms : numpy.ndarray
        Time of the prediction (TR) and of the refinement with its verification (TO), ms.
    """

    cost: np.ndarray
    raw_feasible: np.ndarray
    predict_ms: np.ndarray
    refine_ms: np.ndarray

    @property
    def total_ms(self) -> np.ndarray:
        """TT = TR + TO (ms)."""
        return self.predict_ms + self.refine_ms


def evaluate(
    planner: OptimalPlanner,
    predictor: Predictor,
    problems: list[Problem],
    mode: str,
    batch: bool = False,
    raw: bool = False,
) -> Scores:
    """Predict, verify or refine and score every request.

    Nothing falls back to the global solve: a request without a verified result scores a NaN cost.

    Parameters
    ----------
    planner : OptimalPlanner
        Refinement and verification.
    predictor : Predictor
        Any fitted predictor.
    problems : list of Problem
        The requests.
    mode : {"none", "feasibility", "full"}
        See :func:`refine_prediction`.
    batch : bool
        Predict all requests in one vectorised call (then ``predict_ms`` is the call's time
        shared equally); otherwise one call per request, each timed.
    raw : bool
        Also verify each prediction as it is (not timed); with ``mode="none"`` that is the
        result itself.

    Returns
    -------
    Scores
    """
    check_mode(mode)
    n = len(problems)
    cost, raw_ok = np.full(n, np.nan), np.zeros(n, dtype=bool)
    tr, to = np.zeros(n), np.zeros(n)
    guesses: Any = None
    if batch and n:
        t0 = time.perf_counter()
        guesses = predictor.predict(**stacked([p.query() for p in problems]))
        tr[:] = 1e3 * (time.perf_counter() - t0) / n
    for i, pb in enumerate(problems):
        t0 = time.perf_counter()
        if guesses is None:
            c = np.asarray(predictor.predict(**pb.query()), dtype=float)
            tr[i] = 1e3 * (time.perf_counter() - t0)
        else:
            c = np.asarray(guesses[i], dtype=float)
        t1 = time.perf_counter()
        res = refine_prediction(planner, pb, c, mode)
        to[i] = 1e3 * (time.perf_counter() - t1)
        if res is not None and res.feasible:
            cost[i] = res.cost
        if mode == "none":
            raw_ok[i] = res is not None and res.feasible
        elif raw and res is not None:
            raw_ok[i] = planner.verify(pb, planner.family.from_params(c)).feasible  # not timed
    return Scores(cost, raw_ok, tr, to)
