"""Independent continuous-time check of a trajectory against every constraint.

Nothing here reuses the NLP's grid or its tightened bounds:

* joint angle, speed and acceleration (Eq. 15-17) and |qdd(tf)| (Eq. 20): exact
  extrema of the polynomial pieces (end points and real roots of the derivative);
* torque (Eq. 18) and tip speed (Eq. 21): ``n_dense`` (>= 1,000) uniform samples
  plus a bound on what happens between samples, ``h^2 / 8 * max|f''|`` with the
  second derivative estimated from the samples;
* tf <= t_max (Eq. 19) and the boundary conditions (Eq. 11-14);
* P of Eq. (9) by composite Simpson on the dense samples.

Violations are reported in the unit of each limit (rad, rad/s, rad/s^2, Nm,
m/s, rad/s^2, s) as ``worst value - limit``: <= 0 when satisfied.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from hfm_env.dynamics import rnea
from hfm_env.kinematics import jacobian_casadi
from hfm_env.model import HFMParams, default_params
from planners import codegen
from planners.problem import PlannerConfig, Problem
from planners.trajectory import PolynomialTrajectory

#: constraint names, in the order of the paper's Eq. (15)-(21)
LIMIT_KEYS = ("q", "qd", "qdd", "tau", "tf", "qdd_end", "v_ee")


@dataclass
class Verification:
    """Result of :meth:`Verifier.check`.

    Attributes
    ----------
    feasible : bool
        Every violation <= tolerance and the boundary conditions hold.
    violations : dict[str, float]
        Worst amount over each limit (``LIMIT_KEYS``), <= 0 when satisfied.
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


def _poly_extrema(coeffs: np.ndarray, breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact max and min of each joint's piecewise polynomial, and the time of its max |.|.

    Candidates are the piece ends and the real roots of the derivative inside each
    piece, found for all joints at once as eigenvalues of companion matrices.

    Parameters
    ----------
    coeffs : numpy.ndarray
        (P, J, K) ascending powers of the time since each piece's start.
    breaks : numpy.ndarray
        (P + 1,) piece boundaries (s).

    Returns
    -------
    tuple of numpy.ndarray
        (max, min, time of max |value|), each (J,).
    """
    n_pieces, n_joints, k = coeffs.shape
    dt = np.diff(breaks)  # (P,)
    cand = [np.zeros((n_pieces, n_joints, 1)), np.broadcast_to(dt[:, None, None], (n_pieces, n_joints, 1))]
    if k > 2:
        d = coeffs[..., 1:] * np.arange(1, k)  # derivative, (P, J, K - 1)
        deg = k - 2
        lead = d[..., -1]
        scale = np.max(np.abs(d), axis=-1)
        ok = np.abs(lead) > 1e-12 * np.maximum(scale, 1e-300)
        roots = np.full((n_pieces, n_joints, deg), np.nan)
        if np.any(ok):
            comp = np.zeros((int(ok.sum()), deg, deg))
            comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
            comp[:, :, -1] = -d[ok][:, :-1] / lead[ok][:, None]
            eig = np.linalg.eigvals(comp)
            real = np.where(np.abs(eig.imag) <= 1e-9 * np.maximum(1.0, np.abs(eig.real)), eig.real, np.nan)
            roots[ok] = real
        for p, j in zip(*np.nonzero(~ok), strict=True):  # degenerate leading term: generic root finder
            r = np.polynomial.polynomial.polyroots(np.trim_zeros(d[p, j], "b")) if np.any(d[p, j]) else []
            r = np.asarray(r)
            r = r.real[np.abs(r.imag) <= 1e-9] if r.size else r
            roots[p, j, : len(r)] = r[:deg]
        inside = (roots > 0) & (roots < dt[:, None, None])
        cand.append(np.where(inside, roots, 0.0))
    ts = np.concatenate(cand, axis=-1)  # (P, J, C)
    vals = np.sum(coeffs[..., None, :] * ts[..., None] ** np.arange(k), axis=-1)
    t_abs = ts + breaks[:-1, None, None]
    flat_vals = vals.transpose(1, 0, 2).reshape(n_joints, -1)
    flat_t = t_abs.transpose(1, 0, 2).reshape(n_joints, -1)
    i_abs = np.argmax(np.abs(flat_vals), axis=1)
    return flat_vals.max(axis=1), flat_vals.min(axis=1), flat_t[np.arange(n_joints), i_abs]


class Verifier:
    """Continuous-time constraint checker for one robot model and configuration.

    Parameters
    ----------
    params : HFMParams, optional
        Robot model (limits, dynamics).
    config : PlannerConfig, optional
        Supplies a_s.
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
        self.n_dense = n_dense
        self.tol = tol
        self._dense = self._dense_function(compile)
        self._buf, self._buf_eval = self._dense.buffer()

    def _dense_function(self, compile: bool | None) -> ca.Function:
        """(coeffs (3 x 6), t (1 x n)) -> rows tau (3), v (3), power^2 (1) at each time."""
        prm = self.params
        c, t = ca.SX.sym("c", 3, 6), ca.SX.sym("t")
        powers = ca.vertcat(*[t**k for k in range(6)])
        dpow = ca.vertcat(0, *[k * t ** (k - 1) for k in range(1, 6)])
        ddpow = ca.vertcat(0, 0, *[k * (k - 1) * t ** (k - 2) for k in range(2, 6)])
        q, qd, qdd = c @ powers, c @ dpow, c @ ddpow
        tau = rnea(q, qd, qdd, prm)
        v = jacobian_casadi(q, prm) @ qd
        point = ca.Function("hfm_dense_point", [c, t], [ca.vertcat(tau, v, ca.sumsqr(qd * tau))])
        mapped = point.map(self.n_dense)
        cm, tm = ca.MX.sym("c", 3, 6), ca.MX.sym("t", 1, self.n_dense)
        fn = ca.Function("hfm_dense", [cm, tm], [mapped(cm, tm)])
        if compile is not False:
            key = codegen.cache_key(model=prm.digest, n_dense=self.n_dense, what="dense")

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
        qmax, qmin, _ = _poly_extrema(traj.coeffs, traj.breaks)
        viol["q"] = float(np.max(np.maximum(qmax - prm.q_max, prm.q_min - qmin)))
        for key, order, lim in (("qd", 1, prm.qd_max), ("qdd", 2, prm.qdd_max)):
            hi, lo, t_at = _poly_extrema(traj.derivative_coeffs(order), traj.breaks)
            over = np.maximum(hi, -lo) - lim
            viol[key] = float(np.max(over))
            when[key] = float(t_at[int(np.argmax(over))])
        viol["tf"] = tf - problem.t_max
        qdd_end = traj.evaluate(tf, 2)
        viol["qdd_end"] = float(np.max(np.abs(qdd_end)) - self.config.a_s)
        # dense: torque, tip speed, power
        ts = np.linspace(0.0, tf, self.n_dense)
        if traj.coeffs.shape[0] == 1 and traj.coeffs.shape[1:] == (3, 6):
            rows = self._eval_dense(traj.coeffs[0], ts)
        else:  # several pieces: evaluate piece by piece through the same function
            rows = self._dense_pieces(traj, ts)
        h = ts[1] - ts[0]
        tau, v2 = rows[0:3], np.sum(rows[3:6] ** 2, axis=0, keepdims=True)
        # bound the smooth signals (tau and -tau, |v|^2), not |tau| or |v| which have kinks at 0
        top, when["tau"] = self._sampled_max(np.vstack([tau, -tau]), h, ts)
        viol["tau"] = float(np.max(top - np.tile(prm.tau_max, 2)))
        top, when["v_ee"] = self._sampled_max(v2, h, ts)
        viol["v_ee"] = float(np.sqrt(max(top[0], 0.0)) - prm.v_max_ee)
        power = float(np.sqrt(max(_simpson(rows[6], h), 0.0)))
        # boundary conditions
        bc = np.concatenate(
            [
                traj.evaluate(0.0) - problem.q0,
                traj.evaluate(0.0, 1) - problem.qd0,
                traj.evaluate(tf) - problem.qc,
                traj.evaluate(tf, 1),
            ]
        )
        boundary = float(np.max(np.abs(bc)))
        scale = {
            "q": 1.0,
            "qd": float(prm.qd_max.max()),
            "qdd": float(prm.qdd_max.max()),
            "tau": float(prm.tau_max.max()),
            "tf": problem.t_max,
            "qdd_end": max(self.config.a_s, 1.0),
            "v_ee": prm.v_max_ee,
        }
        ok = all(viol[k] <= tol * scale[k] for k in LIMIT_KEYS) and boundary <= 1e-7 and tf > 0
        return Verification(
            feasible=bool(ok),
            violations={k: viol[k] for k in LIMIT_KEYS},
            boundary_error=boundary,
            power=power,
            worst_time=when,
        )

    def _eval_dense(self, coeffs: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """Dense rows (7, n) through casadi's zero-copy buffer interface."""
        c = np.array(coeffs, dtype=float).ravel(order="F")  # casadi is column-major; keep alive
        t = np.ascontiguousarray(ts, dtype=float)
        out = np.empty((self.n_dense, 7))  # row-major (n, 7) == column-major (7, n)
        self._buf.set_arg(0, memoryview(c))
        self._buf.set_arg(1, memoryview(t))
        self._buf.set_res(0, memoryview(out.reshape(-1)))
        self._buf_eval()
        return out.T

    def _dense_pieces(self, traj: PolynomialTrajectory, ts: np.ndarray) -> np.ndarray:
        raise NotImplementedError("dense evaluation of multi-piece trajectories comes with the piecewise family")

    @staticmethod
    def _sampled_max(vals: np.ndarray, h: float, ts: np.ndarray) -> tuple[np.ndarray, float]:
        """Upper bound of each row's maximum over [0, tf], and the time of the largest sample.

        Between two samples a C2 function exceeds the larger sample by at most
        ``h^2 / 8 * max|f''|``; ``f''`` is estimated by second differences.
        """
        curv = np.abs(np.diff(vals, n=2, axis=1)).max(axis=1) / h**2
        top = vals.max(axis=1) + h**2 / 8.0 * curv
        j = int(np.argmax(vals.max(axis=1)))
        return top, float(ts[int(np.argmax(vals[j]))])


def _simpson(y: np.ndarray, h: float) -> float:
    """Composite Simpson rule over an odd number of equally spaced samples."""
    return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))
