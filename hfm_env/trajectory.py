"""The trajectory math of the project: families, the layout of C, the cost F.

Everything that knows what a trajectory parameter vector means lives here, and every
layer uses it: the env (its action), the NLP, the verifier, the reference policy, the
predictors and the benchmarks.

A :class:`TrajectoryFamily` maps a decision vector to a joint trajectory that
meets the boundary conditions q(0) = q0, qdot(0) = qd0, q(tf) = qc,
qdot(tf) = 0. It offers

* the symbolic evaluation the NLP embeds (:meth:`TrajectoryFamily.symbolic`),
  on normalised time ``s = t / tf`` and with *scaled* decision variables;
* conversions between the scaled vector, the user-facing parameter vector and a
  numeric :class:`PolynomialTrajectory` (piecewise polynomials in t, SI units),
  which the verifier, the simulator and the plots use;
* deterministic initial guesses for the multi-start.

:class:`Quintic` is the paper's Eq. (4)-(6): per joint
``q(t) = c0 + c1 t + ... + c5 t^5`` with c0 = q0, c1 = qd0, free (c2, c3) and
c4, c5 from the end conditions; the parameter vector is the paper's
C = (c2_1, c3_1, c2_2, c3_2, c2_3, c3_3, tf). The scaled vector the NLP uses is
z = (c2_1 tf^2, c3_1 tf^3, ..., tf): every entry but tf is in rad.

The cost of a motion is the paper's Eq. (8)-(9), :func:`cost`:
F = beta alpha tf + (1 - beta) P.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hfm_env.settings import C2_MAX, C3_MAX, SPLINE_CONTROL_MARGIN, TF_MIN


@dataclass(frozen=True, eq=False)
class PolynomialTrajectory:
    """A joint trajectory made of polynomial pieces in time (SI units).

    Attributes
    ----------
    breaks : numpy.ndarray
        (P + 1,) increasing piece boundaries (s), ``breaks[0] = 0``, ``breaks[-1] = tf``.
    coeffs : numpy.ndarray
        (P, J, D + 1) coefficients per piece and joint, ascending powers of the
        time since the piece's start: ``q_j(t) = sum_k coeffs[p, j, k] (t - breaks[p])^k``
        (rad, rad/s, rad/s^2, ...).
    """

    breaks: np.ndarray
    coeffs: np.ndarray

    @property
    def tf(self) -> float:
        """Motion time (s)."""
        return float(self.breaks[-1])

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.coeffs.shape[1])

    def derivative_coeffs(self, order: int) -> np.ndarray:
        """Coefficients of the ``order``-th time derivative, shape (P, J, D + 1 - order)."""
        c = self.coeffs
        for _ in range(order):
            k = np.arange(1, c.shape[-1])
            c = c[..., 1:] * k
        return c

    def evaluate(self, t: Any, order: int = 0) -> np.ndarray:
        """Joint angles (order 0, rad), speeds (1, rad/s) or accelerations (2, rad/s^2).

        Parameters
        ----------
        t : array_like
            Times (s), clipped to [0, tf].
        order : int
            Derivative order, 0, 1 or 2 (or higher).

        Returns
        -------
        numpy.ndarray
            Shape ``t.shape + (J,)``.
        """
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.tf)
        piece = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.breaks) - 2)
        c = self.derivative_coeffs(order)[piece]  # (..., J, K)
        dt = (t - self.breaks[piece])[..., None, None]
        powers = dt ** np.arange(c.shape[-1])
        return np.sum(c * powers, axis=-1)

    def state(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` at times ``t`` (rad, rad/s, rad/s^2), each ``t.shape + (J,)``."""
        return self.evaluate(t, 0), self.evaluate(t, 1), self.evaluate(t, 2)


def cost_terms(beta: Any, alpha: Any, tf: Any, power: Any) -> tuple[Any, Any]:
    """The two terms of the paper's cost, ``(beta alpha tf, (1 - beta) P)`` (Eq. 8).

    Works for floats, numpy arrays and casadi expressions.
    """
    return beta * alpha * tf, (1 - beta) * power


def cost(beta: Any, alpha: Any, tf: Any, power: Any) -> Any:
    """The paper's cost F = beta alpha tf + (1 - beta) P (Eq. 8), P of Eq. (9).

    Parameters
    ----------
    beta : float
        Time/power weight in [0, 1].
    alpha : float
        Time scale factor (> 0).
    tf : float
        Motion time (s).
    power : float
        The motion's P, the L2 norm of the joint powers over time.

    Examples
    --------
    >>> cost(0.5, 10.0, 2.0, 23.41)
    21.705
    """
    time_term, power_term = cost_terms(beta, alpha, tf, power)
    return time_term + power_term


def derivative_basis(t: Any, degree: int, order: int) -> np.ndarray:
    """Rows ``d^order/dt^order (1, t, ..., t^degree)`` at the times ``t``, shape (len(t), degree + 1).

    ``derivative_basis(t, 5, o) @ coeffs`` evaluates the ``o``-th derivative of polynomials
    whose ascending coefficients are the rows of ``coeffs`` (degree + 1, J).

    Examples
    --------
    >>> derivative_basis([2.0], 3, 1)
    array([[ 0.,  1.,  4., 12.]])
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
    k = np.arange(degree + 1)
    factor = np.ones(degree + 1)
    for i in range(order):
        factor = factor * (k - i)
    out = np.zeros((t.shape[0], degree + 1))
    out[:, order:] = factor[order:] * t ** (k[order:] - order)
    return out


class TrajectoryFamily(abc.ABC):
    """Interface of a trajectory parameterization (see the module docstring)."""

    #: short name, e.g. ``"quintic"``
    name: str
    #: length of the decision vector
    n_vars: int
    #: every quintic is one of the family's motions (:meth:`from_quintic`, :meth:`quintic_shadow`); the
    #: quintic itself says False: it has nothing to convert
    contains_quintic = False
    #: the family's parameters can be learnt as the quintic's time-scaled vector (``Quintic.tf_powers``)
    time_scaled = False

    @abc.abstractmethod
    def symbolic(self, z: Any, q0: Any, qd0: Any, qc: Any, s: float) -> tuple[Any, Any, Any]:
        """casadi expressions of (q, qd, qdd) at normalised time ``s`` in [0, 1].

        Parameters
        ----------
        z : casadi.SX or casadi.MX
            Scaled decision vector, last entry tf (s).
        q0, qd0, qc : casadi.SX or casadi.MX
            Initial angles (rad), initial speeds (rad/s), objective angles (rad).
        s : float or casadi.SX
            Normalised time t / tf.

        Returns
        -------
        tuple
            (q, qd, qdd) as (J, 1) expressions in rad, rad/s, rad/s^2.
        """

    @abc.abstractmethod
    def trajectory(self, z: Any, q0: Any, qd0: Any, qc: Any) -> PolynomialTrajectory:
        """Numeric trajectory of a scaled decision vector ``z``."""

    @abc.abstractmethod
    def to_params(self, z: Any) -> np.ndarray:
        """User-facing parameter vector of a scaled decision vector."""

    @abc.abstractmethod
    def from_params(self, params: Any) -> np.ndarray:
        """Scaled decision vector of a user-facing parameter vector."""

    def plan_coeffs(self, traj: PolynomialTrajectory) -> np.ndarray:
        """What a re-planning policy stores of a motion to continue it: its coefficients (all pieces)."""
        return traj.coeffs.copy()

    def remaining(self, coeffs: Any, params: Any, s: float) -> np.ndarray | None:
        """This family's parameters of a stored motion (:meth:`plan_coeffs`, ``params``) from time ``s`` (s) on.

        None when it ends within ``TF_MIN``. The quintic's is exact (:meth:`Quintic.shifted`);
        another family may approximate (it serves as a warm start, verified after refinement).
        """
        raise NotImplementedError

    def slow(self, q0: Any, qd0: Any, qc: Any, tf: float) -> np.ndarray:
        """The parameters of the quintic with c2 = c3 = 0 and duration ``tf`` (s): a slow, smooth fallback."""
        return self.adopt(Quintic.join(np.zeros(3), np.zeros(3), tf), q0, qd0, qc)

    def adopt(self, params: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """This family's parameter vector of ``params``, given in this family or as the paper's C.

        A family that contains the quintic takes a quintic C (7 numbers, e.g. a predictor's)
        and returns the same motion in its own parameters; the quintic returns it unchanged.
        """
        c = np.asarray(params, dtype=float)
        if c.shape != (self.n_vars,):
            raise ValueError(f"{self.name} takes {self.n_vars} parameters; got shape {c.shape}")
        return c

    @abc.abstractmethod
    def guesses(self, q0: np.ndarray, qd0: np.ndarray, qc: np.ndarray, tfs: Any) -> np.ndarray:
        """Deterministic initial guesses: (G, n_vars) scaled vectors for the durations ``tfs`` (s)."""

    #: polynomial pieces of a motion (the spline's first lasts tf / segments)
    segments = 1

    def stretched(self, params: Any, k: float) -> np.ndarray | None:
        """The parameters of the same path run ``k`` times slower; None: the family has no such map."""
        return None

    def from_quintic(self, z_quintic: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """A quintic (its scaled vector) as this family's decision vector (``contains_quintic`` families)."""
        raise NotImplementedError(f"the {self.name} family does not represent the quintic")

    def quintic_shadow(self, z: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """The quintic (scaled vector) nearest a motion of this family (``contains_quintic`` families)."""
        raise NotImplementedError(f"the {self.name} family does not represent the quintic")

    @abc.abstractmethod
    def action_box(self, q_min: np.ndarray, q_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The centre and half-width of each parameter but tf that an action in [-1, 1] spans (SI)."""

    def first_piece(self, params: np.ndarray, q0: np.ndarray, qd0: np.ndarray, qc: np.ndarray) -> np.ndarray:
        """Ascending-power coefficients of the first piece of each motion, (R, 6, n_joints).

        ``params`` (R, n_vars) in SI; ``q0``, ``qd0``, ``qc`` (R, n_joints): rad, rad/s, rad.
        """
        out = np.empty((len(params), 6, self.n_joints))
        for k, c in enumerate(params):
            out[k] = self.trajectory(self.from_params(c), q0[k], qd0[k], qc[k]).coeffs[0].T
        return out


class Quintic(TrajectoryFamily):
    """The paper's quintic (Eq. 4-6) with free (c2, c3) per joint and tf.

    Parameters
    ----------
    n_joints : int
        Number of joints (3 for the HFM).
    """

    name = "quintic"
    time_scaled = True

    def __init__(self, n_joints: int = 3) -> None:
        self.n_joints = n_joints
        self.n_vars = 2 * n_joints + 1
        powers = np.zeros(self.n_vars)
        powers[0:-1:2], powers[1:-1:2] = 2.0, 3.0
        powers.setflags(write=False)
        #: the power of tf in each entry of the scaled vector, z = C tf^k (2 for c2, 3 for c3, 0 for tf)
        self.tf_powers = powers

    def action_box(self, q_min: np.ndarray, q_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """|c2| <= C2_MAX (rad/s^2), |c3| <= C3_MAX (rad/s^3), centred on 0."""
        half = self.join(np.full(self.n_joints, C2_MAX), np.full(self.n_joints, C3_MAX), 1.0)[:-1]
        return np.zeros_like(half), half

    def first_piece(self, params: np.ndarray, q0: np.ndarray, qd0: np.ndarray, qc: np.ndarray) -> np.ndarray:
        return self.coefficients_of_params(params, q0, qd0, qc).transpose(0, 2, 1)

    @staticmethod
    def scaled_coeffs(z: Any, q0: Any, qd0: Any, qc: Any, xp: Any = np) -> list[Any]:
        """Scaled coefficients ``a_k = c_k tf^k`` (rad), k = 0..5, per joint.

        Works for numpy arrays (``xp=np``, joints on the last axis) and casadi
        column vectors (``xp=ca``).
        """
        n = len(q0) if xp is np else q0.shape[0]
        tf = z[-1] if xp is np else z[2 * n]
        if xp is np:
            a2, a3 = z[..., 0 : 2 * n : 2], z[..., 1 : 2 * n : 2]
        else:
            a2, a3 = z[0 : 2 * n : 2], z[1 : 2 * n : 2]
        return Quintic._close(q0, qd0 * tf, a2, a3, qc)

    @staticmethod
    def _close(a0: Any, a1: Any, a2: Any, a3: Any, qc: Any) -> list[Any]:
        """``[a0, ..., a5]``: the scaled a4, a5 that give q(tf) = qc and qdot(tf) = 0 (numpy or casadi)."""
        rest = qc - a0 - a1 - a2 - a3  # a4 + a5
        slope = -(a1 + 2 * a2 + 3 * a3)  # 4 a4 + 5 a5  (qdot(tf) = 0)
        a4 = 5 * rest - slope
        a5 = slope - 4 * rest
        return [a0, a1, a2, a3, a4, a5]

    def symbolic(self, z: Any, q0: Any, qd0: Any, qc: Any, s: float) -> tuple[Any, Any, Any]:
        """casadi (q, qd, qdd) at normalised time ``s`` (see :meth:`TrajectoryFamily.symbolic`)."""
        a = self.scaled_coeffs(z, q0, qd0, qc, xp=ca)
        tf = z[2 * self.n_joints]
        q = sum(a[k] * s**k for k in range(6))
        dq = sum(k * a[k] * s ** (k - 1) for k in range(1, 6))
        ddq = sum(k * (k - 1) * a[k] * s ** (k - 2) for k in range(2, 6))
        return q, dq / tf, ddq / tf**2

    def coefficients(self, z: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """Polynomial coefficients in t, shape (J, 6), ascending powers (SI)."""
        z = np.asarray(z, dtype=float)
        a = self.scaled_coeffs(z, np.asarray(q0, float), np.asarray(qd0, float), np.asarray(qc, float))
        tf = z[-1]
        return np.stack([a[k] / tf**k for k in range(6)], axis=-1)

    def trajectory(self, z: Any, q0: Any, qd0: Any, qc: Any) -> PolynomialTrajectory:
        """Numeric :class:`PolynomialTrajectory` (one piece) of a scaled vector ``z``."""
        z = np.asarray(z, dtype=float)
        return PolynomialTrajectory(breaks=np.array([0.0, z[-1]]), coeffs=self.coefficients(z, q0, qd0, qc)[None])

    def to_params(self, z: Any) -> np.ndarray:
        """Paper's C = (c2_1, c3_1, ..., c2_J, c3_J, tf) of a scaled vector (SI)."""
        z = np.array(z, dtype=float)
        tf = z[..., -1:]
        out = z.copy()
        out[..., 0:-1:2] = z[..., 0:-1:2] / tf**2
        out[..., 1:-1:2] = z[..., 1:-1:2] / tf**3
        return out

    def from_params(self, params: Any) -> np.ndarray:
        """Scaled vector of the paper's C (inverse of :meth:`to_params`)."""
        c = np.array(params, dtype=float)
        tf = c[..., -1:]
        out = c.copy()
        out[..., 0:-1:2] = c[..., 0:-1:2] * tf**2
        out[..., 1:-1:2] = c[..., 1:-1:2] * tf**3
        return out

    @staticmethod
    def split(params: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(c2, c3, tf)`` of the paper's C, (..., J), (..., J) and (...) (rad/s^2, rad/s^3, s).

        C is interleaved per joint, ``(c2_1, c3_1, c2_2, c3_2, ..., tf)``.
        """
        c = np.asarray(params, dtype=float)
        return c[..., 0:-1:2], c[..., 1:-1:2], c[..., -1]

    @staticmethod
    def join(c2: Any, c3: Any, tf: Any) -> np.ndarray:
        """The paper's C of ``(c2, c3, tf)`` (inverse of :meth:`split`); broadcasts over leading axes."""
        c2, c3 = np.asarray(c2, dtype=float), np.asarray(c3, dtype=float)
        if c2.ndim == 1 and c3.ndim == 1 and np.ndim(tf) == 0:  # one C: the env's hot path
            out = np.empty(2 * len(c2) + 1)
            out[0:-1:2], out[1:-1:2], out[-1] = c2, c3, tf
            return out
        tf = np.asarray(tf, dtype=float)
        lead = np.broadcast_shapes(c2.shape[:-1], c3.shape[:-1], tf.shape)
        n = np.broadcast_shapes(c2.shape[-1:], c3.shape[-1:])[0]
        out = np.empty((*lead, 2 * n + 1))
        out[..., 0:-1:2], out[..., 1:-1:2], out[..., -1] = c2, c3, tf
        return out

    def coefficients_of_params(self, params: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """Polynomial coefficients in t, shape (J, 6), of the paper's C from (q0, qd0) to (qc, 0).

        A batch of C, (N, 7), with (N, J) states and ends, gives (N, J, 6).

        The same numbers as ``coefficients(from_params(params), ...)``, in fewer array operations
        (the env calls it every period).
        """
        c = np.asarray(params, dtype=float)
        if c.ndim == 2:  # a batch: params (N, 7), q0, qd0, qc (N, J) -> (N, J, 6), the same arithmetic
            tf_col = c[:, -1:]
            a = self._close(q0, qd0 * tf_col, c[:, 0:-1:2] * tf_col**2, c[:, 1:-1:2] * tf_col**3, qc)
            return np.stack([a[k] / tf_col**k for k in range(6)], axis=-1)
        tf, tf_arr = c[-1], c[-1:]  # from_params scales by array powers, coefficients divides by scalar ones
        a = self._close(q0, qd0 * tf, c[0:-1:2] * tf_arr**2, c[1:-1:2] * tf_arr**3, qc)
        return (np.array(a) / np.array([tf**k for k in range(6)])[:, None]).T

    @staticmethod
    def shifted(coeffs: Any, tf: float, s: float) -> np.ndarray | None:
        """The paper's C of the motion ``coeffs`` (J, 6) from time ``s`` on (None when it ends within ``TF_MIN``).

        A quintic shifted in time is again a quintic with the same end conditions:
        c2 = qdd(s) / 2, c3 = jerk(s) / 6, tf' = tf - s.
        """
        rest = float(tf) - s
        if rest <= TF_MIN:
            return None
        c = np.asarray(coeffs, dtype=float)
        qdd = c[:, 2:] @ derivative_basis([s], 5, 2)[0, 2:]
        jerk = c[:, 3:] @ derivative_basis([s], 5, 3)[0, 3:]
        return Quintic.join(qdd / 2.0, jerk / 6.0, rest)

    def plan_coeffs(self, traj: PolynomialTrajectory) -> np.ndarray:
        """The one piece's (J, 6) coefficients."""
        return traj.coeffs[0].copy()

    def remaining(self, coeffs: Any, params: Any, s: float) -> np.ndarray | None:
        """The exact remaining quintic from time ``s`` (:meth:`shifted`)."""
        return self.shifted(coeffs, float(np.asarray(params)[-1]), s)

    @staticmethod
    def stretched(params: Any, k: float) -> np.ndarray:  # type: ignore[override]
        """The paper's C of the same path run ``k`` times slower: c2 / k^2, c3 / k^3, tf k."""
        c2, c3, tf = Quintic.split(params)
        return Quintic.join(c2 / k**2, c3 / k**3, tf * k)

    def from_coefficients(self, coeffs: Any, tf: float) -> np.ndarray:
        """Paper's C from (J, 6) coefficients in t and the duration tf (s)."""
        coeffs = np.asarray(coeffs, dtype=float)
        return self.join(coeffs[:, 2], coeffs[:, 3], tf)

    def guesses(self, q0: np.ndarray, qd0: np.ndarray, qc: np.ndarray, tfs: Any) -> np.ndarray:
        """Two guesses per duration: the minimum-jerk shape (a2 = 0, a3 = 10 D) and the cubic
        (a2 = 3 D, a3 = -2 D), D = qc - q0 - qd0 tf the displacement net of the initial
        motion. (c4, c5 follow from the end conditions, so every guess meets them.)
        """
        out = []
        for tf in np.atleast_1d(np.asarray(tfs, dtype=float)):
            d = qc - q0 - qd0 * tf
            for a2, a3 in ((0.0 * d, 10.0 * d), (3.0 * d, -2.0 * d)):
                out.append(self.join(a2, a3, tf))  # the scaled vector has C's layout
        return np.array(out)


#: the HFM's family: the paper's quintic for 3 joints
QUINTIC = Quintic(3)


class QuinticSpline(TrajectoryFamily):
    """A clamped quintic B-spline with ``K`` uniform segments in normalised time, C4 at the breaks.

    Per joint, q(s) = sum_i B_i(s) P_i on s = t / tf in [0, 1], with the degree-5 B-spline
    basis B_i of the knots (0 x 6, 1/K, ..., (K-1)/K, 1 x 6) and K + 5 control points P_i
    (rad). The boundary conditions fix four of them: P_0 = q0 and P_1 = q0 + qd0 tf / (5 K)
    (so that qdot(0) = qd0), P_{K+3} = P_{K+4} = qc (q(tf) = qc, qdot(tf) = 0). The decision
    vector, which is also the user-facing parameter vector, holds the K + 1 free control points
    of each joint, joint after joint, then tf: ``(P_2 .. P_{K+2} of joint 1, ..., tf)`` (rad, s).

    The space contains every quintic polynomial (a polynomial of degree 5 is a spline of
    degree 5 on any knots), so :meth:`from_quintic` represents the paper's quintic exactly; with
    K = 1 the family is the quintic itself, in Bezier form. Jerk is continuous (C4), and every
    piece is a quintic in time, so the verifier checks each piece exactly.

    Parameters
    ----------
    n_joints : int
        Number of joints (3 for the HFM).
    segments : int
        Number of polynomial pieces K (>= 1).
    """

    contains_quintic = True

    def __init__(self, n_joints: int = 3, segments: int = 4) -> None:
        if not (isinstance(segments, int) and segments >= 1):
            raise ValueError(f"segments must be an integer in [1, inf); got {segments!r}")
        from scipy.interpolate import BSpline

        self.n_joints, self.segments = n_joints, segments
        self.name = f"spline{segments}"
        self.n_free = segments + 1
        self.n_ctrl = segments + 5
        self.n_vars = n_joints * self.n_free + 1
        self.knots = np.r_[np.zeros(6), np.arange(1, segments) / segments, np.ones(6)]
        self.s_breaks = np.arange(segments + 1) / segments
        self._basis = BSpline(self.knots, np.eye(self.n_ctrl), 5, extrapolate=False)
        # the local Taylor coefficients of each piece: rows j = B_i^(j)(s_k) / j!, (K, 6, n_ctrl)
        fact = np.array([1.0, 1.0, 2.0, 6.0, 24.0, 120.0])
        self._taylor = np.stack(
            [np.stack([self._basis_at(s, j) / fact[j] for j in range(6)]) for s in self.s_breaks[:-1]]
        )
        greville = np.array([self.knots[i + 1 : i + 6].mean() for i in range(self.n_ctrl)])
        self._greville = greville
        self._collocation = np.stack([self._basis_at(s, 0) for s in greville])  # (n_ctrl, n_ctrl)
        # the continuation (:meth:`remaining`): the start's derivatives fix the first control points,
        # the rest are fitted on a fixed grid of normalised times (constant matrices, built once)
        self._n_start = min(5, self.n_ctrl - 2)
        self._start_lower = np.stack([self._basis_at(0.0, k)[: self._n_start] for k in range(self._n_start)])
        self._fit_u = np.linspace(0.0, 1.0, 41)
        self._fit_basis = np.stack([self._basis_at(x, 0) for x in self._fit_u])  # (41, n_ctrl)
        self._cache: dict[tuple[float, int], np.ndarray] = {}

    def action_box(self, q_min: np.ndarray, q_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each free control point on [q_min - margin, q_max + margin] of its joint (``SPLINE_CONTROL_MARGIN``)."""
        mid, half = (q_min + q_max) / 2, (q_max - q_min) / 2 + SPLINE_CONTROL_MARGIN
        return np.repeat(mid, self.n_free), np.repeat(half, self.n_free)

    def _basis_at(self, s: float, order: int) -> np.ndarray:
        """``B_i^(order)(s)``, (n_ctrl,), right-continuous at the breaks (left at s = 1)."""
        s = float(min(max(s, 0.0), 1.0))
        if s >= 1.0:
            s = np.nextafter(1.0, 0.0)
        return np.nan_to_num(self._basis(s, nu=order))

    def _basis_cached(self, s: float, order: int) -> np.ndarray:
        key = (float(s), order)
        if key not in self._cache:
            self._cache[key] = self._basis_at(s, order)
        return self._cache[key]

    def control_points(self, z: Any, q0: Any, qd0: Any, qc: Any, xp: Any = np) -> list[Any]:
        """The K + 5 control points (rad): numpy (J,) arrays (``xp=np``) or casadi (J, 1) columns."""
        n, m, h = self.n_joints, self.n_free, 1.0 / self.segments
        tf = z[-1] if xp is np else z[n * m]
        first = [q0, q0 + qd0 * tf * (h / 5.0)]
        if xp is np:
            z = np.asarray(z, dtype=float)
            free = [z[i : n * m : m] for i in range(m)]
        else:
            free = [ca.vertcat(*[z[j * m + i] for j in range(n)]) for i in range(m)]
        return [*first, *free, qc, qc]

    def symbolic(self, z: Any, q0: Any, qd0: Any, qc: Any, s: float) -> tuple[Any, Any, Any]:
        """casadi (q, qd, qdd) at normalised time ``s`` (see :meth:`TrajectoryFamily.symbolic`)."""
        pts = self.control_points(z, q0, qd0, qc, xp=ca)
        tf = z[self.n_joints * self.n_free]
        if isinstance(s, int | float | np.floating):  # a grid node: constant basis values
            out = []
            for order in range(3):
                b = self._basis_cached(s, order)
                out.append(sum(float(b[i]) * pts[i] for i in range(self.n_ctrl) if b[i] != 0.0))
            return out[0], out[1] / tf, out[2] / tf**2
        out = [0, 0, 0]  # symbolic s: the pieces, each selected on its interval
        for k in range(self.segments):
            lo = float(self.s_breaks[k])
            inside = s >= lo if k == 0 else (s >= lo) * 1
            if k < self.segments - 1:
                inside = inside * (s < float(self.s_breaks[k + 1]))
            c = [sum(float(t) * p for t, p in zip(row, pts, strict=True) if t != 0.0) for row in self._taylor[k]]
            d = s - lo
            out[0] += inside * sum(c[j] * d**j for j in range(6))
            out[1] += inside * sum(j * c[j] * d ** (j - 1) for j in range(1, 6))
            out[2] += inside * sum(j * (j - 1) * c[j] * d ** (j - 2) for j in range(2, 6))
        return out[0], out[1] / tf, out[2] / tf**2

    def trajectory(self, z: Any, q0: Any, qd0: Any, qc: Any) -> PolynomialTrajectory:
        """Numeric :class:`PolynomialTrajectory`: K quintic pieces in local time (SI)."""
        z = np.asarray(z, dtype=float)
        tf = float(z[-1])
        pts = np.stack(self.control_points(z, np.asarray(q0, float), np.asarray(qd0, float), np.asarray(qc, float)))
        local = np.einsum("kjc,cn->knj", self._taylor, pts)  # (K, J, 6) in the normalised local time
        coeffs = local / tf ** np.arange(6)
        return PolynomialTrajectory(breaks=tf * self.s_breaks, coeffs=coeffs)

    def to_params(self, z: Any) -> np.ndarray:
        """The user-facing parameter vector: the decision vector itself (free control points in rad, tf in s)."""
        return np.array(z, dtype=float)

    def from_params(self, params: Any) -> np.ndarray:
        """The decision vector of a parameter vector (the identity; see :meth:`to_params`)."""
        return np.array(params, dtype=float)

    def from_polynomial(self, scaled: Any, tf: float) -> np.ndarray:
        """The decision vector of one polynomial per joint in normalised time.

        Parameters
        ----------
        scaled : array_like
            (6, J) coefficients of q(s) = sum_k a_k s^k (rad), s = t / tf.
        tf : float
            Motion time (s).
        """
        a = np.asarray(scaled, dtype=float)
        values = (self._greville[:, None] ** np.arange(a.shape[0])) @ a  # q at the Greville points
        pts = np.linalg.solve(self._collocation, values)  # (n_ctrl, J), exact for a polynomial
        free = pts[2 : 2 + self.n_free]  # (m, J)
        return np.r_[free.T.ravel(), tf]

    def from_quintic(self, z_quintic: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """The decision vector of the paper's quintic (scaled vector ``z_quintic``): the same motion."""
        zq = np.asarray(z_quintic, dtype=float)
        a = np.stack(Quintic.scaled_coeffs(zq, np.asarray(q0, float), np.asarray(qd0, float), np.asarray(qc, float)))
        return self.from_polynomial(a, float(zq[-1]))

    def quintic_shadow(self, z: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """The paper's C of the quintic that starts as the spline ``z`` does (its q, qd, qdd and jerk
        at t = 0) and has its tf; for a spline that is a quintic (:meth:`from_quintic`) that quintic.
        """
        traj = self.trajectory(z, q0, qd0, qc)
        c2, c3 = traj.evaluate(0.0, 2) / 2.0, traj.evaluate(0.0, 3) / 6.0
        return Quintic.join(c2, c3, float(traj.tf))

    def adopt(self, params: Any, q0: Any, qd0: Any, qc: Any) -> np.ndarray:
        """A spline parameter vector as it is, or the paper's C (7 numbers) as the same motion."""
        c = np.asarray(params, dtype=float)
        if c.shape == (2 * self.n_joints + 1,) and self.n_vars != c.size:
            return self.to_params(self.from_quintic(Quintic(self.n_joints).from_params(c), q0, qd0, qc))
        return super().adopt(c, q0, qd0, qc)

    def remaining(self, coeffs: Any, params: Any, s: float) -> np.ndarray | None:
        """The spline that continues ``traj`` from time ``s`` on; None when it ends within ``TF_MIN``.

        A shifted spline is not a spline on the same uniform knots, so the continuation is built
        in two parts. Its start matches the running motion to the fourth derivative: at s' = 0 a
        clamped quintic B-spline's k-th derivative depends on its first k + 1 control points only,
        so q, qd, qdd, jerk and snap at ``s`` fix P_0 .. P_4, and the first period an env runs of
        it follows the running motion to O(dt^5). The remaining free points are the least-squares
        fit (41 points) of the rest of the motion, which ends at rest at the same qc. The reference
        policy uses it as a warm start (refined and verified) and, when nothing verified exists, to
        continue the running motion.
        """
        traj = PolynomialTrajectory(breaks=float(np.asarray(params)[-1]) * self.s_breaks, coeffs=np.asarray(coeffs))
        tf = float(traj.tf) - s
        if tf <= TF_MIN:
            return None
        qc = traj.evaluate(traj.tf)
        n_start, u, basis = self._n_start, self._fit_u, self._fit_basis  # control points fixed by the start
        derivs = np.stack([traj.evaluate(s, k) * tf**k for k in range(n_start)])  # d^k q / ds'^k, (n_start, J)
        start = np.linalg.solve(self._start_lower, derivs)  # P_0 .. P_{n_start - 1} (lower triangular)
        rhs = traj.evaluate(s + u * tf) - basis[:, :n_start] @ start - basis[:, -2:] @ np.stack([qc, qc])
        rest = np.zeros((self.n_ctrl - 2 - n_start, self.n_joints))
        if len(rest):
            rest, *_ = np.linalg.lstsq(basis[:, n_start:-2], rhs, rcond=None)
        free = np.vstack([start[2:], rest])  # P_2 .. P_{K+2}, (m, J)
        return np.r_[free.T.ravel(), tf]

    def guesses(self, q0: np.ndarray, qd0: np.ndarray, qc: np.ndarray, tfs: Any) -> np.ndarray:
        """The quintic's guesses (:meth:`Quintic.guesses`), each represented exactly."""
        quintic = Quintic(self.n_joints)
        return np.array([self.from_quintic(z, q0, qd0, qc) for z in quintic.guesses(q0, qd0, qc, tfs)])


#: trajectory families by name (``PlannerConfig.family``)
FAMILIES = ("quintic", "spline")
#: the paper's family, every setting's default
PAPER_FAMILY = FAMILIES[0]
#: segments of the ``"spline"`` family (chosen by measurement: ``hfm bench time``)
SPLINE_SEGMENTS = 4


def make_family(name: str, n_joints: int = 3) -> TrajectoryFamily:
    """The trajectory family ``name``: ``"quintic"`` (the paper's) or ``"spline"`` (:class:`QuinticSpline`).

    Raises
    ------
    ValueError
        An unknown name (naming the allowed ones).
    """
    if name == "quintic":
        return Quintic(n_joints)
    if name == "spline":
        return QuinticSpline(n_joints, SPLINE_SEGMENTS)
    raise ValueError(f"family must be one of {list(FAMILIES)}; got {name!r}")


def takes(planner_family: str, given: str) -> bool:
    """Whether a planner of ``planner_family`` takes parameters of the family ``given`` (both ``FAMILIES``
    names): its own, or the quintic's when it contains the quintic."""
    return given == planner_family or (given == "quintic" and make_family(planner_family).contains_quintic)
