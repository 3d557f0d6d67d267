"""The neural regressor: training, checkpoints, numpy inference, and its place in the planners."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planners import database as dbm
from planners.neural import DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.online import OnlinePlanner
from planners.problem import Problem
from training.bench_nlp import random_problems
from training.train_regressor import train


@pytest.fixture(scope="module")
def tiny_db(tmp_path_factory):
    out = tmp_path_factory.mktemp("db") / "tiny.npz"
    dbm.build(out, 8, 5, seed=3, workers=1, progress=False)
    return out


def _train(path, seed=0, epochs=80):
    return train(path, epochs=epochs, seed=seed, hidden=(16,), patience=80, batch=16, progress=False)


def test_training_reduces_validation_loss_and_is_deterministic(tiny_db):
    a, rec = _train(tiny_db)
    assert rec["best_val_loss"] < 0.5 * rec["val_loss"][0]
    b, _ = _train(tiny_db)
    c, _ = _train(tiny_db, seed=1)
    for (wa, ba), (wb, bb) in zip(a.weights, b.weights, strict=True):
        np.testing.assert_array_equal(wa, wb)
        np.testing.assert_array_equal(ba, bb)
    assert not np.array_equal(a.weights[0][0], c.weights[0][0])


def test_checkpoint_round_trip_and_refusals(tiny_db, tmp_path):
    pred, _ = _train(tiny_db)
    path = pred.save(tmp_path / "nn.safetensors")
    assert path.stat().st_size < 1_000_000
    back = NeuralPredictor.load(path)
    q0, qc = np.array([-0.3, -0.2, -1.7]), np.array([0.3, 0.2, -1.2])
    np.testing.assert_array_equal(back.predict(q0, qc), pred.predict(q0, qc))
    batch = np.tile(q0, (4, 1)), np.tile(qc, (4, 1))
    np.testing.assert_array_equal(back.predict(*batch), pred.predict(*batch))
    assert back.meta["database_sha256"] == pred.meta["database_sha256"]
    # a checkpoint of another robot model is refused, naming the mismatch
    from safetensors import safe_open
    from safetensors.numpy import save_file

    with safe_open(str(path), framework="numpy") as f:
        tensors = {k: f.get_tensor(k) for k in f.keys()}
        meta = json.loads(f.metadata()["hfm"])
    meta["model"] = "0" * 20
    save_file(tensors, str(tmp_path / "other.safetensors"), metadata={"hfm": json.dumps(meta)})
    with pytest.raises(ValueError, match=r"was trained for model .0+., not this one"):
        NeuralPredictor.load(tmp_path / "other.safetensors")
    with pytest.raises(ValueError, match="does not exist"):
        NeuralPredictor.load(tmp_path / "missing.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable safetensors"):
        NeuralPredictor.load(tmp_path / "junk.safetensors")


def test_numpy_inference_equals_the_torch_network():
    """Folding the normalisation into the weights changes nothing: compare with torch."""
    import torch

    pred = NeuralPredictor.load(REPLAN_MODEL)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20, 10)) * pred.x_std + pred.x_mean
    x[:, 9] = np.abs(x[:, 9]) + 0.1  # a positive time bound
    layers = []
    for k, (w, b) in enumerate(pred.weights):
        lin = torch.nn.Linear(*w.shape).double()
        lin.weight.data, lin.bias.data = torch.tensor(w.T), torch.tensor(b)
        layers += [lin] + ([torch.nn.Tanh()] if k < len(pred.weights) - 1 else [])
    net = torch.nn.Sequential(*layers)
    with torch.no_grad():
        y = net(torch.tensor((x - pred.x_mean) / pred.x_std)).numpy() * pred.y_std + pred.y_mean
    got = pred.predict(x[:, 0:3], x[:, 6:9], qd0=x[:, 3:6], t_max=x[:, 9])
    np.testing.assert_allclose(got[:, :6], y[:, :6], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(got[:, 6], np.clip(y[:, 6], 0.05, x[:, 9]), rtol=1e-10, atol=1e-10)
    one = pred.predict(x[0, 0:3], x[0, 6:9], qd0=x[0, 3:6], t_max=x[0, 9])
    np.testing.assert_allclose(one, got[0], rtol=1e-12)


def test_neural_predictor_in_the_online_planner(planner):
    online = OnlinePlanner(NeuralPredictor.load(DEFAULT_MODEL), refine="feasibility", planner=planner, fallback=False)
    for pb in random_problems(10, 7, moving=0.0):
        res = online.plan(pb)
        if res.path == "none":  # no verified trajectory from this prediction: reported, never returned as safe
            assert not res.feasible
            continue
        assert res.feasible and res.path == "refine"
        assert planner.verify(pb, res.z).feasible
    with pytest.raises(ValueError, match="inputs must be one of"):
        NeuralPredictor(weights=[(np.zeros((6, 7)), np.zeros(7))], x_mean=0, x_std=1, y_mean=0, y_std=1, inputs="q")


def test_replanning_network_uses_the_initial_speed():
    pred = NeuralPredictor.load(REPLAN_MODEL)
    q0, qc = np.array([0.2, 0.1, -1.5]), np.array([0.1, 0.3, -1.3])
    still = pred.predict(q0, qc, qd0=np.zeros(3), t_max=1.0)
    moving = pred.predict(q0, qc, qd0=np.array([0.8, -0.5, 0.4]), t_max=1.0)
    assert np.abs(still - moving).max() > 0.1
    assert 0.05 <= moving[6] <= 1.0


def test_min_jerk_baseline_is_the_closed_form(planner):
    from planners.baseline import MinJerkPredictor

    pb = Problem.make([-0.3, -0.2, -1.7], [0.3, 0.2, -1.2], t_max=1.5)
    c = MinJerkPredictor().predict(pb.q0, pb.qc, t_max=pb.t_max)
    traj = planner.family.trajectory(planner.family.from_params(c), pb.q0, pb.qd0, pb.qc)
    s = np.linspace(0, 1, 11)
    expect = pb.q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, pb.qc - pb.q0)
    np.testing.assert_allclose(traj.evaluate(s * 1.5), expect, atol=1e-12)


def test_replanning_database_build_resume_and_load(tmp_path, monkeypatch):
    from planners import replan_db

    monkeypatch.setattr(replan_db, "CHUNK", 4)
    out = tmp_path / "rp.npz"
    db = replan_db.build(out, episodes=1, stride=8, workers=1, progress=False)
    assert len(db) >= 10 and np.abs(db.qd0).max() > 0 and (db.t_max < 2.1).all()
    assert db.valid.mean() > 0.5
    back = replan_db.load(out)
    np.testing.assert_array_equal(back.params, db.params)
    # interrupted after its first chunk (Ctrl-C), the build resumes from the finished chunks
    solve, calls = replan_db._solve_chunk, []

    def interrupted(args):
        calls.append(args[0])
        if len(calls) > 1:
            raise KeyboardInterrupt
        return solve(args)

    monkeypatch.setattr(replan_db, "_solve_chunk", interrupted)
    with pytest.raises(KeyboardInterrupt):
        replan_db.build(tmp_path / "rp2.npz", episodes=1, stride=8, workers=1, progress=False)
    parts = tmp_path / "rp2.npz.parts"
    assert (parts / "c00000.npz").exists() and (parts / "requests.npz").exists()
    calls.clear()
    monkeypatch.setattr(replan_db, "_solve_chunk", lambda args: (calls.append(args[0]), solve(args))[1])
    resumed = replan_db.build(tmp_path / "rp2.npz", episodes=1, stride=8, workers=1, progress=False)
    assert 0 not in calls and not parts.exists()
    for k in ("q0", "qd0", "params", "status"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(db, k))
    with pytest.raises(ValueError, match="a re-planning database has"):
        replan_db.load(DEFAULT_MODEL.parent / "db_20x5.npz")
    # a network trained on it takes qd0 and t_max
    pred, rec = train(out, epochs=30, hidden=(8,), patience=30, batch=8, progress=False)
    assert pred.inputs == "q0,qd0,qc,t_max" and rec["n_train"] + rec["n_val"] == int(db.valid.sum())


def test_train_rl_smoke(tmp_path):
    from training.rollout import rollout
    from training.train_rl import load_agent, train_rl

    res = train_rl(
        "ppo",
        timesteps=256,
        out=tmp_path / "agent.zip",
        n_envs=1,
        eval_freq=128,
        eval_episodes=1,
        bc_episodes=1,
        progress=False,
    )
    assert (tmp_path / "agent.zip").exists() and res["bc_loss"] is not None and res["evaluations"]
    agent = load_agent(tmp_path / "agent.zip")
    assert agent.__class__.__name__ == "PPO"
    out = rollout("sb3", episodes=1, model=tmp_path / "agent.zip", quiet=True)
    assert 0.0 <= out["success"] <= 1.0 and len(out["violations"]) == 4
    with pytest.raises(ValueError, match="needs --model"):
        rollout("sb3", episodes=1, quiet=True)
