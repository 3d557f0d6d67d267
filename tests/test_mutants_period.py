"""Tests that kill mutants of hfm_env/period.py that the other tests let survive (docs/mutation.md).

A limit is strict: a value exactly on it is allowed (:func:`hfm_env.period.violations`). The
torque saturation of :func:`hfm_env.period.results` follows the same rule, checked here on a
commanded torque built to equal tau_max exactly (no rounding: zero gains) and one a step beyond it.
"""

from __future__ import annotations

import numpy as np

from hfm_env import period as P
from hfm_env.model import default_params

PRM = default_params()


def _results_for_command(cmd: np.ndarray):
    """``results`` of one arm, one step, whose commanded torque is ``cmd`` exactly (zero gains)."""
    state0 = np.zeros((1, 7))  # time, q (3), qd (3)
    states = np.zeros((1, 1, 7))
    ctrl = np.asarray(cmd, dtype=float).reshape(1, 1, 3)
    gains = np.zeros((1, 3))
    return P.results(state0, states, ctrl, gains, gains, PRM.tau_max)


def test_a_torque_exactly_on_its_limit_is_not_saturated():
    tau_max = np.asarray(PRM.tau_max, dtype=float)
    for sign in (1.0, -1.0):
        _, _, saturated, _ = _results_for_command(sign * tau_max)
        assert not saturated.any(), f"a torque of exactly {sign} tau_max counted as saturated"
        beyond = sign * np.nextafter(tau_max, np.inf)
        _, _, saturated, _ = _results_for_command(beyond)
        assert saturated.all(), "a torque one ulp beyond tau_max must count as saturated"
