"""One re-planning network for every beta: its database over beta, the shipped network, hfm bench beta --replan."""

from __future__ import annotations

import numpy as np
import pytest

from planners import database as dbm
from planners.domain import domain_of
from planners.predictors.neural import REPLAN_BETA_MODEL, NeuralPredictor
from training.data import replan as replan_db
from training.requests import replan_request_arrays
from training.train_regressor import RegressorConfig, dataset, train

Q0, QC, QD0 = np.array([0.2, 0.1, -1.5]), np.array([0.1, 0.3, -1.3]), np.array([0.8, -0.5, 0.4])


@pytest.fixture(scope="module")
def requests():
    """The requests of one short-strided episode, as the policy asked and with beta sampled in [0.2, 0.6]."""
    return (
        replan_request_arrays(1, seed=0, stride=8),
        replan_request_arrays(1, seed=0, stride=8, beta_range=(0.2, 0.6), beta_seed=3),
    )


def test_sampler_draws_beta_in_range_and_keeps_the_rest(requests):
    asked, sampled = requests
    n = len(asked["t_max"])
    assert n >= 10 and set(np.unique(asked["beta"])) <= {0.0, 0.5}  # the policy asks at the env's beta or 0
    assert sampled["beta"].shape == (n,) and (sampled["beta"] >= 0.2).all() and (sampled["beta"] <= 0.6).all()
    assert len(np.unique(sampled["beta"])) == n  # one draw per request
    np.testing.assert_array_equal(sampled["beta"], np.random.default_rng(3).uniform(0.2, 0.6, n))
    for k in ("q0", "qd0", "qc", "t_max", "keep_out"):  # the same episodes: only beta changes
        np.testing.assert_array_equal(sampled[k], asked[k], err_msg=k)
    with pytest.raises(ValueError, match=r"beta_range must be an interval .* within \[0, 1\]; got \(0\.5, 0\.2\)"):
        replan_request_arrays(1, stride=8, beta_range=(0.5, 0.2))
    with pytest.raises(ValueError, match="beta_range must be an interval"):
        replan_db.build(replan_db.ReplanDBConfig("unused.npz", episodes=1, beta_range=(0.0, 2.0)))


def test_build_over_beta_records_the_sampling_and_resumes(tmp_path, monkeypatch, interrupt_build):
    monkeypatch.setattr(replan_db, "CHUNK", 4)
    kw = {"episodes": 1, "stride": 8, "workers": 1, "progress": False, "beta_range": (0.0, 1.0)}
    out = tmp_path / "rb.npz"
    db = replan_db.build(replan_db.ReplanDBConfig(out, **kw))
    back = dbm.load_replan(out)
    meta = back.meta
    assert meta["kind"] == "beta" and meta["beta_range"] == [0.0, 1.0] and meta["t_max_range"] == [0.1, 3.0]
    assert meta["env_beta"] == 0.5 and "beta" not in meta and meta["beta_seed"] == 5100
    req = replan_request_arrays(1, seed=0, stride=8, beta_range=(0.0, 1.0))
    for k in ("q0", "qd0", "qc", "t_max", "beta", "keep_out"):
        np.testing.assert_array_equal(getattr(back, k), req[k], err_msg=k)
    assert (back.beta >= 0.0).all() and (back.beta <= 1.0).all() and np.ptp(back.beta) > 0.3
    assert np.abs(back.qd0).max() > 0 and back.valid.mean() > 0.5
    # interrupted after its first chunk, the build resumes from the finished chunks
    again = tmp_path / "rb2.npz"
    resume = interrupt_build(replan_db, lambda path: replan_db.build(replan_db.ReplanDBConfig(path, **kw)), again)
    with pytest.raises(ValueError, match="unfinished build with other settings"):  # another beta draw
        replan_db.build(replan_db.ReplanDBConfig(again, **{**kw, "beta_seed": 1}))
    resumed, calls = resume()
    assert 0 not in calls and calls and not (tmp_path / "rb2.npz.parts").exists()
    for k in ("q0", "qd0", "qc", "t_max", "beta", "params", "cost", "tf", "status"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(db, k), err_msg=k)
    # the trainer takes beta as an input of a re-planning network, with moving starts
    x, _, inputs = dataset(back)
    assert inputs == "q0,qd0,qc,t_max,beta" and x.shape == (int(back.valid.sum()), 11)
    np.testing.assert_array_equal(x[:, 10], back.beta[back.valid])
    pred, _ = train(RegressorConfig(out, epochs=5, hidden=(8,), patience=5, batch=4, progress=False))
    dom = domain_of(pred)
    assert dom.beta is None and dom.moving and dom.t_max_range == (0.1, 3.0) and dom.betas == (0.0, 1.0)


def test_build_replan_db_cli_refuses_a_bad_beta_range(tmp_path, capsys):
    from training.cli import main

    for bad in ("0.5", "a,b", "0,1,2"):
        assert main(["build-replan-db", "--out", str(tmp_path / "x.npz"), "--beta-range", bad]) == 2
        assert "--beta-range must be two numbers LOW,HIGH within [0, 1]" in capsys.readouterr().err


@pytest.fixture(scope="module")
def shipped():
    return NeuralPredictor.load(REPLAN_BETA_MODEL)


def test_shipped_network_loads_and_predicts_at_beta_0_and_1(shipped):
    assert REPLAN_BETA_MODEL.name == "neural_replan_beta.safetensors" and REPLAN_BETA_MODEL.stat().st_size < 400_000
    assert shipped.inputs == "q0,qd0,qc,t_max,beta" and shipped.uses_beta
    dom = domain_of(shipped)
    assert dom.beta is None and dom.betas == (0.0, 1.0) and dom.moving and dom.t_max_range == (0.1, 3.0)
    q0, qc = np.tile(Q0, (3, 1)), np.tile(QC, (3, 1))
    qd0, t_max = np.array([QD0, np.zeros(3), -QD0]), np.array([0.5, 1.0, 2.0])
    out = {}
    for b in (0.0, 1.0):
        one = shipped.predict(Q0, QC, qd0=QD0, t_max=1.0, beta=b)
        assert one.shape == (7,) and np.isfinite(one).all() and 0.1 <= one[-1] <= 1.0
        out[b] = shipped.predict(q0, qc, qd0=qd0, t_max=t_max, beta=b)
        assert out[b].shape == (3, 7) and np.isfinite(out[b]).all()
        assert (out[b][:, -1] >= 0.05).all() and (out[b][:, -1] <= t_max).all()
        np.testing.assert_allclose(out[b][0], shipped.predict(Q0, QC, qd0=QD0, t_max=0.5, beta=b))
    assert not np.allclose(out[0.0], out[1.0])
    assert out[1.0][2, -1] < out[0.0][2, -1]  # with a loose bound, beta 1 arrives sooner than beta 0
    with pytest.raises(ValueError, match="beta is an input of this network"):
        shipped.predict(Q0, QC, qd0=QD0, t_max=1.0)


def test_bench_beta_replan_prints_its_table(tmp_path, capsys):
    from training.cli import main

    report = tmp_path / "beta_replan.md"
    assert main(["bench", "beta", "--replan", "--episodes", "1", "--report", str(report)]) == 0
    printed = capsys.readouterr().out
    assert report.read_text() == printed
    assert "| requests | method | beta | eF mean raw |" in printed and "seeds 100000..100000" in printed
    assert "disjoint from the episodes that built the re-planning databases" in printed
    rows = [ln for ln in printed.splitlines() if ln.startswith("| re-planning | ")]
    assert [ln.split("|")[3].strip() for ln in rows] == ["0", "0.25", "0.5", "0.75", "1"]
    compare = [ln for ln in printed.splitlines() if ln.startswith("| re-planning, beta 0.5 |")]
    assert len(compare) == 2 and any("neural_replan.safetensors" in ln for ln in compare)
    assert any("neural_replan_beta.safetensors" in ln for ln in compare)
