"""Independent continuous-time check of a trajectory against every constraint.

Nothing here reuses the NLP's grid or its tightened bounds:

* joint angle, speed and acceleration (Eq. 15-17) and |qdd(tf)| (Eq. 20): exact
  extrema of the polynomial pieces (end points and real roots of the derivative);
* a start faster than a joint's speed limit (``Problem.make(overrun=True)``, the measured state
  of an arm that overran): that joint's speed may exceed the limit only from the start on, while
  it falls monotonically, until it first reaches the limit; from then on the limit holds as for
  any joint. Any rise of the speed while above the limit (even one that stays below the start's
  speed) is a violation (rad/s: the rise), so a verified motion brings the joint back at once;
  every other joint, and every other limit, is checked as strictly as before;
* torque (Eq. 18) and tip speed (Eq. 21): ``n_dense`` (>= 1,000) uniform samples
  plus a bound on what happens between samples, ``h^2 / 8 * max|f''|`` with the
  second derivative estimated from the samples;
* tf <= t_max (Eq. 19) and the boundary conditions (Eq. 11-14);
* P of Eq. (9) by composite Simpson on the dense samples.

Violations are reported in the unit of each limit (rad, rad/s, rad/s^2, Nm,
m/s, rad/s^2, s) as ``worst value - limit``: <= 0 when satisfied.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hfm_env.dynamics import rnea
from hfm_env.kinematics import forward_kinematics_casadi, jacobian_casadi
from hfm_env.model import SP_TOLERANCE, HFMParams, default_params
from planners import codegen
from planners.problem import PlannerConfig, Problem
from hfm_env.trajectory import PolynomialTrajectory

#: constraint names, in the order of the paper's Eq. (15)-(21)
LIMIT_KEYS = ("q", "qd", "qdd", "tau", "tf", "qdd_end", "v_ee")
#: the keep-out constraint (not the paper's): checked and reported only for requests that ask
SP_KEY = "sp"
#: rows of the dense function: tau (3), |v|^2, power^2, button position (3)
N_DENSE_ROWS = 8
#: SP intrusion (m) tolerated: the one definition of SP, :data:`hfm_env.model.SP_TOLERANCE`
SP_TOL = SP_TOLERANCE


@dataclass
class Verification:
    """Result of :meth:`Verifier.check`.

    Attributes
    ----------
    feasible : bool
        Every violation <= tolerance and the boundary conditions hold.
    violations : dict[str, float]
        Worst amount over each limit (``LIMIT_KEYS``, plus ``"sp"``, the button's
        largest signed distance into SP (m), for keep-out requests), <= 0 when
        satisfied.
    boundary_error : float
        Largest error of q(0) = q0, qd(0) = qd0, q(tf) = qc, qd(tf) = 0 (rad, rad/s).
    power : float
        P of Eq. (9) by dense quadrature (sqrt(W^2 s)).
    worst_time : dict[str, float]
        Time (s) of the worst value of each path constraint.
    """

    feasible: bool
    violations: dict[str, float]
    boundary_error: float
    power: float
    worst_time: dict[str, float] = field(default_factory=dict)

    def failed(self) -> list[str]:
        """Names of the violated constraints."""
        return [k for k, v in self.violations.items() if v > 0]


@functools.cache
def _derivative_maps(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear maps from polynomial coefficients (k, ascending) to

    * ``E[o]`` (k x k): the coefficients of the o-th derivative, o = 0, 1, 2;
    * ``D[o]`` (k x k-1): the coefficients of the (o+1)-th derivative times t^o,
      so that the three root problems share the degree k - 2.
    """
    deriv = np.diag(np.arange(1.0, k), -1)  # c -> c' (padded)
    e = [np.eye(k), deriv, deriv @ deriv]
    # times t^o: index i -> i + o, keep k - 1 coefficients
    return np.stack(e), np.stack([e[o] @ deriv @ np.eye(k, k - 1, o) for o in range(3)])


def limit_scales(params: HFMParams, t_max: float, a_s: float, q_scale: float = 1.0) -> dict[str, float]:
    """A typical size of each limit of ``LIMIT_KEYS`` (its unit), to express tolerances relatively.

    Parameters
    ----------
    params : HFMParams
        Limits.
    t_max : float
        Motion-time bound (s).
    a_s : float
        End-acceleration bound (rad/s^2).
    q_scale : float
        Size used for the joint range (rad).
    """
    return {
        "q": q_scale,
        "qd": float(params.qd_max.max()),
        "qdd": float(params.qdd_max.max()),
        "tau": float(params.tau_max.max()),
        "tf": t_max,
        "qdd_end": a_s,
        "v_ee": params.v_max_ee,
    }


def _kinematic_extrema(coeffs: np.ndarray, breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact extrema of q, qd and qdd of a piecewise polynomial trajectory, in one batched pass.

    For each piece, joint and derivative order (0, 1, 2) the candidates are the
    piece's ends and the real roots of the next derivative inside the piece. All
    root problems are brought to one degree by multiplying with powers of t (which
    only adds roots at t = 0, an end point anyway) and solved as eigenvalues of one
    stack of companion matrices.

    Parameters
    ----------
    coeffs : numpy.ndarray
        (P, J, K) ascending powers of the time since each piece's start, K >= 4.
    breaks : numpy.ndarray
        (P + 1,) piece boundaries (s).

    Returns
    -------
    vmax, vmin, t_absmax : numpy.ndarray
        (3, J) max, min and time of the max |value| of q, qd, qdd (rows).
    ends : numpy.ndarray
        (3, J, 2) values of q, qd, qdd at t = 0 and t = tf.
    """
    n_p, n_j, k = coeffs.shape
    emap, dmap = _derivative_maps(k)
    polys = coeffs[:, None] @ emap[None]  # (P, 3, J, k): q, qd, qdd
    flat = (coeffs[:, None] @ dmap[None]).reshape(-1, k - 1)  # their derivatives (times t^o), degree k - 2
    deg = k - 2
    lead = flat[:, -1]
    ok = np.abs(lead) > 1e-12 * np.maximum(np.abs(flat).max(axis=1), 1e-300)
    roots = np.zeros((flat.shape[0], deg))
    if np.all(ok):
        comp = np.zeros((flat.shape[0], deg, deg))
        comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        comp[:, :, -1] = -flat[:, :-1] / lead[:, None]
        eig = np.linalg.eigvals(comp)
        roots = np.where(np.abs(eig.imag) <= 1e-9 * np.maximum(1.0, np.abs(eig.real)), eig.real, 0.0)
    else:  # a degenerate leading term (e.g. an exact cubic): generic root finder, row by row
        for i, c in enumerate(flat):
            c = np.trim_zeros(c, "b")
            if len(c) > 1:
                r = np.polynomial.polynomial.polyroots(c)
                r = r.real[np.abs(r.imag) <= 1e-9]
                roots[i, : min(len(r), deg)] = r[:deg]
    dt = np.diff(breaks)[:, None, None, None]
    roots = roots.reshape(n_p, 3, n_j, deg)
    inside = np.where((roots > 0) & (roots < dt), roots, 0.0)
    ts = np.concatenate([np.zeros((n_p, 3, n_j, 1)), np.broadcast_to(dt, (n_p, 3, n_j, 1)), inside], axis=-1)
    vals = ((ts[..., None] ** np.arange(k)) @ polys[..., None])[..., 0]  # (P, 3, J, C)
    if n_p == 1:
        vals2, t2 = vals[0], ts[0]
    else:
        vals2 = vals.transpose(1, 2, 0, 3).reshape(3, n_j, -1)
        t2 = (ts + breaks[:-1, None, None, None]).transpose(1, 2, 0, 3).reshape(3, n_j, -1)
    i_abs = np.abs(vals2).argmax(axis=-1)
    t_at = t2[np.arange(3)[:, None], np.arange(n_j)[None, :], i_abs]
    ends = np.stack([vals[0, :, :, 0], vals[-1, :, :, 1]], axis=-1)
    return vals2.max(axis=-1), vals2.min(axis=-1), t_at, ends


def _real_roots(c: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Sorted real roots in (lo, hi] of the polynomial ``c`` (ascending coefficients)."""
    c = np.trim_zeros(np.asarray(c, dtype=float), "b")
    if len(c) < 2:
        return np.zeros(0)
    r = np.polynomial.polynomial.polyroots(c)
    r = r.real[np.abs(r.imag) <= 1e-9 * np.maximum(1.0, np.abs(r.real))]
    return np.sort(r[(r > lo) & (r <= hi)])


def overrun_speed_violation(traj: PolynomialTrajectory, j: int, limit: float) -> tuple[float, float]:
    """The speed violation (rad/s) of joint ``j`` whose start is faster than ``limit``, and its time (s).

    The rule: from the start until the speed first reaches ``limit`` (time t1), the speed
    ``|qd_j|`` must not rise (the violation is its largest rise over its running minimum,
    exact: the speed is monotone between the pieces' critical points); from t1 on, the usual
    ``max |qd_j| - limit`` (exact extrema). The result is the larger of the two, so that <= 0
    (to round-off) means the joint comes straight back within its limit and stays there.

    Parameters
    ----------
    traj : PolynomialTrajectory
        The motion; ``|qd_j(0)| > limit``.
    j : int
        The joint.
    limit : float
        Its speed limit qd_max (rad/s).

    Returns
    -------
    (float, float)
        The violation (rad/s, <= 0 when satisfied) and the time of the worst value (s).
    """
    poly = np.polynomial.polynomial
    speed = traj.derivative_coeffs(1)[:, j]  # (P, K - 1): qd_j on each piece, local time
    breaks = traj.breaks
    sign = 1.0 if speed[0, 0] > 0 else -1.0
    rise, t_rise, run_min = 0.0, 0.0, np.inf
    first, t1 = len(speed), float(breaks[-1])  # the piece and time where the speed reaches the limit
    for p, c in enumerate(sign * speed):  # phase 1: above the limit, falling
        dt = float(breaks[p + 1] - breaks[p])
        shifted = c.copy()
        shifted[0] -= limit
        cross = _real_roots(shifted, 0.0, dt) if shifted[0] > 0 else np.zeros(1)
        end = float(cross[0]) if len(cross) else dt
        crit = _real_roots(poly.polyder(c), 0.0, end)
        ts = np.concatenate([[0.0], crit[crit < end], [end]])
        for t, v in zip(ts, poly.polyval(ts, c), strict=True):
            run_min = min(run_min, float(v))
            if v - run_min > rise:
                rise, t_rise = float(v - run_min), float(breaks[p] + t)
        if len(cross):
            first, t1 = p, float(breaks[p] + end)
            break
    worst, t_worst = -np.inf, t1  # phase 2: within the limit from t1 on
    for p in range(first, len(speed)):
        c = speed[p]
        dt = float(breaks[p + 1] - breaks[p])
        start = t1 - float(breaks[p]) if p == first else 0.0
        ts = np.concatenate([[start], _real_roots(poly.polyder(c), start, dt), [dt]])
        vals = np.abs(poly.polyval(ts, c)) - limit
        i = int(np.argmax(vals))
        if vals[i] > worst:
            worst, t_worst = float(vals[i]), float(breaks[p] + ts[i])
    if first == len(speed):  # never back within the limit: over it at the end
        worst, t_worst = float(abs(poly.polyval(float(breaks[-1] - breaks[-2]), speed[-1])) - limit), t1
    return (rise, t_rise) if rise > worst else (worst, t_worst)


class Verifier:
    """Continuous-time constraint checker for one robot model and configuration.

    Parameters
    ----------
    params : HFMParams, optional
        Robot model (limits, dynamics).
    config : PlannerConfig, optional
        Supplies a_s and the planned joint acceleration limit (``servo_margin``).
    n_dense : int
        Dense samples for torque, tip speed and P (odd, >= 1001).
    tol : float
        Relative tolerance on every limit (numerical round-off only).
    compile : bool, optional
        Compile the dense evaluation (cached); ``None``: when a compiler exists.
    """

    def __init__(
        self,
        params: HFMParams | None = None,
        config: PlannerConfig | None = None,
        n_dense: int = 1001,
        tol: float = 1e-9,
        compile: bool | None = None,
    ) -> None:
        if n_dense < 1001 or n_dense % 2 == 0:
            raise ValueError(f"n_dense must be an odd integer in [1001, inf); got {n_dense!r}")
        self.params = params or default_params()
        self.config = config or PlannerConfig()
        self.n_dense, self.tol = n_dense, tol
        self._dense = self._dense_function(compile)
        self._buf, self._buf_eval = self._dense.buffer()
        self._unit_grid = np.linspace(0.0, 1.0, n_dense)

    def _dense_function(self, compile: bool | None) -> ca.Function:
        """(coeffs (3 x 6), t (1 x n)) -> rows tau (3), |v|^2, power^2, button position (3) at each time."""
        prm = self.params
        c, t = ca.SX.sym("c", 3, 6), ca.SX.sym("t")
        powers = ca.vertcat(*[t**k for k in range(6)])
        dpow = ca.vertcat(0, *[k * t ** (k - 1) for k in range(1, 6)])
        ddpow = ca.vertcat(0, 0, *[k * (k - 1) * t ** (k - 2) for k in range(2, 6)])
        q, qd, qdd = c @ powers, c @ dpow, c @ ddpow
        tau = rnea(q, qd, qdd, prm)
        v = jacobian_casadi(q, prm) @ qd
        tip = forward_kinematics_casadi(q, prm)
        point = ca.Function("hfm_dense_point", [c, t], [ca.vertcat(tau, ca.sumsqr(v), ca.sumsqr(qd * tau), tip)])
        mapped = point.map(self.n_dense)
        cm, tm = ca.MX.sym("c", 3, 6), ca.MX.sym("t", 1, self.n_dense)
        fn = ca.Function("hfm_dense", [cm, tm], [mapped(cm, tm)])
        if compile is not False:
            key = codegen.cache_key(model=prm.digest, n_dense=self.n_dense, what="dense", rows=N_DENSE_ROWS)

            lib = codegen.compile_cached("hfm_dense", key, lambda path: codegen.generate_c(fn, path))
            if lib is not None:
                return ca.external("hfm_dense", str(lib))
        return fn

    def check(self, traj: PolynomialTrajectory, problem: Problem) -> Verification:
        """Check ``traj`` against every constraint of ``problem``.

        Parameters
        ----------
        traj : PolynomialTrajectory
            The trajectory (one or more polynomial pieces).
        problem : Problem
            The request (boundary conditions, t_max).

        Returns
        -------
        Verification
        """
        prm, tol = self.params, self.tol
        tf = traj.tf
        viol: dict[str, float] = {}
        when: dict[str, float] = {}
        # exact polynomial extrema: q, qd, qdd
        vmax, vmin, t_at, ends = _kinematic_extrema(traj.coeffs, traj.breaks)
        viol["q"] = float(np.max(np.maximum(vmax[0] - prm.q_max, prm.q_min - vmin[0])))
        for row, key, lim in ((1, "qd", prm.qd_max), (2, "qdd", self.config.qdd_limit(prm))):
            over = np.maximum(vmax[row], -vmin[row]) - lim
            at = t_at[row].copy()
            if row == 1:  # joints that start above their speed limit: the overrun rule
                for jo in np.flatnonzero(np.abs(problem.qd0) > prm.qd_max):
                    over[jo], at[jo] = overrun_speed_violation(traj, int(jo), float(prm.qd_max[jo]))
            j = int(np.argmax(over))
            viol[key], when[key] = float(over[j]), float(at[j])
        viol["tf"] = tf - problem.t_max
        viol["qdd_end"] = float(np.max(np.abs(ends[2, :, 1])) - self.config.a_s)
        # dense: torque, tip speed, power
        ts = self._unit_grid * tf
        rows = self._dense_rows(traj, ts)
        h = ts[1] - ts[0]
        # bound the smooth signals tau and |v|^2 (not |tau| or |v|, which have kinks at 0):
        # between two samples a C2 function exceeds the larger one by at most h^2/8 max|f''|
        sig = rows[0:4]  # tau (3) and |v|^2
        slack = np.abs(np.diff(sig, 2, axis=1)).max(axis=1) / 8.0
        i_hi, i_lo = sig.argmax(axis=1), sig.argmin(axis=1)
        rng4 = np.arange(4)
        hi, lo = sig[rng4, i_hi] + slack, sig[rng4, i_lo] - slack
        over = np.maximum(hi[:3], -lo[:3]) - prm.tau_max
        j = int(np.argmax(over))
        viol["tau"] = float(over[j])
        when["tau"] = float(ts[i_hi[j] if hi[j] >= -lo[j] else i_lo[j]])
        viol["v_ee"] = float(np.sqrt(max(hi[3], 0.0)) - prm.v_max_ee)
        when["v_ee"] = float(ts[i_hi[3]])
        power = float(np.sqrt(max(_simpson(rows[4], h), 0.0)))
        if problem.keep_out:
            # the signed distance to the panel plane is smooth: the same h^2/8 bound
            # (violation: the worst distance beyond the plane minus SP_TOL, <= 0 when out of SP)
            dist = prm.panel.signed_distance(rows[5:8].T)
            i = int(dist.argmax())
            viol[SP_KEY] = float(dist[i] + np.abs(np.diff(dist, 2)).max() / 8.0) - SP_TOL
            when[SP_KEY] = float(ts[i])
        # boundary conditions
        bc = np.concatenate(
            [ends[0, :, 0] - problem.q0, ends[1, :, 0] - problem.qd0, ends[0, :, 1] - problem.qc, ends[1, :, 1]]
        )
        boundary = float(np.max(np.abs(bc)))
        scale = limit_scales(prm, problem.t_max, max(self.config.a_s, 1.0), q_scale=1.0)
        ok = all(viol[k] <= tol * scale[k] for k in LIMIT_KEYS) and boundary <= 1e-7 and tf > 0
        ok = ok and (not problem.keep_out or viol[SP_KEY] <= 0.0)
        keys = (*LIMIT_KEYS, SP_KEY) if problem.keep_out else LIMIT_KEYS
        return Verification(
            feasible=bool(ok),
            violations={k: viol[k] for k in keys},
            boundary_error=boundary,
            power=power,
            worst_time=when,
        )

    def _eval_dense(self, coeffs: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """Dense rows (N_DENSE_ROWS, n) through casadi's zero-copy buffer interface."""
        c = np.array(coeffs, dtype=float).ravel(order="F")  # casadi is column-major; keep alive
        t = np.ascontiguousarray(ts, dtype=float)
        out = np.empty((self.n_dense, N_DENSE_ROWS))  # row-major (n, rows) == column-major (rows, n)
        self._buf.set_arg(0, memoryview(c))
        self._buf.set_arg(1, memoryview(t))
        self._buf.set_res(0, memoryview(out.reshape(-1)))
        self._buf_eval()
        return np.ascontiguousarray(out.T)  # row operations below want contiguous rows

    def _dense_rows(self, traj: PolynomialTrajectory, ts: np.ndarray) -> np.ndarray:
        """Dense rows (N_DENSE_ROWS, n) of a trajectory of one or more pieces of degree <= 5."""
        n_p, n_j, k = traj.coeffs.shape
        if n_j != 3 or k > 6:
            raise ValueError(f"the verifier handles 3 joints and degree <= 5; got {n_j} joints, degree {k - 1}")
        coeffs = np.zeros((n_p, 3, 6))
        coeffs[..., :k] = traj.coeffs
        if n_p == 1:
            return self._eval_dense(coeffs[0], ts)
        piece = np.clip(np.searchsorted(traj.breaks, ts, side="right") - 1, 0, n_p - 1)
        rows = np.empty((N_DENSE_ROWS, len(ts)))
        for p in range(n_p):  # each piece on its own local time, through the same function
            mask = piece == p
            rows[:, mask] = self._eval_dense(coeffs[p], ts - traj.breaks[p])[:, mask]
        return rows


def _simpson(y: np.ndarray, h: float) -> float:
    """Composite Simpson rule over an odd number of equally spaced samples."""
    return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))
