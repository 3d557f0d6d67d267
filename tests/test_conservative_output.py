"""The beta networks' conservative output (``meta["stretch"]``): stored, applied, off on request, fitted."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hfm_env.model import default_params
from hfm_env.settings import A_S
from hfm_env.trajectory import QUINTIC, Quintic
from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.optimal import default_planner
from planners.predictors.neural import (
    BETA_MODEL,
    DEFAULT_MODEL,
    REPLAN_BETA_MODEL,
    REPLAN_MODEL,
    STRETCH_KEY,
    NeuralPredictor,
)
from planners.problem import Problem
from training import seeds
from training.conservative_output import CalibrateConfig, calibrate, fit_k

N = 40
Q0 = sample_initial_configurations(N, 31)
QC = sample_objective_configurations(N, 32)
T_MAX = np.random.default_rng(33).uniform(2.0, 3.0, N)
BETA = np.random.default_rng(34).uniform(0.0, 1.0, N)


def _with(pred: NeuralPredictor, cal: dict | None, stretch: bool = True) -> NeuralPredictor:
    meta = {k: v for k, v in pred.meta.items() if k != STRETCH_KEY}
    if cal is not None:
        meta[STRETCH_KEY] = cal
    return dataclasses.replace(pred, meta=meta, stretch=stretch)


def _end_acc(c: np.ndarray, q0: np.ndarray, qd0: np.ndarray, qc: np.ndarray) -> np.ndarray:
    """|qdd(tf)| per joint of the quintic C (from its coefficients)."""
    co = QUINTIC.trajectory(QUINTIC.from_params(c), q0, qd0, qc).coeffs[0]
    tf = c[-1]
    return np.abs(sum(k * (k - 1) * co[:, k] * tf ** (k - 2) for k in range(2, 6)))


@pytest.fixture(scope="module")
def beta_net():
    return NeuralPredictor.load(BETA_MODEL)


def test_the_shipped_beta_networks_carry_a_fitted_calibration(beta_net):
    for path, replan in ((BETA_MODEL, False), (REPLAN_BETA_MODEL, True)):
        cal = NeuralPredictor.load(path).calibration
        assert cal is not None and cal["beta"][0] == 0.0 and cal["beta"][-1] == 1.0 and min(cal["k"]) >= 1.0
        assert cal["end"] == "project" and cal["a_s"] == A_S and cal["kinematic"] is not None
        assert 0.0 <= cal["kinematic"]["from_beta"] < 1.0
        fit = cal["fit"]
        # fitted on the validation draw, never on the benchmark's held-out requests
        if replan:
            assert fit["seed"] == seeds.REPLAN_CALIBRATION_SEED and fit["requests"] == "replanning episodes"
        else:
            assert fit["seed"] == seeds.BETA_CALIBRATION_SEED and fit["requests"] == "rest-to-rest draw"
        assert min(fit["feasible_calibrated"]) >= 100 * fit["level"] - 1e-9
    # the networks for one beta have none, and predict as before
    for path in (DEFAULT_MODEL, REPLAN_MODEL):
        assert NeuralPredictor.load(path).calibration is None


def test_a_stretch_only_calibration_is_the_stretched_prediction(beta_net):
    """With k(beta) only (no guards): prediction with it = Quintic.stretched(prediction without it, k(beta))."""
    cal = {"beta": [0.0, 0.5, 1.0], "k": [1.0, 1.1, 1.3], "end": None, "a_s": None}
    on, off = _with(beta_net, cal), _with(beta_net, None)
    assert on.stretch_of(0.25) == pytest.approx(1.05) and on.stretch_of(1.0) == 1.3 and off.stretch_of(0.7) == 1.0
    t_max = 3.0
    for i in range(N):
        b = float(BETA[i])
        c0, c1 = off.predict(Q0[i], QC[i], t_max=t_max, beta=b), on.predict(Q0[i], QC[i], t_max=t_max, beta=b)
        k = on.stretch_of(b)
        if c0[-1] * k <= t_max:
            np.testing.assert_allclose(c1, Quintic.stretched(c0, k), rtol=1e-12, atol=1e-12)
        else:  # tf at most t_max: the same path, stretched as far as t_max allows
            assert c1[-1] == t_max
            np.testing.assert_allclose(c1, Quintic.stretched(c0, t_max / c0[-1]), rtol=1e-12, atol=1e-12)
    batch = on.predict(Q0, QC, t_max=t_max, beta=BETA)
    one = np.array([on.predict(Q0[i], QC[i], t_max=t_max, beta=float(BETA[i])) for i in range(N)])
    np.testing.assert_allclose(batch, one, rtol=1e-12, atol=1e-14)


def test_the_shipped_calibration_stretches_and_guards_the_end(beta_net):
    off = NeuralPredictor.load(BETA_MODEL, stretch=False)
    zero = np.zeros(3)
    for i in range(N):
        b, t = float(BETA[i]), float(T_MAX[i])
        c0, c1 = off.predict(Q0[i], QC[i], t_max=t, beta=b), beta_net.predict(Q0[i], QC[i], t_max=t, beta=b)
        assert c1[-1] >= min(c0[-1] * beta_net.stretch_of(b), t) - 1e-12 and c1[-1] <= t
        assert _end_acc(c1, Q0[i], zero, QC[i]).max() <= A_S * (1 + 1e-9)
        if _end_acc(c0, Q0[i], zero, QC[i]).max() <= A_S * (1 - 1e-6):  # no projection: a pure stretch
            np.testing.assert_allclose(c1, Quintic.stretched(c0, c1[-1] / c0[-1]), rtol=1e-9, atol=1e-12)
    batch = beta_net.predict(Q0, QC, t_max=T_MAX, beta=BETA)
    one = np.array([beta_net.predict(Q0[i], QC[i], t_max=float(T_MAX[i]), beta=float(BETA[i])) for i in range(N)])
    np.testing.assert_allclose(batch, one, rtol=1e-12, atol=1e-12)


def test_the_guards_make_the_rest_network_feasible_at_beta_1(beta_net):
    planner = default_planner()
    off = NeuralPredictor.load(BETA_MODEL, stretch=False)
    ok_on = ok_off = 0
    for i in range(20):
        pb = Problem.make(Q0[i], QC[i], beta=1.0, alpha=10.0, t_max=float(T_MAX[i]))
        for p, name in ((beta_net, "on"), (off, "off")):
            c = p.predict(pb.q0, pb.qc, qd0=pb.qd0, t_max=pb.t_max, beta=1.0)
            v = planner.verify(pb, QUINTIC.from_params(c))
            if name == "on":
                ok_on += v.feasible
                assert v.violations["qdd_end"] <= 1e-9 * max(A_S, 1.0)
            else:
                ok_off += v.feasible
    assert ok_on >= 18 and ok_on > ok_off


def test_the_replanning_calibration_guards_moving_starts():
    on = NeuralPredictor.load(REPLAN_BETA_MODEL)
    rng = np.random.default_rng(5)
    qd0 = rng.uniform(-1.0, 1.0, (N, 3))
    t_max = rng.uniform(0.3, 2.5, N)
    batch = on.predict(Q0, QC, qd0=qd0, t_max=t_max, beta=BETA)
    for i in range(N):
        c = on.predict(Q0[i], QC[i], qd0=qd0[i], t_max=float(t_max[i]), beta=float(BETA[i]))
        np.testing.assert_allclose(batch[i], c, rtol=1e-12, atol=1e-12)
        assert c[-1] <= t_max[i] + 1e-12
        if c[-1] < t_max[i]:  # tf clipped to t_max may leave the end acceleration above a_s
            assert _end_acc(c, Q0[i], qd0[i], QC[i]).max() <= A_S * (1 + 1e-9)


def test_old_checkpoints_and_stretch_off_predict_as_before(beta_net, tmp_path):
    plain = _with(beta_net, None)
    off = NeuralPredictor.load(BETA_MODEL, stretch=False)
    np.testing.assert_array_equal(
        plain.predict(Q0, QC, t_max=T_MAX, beta=BETA), off.predict(Q0, QC, t_max=T_MAX, beta=BETA)
    )
    # a checkpoint written without the key (as before) loads and predicts as the network itself
    path = plain.save(tmp_path / "old.safetensors")
    from safetensors import safe_open

    with safe_open(str(path), framework="numpy") as f:
        assert STRETCH_KEY not in json.loads(f.metadata()["hfm"])
    back = NeuralPredictor.load(path)
    assert back.calibration is None
    np.testing.assert_array_equal(
        back.predict(Q0[0], QC[0], t_max=2.5, beta=0.9), off.predict(Q0[0], QC[0], t_max=2.5, beta=0.9)
    )
    # the calibration survives a round trip
    again = NeuralPredictor.load(beta_net.save(tmp_path / "cal.safetensors"))
    assert again.calibration == beta_net.calibration
    np.testing.assert_array_equal(
        again.predict(Q0, QC, t_max=T_MAX, beta=BETA), beta_net.predict(Q0, QC, t_max=T_MAX, beta=BETA)
    )


def test_invalid_calibrations_are_refused(beta_net):
    for cal, match in (
        ({"beta": [0.0, 1.0], "k": [1.0, 0.9]}, "each >= 1"),
        ({"beta": [0.2, 1.0], "k": [1.0, 1.0]}, "increasing from 0 to 1"),
        ({"beta": [0.0, 1.0], "k": [1.0]}, "as many"),
        ({"beta": [0.0, 1.0], "k": [1.0, 1.0], "end": "other", "a_s": 5.6}, "end"),
        ({"beta": [0.0, 1.0], "k": [1.0, 1.0], "end": "project", "a_s": -1.0}, "a_s"),
        ({"beta": [0.0, 1.0], "k": [1.0, 1.0], "end": "project", "a_s": 5.6, "direction": [1.0, 1.0]}, "direction"),
    ):
        with pytest.raises(ValueError, match=match):
            _with(beta_net, cal)
    per_beta = NeuralPredictor.load(REPLAN_MODEL)
    with pytest.raises(ValueError, match="time-scaled quintic network with beta"):
        NeuralPredictor(
            per_beta.weights,
            per_beta.x_mean,
            per_beta.x_std,
            per_beta.y_mean,
            per_beta.y_std,
            per_beta.inputs,
            per_beta.activation,
            {**per_beta.meta, STRETCH_KEY: {"beta": [0.0, 1.0], "k": [1.0, 1.0]}},
        )


def test_fit_k_reaches_the_level():
    ks = np.array([1.0] * 5 + [1.01, 1.02, 1.03, 1.04, np.inf])
    assert fit_k(ks, 0.5) == 1.0
    assert fit_k(ks, 0.7) == 1.02
    assert fit_k(ks, 0.9) == 1.04
    assert fit_k(np.array([1.0, np.inf, np.inf, 1.1]), 0.8) == 1.1  # out of reach: the reachable ones' quantile
    assert fit_k(np.array([np.inf]), 0.8) == 1.0


def test_calibrate_writes_the_fit_and_keeps_the_weights(tmp_path):
    out = tmp_path / "cal.safetensors"
    cal = calibrate(CalibrateConfig(BETA_MODEL, out, n=6, seed=seeds.BETA_CALIBRATION_SEED, grid=(0.0, 1.0)))
    back = NeuralPredictor.load(out)
    assert back.calibration == json.loads(json.dumps(cal))
    assert (
        back.calibration["fit"]["n"] == 6
        and back.calibration["kinematic"]["qd_max"] == default_params().qd_max.tolist()
    )
    base = NeuralPredictor.load(BETA_MODEL, stretch=False)
    for (w, b), (w0, b0) in zip(back.weights, base.weights, strict=True):
        np.testing.assert_array_equal(w, w0)
        np.testing.assert_array_equal(b, b0)
    with pytest.raises(ValueError, match="level"):
        calibrate(CalibrateConfig(BETA_MODEL, out, n=2, level=0.0))


def test_settle_rows_and_their_loss_weight():
    from training.train_regressor import _loss_weights, settle_rows

    x = np.zeros((4, 11))
    x[:, 6:9] = [[0.001, 0, 0], [0.5, 0, 0], [0.001, 0, 0], [0.0, 0.04, 0]]
    x[:, 9] = [0.3, 0.3, 1.2, 0.25]
    assert settle_rows(x, "q0,qd0,qc,t_max,beta").tolist() == [True, False, False, True]
    assert not settle_rows(x[:, :6], "q0,qc").any()
    w = _loss_weights(x, "q0,qd0,qc,t_max,beta", np.arange(4), 3.0)
    np.testing.assert_allclose(w, np.array([3.0, 1.0, 1.0, 3.0]) / 2.0)
    np.testing.assert_array_equal(_loss_weights(x, "q0,qd0,qc,t_max,beta", np.arange(4), 1.0), np.ones(4))
    with pytest.raises(ValueError, match="settle_weight"):
        _loss_weights(x, "q0,qd0,qc,t_max,beta", np.arange(4), 0.0)


def test_calibrate_stretch_cli_refuses_bad_options(capsys):
    from training.cli import main

    assert main(["calibrate-stretch", "--model", str(BETA_MODEL), "--level", "1.5"]) == 2
    assert "--level must be in (0, 1]" in capsys.readouterr().err
    assert main(["calibrate-stretch", "--model", str(BETA_MODEL), "--n", "0"]) == 2
    assert "--n must be an integer" in capsys.readouterr().err


def test_the_settle_table_applies_to_settle_requests_only():
    net = NeuralPredictor.load(REPLAN_BETA_MODEL, stretch=False)
    cal = {
        "beta": [0.0, 1.0],
        "k": [1.2, 1.2],
        "end": None,
        "a_s": None,
        "settle": {"t_max": 0.3, "dq": 0.05, "k": [1.0, 1.0]},
    }
    on = _with(net, cal)
    qd0 = np.array([0.01, -0.02, 0.0])
    near = Q0[0] + np.array([0.002, -0.001, 0.0])
    for qc, t_max, k in ((near, 0.3, 1.0), (QC[0], 0.3, 1.2), (near, 2.0, 1.2)):
        c0 = net.predict(Q0[0], qc, qd0=qd0, t_max=t_max, beta=0.4)
        c1 = on.predict(Q0[0], qc, qd0=qd0, t_max=t_max, beta=0.4)
        assert c1[-1] == pytest.approx(min(c0[-1] * k, t_max), rel=1e-12)
    batch = on.predict(np.tile(Q0[0], (2, 1)), np.stack([near, QC[0]]), qd0=qd0, t_max=0.3, beta=0.4)
    for i, qc in enumerate((near, QC[0])):
        np.testing.assert_allclose(batch[i], on.predict(Q0[0], qc, qd0=qd0, t_max=0.3, beta=0.4), rtol=1e-12)
