"""The neural regressor: training, checkpoints, numpy inference, and its place in the planners."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from planners import database as dbm
from training.data import grid
from planners.predictors.neural import DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.online import OnlinePlanner
from planners.problem import Problem
from training.requests import random_problems
from training.train_regressor import RegressorConfig, train


@pytest.fixture(scope="module")
def tiny_db(tmp_path_factory):
    out = tmp_path_factory.mktemp("db") / "tiny.npz"
    grid.build(out, 8, 5, seed=3, workers=1, progress=False)
    return out


def _train(path, seed=0, epochs=80):
    return train(RegressorConfig(path, epochs=epochs, seed=seed, hidden=(16,), patience=80, batch=16, progress=False))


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
    refined = 0
    for pb in random_problems(10, 7, moving=0.0, beta=0.5):  # the network's own beta
        res = online.plan(pb)
        if res.path == "none":  # no verified trajectory from this prediction: reported, never returned as safe
            assert not res.feasible
            continue
        assert res.feasible and res.path == "refine"
        assert planner.verify(pb, res.z).feasible
        refined += 1
    # 10 of 10 measured; the network's matrix products change in their last bits with the BLAS kernel
    # (.ci/numeric_variant_probe.py), so a marginal request may go either way: all but one refine
    assert refined >= 9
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
    from planners.predictors.min_jerk import MinJerkPredictor

    pb = Problem.make([-0.3, -0.2, -1.7], [0.3, 0.2, -1.2], t_max=1.5)
    c = MinJerkPredictor().predict(pb.q0, pb.qc, t_max=pb.t_max)
    traj = planner.family.trajectory(planner.family.from_params(c), pb.q0, pb.qd0, pb.qc)
    s = np.linspace(0, 1, 11)
    expect = pb.q0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, pb.qc - pb.q0)
    np.testing.assert_allclose(traj.evaluate(s * 1.5), expect, atol=1e-12)


def test_replanning_database_build_resume_and_load(tmp_path, monkeypatch, interrupt_build):
    from training.data import replan as replan_db

    monkeypatch.setattr(replan_db, "CHUNK", 4)
    out = tmp_path / "rp.npz"
    db = replan_db.build(replan_db.ReplanDBConfig(out, episodes=1, stride=8, workers=1, progress=False))
    assert len(db) >= 10 and np.abs(db.qd0).max() > 0 and (db.t_max < 2.1).all()
    assert db.valid.mean() > 0.5
    back = dbm.load_replan(out)
    np.testing.assert_array_equal(back.params, db.params)
    # interrupted after its first chunk (Ctrl-C), the build resumes from the finished chunks
    resume = interrupt_build(
        replan_db,
        lambda path: replan_db.build(replan_db.ReplanDBConfig(path, episodes=1, stride=8, workers=1, progress=False)),
        tmp_path / "rp2.npz",
    )
    resumed, calls = resume()
    assert 0 not in calls and not (tmp_path / "rp2.npz.parts").exists()
    for k in ("q0", "qd0", "params", "status"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(db, k))
    with pytest.raises(ValueError, match="a re-planning database has"):
        dbm.load_replan(DEFAULT_MODEL.parent / "db_20x5.npz")
    # a network trained on it takes qd0 and t_max
    pred, rec = train(RegressorConfig(out, epochs=30, hidden=(8,), patience=30, batch=8, progress=False))
    assert pred.inputs == "q0,qd0,qc,t_max" and rec["n_train"] + rec["n_val"] == int(db.valid.sum())


def test_train_rl_smoke(tmp_path, tiny_ppo):
    from training.rollout import RolloutConfig, rollout
    from training.agent_io import load_agent

    res = tiny_ppo("agent.zip", bc_episodes=1)
    assert (tmp_path / "agent.zip").exists() and res["bc_loss"] is not None and res["evaluations"]
    agent = load_agent(tmp_path / "agent.zip")
    assert agent.__class__.__name__ == "PPO"
    out = rollout(RolloutConfig("sb3", episodes=1, model=tmp_path / "agent.zip", quiet=True))
    assert 0.0 <= out["success"] <= 1.0 and {"v_ee", "torque", "joint_limit", "prohibited"} <= set(out["violations"])
    with pytest.raises(ValueError, match="needs --model"):
        rollout(RolloutConfig("sb3", episodes=1, quiet=True))


# ---------------------------------------------------------------------------------------------
# Hand-built networks against an independent forward pass; checkpoint format checks (issue 11)
# ---------------------------------------------------------------------------------------------
import itertools  # noqa: E402

from hfm_env.model import limits_hash  # noqa: E402
from planners.predictors.neural import CHECKPOINT_FORMAT, INPUTS, TF_MIN  # noqa: E402


def _net(inputs="q0,qc", activation="tanh", hidden=(5, 4), seed=0):
    rng = np.random.default_rng(seed)
    sizes = [INPUTS[inputs], *hidden, 7]
    weights = [(rng.normal(0, 0.5, (a, b)), rng.normal(0, 0.1, b)) for a, b in itertools.pairwise(sizes)]
    n = sizes[0]
    return NeuralPredictor(
        weights=weights,
        x_mean=rng.normal(0, 0.3, n),
        x_std=rng.uniform(0.5, 2.0, n),
        y_mean=np.r_[rng.normal(0, 0.3, 6), 1.0],
        y_std=np.r_[rng.uniform(0.5, 2.0, 6), 0.3],
        inputs=inputs,
        activation=activation,
        meta={"model": limits_hash(dbm.default_params()), "note": "hand-built"},
    )


def _forward(net, x, t_max=2.0):
    """The MLP written out: normalise, hidden layers, linear output, de-normalise, clip tf."""
    act = np.tanh if net.activation == "tanh" else (lambda v: v / (1.0 + np.exp(-v)))
    h = (np.atleast_2d(x) - net.x_mean) / net.x_std
    for k, (w, b) in enumerate(net.weights):
        h = h @ w + b
        if k < len(net.weights) - 1:
            h = act(h)
    y = h * net.y_std + net.y_mean
    y[:, 6] = np.clip(y[:, 6], TF_MIN, t_max)
    return y


@pytest.mark.parametrize("activation", ["tanh", "silu"])
def test_inference_equals_the_written_out_network(activation):
    net = _net(activation=activation, seed=3)
    rng = np.random.default_rng(4)
    q0, qc = rng.normal(0, 1, (6, 3)), rng.normal(0, 1, (6, 3))
    ref = _forward(net, np.hstack([q0, qc]))
    np.testing.assert_allclose(net.predict(q0, qc), ref, rtol=1e-12, atol=1e-12)
    for n in range(6):
        np.testing.assert_allclose(net.predict(q0[n], qc[n]), ref[n], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(net.predict(list(q0[n]), tuple(qc[n])), ref[n], rtol=1e-12, atol=1e-12)
    assert net.predict(q0[0], qc[0]).shape == (7,) and net.predict(q0[:1], qc[:1]).shape == (1, 7)


def test_replanning_features_and_time_clipping():
    net = _net(inputs="q0,qd0,qc,t_max", activation="silu", seed=5)
    rng = np.random.default_rng(6)
    q0, qd0, qc = rng.normal(0, 1, (5, 3)), rng.normal(0, 1, (5, 3)), rng.normal(0, 1, (5, 3))
    t_max = np.array([0.06, 0.3, 1.0, 1.5, 3.0])
    x = np.hstack([q0, qd0, qc, t_max[:, None]])
    np.testing.assert_array_equal(net.features(q0, qc, qd0, t_max), x)
    ref = np.vstack([_forward(net, x[n], t_max[n]) for n in range(5)])
    np.testing.assert_allclose(net.predict(q0, qc, qd0=qd0, t_max=t_max), ref, rtol=1e-12, atol=1e-12)
    for n in range(5):
        np.testing.assert_allclose(net.predict(q0[n], qc[n], qd0=qd0[n], t_max=t_max[n]), ref[n], rtol=1e-12)
    # defaults: qd0 = 0 and t_max = 2 s (as a feature and as the clip)
    x0 = np.hstack([q0, np.zeros((5, 3)), qc, np.full((5, 1), 2.0)])
    np.testing.assert_array_equal(net.features(q0, qc), x0)
    ref0 = _forward(net, x0, 2.0)
    np.testing.assert_allclose(net.predict(q0, qc), ref0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(net.predict(q0[2], qc[2]), ref0[2], rtol=1e-12, atol=1e-12)
    # one qd0 and one t_max for a whole batch
    xb = np.hstack([q0, np.tile(qd0[0], (5, 1)), qc, np.full((5, 1), 0.7)])
    np.testing.assert_array_equal(net.features(q0, qc, qd0[0], 0.7), xb)
    np.testing.assert_allclose(net.predict(q0, qc, qd0=qd0[0], t_max=0.7), _forward(net, xb, 0.7), rtol=1e-12)
    # the plain network ignores qd0 and t_max as features but clips tf to t_max
    plain = _net(seed=8)
    np.testing.assert_array_equal(plain.features(q0, qc, qd0, t_max), np.hstack([q0, qc]))
    got = plain.predict(q0, qc, qd0=qd0, t_max=t_max)
    np.testing.assert_allclose(got, _forward(plain, np.hstack([q0, qc]), t_max), rtol=1e-12, atol=1e-12)
    assert plain.predict(q0[0], qc[0], qd0=qd0[0], t_max=0.06)[6] == pytest.approx(
        min(max(_forward(plain, np.r_[q0[0], qc[0]])[0, 6], TF_MIN), 0.06), abs=1e-15
    )


def test_tf_is_clipped_to_its_bounds():
    net = _net(seed=1)
    lo = dataclasses_replace_y(net, tf_mean=-5.0)
    hi = dataclasses_replace_y(net, tf_mean=50.0)
    q0, qc = np.zeros(3), np.ones(3)
    assert lo.predict(q0, qc)[6] == TF_MIN and hi.predict(q0, qc)[6] == 2.0
    assert lo.predict(q0[None], qc[None])[0, 6] == TF_MIN and hi.predict(q0[None], qc[None])[0, 6] == 2.0
    assert hi.predict(q0, qc, t_max=1.25)[6] == 1.25 and hi.predict(q0[None], qc[None], t_max=1.25)[0, 6] == 1.25
    assert lo.predict(q0, qc, t_max=1.25)[6] == TF_MIN


def dataclasses_replace_y(net, tf_mean):
    y_mean = net.y_mean.copy()
    y_mean[6] = tf_mean
    return NeuralPredictor(net.weights, net.x_mean, net.x_std, y_mean, net.y_std, net.inputs, net.activation)


def test_bad_networks_and_inputs_are_refused():
    w = [(np.zeros((6, 7)), np.zeros(7))]
    with pytest.raises(
        ValueError, match=r"^inputs must be one of \['q0,qc', 'q0,qd0,qc,t_max', 'q0,qd0,qc,t_max,beta'\]; got 'q'$"
    ):
        NeuralPredictor(w, 0, 1, 0, 1, inputs="q")
    with pytest.raises(ValueError, match=r"^activation must be one of \['tanh', 'silu'\]; got 'relu'$"):
        NeuralPredictor(w, 0, 1, 0, 1, activation="relu")
    msg = r"^the network maps 6 features to 7 outputs; inputs 'q0,qd0,qc,t_max' need 10 features to 7 outputs$"
    with pytest.raises(ValueError, match=msg):
        NeuralPredictor(w, 0, 1, 0, 1, inputs="q0,qd0,qc,t_max")
    with pytest.raises(ValueError, match=r"^the network maps 6 features to 5 outputs; inputs 'q0,qc' need 6"):
        NeuralPredictor([(np.zeros((6, 5)), np.zeros(5))], 0, 1, 0, 1)
    net = _net()
    assert net.fitted is True and net.name == "neural"
    plain = NeuralPredictor(w, np.zeros(6), np.ones(6), np.zeros(7), np.ones(7))
    assert (plain.inputs, plain.activation, plain.meta) == ("q0,qc", "tanh", {})
    with pytest.raises(ValueError, match=r"^q0 and qc must have shape \(3,\); got \(2,\) and \(3,\)$"):
        net.predict([0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^q0 and qc must have the same shape; got \(2, 3\) and \(1, 3\)$"):
        net.predict(np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"^qc must be finite; got "):
        net.predict([0.0, 0.0, 0.0], [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"^q0 must be finite; got "):
        net.predict([np.inf, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^q0 must be numeric with shape \(3,\) or \(N, 3\); got \['a', 0, 0\]$"):
        net.predict(["a", 0, 0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^qc must be numeric with shape \(3,\) or \(N, 3\); got \['a', 0, 0\]$"):
        net.predict([0.0, 0.0, 0.0], ["a", 0, 0])
    with pytest.raises(ValueError, match=r"^qc must be numeric with shape \(3,\) or \(N, 3\); got 'abc'$"):
        net.predict(np.zeros((2, 3)), "abc")
    with pytest.raises(ValueError, match=r"^t_max must be in \(0, inf\) s; got 0\.0$"):
        net.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], t_max=0.0)
    with pytest.raises(ValueError, match=r"^q0 must"):
        net.predict([[0.0, 0.0], [0.0]], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^q0 must"):
        net.predict("abc", [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^t_max must be"):
        net.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], t_max=0.0)
    rp = _net(inputs="q0,qd0,qc,t_max")
    with pytest.raises(ValueError, match=r"^qd0 must have shape \(3,\); got \(2,\)$"):
        rp.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], qd0=[0.0, 0.0])
    with pytest.raises(ValueError, match=r"^qd0 must be finite; got "):
        rp.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], qd0=[0.0, np.inf, 0.0], t_max=1.0)
    with pytest.raises(ValueError, match=r"^qd0 must be numeric with shape \(3,\) or \(N, 3\); got \['a', 0, 0\]$"):
        rp.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], qd0=["a", 0, 0], t_max=1.0)
    net.predict([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], qd0=[0.0, 0.0])  # ignored by a q0,qc network


def test_checkpoint_header_permissions_and_round_trip(tmp_path, umask_022):
    from safetensors import safe_open

    net = _net(inputs="q0,qd0,qc,t_max", activation="silu", seed=9)
    path = net.save(tmp_path / "sub" / "dir" / "n.safetensors")
    assert path == tmp_path / "sub" / "dir" / "n.safetensors"
    assert (path.stat().st_mode & 0o777) == 0o644
    assert sorted(p.name for p in path.parent.iterdir()) == ["n.safetensors"]
    with safe_open(str(path), framework="numpy") as f:
        header = json.loads(f.metadata()["hfm"])
        names = sorted(f.keys())
        assert f.get_tensor("layer1.weight").dtype == np.float32
    assert names == ["layer0.bias", "layer0.weight", "layer1.bias", "layer1.weight", "layer2.bias", "layer2.weight"]
    assert header["format"] == CHECKPOINT_FORMAT == 1
    assert (header["inputs"], header["activation"], header["layers"], header["note"]) == (
        "q0,qd0,qc,t_max",
        "silu",
        3,
        "hand-built",
    )
    np.testing.assert_allclose(header["x_std"], net.x_std, rtol=1e-15)
    back = NeuralPredictor.load(path)
    assert (back.inputs, back.activation) == ("q0,qd0,qc,t_max", "silu")
    assert back.meta == {k: v for k, v in header.items() if k not in ("x_mean", "x_std", "y_mean", "y_std")}
    for (wa, ba), (wb, bb) in zip(net.weights, back.weights, strict=True):
        assert wb.dtype == np.float64
        np.testing.assert_array_equal(wb, wa.astype(np.float32))
        np.testing.assert_array_equal(bb, ba.astype(np.float32))
    for key in ("x_mean", "x_std", "y_mean", "y_std"):
        np.testing.assert_array_equal(getattr(back, key), getattr(net, key))
    rng = np.random.default_rng(2)
    q0, qd0, qc = rng.normal(0, 1, (3, 3))
    x = np.r_[q0, qd0, qc, 1.2]
    np.testing.assert_allclose(back.predict(q0, qc, qd0=qd0, t_max=1.2), _forward(back, x, 1.2)[0], rtol=1e-12)


def test_checkpoint_format_and_metadata_checks(tmp_path):
    from safetensors.numpy import save_file

    net = _net()
    good = net.save(tmp_path / "good.safetensors")
    assert NeuralPredictor.load(good).meta["note"] == "hand-built"
    from safetensors import safe_open

    with safe_open(str(good), framework="numpy") as f:
        header = json.loads(f.metadata()["hfm"])
        tensors = {k: f.get_tensor(k) for k in f.keys()}

    def write(name, meta):
        path = tmp_path / name
        save_file(tensors, str(path), metadata=None if meta is None else {"hfm": json.dumps(meta)})
        return path

    with pytest.raises(ValueError, match=r"v2\.safetensors' has format 2; want 1$"):
        NeuralPredictor.load(write("v2.safetensors", {**header, "format": 2}))
    with pytest.raises(ValueError, match=r"has format None; want 1$"):
        NeuralPredictor.load(write("v0.safetensors", {k: v for k, v in header.items() if k != "format"}))
    with pytest.raises(ValueError, match=r"bare\.safetensors' lacks the 'hfm' metadata$"):
        NeuralPredictor.load(write("bare.safetensors", None))
    other = dataclasses.replace(dbm.default_params(), tau_max=dbm.default_params().tau_max * 2)
    with pytest.raises(ValueError, match=r"good\.safetensors' was trained for model .*retrain it with hfm train-"):
        NeuralPredictor.load(good, params=other)
    ok = write("ok.safetensors", {**header, "model": limits_hash(other)})
    assert NeuralPredictor.load(ok, params=other).meta["model"] == limits_hash(other)
    (tmp_path / "d.safetensors").mkdir()
    with pytest.raises(ValueError, match=r"d\.safetensors' does not exist$"):
        NeuralPredictor.load(tmp_path / "d.safetensors")
    with pytest.raises(ValueError, match=r"junk\.safetensors' is not a readable safetensors file \("):
        (tmp_path / "junk.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}")
        NeuralPredictor.load(tmp_path / "junk.safetensors")


def test_shipped_checkpoints():
    assert DEFAULT_MODEL.name == "neural_100x25.safetensors" and DEFAULT_MODEL.is_file()
    assert REPLAN_MODEL.name == "neural_replan.safetensors" and REPLAN_MODEL.parent == DEFAULT_MODEL.parent
    assert NeuralPredictor.load(DEFAULT_MODEL).inputs == "q0,qc"
    assert NeuralPredictor.load(str(REPLAN_MODEL)).inputs == "q0,qd0,qc,t_max"


def test_float32_weights_are_computed_in_float64():
    """Weights handed over as float32 (as safetensors stores them) give the same network as float64 copies."""
    nn = NeuralPredictor.load(DEFAULT_MODEL)
    w32 = [(w.astype(np.float32), b.astype(np.float32)) for w, b in nn.weights]
    w64 = [(w.astype(np.float64), b.astype(np.float64)) for w, b in w32]
    kw = {"x_mean": nn.x_mean, "x_std": nn.x_std, "y_mean": nn.y_mean, "y_std": nn.y_std, "inputs": nn.inputs}
    a, b = NeuralPredictor(weights=w32, **kw), NeuralPredictor(weights=w64, **kw)
    assert all(w.dtype == np.float64 for w, _ in a._layers)
    q0 = np.array([[-0.3, -0.2, -1.7], [0.2, 0.1, -1.2]])
    qc = np.array([[0.3, 0.2, -1.0], [-0.4, 0.3, -0.8]])
    np.testing.assert_array_equal(a.predict(q0, qc), b.predict(q0, qc))
