"""A planning request and the planner's settings, validated once at the boundary.

Units: angles rad, speeds rad/s, accelerations rad/s^2, times s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hfm_env.validate import as_vectors, integer_in
from hfm_env.kinematics import check_configuration, tip_velocity
from hfm_env.model import HFMParams, default_params
from hfm_env.settings import A_S, ALPHA, BETA, T_MAX, T_S, TF_MIN
from hfm_env.trajectory import FAMILIES

__all__ = [
    "ALPHA",
    "ALPHA_RANGE",
    "A_S",
    "BETA",
    "OVERRUN_MAX",
    "REFINE_MODES",
    "STARTS_RANGE",
    "T_MAX",
    "T_S",
    "PlannerConfig",
    "Problem",
    "check_starts",
    "min_time_bound",
    "stacked",
]

#: the alpha (1/s) a request may have: where the NLP's scaling still finds the optimum. Measured by
#: ``python -m training.experiments.alpha_range`` (docs/results/alpha_range.md; 48 SE x SC requests
#: at beta 0.5, 0.9 and 1): every request has its verified optimum from alpha = 1e-6 to 2000;
#: at 5000 5 of 144 fail, at 1e4 39, at 1e5 and 1e6 all (the time term swamps the SQP's steps).
#: At beta = 1 (F = alpha tf: the optimum does not depend on alpha) tf is within 1e-6 s of
#: alpha = 10's from 1e-4 to 2000, but 0.45 s off at 1e-6 (the gradient falls under the solver's
#: tolerance). The range keeps a factor 2 from the last alpha without a failure above, 10 below.
ALPHA_RANGE = (1e-3, 1e3)
#: the multi-start sizes a solve may use: at least one start; at most 1000, some 300 times the
#: default's time (one request: 32 s against 0.11 s for 4 starts on a shared 2-core AMD EPYC) and
#: far past where more starts stop finding better optima (``hfm bench nlp``'s "starts" table: the
#: first 4 already find the best of 30), so that a typo cannot start an hours-long solve
STARTS_RANGE = (1, 1000)
#: with ``Problem.make(overrun=True)``, the largest start speed accepted, in units of each joint's qd_max
OVERRUN_MAX = 2.0


def check_starts(starts: Any, name: str = "starts") -> int:
    """Return ``starts`` as an int, raising unless it is an integer in :data:`STARTS_RANGE`.

    Parameters
    ----------
    starts : int
        Multi-start size of a global solve.
    name : str
        Argument name used in the message (e.g. ``"--starts"``).

    Returns
    -------
    int

    Raises
    ------
    ValueError
        Naming the value and the allowed range.
    """
    return integer_in(starts, name, *STARTS_RANGE)


#: refinements of a predicted C, everywhere in the project: none (verify it as predicted),
#: feasibility (the paper's Eq. 27, objective removed), full (the full objective, warm-started)
REFINE_MODES = ("none", "feasibility", "full")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the NLP that are not part of a request.

    Attributes
    ----------
    a_s : float
        Bound on every |qdd_i(tf)| (rad/s^2), Eq. (20).
    t_s : float
        Safety margin Ts between arrival and contact (s), Eq. (19); the
        command line derives ``t_max = tc - t_s`` from a contact time.
    n_grid : int
        Points of the uniform grid on which path constraints are imposed
        (ends included).
    n_quad : int
        Gauss-Legendre nodes of the power quadrature P.
    margin : float
        Relative tightening of the sampled speed, acceleration, torque and tip
        speed bounds, so that the continuous-time maxima between grid points still
        satisfy the true limits (checked by :mod:`planners.verify`).
    servo_margin : float
        Relative room left under the joint acceleration limit for the servo: plans keep
        ``|qdd(t)| <= (1 - servo_margin) qdd_max`` (:meth:`qdd_limit`), in the NLP and in the
        verifier. The PD + feed-forward tracking of a plan that rides the limit overshoots it by
        up to about 1 % for a 2 ms step when the target jumps (a warp, a re-plan to a new button);
        0 (default) plans to the model's limit. The start's acceleration is free in every family,
        so no start state is made infeasible by it.
    tf_min : float
        Lower bound of tf in the NLP (s).
    qpsol : str
        QP solver of the SQP (a casadi conic plugin). Default ``"daqp"``: casadi sets
        DAQP up afresh for every QP, so no solver state crosses from one request to the
        next and the same request gives bit-identical results whatever the process
        solved before. ``"qpoases"`` is as fast (within this machine's noise) but stateful:
        casadi's ``sqpmethod`` always calls its QP solver with memory 0, and the
        qpOASES interface hot-starts every QP after the first one from the previous
        working set, across requests. Results then depend on history (about 1e-7), and
        after about 1,250 hard requests the inherited state made every later solve
        fail (reproduced by ``tests/data/qpoases_poison_8.jsonl`` and ``hfm bench soak --qpsol qpoases``).
    family : {"quintic", "spline"}
        Trajectory family (:func:`hfm_env.trajectory.make_family`): the paper's quintic
        (default; the paper's tables) or a quintic B-spline with
        :data:`hfm_env.trajectory.SPLINE_SEGMENTS` pieces, which contains it.
    max_iter : int
        SQP iteration limit. Converging solves need a handful (at most 18 in 3,400
        re-planning solves of HFM-v0); a lower limit bounds the time a hopeless
        request can cost, which matters on-line.
    """

    a_s: float = A_S
    t_s: float = T_S
    n_grid: int = 21
    n_quad: int = 10
    margin: float = 0.01
    servo_margin: float = 0.0
    tf_min: float = TF_MIN
    qpsol: str = "daqp"
    max_iter: int = 60
    family: str = "quintic"

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ValueError(f"family must be one of {list(FAMILIES)}; got {self.family!r}")
        for name, lo in (("a_s", 0.0), ("t_s", 0.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= lo):
                raise ValueError(f"{name} must be in [{lo}, inf); got {v!r}")
        if not (0.0 <= self.margin < 0.5):
            raise ValueError(f"margin must be in [0, 0.5); got {self.margin!r}")
        if not (0.0 <= self.servo_margin < 0.2):
            raise ValueError(f"servo_margin must be in [0, 0.2); got {self.servo_margin!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"max_iter must be an integer in [1, inf); got {self.max_iter!r}")
        if self.n_grid < 3 or self.n_quad < 2:
            raise ValueError(f"n_grid must be >= 3 and n_quad >= 2; got {self.n_grid}, {self.n_quad}")

    def qdd_limit(self, params: HFMParams) -> np.ndarray:
        """The joint acceleration limits (rad/s^2), (3,), that plans keep: ``(1 - servo_margin) qdd_max``."""
        return params.qdd_max * (1.0 - self.servo_margin)

    def replace(self, **changes: Any) -> PlannerConfig:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class Problem:
    """One trajectory request x = (q0, qc), with the initial speed and the weights.

    Build it with :meth:`make`, which validates every field.

    Attributes
    ----------
    q0 : numpy.ndarray
        Initial joint angles (rad), inside the joint range.
    qd0 : numpy.ndarray
        Initial joint speeds (rad/s), inside the speed limits (re-planning starts
        from the current, moving state); with ``overrun`` up to ``OVERRUN_MAX`` times them.
    qc : numpy.ndarray
        Objective joint angles (rad), inside the joint range.
    beta : float
        Time/power weight in [0, 1] of Eq. (8).
    alpha : float
        Time scale factor of Eq. (8) (1/s), in :data:`ALPHA_RANGE`.
    t_max : float
        Upper bound on tf (s), = tc - Ts.
    keep_out : bool
        Keep the button on the robot's side of the control-panel plane (in SE, out of
        the user's area SP) during the motion. Not part of the paper's NLP; HFM-v0's
        reference policy sets it.
    overrun : bool
        The start may be faster than the speed limits (a re-planning start of an arm that
        overran them): :class:`planners.verify.Verifier` then lets a joint's speed exceed its
        limit only from the start, falling monotonically until it is back within it.
    """

    q0: np.ndarray
    qd0: np.ndarray
    qc: np.ndarray
    beta: float = BETA
    alpha: float = ALPHA
    t_max: float = T_MAX
    keep_out: bool = False
    params: HFMParams = field(default_factory=default_params, repr=False)
    overrun: bool = False

    @classmethod
    def make(
        cls,
        q0: Any,
        qc: Any,
        qd0: Any = None,
        beta: float = BETA,
        alpha: float = ALPHA,
        t_max: float = T_MAX,
        params: HFMParams | None = None,
        keep_out: bool = False,
        overrun: bool = False,
    ) -> Problem:
        """Validated request.

        Parameters
        ----------
        q0 : array_like
            Initial joint angles (rad), shape (3,), inside the joint range.
        qc : array_like
            Objective joint angles (rad), shape (3,), inside the joint range.
        qd0 : array_like, optional
            Initial joint speeds (rad/s), default zero; inside the speed limits and
            with a tip speed below the ISO limit.
        beta : float
            Weight in [0, 1].
        alpha : float
            Scale factor of the time term (1/s), in :data:`ALPHA_RANGE`.
        t_max : float
            Motion-time bound (s), > 0.
        params : HFMParams, optional
            Robot parameters.
        keep_out : bool
            Keep the button out of SP during the motion (the start must then be in
            SE or on the panel plane).
        overrun : bool
            Accept joint speeds ``qd0`` above the limits, up to ``OVERRUN_MAX`` times them (the
            tip speed must still be below the ISO limit): the measured start of an arm that
            overran. A verified motion from it brings each joint back at once (``Problem.overrun``).

        Returns
        -------
        Problem

        Raises
        ------
        ValueError
            Naming the bad argument, its value and the allowed range.
        """
        prm = params or default_params()
        q0a = _one(check_configuration(q0, prm, "q0"), "q0")
        qca = _one(check_configuration(qc, prm, "qc"), "qc")
        qd0a = np.zeros(3) if qd0 is None else _one(as_vectors(qd0, "qd0"), "qd0")
        if not isinstance(overrun, bool | np.bool_):
            raise ValueError(f"overrun must be True or False; got {overrun!r}")
        qd_allowed = prm.qd_max * (OVERRUN_MAX if overrun else 1.0)
        over = np.abs(qd0a) > qd_allowed * (1 + 1e-9)
        if np.any(over):
            i = int(np.argmax(over))
            raise ValueError(
                f"qd0[{i}] = {qd0a[i]:.6g} rad/s is outside the allowed range "
                f"[{-qd_allowed[i]:.6g}, {qd_allowed[i]:.6g}] rad/s"
            )
        v0 = float(np.linalg.norm(tip_velocity(q0a, qd0a, prm)))
        if v0 > prm.v_max_ee * (1 + 1e-9):
            raise ValueError(
                f"qd0 gives a tip speed of {v0:.6g} m/s, outside the allowed range [0, {prm.v_max_ee:.6g}]"
            )
        beta = _scalar(beta, "beta")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1]; got {beta!r}")
        alpha = _scalar(alpha, "alpha")
        if not ALPHA_RANGE[0] <= alpha <= ALPHA_RANGE[1]:
            raise ValueError(
                f"alpha must be in [{ALPHA_RANGE[0]:g}, {ALPHA_RANGE[1]:g}] 1/s (where the NLP's scaling holds); "
                f"got {alpha!r}"
            )
        t_max = _scalar(t_max, "t_max")
        if t_max <= 0:
            raise ValueError(f"t_max must be in (0, inf) s; got {t_max!r}")
        if not isinstance(keep_out, bool | np.bool_):
            raise ValueError(f"keep_out must be True or False; got {keep_out!r}")
        return cls(
            q0=_ro(q0a),
            qd0=_ro(qd0a),
            qc=_ro(qca),
            beta=beta,
            alpha=alpha,
            t_max=t_max,
            keep_out=bool(keep_out),
            params=prm,
            overrun=bool(overrun),
        )

    def replace(self, **changes: Any) -> Problem:
        """A validated copy with some fields changed (same keywords as :meth:`make`)."""
        return Problem.make(**{**{f.name: getattr(self, f.name) for f in dataclasses.fields(self)}, **changes})

    def query(self) -> dict[str, Any]:
        """The request as a predictor's keyword arguments: ``predictor.predict(**problem.query())``."""
        return {"q0": self.q0, "qc": self.qc, "qd0": self.qd0, "t_max": self.t_max, "beta": self.beta}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready request fields."""
        return {
            "q0": self.q0.tolist(),
            "qd0": self.qd0.tolist(),
            "qc": self.qc.tolist(),
            "beta": self.beta,
            "alpha": self.alpha,
            "t_max": self.t_max,
            "keep_out": self.keep_out,
            **({"overrun": True} if self.overrun else {}),
        }


def stacked(queries: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Predictor keyword arguments of many requests (each a :meth:`Problem.query`) as one batch's arrays."""
    return {key: np.array([q[key] for q in queries], dtype=float) for key in queries[0]}


def _one(a: np.ndarray, name: str) -> np.ndarray:
    if a.ndim != 1:
        raise ValueError(f"{name} must have shape (3,); got shape {a.shape}")
    return a


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _scalar(x: Any, name: str) -> float:
    try:
        if isinstance(x, str | bytes | bool | np.bool_):  # float() would take "0.5" and True
            raise TypeError(f"{type(x).__name__} is not a number")
        v = float(x)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be a finite number; got {x!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number; got {v!r}")
    return v


def min_time_bound(q0: Any, qc: Any, qd0: Any, qd_max: Any, qdd_max: Any) -> float:
    """A lower bound on the motion time of any trajectory from (q0, qd0) to (qc, 0) (s).

    Each joint on its own, with only its speed and acceleration limits, moves fastest
    by a bang-(coast-)bang profile; the largest of these times bounds every trajectory
    (quintic or not) that respects the limits. A request with ``t_max`` below it is
    infeasible, which saves the solver's futile iterations.

    Parameters
    ----------
    q0, qc : array_like
        Initial and final configurations (rad), shape (3,).
    qd0 : array_like
        Initial joint speeds (rad/s); above ``qd_max`` (an overrun start), the fastest motion
        first brakes at qdd_max to qd_max, as :class:`planners.verify.Verifier` asks.
    qd_max, qdd_max : array_like
        Speed (rad/s) and acceleration (rad/s^2) limits.

    Returns
    -------
    float

    Examples
    --------
    Rest to rest over 1 rad with 1 rad/s and 1 rad/s^2: accelerate 1 s, decelerate 1 s.

    >>> min_time_bound([0.0], [1.0], [0.0], [1.0], [1.0])
    2.0
    """
    q0, qc, v0 = (np.asarray(x, dtype=float) for x in (q0, qc, qd0))
    vmax, amax = np.asarray(qd_max, dtype=float), np.asarray(qdd_max, dtype=float)
    d = qc - q0
    # head towards the goal; after flipping, d - stop >= 0 with stop the braking distance
    sign = np.where(d - v0 * np.abs(v0) / (2 * amax) >= 0, 1.0, -1.0)
    d, v0 = d * sign, v0 * sign
    vp = np.sqrt(np.maximum(amax * d + 0.5 * v0 * v0, 0.0))  # peak speed of bang-bang
    t = np.where(
        vp <= vmax,
        (2 * vp - v0) / amax,
        np.where(
            v0 > vmax,  # overrun towards the goal: brake to vmax, coast, brake to rest (vp > v0 > vmax here)
            v0 / amax + (d - v0**2 / (2 * amax)) / vmax,
            (2 * vmax - v0) / amax + (d - (2 * vmax**2 - v0**2) / (2 * amax)) / vmax,
        ),
    )
    return float(np.max(t))
