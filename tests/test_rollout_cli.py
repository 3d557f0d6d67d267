"""``hfm rollout`` and ``hfm bench env`` run and print their tables."""

from __future__ import annotations

import os

import pytest

from training.cli import main


def _table(out: str) -> dict[str, str]:
    return {c[1].strip(): c[2].strip() for c in (ln.split("|") for ln in out.splitlines()) if len(c) == 4}


def test_rollout_reference_and_random(capsys):
    from training.rollout import RolloutConfig, rollout

    assert main(["rollout", "--policy", "reference", "--episodes", "1", "--seed", "1", "--difficulty", "0"]) == 0
    t = _table(capsys.readouterr().out)
    ref = rollout(RolloutConfig("reference", episodes=1, seed=1, difficulty=0, quiet=True))  # the same episode again
    assert t["success rate"] == f"{100 * ref['success']:.1f} %" == "100.0 %"
    assert t["steps in violation of any kind per episode (each step once)"] == "0.00"
    assert t["v_ee violations per episode (simulation steps)"] == "0.00"
    assert t["mean cost F of the executed motion"] == f"{ref['cost']:.3f}"
    assert float(t["env steps per second (env.step only)"]) > 0
    assert main(["rollout", "--policy", "random", "--episodes", "1"]) == 0
    t = _table(capsys.readouterr().out)
    rnd = rollout(RolloutConfig("random", episodes=1, quiet=True))  # the CLI's default seed is the function's
    assert t["success rate"] == f"{100 * rnd['success']:.1f} %"
    assert t["steps in violation of any kind per episode (each step once)"] == f"{rnd['unsafe_steps']:.2f}"
    # a step that breaks two limits counts once: the union is at most the per-kind sum, at least its max
    assert max(rnd["violations"].values()) <= rnd["unsafe_steps"] <= sum(rnd["violations"].values())


def test_rollout_video(tmp_path, capsys):
    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("headless rendering needs MUJOCO_GL=egl or osmesa (set by .ci/run)")
    gif = tmp_path / "ep.gif"
    assert main(["rollout", "--policy", "random", "--episodes", "1", "--video", str(gif)]) == 0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_bench_env(capsys):
    args = ["bench", "env", "--steps", "50", "--num-envs", "4", "--blocks", "2"]
    assert main([*args, "--policy-sizes", "2", "--policy-workers", "0", "--policy-periods", "2"]) == 0
    out = capsys.readouterr().out
    t = _table(out)
    assert float(t["random"]) > 0 and float(t["reference"]) > 0
    assert "| 2 | none (this process) |" in out and "native vector env" in out


def test_learned_baseline_commands(tmp_path, capsys):
    """train-regressor, plan --method neural, rollout of the shipped SB3 agent and the naive policy."""
    import json

    from training.data import grid

    db = tmp_path / "tiny.npz"
    grid.build(db, 6, 4, seed=2, workers=1, progress=False)
    ckpt = tmp_path / "nn.safetensors"
    assert main(["train-regressor", "--db", str(db), "--out", str(ckpt), "--epochs", "20", "--hidden", "8"]) == 0
    assert "inputs q0,qc" in capsys.readouterr().out and ckpt.exists()
    args = ["plan", "--method", "neural", "--model", str(ckpt), "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.2"]
    assert main([*args, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["feasible"] and res["method"].startswith("neural")
    from training.bench.compare import SB3_MODEL

    assert main(["rollout", "--policy", "sb3", "--model", str(SB3_MODEL), "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out
    assert main(["rollout", "--policy", "min-jerk", "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["train-regressor", "--db", str(db)])  # --out is required


def test_rollout_json_is_strict_json(capsys):
    import json

    from training.rollout import RolloutConfig, rollout

    def refuse(token):
        raise ValueError(f"not strict JSON: {token}")

    assert main(["rollout", "--policy", "random", "--episodes", "2", "--seed", "5", "--json"]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out, parse_constant=refuse)  # NaN / Infinity are refused
    ref = rollout(RolloutConfig("random", episodes=2, seed=5, quiet=True))  # the same episodes again
    assert doc["success_rate"] == ref["success"] and 0.0 <= doc["success_rate"] <= 1.0
    kinds = {"v_ee", "torque", "joint_limit", "prohibited", "joint_speed", "joint_acceleration"}
    assert set(doc["violations"]) == kinds
    assert doc["violations"] == ref["violations"] and doc["unsafe_steps"] == ref["unsafe_steps"]
    assert doc["mean_cost"] == pytest.approx(ref["cost"], rel=1e-12)
    assert set(doc["latency_ms"]) == {"median", "p99"} and doc["steps_per_s"] > 0
    assert doc["episodes"] == 2 and doc["seeds"] == [5, 6] and doc["policy"] == "random"
    assert doc["difficulty"] == 1 and doc["trajectory"] == "quintic" and doc["end"] == "target"
    assert doc["paths"] is None  # the random policy has no planning paths
    main(["rollout", "--policy", "reference", "--episodes", "1", "--seed", "1", "--difficulty", "0", "--json"])
    doc = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert doc["success_rate"] == 1.0 and sum(doc["paths"].values()) > 0
    assert doc["latency_ms"]["median"] > 0
