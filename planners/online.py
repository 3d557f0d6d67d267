"""The paper's online method as a planner: predict from the database, refine, verify, fall back.

Stages and their times (the paper's Table 6 names):

* TR, ``predict``: the regression's C for (q0, qc);
* TO, ``refine``: ``"none"`` (verify the prediction as it is), ``"feasibility"``
  (the paper's Eq. 27) or ``"full"`` (full objective, warm-started);
* TT, ``total``: everything, verification included.

Whatever the path, the result has passed continuous-time verification or is
reported infeasible. ``path`` says which stage produced it: ``"predict"``,
``"refine"``, ``"fallback"`` (the refined result failed; the global solve was
used) or ``"none"`` (nothing feasible).
"""

from __future__ import annotations

import pathlib
import time
from typing import Any

from hfm_checkpoints import path as checkpoint

from planners.database import Database, load
from planners.domain import Domain, domain_of
from planners.evaluate import check_mode, refine_prediction
from planners.optimal import OptimalPlanner, PlanResult, Status, default_planner
from planners.problem import Problem
from planners.predictors.base import Predictor, check_predictor
from planners.predictors.regression import make_predictor

#: the shipped default database
DEFAULT_DB = checkpoint("db_100x25.npz")


class OnlinePlanner:
    """Database regression + refinement, every output verified.

    Parameters
    ----------
    predictor : Predictor or NeuralPredictor
        A fitted predictor (see :func:`planners.predictors.regression.make_predictor` and
        :class:`planners.predictors.neural.NeuralPredictor`).
    refine : {"none", "feasibility", "full"}
        Refinement of the prediction.
    planner : OptimalPlanner, optional
        Supplies the refinement, the verifier and the fallback global solve.
    fallback : bool
        Run the global solve when the refined prediction fails verification.
    strict : bool
        Refuse (``ValueError``) a request whose beta or alpha is not the one the
        predictor's database was built for (:class:`planners.domain.Domain`). Set it
        to False only where the mismatch is intended and stated (e.g. a soak over
        random beta).

    Raises
    ------
    ValueError
        A predictor whose parameters the planner cannot take (a spline predictor with a
        quintic planner; :meth:`planners.domain.Domain.check_planner`), naming both families.
        A quintic predictor with a spline planner is accepted: its C is refined as the same motion.

    Attributes
    ----------
    domain : Domain or None
        What the predictor was built for (``None``: it needs no database).
    """

    def __init__(
        self,
        predictor: Predictor,
        refine: str = "feasibility",
        planner: OptimalPlanner | None = None,
        fallback: bool = True,
        strict: bool = True,
    ) -> None:
        self.predictor = check_predictor(predictor)
        self.refine_mode = check_mode(refine)
        self.planner = planner or default_planner()
        self.fallback = fallback
        self.strict = bool(strict)
        self.domain: Domain | None = domain_of(predictor)
        if self.domain is not None:
            self.domain.check_planner(self.planner)

    @classmethod
    def from_database(
        cls,
        db: Database | str | pathlib.Path | None = None,
        method: str = "knn",
        refine: str = "feasibility",
        planner: OptimalPlanner | None = None,
        strict: bool = True,
        **kwargs: Any,
    ) -> OnlinePlanner:
        """Load a database (default: the shipped 100 x 25), fit a predictor, wrap it.

        Parameters
        ----------
        db : Database, str or pathlib.Path, optional
            The database or its file.
        method : {"knn", "k0kc", "lwr"}
            Regression method.
        refine : {"none", "feasibility", "full"}
            Refinement mode.
        planner : OptimalPlanner, optional
            Refinement / verification / fallback planner.
        strict : bool
            See :class:`OnlinePlanner`.
        **kwargs
            ``k``, ``k0``, ``kc``, ``lam`` of :func:`planners.predictors.regression.make_predictor`.
        """
        pl = planner or default_planner()
        if not isinstance(db, Database):
            db = load(DEFAULT_DB if db is None else db, params=pl.params)
        return cls(make_predictor(method, **kwargs).fit(db), refine=refine, planner=pl, strict=strict)

    def plan(self, problem: Problem) -> PlanResult:
        """Predict, refine, verify and, if needed, fall back.

        Parameters
        ----------
        problem : Problem
            The request.

        Returns
        -------
        PlanResult
            With ``timing_ms`` = ``predict``, ``refine``, ``total`` (ms) and ``path``
            set in :attr:`PlanResult.method` as ``"<method> / <path>"``.

        Raises
        ------
        ValueError
            With ``strict``, a request of another beta or alpha than the predictor's
            database (naming both values).
        """
        if self.strict and self.domain is not None:
            self.domain.check(problem)
        t0 = time.perf_counter()
        guess = self.predictor.predict(**problem.query())
        t_pred = time.perf_counter()
        res = refine_prediction(self.planner, problem, guess, self.refine_mode)
        t_ref = time.perf_counter()
        path = "predict" if self.refine_mode == "none" else "refine"
        if res is None or not res.feasible:
            path = "none"
            if self.fallback:
                res = self.planner.solve(problem)
                path = "fallback" if res.feasible else "none"
            elif res is None:
                res = PlanResult(Status.INFEASIBLE, False, problem, reason="the prediction is not a valid trajectory")
        t1 = time.perf_counter()
        res.timing_ms = {"predict": 1e3 * (t_pred - t0), "refine": 1e3 * (t_ref - t_pred), "total": 1e3 * (t1 - t0)}
        res.method = f"{self.predictor.name} ({self.refine_mode}) / {path}"
        res.path = path
        return res
