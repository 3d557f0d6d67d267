"""The map between HFM-v0's action in [-1, 1]^n and a trajectory family's parameters (SI).

Every entry but tf maps affinely onto the family's box (:meth:`TrajectoryFamily.action_box`:
the quintic's |c2| <= 7.5 rad/s^2, |c3| <= 100 rad/s^3; the spline's control points on each
joint's range widened by 0.5 rad), tf onto ``TF_RANGE`` (0.1-3 s). With ``end="action"`` three
numbers follow: the motion's end configuration, mapped from [-1, 1] onto [q_min, q_max].
The maps work on one action (n,) or a batch (R, n).
"""

from __future__ import annotations

import functools

import numpy as np

from hfm_env.model import HFMParams, default_params
from hfm_env.settings import TF_RANGE
from hfm_env.trajectory import QUINTIC, TrajectoryFamily

#: where a motion ends: ``"target"``, IK(pc) (the paper's action); ``"action"``, an end configuration the
#: action carries (three more numbers), so that a policy can continue or stop a motion away from a target
#: that has just moved
END_MODES = ("target", "action")
_TF0, _TF_SPAN = TF_RANGE[0], TF_RANGE[1] - TF_RANGE[0]


class ActionMap:
    """Action <-> parameters of ``family``, and the motion's end (``end``: one of ``END_MODES``).

    Parameters
    ----------
    family : TrajectoryFamily
        The action's trajectory family.
    end : str
        ``"target"`` (the motion ends at IK(pc)) or ``"action"`` (three more action numbers).
    params : HFMParams
        The arm (its joint ranges, rad).
    """

    def __init__(self, family: TrajectoryFamily, end: str, params: HFMParams) -> None:
        if end not in END_MODES:
            raise ValueError(f"end must be one of {list(END_MODES)}; got {end!r}")
        self.family, self.end = family, end
        self.mid, self.half = family.action_box(params.q_min, params.q_max)
        self.end_mid, self.end_half = (params.q_min + params.q_max) / 2, (params.q_max - params.q_min) / 2
        #: the action's length
        self.n = family.n_vars + (3 if end == "action" else 0)

    def to_params(self, action: np.ndarray) -> np.ndarray:
        """The family's parameters (SI) of actions in [-1, 1], (..., n) -> (..., n_vars)."""
        a = np.asarray(action, dtype=float)[..., : self.family.n_vars]
        c = np.empty(a.shape)
        c[..., :-1] = self.mid + a[..., :-1] * self.half
        c[..., -1] = _TF0 + 0.5 * (a[..., -1] + 1.0) * _TF_SPAN
        return c

    def to_action(self, params: np.ndarray, end: np.ndarray | None = None) -> np.ndarray:
        """The action (float32, clipped into [-1, 1]) of the family's parameters.

        With ``end="action"`` the end configuration ``end`` (rad, required) follows.
        """
        c = np.asarray(params, dtype=float)
        a = np.empty(c.shape)
        a[..., :-1] = (c[..., :-1] - self.mid) / self.half
        a[..., -1] = 2.0 * (c[..., -1] - _TF0) / _TF_SPAN - 1.0
        a = np.clip(a, -1.0, 1.0).astype(np.float32)
        if self.end != "action":
            return a
        if end is None:
            raise ValueError('to_action needs the end configuration (rad) with end="action"')
        a_end = np.clip((np.asarray(end, dtype=float) - self.end_mid) / self.end_half, -1.0, 1.0).astype(np.float32)
        return np.concatenate([a, a_end], axis=-1)

    def to_end(self, action: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The motion's end configuration (rad): ``target`` (IK(pc)), or the action's last three numbers."""
        if self.end != "action":
            return np.array(target, dtype=float)
        return self.end_mid + np.asarray(action, dtype=float)[..., -3:] * self.end_half

    def clip(self, params: np.ndarray) -> np.ndarray:
        """The family's parameters clipped into what an action carries (each entry into its box, tf into
        ``TF_RANGE``)."""
        c = np.array(params, dtype=float)
        c[:-1] = np.clip(c[:-1], self.mid - self.half, self.mid + self.half)
        c[-1] = min(max(c[-1], TF_RANGE[0]), TF_RANGE[1])
        return c

    def carries(self, params: np.ndarray) -> bool:
        """Whether an action carries the family's parameter vector unclipped."""
        c = np.asarray(params, dtype=float)
        if c.shape != (self.family.n_vars,):
            return False
        inside = np.abs(c[:-1] - self.mid) <= self.half
        return bool(np.all(inside) and TF_RANGE[0] <= c[-1] <= TF_RANGE[1])


#: the action's scale per entry of C: |c2| <= C2_MAX, |c3| <= C3_MAX (tf maps affinely onto TF_RANGE)
ACTION_SCALE = np.append(QUINTIC.action_box(np.zeros(3), np.zeros(3))[1], 1.0)


@functools.cache
def _paper_map() -> ActionMap:
    """The paper's action: the quintic's C, ending at IK(pc)."""
    return ActionMap(QUINTIC, "target", default_params())


def params_from_action(action: np.ndarray) -> np.ndarray:
    """The paper's C (SI) of an action in [-1, 1]^7 (or of a batch of them, (N, 7))."""
    return _paper_map().to_params(action)


def action_from_params(params: np.ndarray) -> np.ndarray:
    """The action in [-1, 1]^7 (float32, clipped) that encodes the paper's C."""
    return _paper_map().to_action(params)


def representable(params: np.ndarray) -> bool:
    """Whether the paper's C (SI) lies inside the action's physical ranges (no clipping)."""
    return _paper_map().carries(params)
