"""What requests a predictor was built for, read from its database's metadata.

A database of optima (:mod:`planners.database`, either kind) holds optima of
one objective, F = beta alpha tf + (1 - beta) P (paper Eq. 8-9), for one beta and
alpha, and either one bound t_max with starts at rest (the paper's grid) or t_max
and qd0 as inputs (the re-planning database). A predictor built on it (the
classified regressions, a neural regressor trained on it) predicts optima of that
objective only. A database sampled over beta (:mod:`training.data.beta_db`) holds every
beta in [0, 1] of one alpha: a network trained on it takes beta as an input
(:attr:`Domain.beta` ``None``) and serves any beta in its range
(:attr:`Domain.beta_range`). :func:`domain_of` reads the settings back; :meth:`Domain.check`
raises a ``ValueError`` for a request of another objective (beta or alpha), and
:meth:`Domain.outside` names the request inputs the database never held (a t_max
other than its own, a start in motion), which a benchmark must state beside its
figures.

A predictor also predicts in one trajectory family, its database's
(:attr:`Domain.family`): :meth:`Domain.check_planner` refuses a planner that cannot take
its parameters (a spline prediction for a quintic planner), and accepts a quintic
prediction for a family that contains the quintic (the planner adopts it as the same
motion, :meth:`hfm_env.trajectory.TrajectoryFamily.adopt`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hfm_env.trajectory import PAPER_FAMILY, takes
from planners.problem import Problem

#: two settings are the same when they agree to this (beta and alpha are read from JSON)
_TOL = 1e-9


def _same(a: float, b: float) -> bool:
    return math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=_TOL)


def _within(x: float, interval: tuple[float, float]) -> bool:
    """Whether ``x`` lies in the closed ``interval`` (to ``_TOL``); False for NaN."""
    lo, hi = interval
    return lo - _TOL <= float(x) <= hi + _TOL


def _off(x: float, own: float | None, interval: tuple[float, float] | None) -> bool:
    """Whether ``x`` differs from the database's one value ``own``, or (``own`` None: an input) lies outside
    ``interval`` (None: not recorded, any value)."""
    if own is not None:
        return not _same(x, own)
    return interval is not None and not _within(x, interval)


@dataclass(frozen=True)
class Domain:
    """The requests a database-backed predictor was built for.

    Attributes
    ----------
    source : str
        Where the settings were read (a database or checkpoint file name).
    beta : float or None
        Weight of the time term (-); ``None``: beta is an input of the predictor, which then
        accepts any beta in :attr:`beta_range`.
    alpha : float
        Time-term scale (1/s).
    t_max : float or None
        The database's bound on tf (s); ``None``: t_max is an input of the predictor.
    moving : bool
        Whether the start speed qd0 is an input (else every start is at rest).
    family : str
        Trajectory family of the predictions (:data:`hfm_env.trajectory.FAMILIES`; the
        database's ``meta["planner"]["family"]``, ``"quintic"`` where absent).
    beta_range : (float, float) or None
        Where beta is an input: the interval of beta (-) the database was sampled over
        (``None``: [0, 1]).
    t_max_range : (float, float) or None
        Where t_max is an input and the database recorded it: the interval of t_max (s) it was
        sampled over (a bound outside it is named by :meth:`outside`, not refused).
    """

    source: str
    beta: float | None
    alpha: float
    t_max: float | None
    moving: bool
    family: str = "quintic"
    beta_range: tuple[float, float] | None = None
    t_max_range: tuple[float, float] | None = None

    @property
    def betas(self) -> tuple[float, float]:
        """The interval of beta (-) the predictor accepts: ``(beta, beta)``, or :attr:`beta_range` (default [0, 1])."""
        if self.beta is not None:
            return (self.beta, self.beta)
        return self.beta_range or (0.0, 1.0)

    def describe(self) -> str:
        """One line for table headers, e.g. ``db_100x25.npz: beta 0.5, alpha 10, t_max 2 s, at rest``.

        A family other than the quintic is named at the end (``..., at rest, spline family``);
        inputs are named with their ranges where recorded (``beta an input in [0, 1], ...,
        t_max an input in [2, 3] s``).
        """
        if self.beta is None:
            lo, hi = self.betas
            b = f"beta an input in [{lo:g}, {hi:g}]"
        else:
            b = f"beta {self.beta:g}"
        if self.t_max is not None:
            t = f"t_max {self.t_max:g} s"
        elif self.t_max_range is not None:
            t = f"t_max an input in [{self.t_max_range[0]:g}, {self.t_max_range[1]:g}] s"
        else:
            t = "t_max an input"
        start = "moving starts" if self.moving else "at rest"
        family = "" if self.family == PAPER_FAMILY else f", {self.family} family"
        return f"{self.source}: {b}, alpha {self.alpha:g}, {t}, {start}{family}"

    def check_planner(self, planner: Any) -> None:
        """Raise ``ValueError`` if ``planner`` cannot take the predictor's parameters.

        A planner takes predictions of its own family, and quintic predictions when its
        family contains the quintic (it has ``from_quintic``; the spline does).

        Parameters
        ----------
        planner : OptimalPlanner
            Its ``config.family`` names its family, ``family`` is the family itself.

        Raises
        ------
        ValueError
            Naming the predictor's family and the planner's.
        """
        have = str(planner.config.family)
        if takes(have, self.family):
            return
        raise ValueError(
            f"the predictor gives parameters of the {self.family!r} family ({self.describe()}), which a planner "
            f"of the {have!r} family cannot take; plan with PlannerConfig(family={self.family!r}) "
            f"(--family {self.family}), or use a predictor built on a {have!r} database"
        )

    def check(self, problem: Problem) -> None:
        """Raise ``ValueError`` if the objective of the request ``problem`` is not the one the predictor was built for.

        Raises
        ------
        ValueError
            ``beta`` or ``alpha`` differs from the database's (naming both values); for a
            predictor that takes beta as an input, a beta outside :attr:`betas` (naming the range).
        """
        self.check_objective(problem.beta, problem.alpha)

    def check_objective(self, beta: float, alpha: float) -> None:
        """:meth:`check` for an objective given by its weights (beta: -, alpha: 1/s)."""
        got_beta = float(beta)
        if self.beta is None and not _within(got_beta, self.betas):  # NaN is refused too
            lo, hi = self.betas
            raise ValueError(
                f"beta = {got_beta!r} is outside what the predictor was built for: {self.describe()} "
                f"(allowed beta: [{lo!r}, {hi!r}])"
            )
        for name, got, want in (("beta", got_beta, self.beta), ("alpha", float(alpha), self.alpha)):
            if want is not None and not _same(got, want):  # beta None: an input, checked above
                raise ValueError(
                    f"{name} = {got!r} is outside what the predictor was built for: {self.describe()} "
                    f"(allowed {name}: {want!r}); use a predictor built for {name} = {got!r}, or "
                    "evaluate it at its own setting"
                )

    def outside(self, problem: Problem) -> list[str]:
        """The inputs of the request ``problem`` the database never held (empty when it is inside).

        Among ``"beta"`` (another beta, or one outside :attr:`beta_range` where beta is an input),
        ``"alpha"``, ``"t_max"`` (a bound other than the database's own, or one outside
        :attr:`t_max_range` where t_max is an input) and ``"qd0"`` (a start in motion for a
        rest-to-rest database), in that order.
        """
        off = {
            "beta": _off(problem.beta, self.beta, self.betas),
            "alpha": not _same(problem.alpha, self.alpha),
            "t_max": _off(problem.t_max, self.t_max, self.t_max_range),
            "qd0": not self.moving and bool(np.any(np.asarray(problem.qd0) != 0.0)),
        }
        return [name for name, out in off.items() if out]


def domain_of(predictor: Any) -> Domain | None:
    """The domain of a predictor, or ``None`` for one that needs no database (e.g. min-jerk).

    Parameters
    ----------
    predictor : Predictor or NeuralPredictor
        A fitted classified regression (its database's ``meta``) or a neural regressor
        (its checkpoint's metadata: ``beta``, ``alpha`` and, for inputs ``"q0,qc"``,
        ``t_max`` of the database it was trained on; for inputs that hold beta, no ``beta``
        but ``beta_range`` and ``t_max_range``, the intervals its database was sampled over;
        ``moving``: False where qd0 is an input but the database's starts were all at rest).

    Raises
    ------
    ValueError
        A database-backed predictor whose metadata lacks beta or alpha.
    """
    db = getattr(predictor, "db", None)
    if db is not None:  # a classified regression: the grid database's own settings
        return domain_of_database(db)
    if hasattr(predictor, "meta") and hasattr(predictor, "inputs"):  # a neural regressor
        meta, features = predictor.meta, str(predictor.inputs).split(",")
        return _from_meta(
            meta,
            str(meta.get("database", "checkpoint")),
            None if "t_max" in features else meta.get("t_max"),
            "qd0" in features and bool(meta.get("moving", True)),  # a database of rest starts records False
            str(meta.get("family", "quintic")),
            beta_input="beta" in features,
        )
    return None


def domain_of_database(db: Any) -> Domain:
    """The domain of a grid database (:class:`planners.database.Database`): its beta, alpha, t_max, at rest, family."""
    source = getattr(db.path, "name", None) or "database"
    return _from_meta(db.meta, source, db.meta.get("t_max"), False, str(getattr(db, "family", "quintic")))


def _interval(meta: dict[str, Any], key: str, source: str) -> tuple[float, float] | None:
    value = meta.get(key)
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source} records {key} = {value!r}; expected [low, high]") from exc
    return lo, hi


def _from_meta(
    meta: dict[str, Any], source: str, t_max: Any, moving: bool, family: str = "quintic", beta_input: bool = False
) -> Domain:
    missing = [k for k in (("alpha",) if beta_input else ("beta", "alpha")) if meta.get(k) is None]
    if missing:
        raise ValueError(f"{source} does not record {', '.join(missing)}; rebuild or retrain it with this version")
    return Domain(
        source=source,
        beta=None if beta_input else float(meta["beta"]),
        alpha=float(meta["alpha"]),
        t_max=None if t_max is None else float(t_max),
        moving=moving,
        family=family,
        beta_range=_interval(meta, "beta_range", source) if beta_input else None,
        t_max_range=_interval(meta, "t_max_range", source) if t_max is None else None,
    )
