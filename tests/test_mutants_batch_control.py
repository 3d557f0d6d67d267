"""Tests that kill mutants of hfm_env/batch_control.py that the other tests let survive (docs/mutation.md).

* A limit is strict: a value exactly on it is allowed (:func:`hfm_env.batch_control.violations`). The
  torque saturation of :func:`hfm_env.batch_control.results` follows the same rule, checked here on a
  commanded torque built to equal tau_max exactly (no rounding: zero gains) and one a step beyond.
* Each arm's reference is its own: the batch (the vector env's N arms) gives every row what the
  row alone (the single env, N = 1) gives, also for a motion ending exactly at the period's end
  next to one that ends within it.
* The counts are integers, as documented (and as the env's ``info["violations"]`` reports them).
* The feed-forward is the given model's (compiled or on casadi's virtual machine), and a failure of
  the compiled function raises.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from hfm_env import codegen
from hfm_env import batch_control as P
from hfm_env.dynamics import dynamics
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


def test_each_arms_reference_is_the_reference_of_that_arm_alone():
    grid = P.PeriodGrid(10, 0.002)
    rng = np.random.default_rng(4)
    coeffs = rng.normal(0.0, 1.0, (3, 6, 3))
    end = grid.s[-1]
    tf = np.array([0.5 * end, end, 2.0 * end])  # ends within, exactly at, and after the period's end
    batch = P.reference(grid, coeffs, tf)
    for i in range(3):
        alone = P.reference(grid, coeffs[i : i + 1], tf[i : i + 1])
        for got, want in zip(batch, alone, strict=True):
            np.testing.assert_array_equal(got[i], want[0])
    # the motion that ends within the period holds its end state: speed and acceleration 0 from tf on
    _, qd, qdd = batch
    after = grid.s >= tf[0]
    assert after.any() and not after.all()
    assert not qd[0, after].any() and not qdd[0, after].any()


def test_the_counts_are_integers():
    rng = np.random.default_rng(6)
    n, steps = 2, 4
    qs = rng.uniform(PRM.q_min, PRM.q_max, (n, steps, 3))
    vs = rng.normal(0.0, 1.0, (n, steps, 3))
    tips = PRM.panel.center + rng.normal(0.0, 0.01, (n, steps, 3))
    sat = rng.random((n, steps, 3)) < 0.3
    qds, qdds = rng.normal(0.0, 1.0, (n, steps, 3)), rng.normal(0.0, 10.0, (n, steps, 3))
    counts, unsafe = P.violations(
        qs, vs, tips, sat, PRM.v_max_ee, PRM.q_min, PRM.q_max, PRM.panel.normal, P.sp_level(PRM),
        qds, qdds, PRM.qd_max, PRM.qdd_max,
    )  # fmt: skip
    assert counts.shape == (n, len(P.KINDS)) and unsafe.shape == (n,)
    assert counts.dtype.kind == "i" and unsafe.dtype.kind == "i"
    assert (counts >= 0).all() and (counts <= steps).all() and (unsafe <= steps).all()


def _rows(n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    span = PRM.q_max - PRM.q_min
    rows = []
    for _ in range(2):  # (q, qd, qdd) at the period's two ends
        rows += [rng.uniform(PRM.q_min, PRM.q_min + span, (n, 3)), rng.normal(0, 2, (n, 3)), rng.normal(0, 10, (n, 3))]
    return rows


def _inverse_dynamics(params, rows):
    """The reference: the casadi RNEA of ``params`` row by row (tau at both ends)."""
    d = dynamics(params)
    tau0 = np.array([np.asarray(d.tau_fn(*(r[i] for r in rows[:3]))).ravel() for i in range(len(rows[0]))])
    tau1 = np.array([np.asarray(d.tau_fn(*(r[i] for r in rows[3:]))).ravel() for i in range(len(rows[0]))])
    return tau0, tau1


@pytest.mark.parametrize("vm", [False, True], ids=["compiled", "virtual-machine"])
def test_the_feedforward_is_the_given_models(vm, monkeypatch, tmp_path):
    """Another model (half the gravity, its own digest) gets its own feed-forward, not the default's."""
    monkeypatch.setenv("HFM_CACHE_DIR", str(tmp_path))
    other = dataclasses.replace(PRM, gravity=0.5 * np.asarray(PRM.gravity), digest=PRM.digest + "-half-gravity")
    if vm:
        monkeypatch.setattr(codegen, "compiler", lambda: None)
    P._compiled_feedforward.cache_clear()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no C compiler" on the virtual-machine path
            ff = P.rigid_body_feedforward(other)
        rows = _rows(5, 8)
        tau0, tau1, _ = ff(*rows)
    finally:
        P._compiled_feedforward.cache_clear()
    want0, want1 = _inverse_dynamics(other, rows)
    np.testing.assert_allclose(tau0, want0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tau1, want1, rtol=0, atol=1e-9)
    default0, _ = _inverse_dynamics(PRM, rows)
    assert np.abs(default0 - want0).max() > 1e-3  # the two models differ: the check above can fail


def test_a_failing_compiled_feedforward_raises(monkeypatch):
    """A nonzero flag of the compiled function is an error, never silently returned numbers."""
    monkeypatch.setattr(P, "_compiled_feedforward", lambda params: lambda n, x, y: 1)
    ff = P.rigid_body_feedforward(PRM)
    with pytest.raises(RuntimeError, match=r"^the compiled feed-forward failed$"):
        ff(*_rows(2, 9))
