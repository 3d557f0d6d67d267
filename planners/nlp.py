"""The paper's NLP, Eq. (7)-(23), in casadi, solved by SQP (``sqpmethod`` + DAQP).

Reads like Section 4.3 of the paper::

    minimise   F = w * ( beta * alpha * tf + (1 - beta) * P )              (8)
               P = sqrt( int_0^tf sum_i (qd_i tau_i)^2 dt )                 (9)
    over       z = (c2_i tf^2, c3_i tf^3 for each joint i, tf)              (scaled C)
    subject to tau = M(q) qdd + C(q, qd) qd + G(q)                          (10)
               q(0) = q0, qd(0) = qd0, q(tf) = qc, qd(tf) = 0          (11-14, by construction)
               q_min <= q(t) <= q_max                                       (15)
               |qd(t)| <= qd_max, |qdd(t)| <= qdd_max, |tau(t)| <= tau_max  (16-18)
               tf <= t_max = tc - Ts                                        (19)
               |qdd(tf)| <= a_s                                             (20)
               |J(q) qd| <= Vs                                              (21-23)
               n . (p(q) - c) <= 0          (optional: the button stays in SE; not the paper's)

``w`` is 1 for the full problem and 0 for the paper's feasibility-only
refinement (Eq. 27): one compiled solver serves both. Path constraints are
imposed on a uniform grid of ``n_grid`` normalised times with bounds tightened
by ``margin``; P uses ``n_quad`` Gauss-Legendre nodes. One SX function of a
single time point (trajectory, RNEA, Jacobian) is mapped over all nodes; the
NLP's functions (objective, constraints, their Jacobian and the exact Lagrangian
Hessian) are generated as C from the flat SX graph and compiled once per machine
(:mod:`planners.codegen`); without a compiler the same SX graph runs in casadi's
virtual machine.

The NLP parameter vector ``p`` holds the request and the limits' normalisers,
so changing a request or a bound never recompiles.
"""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hfm_env.dynamics import rnea
from hfm_env.kinematics import forward_kinematics_casadi, jacobian_casadi
from hfm_env.model import SP_TOLERANCE, HFMParams, default_params
from planners import codegen
from planners.problem import PlannerConfig, Problem
from hfm_env.trajectory import TrajectoryFamily, cost, make_family

#: rows of the per-point function ("sp": the button's signed distance to the panel plane
#: (m), times the request's keep-out flag)
ROWS = {"q": slice(0, 3), "qd": slice(3, 6), "qdd": slice(6, 9), "tau": slice(9, 12), "v2": 12, "sp": 13, "pow": 14}
N_CON_ROWS = 14  # rows that are constrained (all but the power)
#: the NLP's parameter vector p, entry by entry (name -> size), in order: the request
#: (rad, rad/s), the objective's alpha, beta and weight w (0: feasibility only), the limits
#: (rad/s, rad/s^2, Nm, m/s) and the panel plane (unit normal, offset n . c in m, keep-out flag)
PARAM_SIZES = {
    "q0": 3,
    "qd0": 3,
    "qc": 3,
    "alpha": 1,
    "beta": 1,
    "w": 1,
    "qd_max": 3,
    "qdd_max": 3,
    "tau_max": 3,
    "v_max": 1,
    "normal": 3,
    "offset": 1,
    "keep_out": 1,
}
#: name -> index (size 1) or slice of p
PARAM_LAYOUT: dict[str, int | slice] = {}
N_PARAM = 0
for _name, _size in PARAM_SIZES.items():
    PARAM_LAYOUT[_name] = N_PARAM if _size == 1 else slice(N_PARAM, N_PARAM + _size)
    N_PARAM += _size
del _name, _size


def unpack_params(p: Any) -> dict[str, Any]:
    """The named entries of an NLP parameter vector (casadi or numpy), see :data:`PARAM_LAYOUT`."""
    return {name: p[where] for name, where in PARAM_LAYOUT.items()}


#: The keep-out row on the NLP's grid: d <= SP_TOLERANCE / 2 - SP_MARGIN_PER_UNIT * margin (m),
#: i.e. 0.25 mm at the default margin, 0 and -0.5 mm at the planner's 2x and 4x re-solves. The
#: verifier allows SP_TOLERANCE (1 mm) in continuous time. The button must end on the panel
#: plane at rest, so near tf it approaches as d(t) ~ d''(tf) (t - tf)^2 / 2, and a large margin
#: at the last grid points would demand a large end acceleration (a_s bounds it)
SP_MARGIN_PER_UNIT = 0.025
#: joint-range tightening per unit of relative margin (rad): margin 0.01 -> 0.005 rad
Q_MARGIN_PER_UNIT = 0.5

_QP_OPTIONS: dict[str, dict[str, Any]] = {
    "qpoases": {"printLevel": "none", "error_on_fail": False},
    # DAQP's default primal tolerance (1e-6, absolute) is coarse against the keep-out row's
    # bound (0.25 mm): the SQP then stalls at its iteration limit on re-planning requests that
    # qpOASES solves in a few iterations (23 of 445 HFM-v0 refinements); 1e-9 solves 22 of them
    "daqp": {"error_on_fail": False, "daqp": {"primal_tol": 1e-9}},
}
#: QP solvers whose casadi interface keeps state from one call to the next (see
#: :class:`planners.problem.PlannerConfig`); their memory is rebound after a failed run
STATEFUL_QPSOLS = frozenset({"qpoases"})
_SQP_OPTIONS: dict[str, Any] = {
    "qpsol": "daqp",
    "qpsol_options": _QP_OPTIONS["daqp"],
    "convexify_strategy": "eigen-clip",
    "max_iter": 60,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
    "print_time": False,
    "error_on_fail": False,
    "show_eval_warnings": False,  # NaN trial points are rejected by the line search; say nothing
}


@dataclass
class RawSolution:
    """What one SQP run returns (scaled variables; not yet verified).

    Attributes
    ----------
    z : numpy.ndarray
        Scaled decision vector.
    f : float
        Objective value at ``z`` (NLP quadrature).
    lam_g, lam_x : numpy.ndarray
        Multipliers of the constraints and the variable bounds (for warm starts).
    success : bool
        The SQP reported convergence.
    status : str
        The SQP's return status.
    iterations : int
        SQP iterations.
    t_ms : float
        Wall time of the solve (ms).
    """

    z: np.ndarray
    f: float
    lam_g: np.ndarray
    lam_x: np.ndarray
    success: bool
    status: str
    iterations: int
    t_ms: float


class TrajectoryNLP:
    """The parametric NLP and its SQP solver for one robot model and configuration.

    Parameters
    ----------
    params, config : HFMParams, PlannerConfig, optional
        Robot model and NLP settings; default the shipped model and ``PlannerConfig()``.
    family : TrajectoryFamily, optional
        Trajectory parameterization; default: ``config.family`` (:func:`hfm_env.trajectory.make_family`).
    compile : bool, optional
        Generate and compile C (cached on disk). ``None`` (default): compile when a
        compiler exists. ``False``: casadi's virtual machine.
    """

    def __init__(
        self,
        params: HFMParams | None = None,
        config: PlannerConfig | None = None,
        family: TrajectoryFamily | None = None,
        compile: bool | None = None,
    ) -> None:
        self.params = params or default_params()
        self.config = config or PlannerConfig()
        self.family = family or make_family(self.config.family, self.params.n_joints)
        cfg = self.config
        self.s_grid = np.linspace(0.0, 1.0, cfg.n_grid)
        x, w = np.polynomial.legendre.leggauss(cfg.n_quad)
        self.s_quad, self.w_quad = 0.5 * (x + 1.0), 0.5 * w
        self._nodes = np.concatenate([self.s_grid, self.s_quad])  # the grid's, then the quadrature's
        self.point_fn = self._point_function()
        self._gbounds: dict[tuple[float, bool], tuple[np.ndarray, np.ndarray]] = {}
        self.solver = self._make_solver(compile)
        self._bind_buffers()

    # ----------------------------------------------------------------- model ---
    def _point_function(self) -> ca.Function:
        """(z, p, s) -> the 15 rows of ROWS at normalised time s."""
        nv = self.family.n_vars
        z, p, s = ca.SX.sym("z", nv), ca.SX.sym("p", N_PARAM), ca.SX.sym("s")
        par = unpack_params(p)
        q, qd, qdd = self.family.symbolic(z, par["q0"], par["qd0"], par["qc"], s)
        tau = rnea(q, qd, qdd, self.params)
        v = jacobian_casadi(q, self.params) @ qd
        sp = par["keep_out"] * (ca.dot(par["normal"], forward_kinematics_casadi(q, self.params)) - par["offset"])
        limited = (qd / par["qd_max"], qdd / par["qdd_max"], tau / par["tau_max"], ca.sumsqr(v) / par["v_max"] ** 2)
        rows = ca.vertcat(q, *limited, sp, ca.sumsqr(qd * tau))
        return ca.Function("hfm_point", [z, p, s], [rows], ["z", "p", "s"], ["rows"])

    def _nlp(self) -> dict[str, Any]:
        """The NLP dict over the flat SX graph (the point function inlined at every node)."""
        nv, ng = self.family.n_vars, self.config.n_grid
        z, p = ca.SX.sym("z", nv), ca.SX.sym("p", N_PARAM)
        rows = ca.horzcat(*[self.point_fn(z, p, float(s)) for s in self._nodes])
        g = ca.vec(rows[:N_CON_ROWS, :ng])
        tf = z[nv - 1]
        power = ca.sqrt(tf * ca.mtimes(rows[ROWS["pow"], ng:], ca.DM(self.w_quad)) + 1e-12)
        par = unpack_params(p)
        f = par["w"] * cost(par["beta"], par["alpha"], tf, power)
        return {"x": z, "p": p, "f": f, "g": g}

    def _make_solver(self, compile: bool | None) -> ca.Function:
        qp = self.config.qpsol
        opts = {
            **_SQP_OPTIONS,
            "qpsol": qp,
            "qpsol_options": _QP_OPTIONS.get(qp, {"error_on_fail": False}),
            "max_iter": self.config.max_iter,
        }
        lib = None
        if compile is not False:
            key = codegen.cache_key(
                model=self.params.digest,
                family=self.family.name,
                n_grid=self.config.n_grid,
                n_quad=self.config.n_quad,
                solver="sqpmethod",
                form="sx-flat",
            )
            # The flat SX form gives the fastest code (exact Hessian 3x faster than the mapped
            # MX form) at the price of a ~25 s compile, paid once per machine.
            lib = codegen.compile_cached("hfm_nlp", key, lambda path: _generate(self._nlp(), path), flags="-O1")
        self.compiled = lib is not None
        with codegen.quiet_stdout():
            return ca.nlpsol("hfm_nlp", "sqpmethod", self._nlp() if lib is None else str(lib), opts)

    # -------------------------------------------------------------- numbers ---
    def param_vector(self, problem: Problem, objective: bool = True) -> np.ndarray:
        """NLP parameter vector of a request (``objective=False``: feasibility only)."""
        prm = self.params
        values = {
            "q0": problem.q0,
            "qd0": problem.qd0,
            "qc": problem.qc,
            "alpha": problem.alpha,
            "beta": problem.beta,
            "w": 1.0 if objective else 0.0,
            "qd_max": prm.qd_max,
            "qdd_max": self.config.qdd_limit(prm),
            "tau_max": prm.tau_max,
            "v_max": prm.v_max_ee,
            "normal": prm.panel.normal,
            "offset": float(prm.panel.normal @ prm.panel.center),
            "keep_out": 1.0 if problem.keep_out else 0.0,
        }
        return np.hstack([values[name] for name in PARAM_LAYOUT])

    def bounds(self, problem: Problem, margin: float | None = None) -> dict[str, np.ndarray]:
        """Variable and constraint bounds (tightened by ``margin``, default the config's)."""
        cfg = self.config
        m = cfg.margin if margin is None else margin
        key = (m, problem.keep_out)
        if key not in self._gbounds:
            self._gbounds[key] = self._constraint_bounds(m, problem.keep_out)
        lbg, ubg = self._gbounds[key]
        nv = self.family.n_vars
        lbx, ubx = np.full(nv, -np.inf), np.full(nv, np.inf)
        lbx[-1], ubx[-1] = min(cfg.tf_min, problem.t_max), problem.t_max
        return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}

    def _constraint_bounds(self, m: float, keep_out: bool) -> tuple[np.ndarray, np.ndarray]:
        cfg, prm = self.config, self.params
        ng = cfg.n_grid
        lbg, ubg = np.full((N_CON_ROWS, ng), -np.inf), np.full((N_CON_ROWS, ng), np.inf)
        inner = slice(1, ng - 1)  # q, qd and v are fixed at both ends
        m_q = Q_MARGIN_PER_UNIT * m  # rad: q overshoots between samples by up to qdd h^2 / 8
        lbg[ROWS["q"], inner] = prm.q_min[:, None] + m_q
        ubg[ROWS["q"], inner] = prm.q_max[:, None] - m_q
        lbg[ROWS["qd"], inner], ubg[ROWS["qd"], inner] = -(1 - m), 1 - m
        lbg[6:12, :], ubg[6:12, :] = -(1 - m), 1 - m
        ubg[ROWS["v2"], inner] = (1 - m) ** 2
        if keep_out:
            ubg[ROWS["sp"], inner] = 0.5 * SP_TOLERANCE - SP_MARGIN_PER_UNIT * m
        a_end = np.minimum(1 - m, cfg.a_s * (1 - m) / cfg.qdd_limit(prm))
        lbg[ROWS["qdd"], -1], ubg[ROWS["qdd"], -1] = -a_end, a_end
        lbg, ubg = lbg.ravel(order="F"), ubg.ravel(order="F")
        lbg.setflags(write=False)
        ubg.setflags(write=False)
        return lbg, ubg

    def solve(
        self,
        problem: Problem,
        z0: np.ndarray,
        objective: bool = True,
        lam_g0: np.ndarray | None = None,
        lam_x0: np.ndarray | None = None,
        margin: float | None = None,
        t_max: float | None = None,
    ) -> RawSolution:
        """One SQP run from ``z0`` (scaled variables).

        Parameters
        ----------
        problem : Problem
            The request.
        z0 : numpy.ndarray
            Initial guess.
        objective : bool
            Minimise F (True) or only restore feasibility (False, Eq. 27).
        lam_g0, lam_x0 : numpy.ndarray, optional
            Initial multipliers (warm start).
        margin : float, optional
            Bound tightening; default the config's.
        t_max : float, optional
            Override of the tf bound (s), used by the lexicographic tie-break.

        Returns
        -------
        RawSolution
        """
        b = self.bounds(problem, margin)
        if t_max is not None:
            b["ubx"][-1] = t_max
        io = self._io
        io["x0"][:] = z0
        io["x0"][-1] = np.clip(io["x0"][-1], b["lbx"][-1], b["ubx"][-1])
        io["p"][:] = self.param_vector(problem, objective)
        for key in ("lbx", "ubx", "lbg", "ubg"):
            io[key][:] = b[key]
        io["lam_x0"][:] = 0.0 if lam_x0 is None else lam_x0
        io["lam_g0"][:] = 0.0 if lam_g0 is None else lam_g0
        t0 = time.perf_counter()
        try:
            with codegen.quiet_stdout():
                self._eval()
        except RuntimeError as exc:  # casadi raises on internal failures (e.g. a NaN it cannot step past)
            t_ms = 1e3 * (time.perf_counter() - t0)
            self._bind_buffers()
            nan = np.full(self.family.n_vars, np.nan)
            status = f"solver error: {exc}"[:200]
            return RawSolution(nan, float("nan"), np.zeros(0), np.zeros(0), False, status, 0, t_ms)
        t_ms = 1e3 * (time.perf_counter() - t0)
        try:
            st = self._buf.stats()
        except RuntimeError:  # stats of a run that failed deep inside the QP solver
            st = {}
        z = io["x"].copy()
        if st.get("return_status") == "Solve_Succeeded" and not st.get("success", False):
            # casadi's final check failed: the SQP stopped at a point outside the bounds
            st["return_status"] = "Converged_Outside_Bounds"
        raw = RawSolution(
            z=z,
            f=float(io["f"][0]),
            lam_g=io["lam_g"].copy(),
            lam_x=io["lam_x"].copy(),
            success=bool(st.get("success", False)) and bool(np.all(np.isfinite(z))),
            status=str(st.get("return_status", "unknown")),
            iterations=int(st.get("iter_count", 0)),
            t_ms=t_ms,
        )
        if not raw.success and self.config.qpsol in STATEFUL_QPSOLS:
            # qpOASES only: after a failed run it can keep a broken working set, and later
            # runs then stop at once with Non_Regular_Sensitivities. Fresh outer memory
            # (about 40 us) helps in that case but cannot reset the QP solver's own memory
            # 0, which sqpmethod shares across all runs; DAQP (the default) has no such state
            self._bind_buffers()
        return raw

    def _bind_buffers(self) -> None:
        """Bind numpy arrays to the solver's inputs and outputs (casadi's zero-copy buffer call)."""
        nv, ng = self.family.n_vars, N_CON_ROWS * self.config.n_grid
        sizes_in = {"x0": nv, "p": N_PARAM, "lbx": nv, "ubx": nv, "lbg": ng, "ubg": ng, "lam_x0": nv, "lam_g0": ng}
        sizes_out = {"x": nv, "f": 1, "g": ng, "lam_x": nv, "lam_g": ng, "lam_p": N_PARAM}
        self._io = {k: np.zeros(n) for k, n in {**sizes_in, **sizes_out}.items()}
        with codegen.quiet_stdout():  # qpOASES greets when its memory is set up
            self._buf, self._eval = self.solver.buffer()
        for i, name in enumerate(self.solver.name_in()):
            self._buf.set_arg(i, memoryview(self._io[name]))
        for i, name in enumerate(self.solver.name_out()):
            self._buf.set_res(i, memoryview(self._io[name]))

    def grid_values(self, problem: Problem, z: np.ndarray) -> np.ndarray:
        """The 15 per-point rows at the grid and quadrature nodes, shape (15, n_grid + n_quad)."""
        return np.asarray(self.point_fn(z, self.param_vector(problem), self._nodes[None, :]))

    def objective(self, problem: Problem, z: np.ndarray) -> tuple[float, float]:
        """(F, P) at ``z`` with the NLP's own quadrature."""
        return self._objective(problem, z, self.grid_values(problem, z))

    def merit(self, problem: Problem, z: np.ndarray) -> tuple[float, float]:
        """(largest violation of the NLP's grid constraints, F) at ``z``, from one evaluation.

        The violation is in the rows' normalised units (0 when every bound holds); used to
        rank candidate warm starts.
        """
        rows = self.grid_values(problem, z)
        b = self.bounds(problem)
        g = rows[:N_CON_ROWS, : self.config.n_grid].ravel(order="F")
        viol = float(np.max(np.maximum(b["lbg"] - g, g - b["ubg"]), initial=0.0))
        return max(viol, 0.0), self._objective(problem, z, rows)[0]

    def _objective(self, problem: Problem, z: np.ndarray, rows: np.ndarray) -> tuple[float, float]:
        tf = float(z[-1])
        power = float(np.sqrt(max(tf * rows[ROWS["pow"], self.config.n_grid :] @ self.w_quad, 0.0)))
        return cost(problem.beta, problem.alpha, tf, power), power


def _generate(nlp: dict[str, Any], path: pathlib.Path) -> None:
    """Write the C of every function the SQP needs (f, g, their derivatives, exact Hessian)."""
    with codegen.quiet_stdout():
        proto = ca.nlpsol("hfm_nlp_proto", "sqpmethod", nlp, _SQP_OPTIONS)
    with codegen.in_folder(path.parent):  # casadi writes generated files into the working directory
        proto.generate_dependencies(path.name)
