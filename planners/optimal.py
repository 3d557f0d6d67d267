"""The optimal trajectory planner: global multi-start solve, refinement, verification.

Every trajectory this module returns has passed :class:`planners.verify.Verifier`
in continuous time; anything else comes back with ``feasible = False`` and a
reason. Typical use::

    planner = OptimalPlanner()
    res = planner.solve(Problem.make(q0, qc, beta=0.5))          # global optimum
    res2 = planner.refine(problem, guess_params, mode="feasibility")  # the paper's Eq. 27
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hfm_env.model import HFMParams, default_params
from planners.nlp import RawSolution, TrajectoryNLP
from planners.problem import REFINE_MODES, PlannerConfig, Problem, check_starts
from hfm_env.trajectory import PolynomialTrajectory
from hfm_env.trajectory import cost as trajectory_cost
from planners.verify import LIMIT_KEYS, Verification, Verifier

#: multi-start size chosen by measurement (see ``hfm bench nlp``, "starts" table)
DEFAULT_STARTS = 4
#: bound tightenings tried in turn when a solution fails verification
MARGIN_STEPS = (1.0, 2.0, 4.0)
#: relative slack on tf in the second (least-P) stage of the beta = 1 tie-break
TIE_BREAK_TOL = 1e-8


class Status(str, enum.Enum):
    """Outcome of a planning call."""

    OPTIMAL = "optimal"  #: converged optimum (global multi-start or warm refine), verified
    FEASIBLE = "feasible"  #: verified, not a converged optimum (feasibility refinement, or a stopped warm one)
    INFEASIBLE = "infeasible"  #: no verified trajectory was found
    INVALID = "invalid"  #: the request itself was rejected


@dataclass
class PlanResult:
    """A planning outcome.

    Attributes
    ----------
    status : Status
        See :class:`Status`.
    feasible : bool
        True only for a trajectory that passed continuous-time verification.
    problem : Problem or None
        The request (None if it could not be parsed).
    trajectory : PolynomialTrajectory or None
        The trajectory (also set when infeasible, for inspection; never use it then).
    params : numpy.ndarray or None
        The paper's C = (c2_1, c3_1, c2_2, c3_2, c2_3, c3_3, tf) (SI).
    tf : float
        Motion time (s).
    power : float
        P of Eq. (9) by dense quadrature.
    cost : float
        F of Eq. (8) with the dense P.
    violations : dict[str, float]
        Worst amount over each limit (<= 0 when satisfied).
    timing_ms : dict[str, float]
        ``total`` and its parts, measured in this process.
    method : str
        How the result was obtained.
    reason : str
        Why it is infeasible or invalid (empty otherwise).
    z, lam_g, lam_x : numpy.ndarray or None
        Scaled solution and multipliers, for warm starts.
    iterations : int
        SQP iterations summed over every run.
    path : str
        For the online planner: the stage that produced the result.
    """

    status: Status
    feasible: bool
    problem: Problem | None = None
    trajectory: PolynomialTrajectory | None = None
    params: np.ndarray | None = None
    tf: float = float("nan")
    power: float = float("nan")
    cost: float = float("nan")
    violations: dict[str, float] = field(default_factory=dict)
    timing_ms: dict[str, float] = field(default_factory=dict)
    method: str = ""
    reason: str = ""
    z: np.ndarray | None = None
    lam_g: np.ndarray | None = None
    lam_x: np.ndarray | None = None
    iterations: int = 0
    path: str = ""
    family: str = ""

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``hfm solve --json``.

        Every family gives ``family``, ``breaks`` (K + 1 times in s, 0 to tf) and ``pieces``
        (K x 3 x (degree + 1) coefficients per joint, ascending powers of the local time
        t - breaks[k]); tools outside the project check a trajectory from these alone. For a
        one-piece trajectory (the quintic) ``coeffs`` is ``pieces[0]``; else it is ``null``.
        """
        pb = self.problem.as_dict() if self.problem is not None else {}
        traj = self.trajectory
        pieces = traj.coeffs.tolist() if traj is not None else None
        coeffs = pieces[0] if pieces is not None and len(pieces) == 1 else None
        return {
            **{k: pb.get(k) for k in ("q0", "qd0", "qc", "beta", "alpha", "t_max")},
            "tf": _num(self.tf),
            "power": _num(self.power),
            "cost": _num(self.cost),
            "params": None if self.params is None else self.params.tolist(),
            "coeffs": coeffs,
            "family": self.family or None,
            "breaks": traj.breaks.tolist() if traj is not None else None,
            "pieces": pieces,
            "feasible": self.feasible,
            "violations": {k: _num(v) for k, v in self.violations.items()},
            "status": self.status.value if not self.reason else f"{self.status.value}: {self.reason}",
            "timing_ms": {k: round(v, 4) for k, v in self.timing_ms.items()},
            "method": self.method,
            "iterations": self.iterations,
            **({"path": self.path} if self.path else {}),
        }


def _num(x: float) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


class OptimalPlanner:
    """Global, verified solutions of the HFM trajectory NLP.

    Parameters
    ----------
    params : HFMParams, optional
        Robot model; default the shipped one.
    config : PlannerConfig, optional
        NLP settings (a_s, Ts, grid, margin).
    compile : bool, optional
        Compile generated C (cached on disk); ``None``: when a compiler exists.
    n_starts : int
        Default number of starts of :meth:`solve`.
    """

    def __init__(
        self,
        params: HFMParams | None = None,
        config: PlannerConfig | None = None,
        compile: bool | None = None,
        n_starts: int = DEFAULT_STARTS,
    ) -> None:
        self.params = params or default_params()
        self.config = config or PlannerConfig()
        self.nlp = TrajectoryNLP(self.params, self.config, compile=compile)
        self.verifier = Verifier(self.params, self.config, compile=compile)
        self.family = self.nlp.family
        self.n_starts = check_starts(n_starts, "n_starts")
        self._quintic: OptimalPlanner | None = None  # the quintic planner a containing family starts from

    def reset(self) -> None:
        """Start from a fresh solver instance (loads the cached library, about 0.3 ms).

        Not needed for history independence with the default QP solver (DAQP keeps no
        state between calls; see :class:`planners.problem.PlannerConfig`). With the
        stateful ``qpsol="qpoases"`` it is the only way to drop the QP solver's memory.
        """
        self.nlp = TrajectoryNLP(self.params, self.config, compile=self.nlp.compiled or None)
        if self._quintic is not None:  # the quintic planner a containing family starts and falls back on
            self._quintic.reset()

    # ------------------------------------------------------------ starts ---
    def time_estimate(self, problem: Problem) -> float:
        """Rough lower bound on tf from the speed and acceleration limits (s)."""
        d = np.abs(problem.qc - problem.q0)
        t_speed = 1.875 * d / self.params.qd_max  # peak speed of the minimum-jerk profile
        t_acc = np.sqrt(5.7735 * d / self.params.qdd_max)  # its peak acceleration
        return float(np.clip(np.max(np.maximum(t_speed, t_acc)), self.config.tf_min, problem.t_max))

    def start_guesses(self, problem: Problem, n: int) -> np.ndarray:
        """``n`` deterministic initial guesses (scaled), most promising first.

        Durations spread between the estimate of :meth:`time_estimate` and t_max,
        each with the minimum-jerk and the cubic shape; the first duration leans
        towards t_max when beta is small (power matters) and towards the
        estimate when beta is large (time matters).
        """
        t_lo, t_hi = self.time_estimate(problem), problem.t_max
        fracs = [1.0 - problem.beta, problem.beta, 0.5, 1.0, 0.0, 0.25, 0.75]
        seen: list[float] = []
        for f in fracs:
            if all(abs(f - s) > 1e-9 for s in seen):
                seen.append(f)
        tfs = [t_lo + f * (t_hi - t_lo) for f in seen]
        guesses = self.family.guesses(problem.q0, problem.qd0, problem.qc, tfs)
        # interleave: shape 0 of duration 0, shape 0 of duration 1, shape 1 of duration 0, ...
        order = [2 * i for i in range(len(tfs))] + [2 * i + 1 for i in range(len(tfs))]
        out = guesses[order[: max(n, 1)]]
        if n > len(out):  # beyond the deterministic set: seeded perturbations
            rng = np.random.default_rng(12345)
            extra = [out[i % len(out)] * (1 + 0.5 * rng.standard_normal(out.shape[1])) for i in range(n - len(out))]
            for e in extra:
                e[-1] = float(np.clip(abs(e[-1]), self.config.tf_min, problem.t_max))
            out = np.vstack([out, extra])
        return out

    # ----------------------------------------------------------- results ---
    def make_result(
        self,
        problem: Problem,
        raw: RawSolution,
        ver: Verification,
        status: Status,
        method: str,
        timing: dict[str, float],
        iterations: int,
    ) -> PlanResult:
        """Verified :class:`PlanResult` of a scaled solution (INFEASIBLE with a reason if ``ver`` failed)."""
        traj = self.family.trajectory(raw.z, problem.q0, problem.qd0, problem.qc)
        reason = ""
        if not ver.feasible:
            status = Status.INFEASIBLE
            broken = ver.failed() or ["boundary conditions"]
            reason = f"no verified trajectory (best candidate violates {', '.join(broken)})"
        return PlanResult(
            status=status,
            feasible=ver.feasible,
            problem=problem,
            trajectory=traj,
            params=self.family.to_params(raw.z),
            tf=traj.tf,
            power=ver.power,
            cost=trajectory_cost(problem.beta, problem.alpha, traj.tf, ver.power),
            violations=ver.violations,
            timing_ms=timing,
            method=method,
            reason=reason,
            z=raw.z,
            lam_g=raw.lam_g,
            lam_x=raw.lam_x,
            iterations=iterations,
            family=self.family.name,
        )

    def verify(self, problem: Problem, z: np.ndarray) -> Verification:
        """Continuous-time verification of a scaled decision vector."""
        return self.verifier.check(self.family.trajectory(z, problem.q0, problem.qd0, problem.qc), problem)

    def _timed_verify(self, problem: Problem, z: np.ndarray) -> tuple[Verification, float]:
        """:meth:`verify` and the time it took (ms)."""
        tv = time.perf_counter()
        return self.verify(problem, z), 1e3 * (time.perf_counter() - tv)

    def _infeasible(self, problem: Problem, method: str, reason: str, **fields: Any) -> PlanResult:
        """An ``INFEASIBLE`` result without a trajectory (``fields``: further :class:`PlanResult` fields)."""
        return PlanResult(
            Status.INFEASIBLE, False, problem, method=method, reason=reason, family=self.family.name, **fields
        )

    def _checked_guess(self, guess: Any) -> np.ndarray:
        """``guess`` as this family's parameter vector: n_vars finite numbers with tf > 0 (ValueError naming it)."""
        n = self.family.n_vars
        try:
            c = np.asarray(guess, dtype=float)
        except (TypeError, ValueError):
            c = np.zeros(0)  # not numbers: refused below
        if c.shape != (n,) or not np.all(np.isfinite(c)):
            raise ValueError(
                f"guess must be {n} finite numbers (the {self.family.name} family's parameters); got {guess!r}"
            )
        if not 0 < c[-1]:
            raise ValueError(f"guess tf = {float(c[-1])!r} s must be in (0, inf)")
        return c

    # -------------------------------------------------------------- solve ---
    def solve(self, problem: Problem, starts: int | None = None) -> PlanResult:
        """Global optimum by deterministic multi-start, verified.

        Parameters
        ----------
        problem : Problem
            The request.
        starts : int, optional
            Number of starts (default :attr:`n_starts`; 1 = a single cold start).

        Returns
        -------
        PlanResult
            ``OPTIMAL`` and feasible, or ``INFEASIBLE`` with a reason.
        """
        t0 = time.perf_counter()
        n = self.n_starts if starts is None else check_starts(starts)
        t_nlp, t_ver, iters = 0.0, 0.0, 0
        best: tuple[RawSolution, Verification] | None = None
        fallback: tuple[RawSolution, Verification] | None = None
        quintic = self._quintic_optimum(problem)
        starts = self.start_guesses(problem, n)
        if quintic is not None:  # a family that contains the quintic starts from its optimum first
            starts = np.vstack([quintic[0].z[None], starts[: max(n - 1, 0)]])
        for scale in MARGIN_STEPS:
            margin = min(self.config.margin * scale, 0.2)
            runs = [self.nlp.solve(problem, z0, margin=margin) for z0 in starts]
            t_nlp += sum(r.t_ms for r in runs)
            iters += sum(r.iterations for r in runs)
            for raw in sorted((r for r in runs if r.success), key=lambda r: r.f):
                ver, dt = self._timed_verify(problem, raw.z)
                t_ver += dt
                if ver.feasible:
                    best = (raw, ver)
                    break
                if fallback is None:
                    fallback = (raw, ver)
            if best is not None or not any(r.success for r in runs):
                break
        method = f"multi-start x{n}" if n > 1 else "single start"
        if best is None and quintic is not None:
            best = quintic  # no start of this family verified: the quintic optimum, which it contains
            method += " (the quintic optimum)"
        if best is None:
            timing = {"total": 1e3 * (time.perf_counter() - t0), "nlp": t_nlp, "verify": t_ver}
            if fallback is not None:
                return self.make_result(problem, *fallback, Status.INFEASIBLE, method, timing, iters)
            statuses = ", ".join(sorted({r.status for r in runs}))
            reason = f"the NLP has no feasible point from {n} start(s) (solver: {statuses}); "
            reason += f"is t_max = {problem.t_max:g} s long enough?"
            return self._infeasible(problem, method, reason, timing_ms=timing, iterations=iters)
        raw, ver = best
        if quintic is not None and best is not quintic and self._cost(problem, quintic) < self._cost(problem, best):
            raw, ver = quintic  # never worse than the quintic it contains
            method += " (the quintic optimum)"
        if problem.beta == 1.0:  # lexicographic: among minimum-time trajectories, least P
            raw2, ver2, dt = self._least_power_at_min_time(problem, raw)
            t_ver += dt
            if raw2 is not None:
                t_nlp += raw2.t_ms
                iters += raw2.iterations
                raw, ver = raw2, ver2
                method += " + least-P tie-break"
        timing = {"total": 1e3 * (time.perf_counter() - t0), "nlp": t_nlp, "verify": t_ver}
        return self.make_result(problem, raw, ver, Status.OPTIMAL, method, timing, iters)

    def _quintic_optimum(self, problem: Problem) -> tuple[RawSolution, Verification] | None:
        """For a family that contains the quintic: the quintic's verified optimum in this family's
        variables, with its verification (None for the quintic itself, or when it has none)."""
        if not self.family.contains_quintic:
            return None
        return self._from_quintic(problem, self._quintic_planner().solve(problem), "quintic optimum")

    def _from_quintic(self, problem: Problem, res: PlanResult, status: str) -> tuple[RawSolution, Verification] | None:
        """The quintic planner's result ``res`` represented exactly in this family and verified, as a solution
        of solver status ``status`` with its verification (None when ``res`` or the verification fails)."""
        if not res.feasible:
            return None
        quintic = self._quintic_planner().family
        z = self.family.from_quintic(quintic.from_params(res.params), problem.q0, problem.qd0, problem.qc)
        ver = self.verify(problem, z)
        if not ver.feasible:
            return None
        return RawSolution(z, float("nan"), np.zeros(0), np.zeros(0), True, status, 0, 0.0), ver

    def _quintic_planner(self) -> OptimalPlanner:
        """The quintic planner of the same model and settings (built once)."""
        if self._quintic is None:
            self._quintic = OptimalPlanner(self.params, self.config.replace(family="quintic"), n_starts=self.n_starts)
        return self._quintic

    @staticmethod
    def _cost(problem: Problem, solution: tuple[RawSolution, Verification]) -> float:
        return float(trajectory_cost(problem.beta, problem.alpha, float(solution[0].z[-1]), solution[1].power))

    def _least_power_at_min_time(
        self, problem: Problem, raw: RawSolution
    ) -> tuple[RawSolution | None, Verification | None, float]:
        """Second stage of the beta = 1 tie-break: minimise P with tf <= tf* (1 + TIE_BREAK_TOL)."""
        tf_cap = float(raw.z[-1]) * (1 + TIE_BREAK_TOL)
        raw2 = self.nlp.solve(problem.replace(beta=0.0), raw.z, t_max=min(problem.t_max, tf_cap))
        if not raw2.success:
            return None, None, 0.0
        ver2, dt = self._timed_verify(problem, raw2.z)
        if not ver2.feasible or raw2.z[-1] > tf_cap:
            return None, None, dt
        return raw2, ver2, dt

    def refine(
        self,
        problem: Problem,
        guess: Any,
        mode: str = "feasibility",
        lam_g: np.ndarray | None = None,
        lam_x: np.ndarray | None = None,
    ) -> PlanResult:
        """Refine a predicted parameter vector by one local solve, verified.

        Parameters
        ----------
        problem : Problem
            The request.
        guess : array_like
            Initial guess: the paper's C (7 numbers, SI), e.g. a regression's prediction.
        mode : {"feasibility", "full"}
            ``"feasibility"``: the paper's Eq. (27), objective removed (result
            ``FEASIBLE``); ``"full"``: the full objective, warm-started from the guess
            (result ``OPTIMAL``, a local optimum, or ``FEASIBLE`` if the SQP stopped
            early). The project's one vocabulary of refinements is
            :data:`planners.problem.REFINE_MODES` (``"none"`` means no solve at all).
        lam_g, lam_x : numpy.ndarray, optional
            Previous multipliers (e.g. of the neighbouring database entry).

        Returns
        -------
        PlanResult
        """
        if mode not in REFINE_MODES[1:]:
            raise ValueError(f"mode must be one of {list(REFINE_MODES[1:])}; got {mode!r}")
        guess = self._checked_guess(guess)
        t0 = time.perf_counter()
        z0 = self.family.from_params(guess)
        objective = mode == "full"
        t_nlp, t_ver, iters = 0.0, 0.0, 0
        for scale in MARGIN_STEPS:  # the last run's raw and ver are the result's
            margin = min(self.config.margin * scale, 0.2)
            raw = self.nlp.solve(problem, z0, objective=objective, lam_g0=lam_g, lam_x0=lam_x, margin=margin)
            t_nlp += raw.t_ms
            iters += raw.iterations
            ver, dt = self._timed_verify(problem, raw.z)
            t_ver += dt
            if ver.feasible or not raw.success:
                break
            z0, lam_g, lam_x = raw.z, None, None
        # optimal only when the full objective converged; a verified iterate at the iteration
        # limit is feasible, not optimal (measured: beta-0 settle requests from a min-jerk start)
        status = Status.OPTIMAL if objective and raw.success else Status.FEASIBLE
        timing = {"total": 1e3 * (time.perf_counter() - t0), "nlp": t_nlp, "verify": t_ver}
        res = self.make_result(problem, raw, ver, status, f"refine ({mode})", timing, iters)
        if not raw.success and res.feasible:
            res.method += f" [solver: {raw.status}]"
        if not res.feasible and self.family.contains_quintic:
            res = self._refine_as_quintic(problem, self.family.from_params(guess), mode, res, t0)
        return res

    def refine_as_quintic(self, problem: Problem, guess: Any, mode: str = "feasibility") -> PlanResult:
        """Refine within the quintic: for a family that contains it, the quintic's refinement of
        the guess's quintic shadow, as this family's parameters (verified); :meth:`refine` otherwise.

        The reference policy settles this way: a least-power receding-horizon request (beta 0,
        0.3 s) in the spline's own space let the optimum postpone its motion, so that the button
        still moved faster than 0.05 m/s at contact (seeds 600003 and 600027, difficulty 2).

        Parameters
        ----------
        problem : Problem
            The request.
        guess : array_like
            This family's parameter vector.
        mode : {"feasibility", "full"}
            As for :meth:`refine`.
        """
        if not self.family.contains_quintic:
            return self.refine(problem, guess, mode=mode)
        guess = self._checked_guess(guess)
        reason = "the quintic's refinement of the guess's quintic shadow is not verified"
        failed = self._infeasible(problem, "quintic shadow", reason)
        return self._refine_as_quintic(problem, self.family.from_params(guess), mode, failed, time.perf_counter())

    def _refine_as_quintic(
        self, problem: Problem, z0: np.ndarray, mode: str, failed: PlanResult, t0: float
    ) -> PlanResult:
        """A family that contains the quintic, whose own refinement found nothing verified: the
        quintic's refinement of the guess's quintic shadow (the guess itself when it is a quintic),
        represented exactly in this family and verified; ``failed`` when that fails too.

        Measured on 215 re-planning requests from HFM-v0 episodes, with the predictor's quintic
        guess: the spline's own SQP verified 171 (from the same start it can diverge, tf and q
        far off), the quintic's 215.
        """
        quintic = self._quintic_planner()
        shadow = self.family.quintic_shadow(z0, problem.q0, problem.qd0, problem.qc)
        if not (np.all(np.isfinite(shadow)) and shadow[-1] > 0):
            return failed
        rq = quintic.refine(problem, shadow, mode=mode)
        solution = self._from_quintic(problem, rq, "quintic refinement")
        if solution is None:
            return failed
        raw, ver = solution
        timing = {"total": 1e3 * (time.perf_counter() - t0), **{k: v for k, v in rq.timing_ms.items() if k != "total"}}
        method = f"{failed.method} -> the quintic's {rq.method}"
        return self.make_result(problem, raw, ver, rq.status, method, timing, failed.iterations + rq.iterations)


def violation_summary(violations: dict[str, float]) -> str:
    """One line: each limit with its worst excess (<= 0 is satisfied)."""
    keys = [*LIMIT_KEYS, *(k for k in violations if k not in LIMIT_KEYS)]
    return ", ".join(f"{k} {violations.get(k, float('nan')):+.3g}" for k in keys)


_DEFAULT: dict[int, OptimalPlanner] = {}


def default_planner() -> OptimalPlanner:
    """A shared planner of the shipped model and default settings (built once per process)."""
    prm = default_params()
    if id(prm) not in _DEFAULT:
        _DEFAULT[id(prm)] = OptimalPlanner(prm)
    return _DEFAULT[id(prm)]
