"""Peer trajectory generators for the HFM: Ruckig (jerk-limited) and TOPP-RA (time-optimal along a path).

Each peer returns a :class:`hfm_env.trajectory.PolynomialTrajectory` (pieces of degree <= 5),
so that the project's continuous-time verifier (:class:`planners.verify.Verifier`) checks it
against every limit exactly as it checks the planner's quintic:

* :func:`ruckig_trajectory`: Ruckig's offline, time-synchronised, jerk-limited motion from
  (q0, qd0, 0) to (qc, 0, 0) under the joint speed, acceleration and a jerk limit. Ruckig knows
  neither the torque limit nor the tip speed; its profiles are piecewise cubic in time, and the
  conversion is exact.
* :func:`ruckig_scaled`: the largest common scale of Ruckig's three limits whose motion passes
  the verifier (bisection).
* :func:`toppra_trajectory`: TOPP-RA's time-optimal parameterization of a geometric path
  (:func:`straight_path`, or the path of a given trajectory, :func:`trajectory_path`) under the
  joint speed, acceleration and torque limits (our inverse dynamics), the tip speed and the end
  acceleration a_s. Its output is not piecewise polynomial in time; it is converted by piecewise
  quintic Hermite interpolation of samples (see the function).
* :func:`lower_bound`: the per-joint bang-bang bound every motion's duration is at least.

:func:`measure` compares them on seeded requests (``python -m training.bench.peers``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import ruckig
import toppra
import toppra.constraint as tc
from toppra.interpolator import AbstractGeometricPath

from hfm_env.dynamics import dynamics
from hfm_env.kinematics import jacobian
from hfm_env.model import HFMParams
from hfm_env.trajectory import PolynomialTrajectory
from planners.optimal import OptimalPlanner
from planners.problem import A_S, Problem, min_time_bound
from planners.verify import Verification, Verifier

#: Ruckig results that carry a trajectory
_RUCKIG_OK = (ruckig.Result.Working, ruckig.Result.Finished)
#: Ruckig's jerk limit (rad/s^3) in the benchmarks: the peer's own setting (the planner's families have none)
JERK_MAX = 1000.0
#: breaks closer than this (s) are merged
_BREAK_TOL = 1e-12
#: toppra's logger warns on every failed parameterization; the caller gets None instead
toppra.setup_logging("ERROR")


# ------------------------------------------------------------------ Ruckig ---
def _ruckig_segments(profile: Any) -> list[tuple[float, float, float, float, float]]:
    """Constant-jerk segments ``(duration, p, v, a, j)`` of one DoF's Ruckig profile, in time order.

    The optional brake pre-profile (two phases), then the seven phases of the main profile.
    """
    brake = [(profile.brake, k) for k in range(2)] if profile.brake.duration > 0 else []
    phases = [*brake, *((profile, k) for k in range(7))]
    return [(ph.t[k], ph.p[k], ph.v[k], ph.a[k], ph.j[k]) for ph, k in phases if ph.t[k] > 0]


def ruckig_trajectory(problem: Problem, jerk_max: Any, scale: float = 1.0) -> PolynomialTrajectory | None:
    """Ruckig's jerk-limited, time-synchronised motion from (q0, qd0, 0) to (qc, 0, 0), as exact cubics.

    Ruckig (offline: ``Ruckig(dofs).calculate(input, trajectory)``) is asked for the motion under
    ``scale * (qd_max, qdd_max, jerk_max)``; it knows neither the torque limit, the tip speed nor
    the joint range. Its per-DoF profiles are sequences of constant-jerk phases; the breaks of the
    result are the union of every DoF's phase boundaries, and each piece is, per joint, the cubic
    ``p + v t + a t^2 / 2 + j t^3 / 6`` from the state at the piece's start and the phase's jerk,
    so the result equals ``trajectory.at_time`` up to round-off.

    Parameters
    ----------
    problem : Problem
        The request: q0 (rad), qd0 (rad/s, may be non-zero: Ruckig brakes if it exceeds the scaled
        speed limit), qc (rad); the limits are ``problem.params``'s.
    jerk_max : float or array_like
        Jerk limit (rad/s^3), scalar or one per joint (> 0).
    scale : float
        Common factor in (0, 1] (or above) of the speed, acceleration and jerk limits.

    Returns
    -------
    PolynomialTrajectory or None
        Piecewise cubic (degree 3) in SI units, tf = Ruckig's duration (s); None when Ruckig
        reports an error or its profile holds a phase this conversion does not handle.
    """
    prm = problem.params
    n = len(problem.q0)
    jerk = np.broadcast_to(np.asarray(jerk_max, dtype=float), (n,))
    if not (scale > 0 and np.all(jerk > 0)):
        raise ValueError(f"scale and jerk_max must be > 0; got {scale!r}, {jerk_max!r}")
    inp = ruckig.InputParameter(n)
    inp.current_position = problem.q0.tolist()
    inp.current_velocity = problem.qd0.tolist()
    inp.current_acceleration = [0.0] * n
    inp.target_position = problem.qc.tolist()
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = (scale * prm.qd_max).tolist()
    inp.max_acceleration = (scale * prm.qdd_max).tolist()
    inp.max_jerk = (scale * jerk).tolist()
    out = ruckig.Trajectory(n)
    try:
        result = ruckig.Ruckig(n).calculate(inp, out)
    except RuntimeError:
        return None
    if result not in _RUCKIG_OK or len(out.profiles) != 1:
        return None
    return _ruckig_to_polynomial(out)


def _ruckig_to_polynomial(traj: Any) -> PolynomialTrajectory | None:
    """Exact piecewise cubic of a one-section Ruckig trajectory (None for an unhandled profile)."""
    tf = float(traj.duration)
    per_dof = []
    for profile in traj.profiles[0]:
        if profile.accel.duration > 0:  # an acceleration post-profile: not produced for a target at rest
            return None
        segs = _ruckig_segments(profile)
        # after the last phase Ruckig keeps the final state with zero jerk
        segs.append((math.inf, profile.p[7], profile.v[7], profile.a[7], 0.0))
        starts = np.concatenate([[0.0], np.cumsum([s[0] for s in segs[:-1]])])
        per_dof.append((starts, np.array([s[1:] for s in segs])))
    cand = np.sort(np.concatenate([s for s, _ in per_dof] + [[tf]]))
    cand = cand[(cand >= 0) & (cand <= tf)]
    breaks = [0.0]
    for b in cand[1:]:
        if b - breaks[-1] > _BREAK_TOL:
            breaks.append(float(b))
    breaks[-1] = tf
    br = np.array(breaks)
    if len(br) < 2:
        return None
    coeffs = np.zeros((len(br) - 1, len(per_dof), 4))
    mid = 0.5 * (br[:-1] + br[1:])
    for j, (starts, state) in enumerate(per_dof):
        seg = np.clip(np.searchsorted(starts, mid, side="right") - 1, 0, len(starts) - 1)
        d = br[:-1] - starts[seg]
        p, v, a, jk = state[seg].T
        coeffs[:, j, 0] = p + v * d + a * d**2 / 2 + jk * d**3 / 6
        coeffs[:, j, 1] = v + a * d + jk * d**2 / 2
        coeffs[:, j, 2] = (a + jk * d) / 2
        coeffs[:, j, 3] = jk / 6
    return PolynomialTrajectory(breaks=br, coeffs=coeffs)


def ruckig_scaled(
    problem: Problem, planner: OptimalPlanner, jerk_max: Any, tol: float = 1e-3
) -> tuple[PolynomialTrajectory | None, float, Verification | None]:
    """Ruckig under the largest common scale of its limits whose motion passes the verifier.

    Ruckig ignores the torque limit, the tip speed and the joint range; scaling its speed,
    acceleration and jerk limits by one factor s in (0, 1] slows it down until
    ``planner.verifier.check`` passes every limit (joint range, speed, acceleration, torque,
    tip speed, |qdd(tf)| <= a_s, tf <= t_max and the boundary conditions). s = 1 is tried first
    and returned when it passes; otherwise s is halved until a motion passes (or tf exceeds
    t_max, which a smaller s only lengthens), then bisected between the passing and the failing
    scale until they are within ``tol``.

    Parameters
    ----------
    problem : Problem
        The request.
    planner : OptimalPlanner
        Supplies the verifier (its model and a_s).
    jerk_max : float or array_like
        Unscaled jerk limit (rad/s^3).
    tol : float
        Width of the final bracket of s (dimensionless).

    Returns
    -------
    trajectory : PolynomialTrajectory or None
        The verified motion of the largest passing scale found; None when none passes.
    scale : float
        Its scale (dimensionless; 0.0 when none passes).
    verification : Verification or None
        The verifier's result of the returned motion (of the last tried one when none passes;
        None when Ruckig produced nothing).
    """

    def attempt(s: float) -> tuple[PolynomialTrajectory | None, Verification | None]:
        traj = ruckig_trajectory(problem, jerk_max, s)
        return traj, (None if traj is None else planner.verifier.check(traj, problem))

    traj, ver = attempt(1.0)
    if ver is not None and ver.feasible:
        return traj, 1.0, ver
    last = ver
    hi, lo = 1.0, 0.5
    best: tuple[PolynomialTrajectory, Verification] | None = None
    while lo >= tol:
        traj, ver = attempt(lo)
        last = ver or last
        if ver is not None and ver.feasible:
            best = (traj, ver)
            break
        if traj is not None and traj.tf > problem.t_max:
            break
        hi, lo = lo, lo / 2
    if best is None:
        return None, 0.0, last
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        traj, ver = attempt(mid)
        if ver is not None and ver.feasible:
            lo, best = mid, (traj, ver)
        else:
            hi = mid
    return best[0], lo, best[1]


# ----------------------------------------------------------------- TOPP-RA ---
class _Path(AbstractGeometricPath):
    """A toppra geometric path q(s), s in [s0, s1], from a vectorised evaluator ``fn(s, order)``."""

    def __init__(self, fn: Any, interval: tuple[float, float], dof: int) -> None:
        self._fn, self._interval, self._dof = fn, np.array(interval, dtype=float), dof

    def __call__(self, path_positions: Any, order: int = 0) -> np.ndarray:
        s = np.asarray(path_positions, dtype=float)
        out = self._fn(np.atleast_1d(s), order)
        return out[0] if s.ndim == 0 else out

    @property
    def dof(self) -> int:
        return self._dof

    @property
    def path_interval(self) -> np.ndarray:
        return self._interval


def straight_path(q0: Any, qc: Any) -> AbstractGeometricPath:
    """The joint-space segment q(s) = q0 + s (qc - q0), s in [0, 1] (rad), as a toppra path.

    Parameters
    ----------
    q0, qc : array_like
        Start and end configurations (rad), shape (J,).

    Returns
    -------
    toppra.interpolator.AbstractGeometricPath
    """
    a, d = np.array(q0, dtype=float), np.array(qc, dtype=float) - np.asarray(q0, dtype=float)

    def fn(s: np.ndarray, order: int) -> np.ndarray:
        if order == 0:
            return a + s[:, None] * d
        return np.broadcast_to(d if order == 1 else 0.0 * d, (len(s), len(d))).copy()

    return _Path(fn, (0.0, 1.0), len(a))


def trajectory_path(traj: PolynomialTrajectory) -> AbstractGeometricPath:
    """The geometric path of a trajectory, q(s) = traj(s), s in [0, tf] (s = the trajectory's time).

    Parameters
    ----------
    traj : PolynomialTrajectory
        E.g. the planner's quintic optimum.

    Returns
    -------
    toppra.interpolator.AbstractGeometricPath
    """
    return _Path(lambda s, order: traj.evaluate(s, order), (0.0, traj.tf), traj.n_joints)


class _PathAcceleration(tc.LinearConstraint):
    """|q'(s) u + q''(s) x| <= limit per gridpoint: the joint accelerations, and a_s at the path's end."""

    def __init__(self, qdd_max: np.ndarray, a_end: float) -> None:
        super().__init__()
        self.qdd_max, self.a_end, self.dof = np.asarray(qdd_max, dtype=float), float(a_end), len(qdd_max)
        self.set_discretization_type(tc.DiscretizationType.Interpolation)

    def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args: Any, **kwargs: Any) -> tuple:
        ps, pss = path(gridpoints, 1), path(gridpoints, 2)
        d, n1 = self.dof, len(gridpoints)
        lim = np.tile(self.qdd_max, (n1, 1))
        lim[-1] = np.minimum(lim[-1], self.a_end)  # qdd(tf) = q'(s_N) u_{N-1} + q''(s_N) x_N
        f = np.tile(np.vstack([np.eye(d), -np.eye(d)]), (n1, 1, 1))
        g = np.hstack([lim, lim])
        return tc.canlinear_colloc_to_interpolate(ps, pss, np.zeros_like(ps), f, g, None, None, gridpoints)


class _TipSpeed(tc.LinearConstraint):
    """|J(q(s)) q'(s)| sd <= v_max: an upper bound on x = sd^2 at each gridpoint."""

    def __init__(self, v_max: float, params: HFMParams) -> None:
        super().__init__()
        self.v_max, self.params, self.dof = float(v_max), params, params.n_joints

    def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args: Any, **kwargs: Any) -> tuple:
        q, qs = path(gridpoints, 0), path(gridpoints, 1)
        speed = np.linalg.norm(np.einsum("nij,nj->ni", jacobian(q, self.params), qs), axis=1)  # m per unit s
        xmax = (self.v_max / np.maximum(speed, self.v_max * 1e-8)) ** 2  # at most 1e16
        return None, None, None, None, None, None, np.stack([np.zeros_like(xmax), xmax], axis=1)


def hermite_quintic(
    ts: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, qdd_end: np.ndarray | None = None
) -> PolynomialTrajectory:
    """Piecewise quintic through samples of (q, qd, qdd), exact at every sample time.

    Parameters
    ----------
    ts : numpy.ndarray
        (K + 1,) increasing sample times (s), ``ts[0] = 0``.
    q, qd : numpy.ndarray
        (K + 1, J) angles (rad) and speeds (rad/s) at ``ts``.
    qdd : numpy.ndarray
        (K + 1, J) accelerations (rad/s^2) at ``ts`` (a C2 interpolant); or, with ``qdd_end``,
        (K, J) at the start of each piece.
    qdd_end : numpy.ndarray, optional
        (K, J) accelerations at the end of each piece (one-sided values: qdd may jump at a knot).

    Returns
    -------
    PolynomialTrajectory
        K pieces of degree 5.
    """
    ts = np.asarray(ts, dtype=float)
    h = np.diff(ts)[:, None]
    acc0, acc1 = (qdd[:-1], qdd[1:]) if qdd_end is None else (qdd, qdd_end)
    dq = q[1:] - q[:-1]
    v0, v1, a0, a1 = qd[:-1] * h, qd[1:] * h, acc0 * h**2, acc1 * h**2  # in normalised time (t - t_k) / h
    c3 = 10 * dq - 6 * v0 - 4 * v1 - (3 * a0 - a1) / 2
    c4 = -15 * dq + 8 * v0 + 7 * v1 + (3 * a0 - 2 * a1) / 2
    c5 = 6 * dq - 3 * (v0 + v1) - (a0 - a1) / 2
    norm = np.stack([q[:-1], v0, a0 / 2, c3, c4, c5], axis=-1)  # (K, J, 6)
    return PolynomialTrajectory(breaks=ts, coeffs=norm / h[..., None] ** np.arange(6))


def toppra_trajectory(
    problem: Problem,
    path: AbstractGeometricPath | PolynomialTrajectory,
    n_grid: int = 200,
    dt: float = 0.002,
    margin: float = 0.01,
    a_s: float = A_S,
    aligned: bool = True,
    report: dict[str, Any] | None = None,
) -> PolynomialTrajectory | None:
    """TOPP-RA's time-optimal motion along a geometric path, as a piecewise quintic Hermite interpolant.

    TOPP-RA (``toppra.algorithm.TOPPRA``, seidel solver, ``n_grid`` uniform path intervals,
    interpolation discretisation) parameterises ``path`` under

    * the joint speeds ``qd_max`` (``JointVelocityConstraint``);
    * the joint accelerations ``qdd_max``, and |qdd(tf)| <= a_s at the last gridpoint;
    * the joint torques ``tau_max`` (``JointTorqueConstraint`` with our inverse dynamics,
      :func:`hfm_env.dynamics.dynamics`);
    * the tip speed: |J(q) q'(s)| sd <= v_max_ee, an upper bound on sd^2 per gridpoint;

    every limit tightened by ``margin`` (relative), since TOPP-RA imposes them at gridpoints
    only. The path speed sd starts at 0 (or, where the path itself has zero speed at its start,
    e.g. the path of a trajectory that starts at rest, at the largest controllable value: the
    joints still start at rest) and ends at 0. The joint range is the path's own (not imposed).

    **Conversion.** TOPP-RA's output (``ParametrizeConstAccel``: q(t) = path(s(t)) with s(t)
    quadratic between the gridpoint times, so qdd jumps there) is not piecewise polynomial of
    degree <= 5 in t. It is sampled, (q, qd, qdd), on a time grid of step <= ``dt`` and replaced
    by the piecewise quintic Hermite interpolant of those samples, which equals TOPP-RA's output
    at every sample; the verifier then checks that interpolant exactly, not TOPP-RA's output.
    ``aligned=True`` (default): the grid holds every gridpoint time, each TOPP-RA interval cut
    into equal steps <= ``dt``, and the accelerations at a gridpoint time are one-sided (each
    piece takes its own interval's limit), so the interpolant is C1 with TOPP-RA's jumps of qdd
    where TOPP-RA has them (exact for the straight path). ``aligned=False``: a uniform grid, a
    C2 interpolant that smooths each jump over one step (and overshoots the limits there).
    The largest deviations from TOPP-RA's output at the midpoints of the steps go to ``report``.

    Parameters
    ----------
    problem : Problem
        The request; only a start at rest (qd0 = 0) is handled.
    path : toppra.interpolator.AbstractGeometricPath or PolynomialTrajectory
        From q0 to qc (rad), e.g. :func:`straight_path`; a PolynomialTrajectory stands for its
        path (:func:`trajectory_path`).
    n_grid : int
        TOPP-RA's path intervals.
    dt : float
        Largest sample step of the conversion (s).
    margin : float
        Relative tightening of every limit, in [0, 0.5).
    a_s : float
        End-acceleration bound (rad/s^2); default the paper's :data:`planners.problem.A_S`.
    aligned : bool
        Knots at TOPP-RA's gridpoint times with one-sided accelerations (see above).
    report : dict, optional
        Filled with ``toppra_tf`` (s), ``pieces``, ``sd_start`` (path speed at s0),
        ``dev_q`` (rad), ``dev_qd`` (rad/s), ``dev_qdd`` (rad/s^2): the largest midpoint
        deviations of the interpolant from TOPP-RA's output.

    Returns
    -------
    PolynomialTrajectory or None
        Piecewise quintic in SI units; None for a moving start (qd0 != 0) or when TOPP-RA fails.
    """
    if np.any(problem.qd0 != 0):
        return None
    if not 0.0 <= margin < 0.5:
        raise ValueError(f"margin must be in [0, 0.5); got {margin!r}")
    if isinstance(path, PolynomialTrajectory):
        path = trajectory_path(path)
    prm, keep = problem.params, 1.0 - margin
    dyn = dynamics(prm)

    def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return np.asarray(dyn.tau_fn(q, qd, qdd)).ravel()

    tau = keep * prm.tau_max
    constraints = [
        tc.JointVelocityConstraint(keep * prm.qd_max),
        _PathAcceleration(keep * prm.qdd_max, keep * a_s),
        tc.JointTorqueConstraint(
            inv_dyn, np.stack([-tau, tau], axis=1), np.zeros(len(tau)), tc.DiscretizationType.Interpolation
        ),
        _TipSpeed(keep * prm.v_max_ee, prm),
    ]
    s0, s1 = path.path_interval
    algo = toppra.algorithm.TOPPRA(
        constraints,
        path,
        gridpoints=np.linspace(s0, s1, n_grid + 1),
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    sd_start = 0.0
    if np.linalg.norm(path(s0, 1)) < 1e-9:  # the path starts at rest: any sd_start keeps qd(0) = 0
        k = algo.compute_controllable_sets(0.0, 0.0)
        if np.all(np.isfinite(k)):
            sd_start = math.sqrt(max(k[0, 1], 0.0)) * (1 - 1e-6)
    out = algo.compute_trajectory(sd_start, 0.0)
    if out is None or not np.isfinite(out.duration):
        return None
    ss, sd = np.asarray(algo.problem_data.gridpoints), np.asarray(algo.problem_data.sd_vec)
    if aligned:
        traj = hermite_quintic(*_aligned_samples(path, ss, sd, dt))
    else:
        ts = np.linspace(0.0, out.duration, max(1, math.ceil(out.duration / dt - 1e-9)) + 1)
        traj = hermite_quintic(ts, out(ts, 0), out(ts, 1), out(ts, 2))
    if report is not None:
        mid = 0.5 * (traj.breaks[:-1] + traj.breaks[1:])
        dev = [float(np.max(np.abs(traj.evaluate(mid, o) - out(mid, o)))) for o in range(3)]
        report.update(toppra_tf=float(out.duration), pieces=len(mid), sd_start=sd_start)
        report.update(dev_q=dev[0], dev_qd=dev[1], dev_qdd=dev[2])
    return traj


def _aligned_samples(path: AbstractGeometricPath, ss: np.ndarray, sd: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """Samples of the aligned conversion: knots (K + 1,), q and qd (K + 1, J), qdd at each piece's start and end (K, J).

    TOPP-RA's constant path acceleration parameterization (as ``ParametrizeConstAccel``):
    on interval i, u_i = (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i)), T_i = 2 (s_{i+1} - s_i) / (sd_i + sd_{i+1}),
    s = s_i + sd_i tau + u_i tau^2 / 2, and q = p(s), qd = p'(s) sd, qdd = p''(s) sd^2 + p'(s) u_i.
    """
    ds = np.diff(ss)
    u = (sd[1:] ** 2 - sd[:-1] ** 2) / (2 * ds)
    dur = 2 * ds / (sd[:-1] + sd[1:])
    t0 = np.concatenate([[0.0], np.cumsum(dur)])
    m = np.maximum(1, np.ceil(dur / dt - 1e-9).astype(int))  # steps per interval
    idx = np.repeat(np.arange(len(ds)), m)  # interval of each piece
    frac = np.concatenate([np.arange(k) / k for k in m])  # piece start within its interval
    tau0 = frac * dur[idx]
    tau1 = tau0 + dur[idx] / m[idx]

    def state(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = ss[idx] + sd[idx] * tau + 0.5 * u[idx] * tau**2
        v = (sd[idx] + u[idx] * tau)[:, None]
        p1 = path(s, 1)
        return path(s, 0), p1 * v, path(s, 2) * v**2 + p1 * u[idx][:, None]

    qa, qda, qdda = state(tau0)
    qb, qdb, qddb = state(tau1)
    ts = np.concatenate([t0[idx] + tau0, [t0[-1]]])
    return ts, np.vstack([qa, qb[-1:]]), np.vstack([qda, qdb[-1:]]), qdda, qddb


# ----------------------------------------------------------------- bounds ---
def lower_bound(problem: Problem, params: HFMParams | None = None) -> float:
    """The per-joint bang-bang lower bound on the duration of any motion of the request (s).

    :func:`planners.problem.min_time_bound` of (q0, qc, qd0) under the speed and acceleration
    limits; no motion that respects them (quintic, Ruckig, TOPP-RA or any other) is faster.

    Parameters
    ----------
    problem : Problem
        The request.
    params : HFMParams, optional
        Limits (qd_max rad/s, qdd_max rad/s^2); default ``problem.params``.

    Returns
    -------
    float
    """
    prm = params or problem.params
    return min_time_bound(problem.q0, problem.qc, problem.qd0, prm.qd_max, prm.qdd_max)


# ------------------------------------------------------------- the rows ---
RUCKIG = f"Ruckig (jerk {JERK_MAX:g} rad/s^3), unscaled"
RUCKIG_SCALED = "Ruckig, limits scaled until verified"
TOPPRA_STRAIGHT = "TOPP-RA, straight joint path"
TOPPRA_OPTIMUM = "TOPP-RA, along the quintic optimum's path"


def run_peers(
    problem: Problem, planner: OptimalPlanner, optimum: PolynomialTrajectory | None, toppra: bool = True
) -> list[tuple[str, PolynomialTrajectory | None, float]]:
    """Every peer's motion of ``problem`` and its planning time: ``(row name, motion or None, ms)``.

    Ruckig unscaled and scaled until ``planner``'s verifier passes (its verifications timed in),
    then, with ``toppra``, TOPP-RA along the straight path and, when ``optimum`` is given, along
    its path (the conversion timed in, not the verification). The caller verifies each motion.
    """
    jobs: list[tuple[str, Callable[[], PolynomialTrajectory | None]]] = [
        (RUCKIG, lambda: ruckig_trajectory(problem, JERK_MAX)),
        (RUCKIG_SCALED, lambda: ruckig_scaled(problem, planner, JERK_MAX)[0]),
    ]
    if toppra:
        jobs.append((TOPPRA_STRAIGHT, lambda: toppra_trajectory(problem, straight_path(problem.q0, problem.qc))))
        if optimum is not None:
            jobs.append((TOPPRA_OPTIMUM, lambda: toppra_trajectory(problem, trajectory_path(optimum))))
    out = []
    for name, job in jobs:
        t0 = time.perf_counter()
        traj = job()
        out.append((name, traj, 1e3 * (time.perf_counter() - t0)))
    return out


def record(
    row: dict[str, Any], verifier: Verifier, traj: PolynomialTrajectory | None, ms: float, pb: Problem, lb: float
) -> Verification | None:
    """Add a planned motion to a benchmark row: its planning time ``ms``, whether it verifies on ``pb`` and, when it
    does, its tf against the bound ``lb`` (s); returns its verification when it passes (else None)."""
    row["ms"].append(ms)
    ver = None if traj is None else verifier.check(traj, pb)
    ok = bool(ver is not None and ver.feasible)
    row["verified"].append(ok)
    if not ok:
        return None
    row["ratio"].append(traj.tf / lb)
    return ver
