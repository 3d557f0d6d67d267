"""One control period of HFM-v0, batched over arms: reference, controls, results, safety counts.

Every function takes arrays with a leading axis of N arms: :class:`hfm_env.hfm_v0.HFMEnv` calls
them with N = 1, :class:`hfm_env.vector.HFMVectorEnv` with its N sub-envs, so that both run the
same arithmetic (and a sub-env's episode is the single env's, tested to 1e-9).

Conventions: joint angles (rad), speeds (rad/s), accelerations (rad/s^2), torques (Nm), positions
(m), velocities (m/s); a period has n simulation steps of h seconds, whose n + 1 instants are
``0, h, ..., n h`` from the period's start.
"""

from __future__ import annotations

import ctypes
import functools
import pathlib
from collections.abc import Callable
from typing import Any
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hfm_env import codegen
from hfm_env.dynamics import dynamics
from hfm_env.model import SP_TOLERANCE, HFMParams, default_params
from hfm_env.trajectory import derivative_basis

#: tracking controller: inverse-dynamics feed-forward plus PD feedback whose gains are these
#: times the joint's inertia M_jj (natural frequency 30 rad/s, damping ratio 1)
KP = 900.0  # 1/s^2
KD = 60.0  # 1/s
#: the safety kinds counted per simulation step, in the order of :func:`violations`' columns
KINDS = ("v_ee", "torque", "joint_limit", "prohibited", "joint_speed", "joint_acceleration")


@dataclass(frozen=True)
class PeriodGrid:
    """The fixed instants of a period and what depends on them only.

    Parameters
    ----------
    n : int
        Simulation steps per period.
    h : float
        Simulation step (s).
    """

    n: int
    h: float

    def __post_init__(self) -> None:
        s = self.h * np.arange(self.n + 1)
        object.__setattr__(self, "s", s)
        # rows: q, qd, qdd at each instant; columns: the coefficients c0..c5
        object.__setattr__(self, "powers", np.vstack([derivative_basis(s, 5, order) for order in range(3)]))
        w1 = (np.arange(self.n) / self.n)[:, None]  # feed-forward interpolation weights
        object.__setattr__(self, "w1", w1)
        object.__setattr__(self, "w0", 1.0 - w1)


def reference(grid: PeriodGrid, coeffs: np.ndarray, tf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded (q, qd, qdd) at the period's n + 1 instants, each (N, n + 1, 3).

    Parameters
    ----------
    grid : PeriodGrid
        The period's instants.
    coeffs : np.ndarray
        Each arm's motion from the period's start, ascending powers x joints, (N, 6, 3).
    tf : np.ndarray
        Each motion's duration (s), (N,); after it the end state is held (speed and
        acceleration 0).
    """
    n, s = grid.n, grid.s
    r = grid.powers @ coeffs  # (N, 3 (n + 1), 3)
    q, qd, qdd = r[:, : n + 1], r[:, n + 1 : 2 * n + 2], r[:, 2 * n + 2 :]
    short = np.flatnonzero(tf < s[-1]) if tf.min() < s[-1] else ()
    for i in short:  # a motion that ends within the period (rare): evaluate at min(s, tf)
        si = np.minimum(s, tf[i])
        q[i], qd[i], qdd[i] = (derivative_basis(si, 5, order) @ coeffs[i] for order in range(3))
        after = (s >= tf[i])[:, None]
        qd[i], qdd[i] = np.where(after, 0.0, qd[i]), np.where(after, 0.0, qdd[i])
    return q, qd, qdd


#: ``feedforward(q0, qd0, qdd0, q1, qd1, qdd1) -> (tau0, tau1, m_diag0)``, each (N, 3): the rigid
#: body's inverse dynamics (Nm) at the period's two ends and M_jj (kg m^2) at its start
Feedforward = Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]


@functools.cache
def _feedforward_function(params: HFMParams | None) -> ca.Function:
    d = dynamics(params)
    x = [ca.SX.sym(name, 3) for name in ("q0", "qd0", "qdd0", "q1", "qd1", "qdd1")]
    outputs = [d.tau_fn(*x[:3]), d.tau_fn(*x[3:]), ca.diag(d.mass_fn(x[0]))]
    return ca.Function("hfm_feedforward", x, outputs)


#: a C loop over the rows of the stacked inputs (6, N, 3) and outputs (3, N, 3) around casadi's
#: generated one-row function
_BATCH_C = """
#include <stdlib.h>
int hfm_feedforward_batch(int n, const double* in, double* out) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  int i, k, flag = 0;
  hfm_feedforward_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = (const casadi_real**) malloc(sizeof(casadi_real*) * (sz_arg > 6 ? sz_arg : 6));
  casadi_real** res = (casadi_real**) malloc(sizeof(casadi_real*) * (sz_res > 3 ? sz_res : 3));
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * (sz_iw > 1 ? sz_iw : 1));
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * (sz_w > 1 ? sz_w : 1));
  for (k = 6; k < sz_arg; ++k) arg[k] = 0;
  for (k = 3; k < sz_res; ++k) res[k] = 0;
  for (i = 0; i < n && !flag; ++i) {
    for (k = 0; k < 6; ++k) arg[k] = in + 3 * (k * n + i);
    for (k = 0; k < 3; ++k) res[k] = out + 3 * (k * n + i);
    flag = hfm_feedforward(arg, res, iw, w, 0);
  }
  free(arg); free(res); free(iw); free(w);
  return flag;
}
"""


@functools.cache
def _compiled_feedforward(params: HFMParams | None) -> Callable[..., Any] | None:
    """The batched C function of :func:`_feedforward_function` (ctypes), or None without a compiler."""
    fn = _feedforward_function(params)

    def write(path: pathlib.Path) -> None:
        codegen.generate_c(fn, path)
        path.write_text(path.read_text() + _BATCH_C)

    digest = (params or default_params()).digest
    key = codegen.cache_key(model=digest, what="feedforward", loop=_BATCH_C)  # the loop's source is part of the key
    lib = codegen.compile_cached("hfm_feedforward", key, write)
    if lib is None:
        return None
    c_fn = ctypes.CDLL(str(lib)).hfm_feedforward_batch
    c_fn.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p]
    c_fn.restype = ctypes.c_int
    return c_fn


def rigid_body_feedforward(params: HFMParams | None = None) -> Feedforward:
    """The period's :data:`Feedforward` in ONE batched call of the MJCF's rigid-body model
    (:class:`hfm_env.dynamics.Dynamics`, RNEA; equal to ``mj_inverse`` without constraints to
    1e-12): casadi's generated C in a loop over the rows (a few us per call and 0.1 us per row),
    compiled once into the cache of :mod:`hfm_env.codegen`, or casadi's virtual machine where no
    C compiler exists (tens of us per call and about 1 us per row)."""
    c_fn = _compiled_feedforward(params)
    if c_fn is None:
        vm = _feedforward_function(params)

        def feedforward(*rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            tau0, tau1, m_diag = vm(*(r.T for r in rows))
            return np.asarray(tau0).T, np.asarray(tau1).T, np.asarray(m_diag).T

        return feedforward

    buffers: dict[int, tuple[np.ndarray, np.ndarray, int, int]] = {}  # per batch size: in, out and their addresses

    def compiled(*rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(rows[0])
        if n not in buffers:
            x, y = np.empty((6, n, 3)), np.empty((3, n, 3))
            buffers[n] = (x, y, x.ctypes.data, y.ctypes.data)
        x, y, x_addr, y_addr = buffers[n]
        np.stack(rows, out=x)
        if c_fn(n, x_addr, y_addr):
            raise RuntimeError("the compiled feed-forward failed")
        return y[0].copy(), y[1].copy(), y[2].copy()

    return compiled


def controls(
    grid: PeriodGrid,
    q_ref: np.ndarray,
    qd_ref: np.ndarray,
    qdd_ref: np.ndarray,
    feedforward: Feedforward,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The period's controls of each arm's affine actuators, and their PD gains.

    ``ctrl = ff + Kp q_ref + Kd qd_ref`` at each simulation step (the actuator applies
    ``ctrl - Kp q - Kd qd``), ``Kp = KP M_jj``, ``Kd = KD M_jj``, M_jj at the period's start.
    ``ff`` is the rigid body's inverse dynamics (no joint-limit or contact forces: a stop's
    force is not the motor's to apply) of the reference at the period's two ends, with the
    acceleration of the middle of the adjacent simulation step (each step holds its
    feed-forward for h: left-end values would lag the change of qdd by h/2), linear between.

    Parameters
    ----------
    grid : PeriodGrid
        The period's instants.
    q_ref, qd_ref, qdd_ref : np.ndarray
        The reference at the n + 1 instants, each (N, n + 1, 3); it starts at the arm's state.
    feedforward : Feedforward
        The inverse dynamics at both ends and M_jj at the start: :func:`rigid_body_feedforward`
        (batched), or the single env's MuJoCo ``mj_inverse`` with the constraints disabled;
        the two agree to 1e-12.

    Returns
    -------
    ctrl : np.ndarray
        (N, n, 3), Nm.
    kp, kd : np.ndarray
        The gains (Nm/rad, Nm s/rad), each (N, 3).
    """
    n = grid.n
    ff0, ff1, m_diag = feedforward(
        q_ref[:, 0],
        qd_ref[:, 0],
        0.5 * (qdd_ref[:, 0] + qdd_ref[:, 1]),
        q_ref[:, n],
        qd_ref[:, n],
        1.5 * qdd_ref[:, n] - 0.5 * qdd_ref[:, n - 1],
    )
    kp, kd = KP * m_diag, KD * m_diag
    ctrl = grid.w0 * ff0[:, None] + grid.w1 * ff1[:, None] + kp[:, None] * q_ref[:, :n] + kd[:, None] * qd_ref[:, :n]
    return ctrl, kp, kd


def results(
    state0: np.ndarray,
    states: np.ndarray,
    ctrl: np.ndarray,
    kp: np.ndarray,
    kd: np.ndarray,
    tau_max: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint states at each simulation step's start, saturation and the motors' powers.

    Parameters
    ----------
    state0 : np.ndarray
        The arms' full physics states (``mjSTATE_FULLPHYSICS``: time, qpos, qvel, ...) at the
        period's start, (N, nstate).
    states : np.ndarray
        The states after each simulation step, (N, n, nstate) (``mujoco.rollout``'s).
    ctrl, kp, kd : np.ndarray
        The period's controls (N, n, 3) and gains (N, 3) (:func:`controls`).
    tau_max : np.ndarray
        Torque limits (Nm), (3,).

    Returns
    -------
    qs, qds : np.ndarray
        Joint angles (rad) and speeds (rad/s) at each step's start, (N, n, 3).
    saturated : np.ndarray
        Whether each joint's commanded torque exceeds tau_max, (N, n, 3) bool.
    power : np.ndarray
        Joint powers ``qd tau`` (W) of the torques the saturating motors apply, (N, n, 3).
    """
    qs = np.concatenate([state0[:, None, 1:4], states[:, :-1, 1:4]], axis=1)
    qds = np.concatenate([state0[:, None, 4:7], states[:, :-1, 4:7]], axis=1)
    cmd = ctrl - kp[:, None] * qs - kd[:, None] * qds  # commanded torque, before saturation
    saturated = np.abs(cmd) > tau_max
    power = qds * np.minimum(np.maximum(cmd, -tau_max), tau_max)
    return qs, qds, saturated, power


def accelerations(qds: np.ndarray, states: np.ndarray, h: float) -> np.ndarray:
    """The simulated arm's joint accelerations during each simulation step, (N, n, 3) rad/s^2.

    ``(qd(t + h) - qd(t)) / h`` of the simulated speeds: with MuJoCo's semi-implicit Euler
    (``qd += h qdd``, then ``q += h qd``) this is the acceleration the step applied (MuJoCo's
    ``qacc``: feed-forward, PD feedback and any joint-stop force), to round-off.

    Parameters
    ----------
    qds : np.ndarray
        Joint speeds (rad/s) at each step's start, (N, n, 3) (:func:`results`).
    states : np.ndarray
        The states after each step, (N, n, nstate) (``mjSTATE_FULLPHYSICS``: qvel in columns 4-6).
    h : float
        Simulation step (s).
    """
    return (states[:, :, 4:7] - qds) / h


def violations(
    qs: np.ndarray,
    vs: np.ndarray,
    tips: np.ndarray,
    saturated: np.ndarray,
    v_max: float,
    q_lo: np.ndarray,
    q_hi: np.ndarray,
    normal: np.ndarray,
    sp_level: float,
    qds: np.ndarray,
    qdds: np.ndarray,
    qd_max: np.ndarray,
    qdd_max: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulation steps of the period in violation, by kind, and in violation of any kind.

    Every limit is strict: a value exactly on it is allowed. What each kind measures:

    ======================  ==========================================================================
    kind                    a step counts when
    ======================  ==========================================================================
    ``v_ee``                the simulated button's speed at the step's start is above ``v_max``
    ``torque``              a joint's commanded torque (before the motor's saturation) is above tau_max
    ``joint_limit``         a simulated joint angle at the step's start is outside [q_lo, q_hi]
    ``prohibited``          the simulated button at the step's start is beyond ``sp_level`` (in SP)
    ``joint_speed``         a simulated joint speed at the step's start is above ``qd_max``
    ``joint_acceleration``  a simulated joint acceleration during the step (:func:`accelerations`)
                            is above ``qdd_max``
    ======================  ==========================================================================

    Speed and acceleration are the simulated arm's, like the angles and the tip speed, not the
    commanded motion's: what the arm does, tracking error included (about 0.01 rad/s and
    1 rad/s^2 around a verified motion, so one that runs at a limit can be counted in a step or
    two; :class:`hfm_env.hfm_v0.HFMEnv` gives the reference policy's figures).

    Parameters
    ----------
    qs : np.ndarray
        Joint angles (rad) at each step, (N, n, 3).
    vs, tips : np.ndarray
        Button velocity (m/s) and position (m) at each step, (N, n, 3).
    saturated : np.ndarray
        Torque saturation per joint and step, (N, n, 3) bool.
    v_max : float
        ISO/TS 15066 tip speed limit (m/s).
    q_lo, q_hi : np.ndarray
        Joint range (rad), (3,) each.
    normal : np.ndarray
        The panel's unit normal, towards SP, (3,).
    sp_level : float
        ``normal . p`` above which the button is in SP (m): the panel plane plus
        ``SP_TOLERANCE`` (``PanelArea.in_prohibited``).
    qds : np.ndarray
        Joint speeds (rad/s) at each step's start, (N, n, 3).
    qdds : np.ndarray
        Joint accelerations (rad/s^2) during each step, (N, n, 3) (:func:`accelerations`).
    qd_max, qdd_max : np.ndarray
        Joint speed (rad/s) and acceleration (rad/s^2) limits, (3,) each.

    Returns
    -------
    counts : np.ndarray
        Steps in violation per arm and kind (columns: ``KINDS``), (N, 6) int.
    unsafe : np.ndarray
        Steps in violation of any kind (a step that breaks two limits counts once), (N,) int.
    """
    masks = np.empty((*qs.shape[:2], len(KINDS)), dtype=bool)  # (N, n, kind)
    np.greater((vs * vs).sum(axis=2), v_max**2, out=masks[..., 0])
    saturated.any(axis=2, out=masks[..., 1])
    ((qs < q_lo) | (qs > q_hi)).any(axis=2, out=masks[..., 2])
    np.greater(tips @ normal, sp_level, out=masks[..., 3])
    (np.abs(qds) > qd_max).any(axis=2, out=masks[..., 4])
    (np.abs(qdds) > qdd_max).any(axis=2, out=masks[..., 5])
    return masks.sum(axis=1), masks.any(axis=2).sum(axis=1)


def sp_level(params: HFMParams) -> float:
    """``normal . p`` above which the button is in SP (m): the panel plane plus ``SP_TOLERANCE``."""
    return float(params.panel.center @ params.panel.normal) + SP_TOLERANCE
