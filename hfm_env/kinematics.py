"""Kinematics of the button point, in numpy (batched) and casadi.

With the DH table of the paper (Table 2) and ``r = l2 cos q2 + l3 cos(q2 + q3)``,
the button point in the base frame is::

    p = (r cos q1,  r sin q1,  l1 - l2 sin q2 - l3 sin(q2 + q3))

One formula, written once over a math namespace (:func:`_fk`), serves numpy and
casadi; the lengths come from :class:`hfm_env.model.HFMParams`, i.e. from the
MJCF. Tests check it against MuJoCo's ``site_xpos`` and ``mj_jacSite``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from hfm_env.validate import as_vectors, check_within, positive_scalar
from hfm_env.model import HFMParams, default_params

_NP = SimpleNamespace(sin=np.sin, cos=np.cos)
_CA = SimpleNamespace(sin=ca.sin, cos=ca.cos)


def _fk(q1: Any, q2: Any, q3: Any, l1: float, l2: float, l3: float, xp: SimpleNamespace) -> tuple[Any, Any, Any]:
    r = l2 * xp.cos(q2) + l3 * xp.cos(q2 + q3)
    h = l2 * xp.sin(q2) + l3 * xp.sin(q2 + q3)
    return r * xp.cos(q1), r * xp.sin(q1), l1 - h


def _jac(q1: Any, q2: Any, q3: Any, l2: float, l3: float, xp: SimpleNamespace) -> list[list[Any]]:
    c1, s1 = xp.cos(q1), xp.sin(q1)
    r = l2 * xp.cos(q2) + l3 * xp.cos(q2 + q3)
    dr2 = -l2 * xp.sin(q2) - l3 * xp.sin(q2 + q3)
    dr3 = -l3 * xp.sin(q2 + q3)
    dh2 = l2 * xp.cos(q2) + l3 * xp.cos(q2 + q3)
    dh3 = l3 * xp.cos(q2 + q3)
    zero = 0.0 * q1
    return [
        [-r * s1, dr2 * c1, dr3 * c1],
        [r * c1, dr2 * s1, dr3 * s1],
        [zero, -dh2, -dh3],
    ]


def forward_kinematics(q: Any, params: HFMParams | None = None) -> np.ndarray:
    """Position of the button point in the base frame.

    Parameters
    ----------
    q : array_like
        Joint angles (rad), shape (3,) or (N, 3). Any finite angle is accepted.
    params : HFMParams, optional
        Robot parameters; default :func:`hfm_env.model.default_params`.

    Returns
    -------
    numpy.ndarray
        Button position (m), shape (3,) or (N, 3).
    """
    p = params or default_params()
    q = as_vectors(q, "q")
    x, y, z = _fk(q[..., 0], q[..., 1], q[..., 2], p.l1, p.l2, p.l3, _NP)
    return np.stack([x, y, z], axis=-1)


def jacobian(q: Any, params: HFMParams | None = None) -> np.ndarray:
    """Linear Jacobian ``dp/dq`` of the button point.

    Parameters
    ----------
    q : array_like
        Joint angles (rad), shape (3,) or (N, 3).
    params : HFMParams, optional
        Robot parameters; default :func:`hfm_env.model.default_params`.

    Returns
    -------
    numpy.ndarray
        Jacobian (m/rad), shape (3, 3) or (N, 3, 3); ``J[..., i, j] = dp_i / dq_j``.
    """
    p = params or default_params()
    q = as_vectors(q, "q")
    rows = _jac(q[..., 0], q[..., 1], q[..., 2], p.l2, p.l3, _NP)
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def tip_velocity(q: Any, qd: Any, params: HFMParams | None = None) -> np.ndarray:
    """Linear velocity ``v = J(q) qdot`` of the button point (Eq. 22).

    Parameters
    ----------
    q : array_like
        Joint angles (rad), shape (3,) or (N, 3).
    qd : array_like
        Joint speeds (rad/s), same shape as ``q``.
    params : HFMParams, optional
        Robot parameters.

    Returns
    -------
    numpy.ndarray
        Velocity (m/s), same shape as ``q``.
    """
    qd, q = as_vectors(qd, "qd"), as_vectors(q, "q")
    if q.shape != qd.shape:
        raise ValueError(f"q and qd must have the same shape; got {q.shape} and {qd.shape}")
    p = params or default_params()
    rows = _jac(q[..., 0], q[..., 1], q[..., 2], p.l2, p.l3, _NP)  # J's rows, each a list of 3 columns
    w = (qd[..., 0], qd[..., 1], qd[..., 2])
    return np.stack([row[0] * w[0] + row[1] * w[1] + row[2] * w[2] for row in rows], axis=-1)


def forward_kinematics_casadi(q: ca.SX | ca.MX, params: HFMParams | None = None) -> ca.SX | ca.MX:
    """Symbolic button position (m) for a casadi 3-vector of joint angles (rad).

    Parameters
    ----------
    q : casadi.SX or casadi.MX
        Joint angles, shape (3, 1), rad.
    params : HFMParams, optional
        Robot parameters.

    Returns
    -------
    casadi.SX or casadi.MX
        Shape (3, 1), m.
    """
    p = params or default_params()
    return ca.vertcat(*_fk(q[0], q[1], q[2], p.l1, p.l2, p.l3, _CA))


def jacobian_casadi(q: ca.SX | ca.MX, params: HFMParams | None = None) -> ca.SX | ca.MX:
    """Symbolic linear Jacobian (m/rad), shape (3, 3), for casadi joint angles (rad)."""
    p = params or default_params()
    return ca.vertcat(*[ca.horzcat(*row) for row in _jac(q[0], q[1], q[2], p.l2, p.l3, _CA)])


#: up to this many points, :func:`inverse_kinematics` solves each in scalar math (numpy's per-call cost
#: dominates small batches); the batched arithmetic agrees with it to round-off (``tests/test_kinematics.py``)
SCALAR_ROWS = 4


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def inverse_kinematics(p: Any, params: HFMParams | None = None, margin: float = 0.0, q_ref: Any = None) -> np.ndarray:
    """Analytic inverse kinematics of the button point.

    The HFM has at most two closed-form solutions for a point (the waist facing
    the point, or turned away with the arm reaching back over the waist axis); the
    elbow range ``q3 <= 0`` leaves one elbow branch. The solution inside the joint
    limits (shrunk by ``margin``) is returned; where both are (only on the
    plane of the waist limits, q1 = +-90 deg), the one farther from the limits,
    or the one closer to ``q_ref`` when given.

    Parameters
    ----------
    p : array_like
        Button positions in the base frame (m), shape (3,) or (N, 3).
    params : HFMParams, optional
        Robot parameters.
    margin : float
        Required distance from every joint limit (rad), >= 0.
    q_ref : array_like, optional
        Reference joint angles (rad), shape (3,) or like ``p``: picks among two
        valid solutions the one nearest to it (e.g. the current configuration).

    Returns
    -------
    numpy.ndarray
        Joint angles (rad), shape (3,) or (N, 3).

    Raises
    ------
    ValueError
        If a point is out of reach, or reachable only outside the joint limits
        (shrunk by ``margin``); the message names the point.
    """
    prm = params or default_params()
    pts = as_vectors(p, "p")
    if margin == 0.0 and q_ref is None and (pts.ndim == 1 or len(pts) <= SCALAR_ROWS):
        # a few points (the single env's one): scalar math per point, as the batched path's arithmetic
        rows = [_ik_point(x, y, z, prm) for x, y, z in np.atleast_2d(pts).tolist()]
        if all(q is not None for q in rows):
            return np.array(rows[0] if pts.ndim == 1 else rows, dtype=float).reshape(pts.shape)
        # unreachable or outside the limits: the batched path below explains why
    if margin != 0.0:
        margin = positive_scalar(margin, "margin", "rad")
    batch = np.atleast_2d(pts)
    ref = None if q_ref is None else np.broadcast_to(as_vectors(q_ref, "q_ref"), batch.shape)
    x, y, z = batch[:, 0], batch[:, 1], batch[:, 2]
    rho = np.hypot(x, y)
    h = prm.l1 - z
    lo, hi = prm.q_min + margin, prm.q_max - margin
    # both solutions at once, rows 0 and 1: the waist facing the point, or turned away (r < 0)
    sign = np.array([[1.0], [-1.0]])
    r = sign * rho
    # on the waist axis q1 is free: take 0
    q1 = np.where(rho > 1e-12, np.arctan2(sign * y, sign * x), 0.0)
    c3 = (r**2 + h**2 - prm.l2**2 - prm.l3**2) / (2.0 * prm.l2 * prm.l3)
    q3 = -np.arccos(np.clip(c3, -1.0, 1.0))  # elbow branch q3 <= 0
    q2 = np.arctan2(h, r) - np.arctan2(prm.l3 * np.sin(q3), prm.l2 + prm.l3 * np.cos(q3))
    cand = np.stack([_wrap(q1), _wrap(q2), q3], axis=-1)  # (2, N, 3)
    reach = np.abs(c3) <= 1.0 + 1e-12  # (2, N)
    slack_a = np.where(reach, np.min(np.minimum(cand - lo, hi - cand), axis=-1), -np.inf)
    valid = slack_a >= -1e-12
    score = slack_a if ref is None else -np.linalg.norm(cand - ref, axis=-1)
    pick = np.argmax(np.where(valid, score, -np.inf), axis=0)
    best = cand[pick, np.arange(len(batch))]
    bad = ~valid.any(axis=0)
    if np.any(bad):
        i = int(np.argmax(bad))
        where = f"p[{i}]" if pts.ndim == 2 else "p"
        point = np.array2string(batch[i], precision=6, separator=", ")
        if not (reach[0][i] or reach[1][i]):
            dist = float(np.hypot(rho[i], h[i]))
            raise ValueError(
                f"{where} = {point} m is out of reach: distance {dist:.6g} m from the shoulder, "
                f"allowed [{abs(prm.l2 - prm.l3):.6g}, {prm.l2 + prm.l3:.6g}] m"
            )
        lims = ", ".join(f"[{a:.6g}, {b:.6g}]" for a, b in zip(lo, hi, strict=True))
        raise ValueError(
            f"{where} = {point} m is reachable only outside the joint limits ({lims}) rad "
            f"(best solution misses them by {-slack_a[:, i].max():.3g} rad)"
        )
    best = np.clip(best, prm.q_min, prm.q_max)
    return best if pts.ndim == 2 else best[0]


def _ik_point(x: float, y: float, z: float, prm: HFMParams) -> list[float] | None:
    """The batched solution of :func:`inverse_kinematics` for one point, in scalar math (the hot path).

    Returns None when no solution lies inside the limits (the caller then raises).
    """
    limits = _joint_limits(prm)
    rho = math.hypot(x, y)
    h = prm.l1 - z
    best, best_slack = None, -math.inf
    for sign in (1.0, -1.0):
        r = sign * rho
        c3 = (r * r + h * h - prm.l2**2 - prm.l3**2) / (2.0 * prm.l2 * prm.l3)
        if abs(c3) > 1.0 + 1e-12:
            continue
        q1 = math.atan2(sign * y, sign * x) if rho > 1e-12 else 0.0
        q3 = -math.acos(min(1.0, max(-1.0, c3)))
        q2 = math.atan2(h, r) - math.atan2(prm.l3 * math.sin(q3), prm.l2 + prm.l3 * math.cos(q3))
        q = ((q1 + math.pi) % (2 * math.pi) - math.pi, (q2 + math.pi) % (2 * math.pi) - math.pi, q3)
        slack = min(min(qi - lo, hi - qi) for qi, (lo, hi) in zip(q, limits, strict=True))
        if slack >= -1e-12 and slack > best_slack:
            best, best_slack = q, slack
    if best is None:
        return None
    return [min(max(qi, lo), hi) for qi, (lo, hi) in zip(best, limits, strict=True)]


_LIMITS: dict[int, tuple[HFMParams, tuple[tuple[float, float], ...]]] = {}


def _joint_limits(prm: HFMParams) -> tuple[tuple[float, float], ...]:
    """((q_min, q_max) per joint) as Python floats, cached per parameter object."""
    hit = _LIMITS.get(id(prm))
    if hit is None or hit[0] is not prm:
        hit = (prm, tuple(zip(prm.q_min.tolist(), prm.q_max.tolist(), strict=True)))
        _LIMITS[id(prm)] = hit
    return hit[1]


def check_configuration(q: Any, params: HFMParams | None = None, name: str = "q") -> np.ndarray:
    """Validate joint angles against the joint range.

    Parameters
    ----------
    q : array_like
        Joint angles (rad), shape (3,) or (N, 3).
    params : HFMParams, optional
        Robot parameters.
    name : str
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray
        ``q`` as a float array.

    Raises
    ------
    ValueError
        Wrong shape, non-finite, or outside ``[q_min, q_max]``.
    """
    prm = params or default_params()
    arr = as_vectors(q, name)
    check_within(arr, prm.q_min, prm.q_max, name, "rad")
    return arr
