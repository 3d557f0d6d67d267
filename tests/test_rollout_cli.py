"""``hfm rollout`` and ``hfm bench env`` run and print their tables."""

from __future__ import annotations

import os

import pytest

from training.cli import main


def test_rollout_reference_and_random(capsys):
    assert main(["rollout", "--policy", "reference", "--episodes", "1", "--seed", "1", "--difficulty", "0"]) == 0
    out = capsys.readouterr().out
    for text in ("success rate", "v_ee violations", "planning latency", "env steps per second"):
        assert text in out
    assert main(["rollout", "--policy", "random", "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out


def test_rollout_video(tmp_path, capsys):
    if os.environ.get("MUJOCO_GL") not in ("egl", "osmesa"):
        pytest.skip("headless rendering needs MUJOCO_GL=egl or osmesa (set by .ci/run)")
    gif = tmp_path / "ep.gif"
    assert main(["rollout", "--policy", "random", "--episodes", "1", "--video", str(gif)]) == 0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_bench_env(capsys):
    assert main(["bench", "env", "--steps", "50"]) == 0
    out = capsys.readouterr().out
    assert "| random |" in out and "| reference |" in out


def test_learned_baseline_commands(tmp_path, capsys):
    """train-regressor, plan --method neural, rollout of the shipped SB3 agent and the naive policy."""
    import json

    from planners import database as dbm

    db = tmp_path / "tiny.npz"
    dbm.build(db, 6, 4, seed=2, workers=1, progress=False)
    ckpt = tmp_path / "nn.safetensors"
    assert main(["train-regressor", "--db", str(db), "--out", str(ckpt), "--epochs", "20", "--hidden", "8"]) == 0
    assert "inputs q0,qc" in capsys.readouterr().out and ckpt.exists()
    args = ["plan", "--method", "neural", "--model", str(ckpt), "--q0", "-0.3,-0.2,-1.7", "--qc", "0.3,0.2,-1.2"]
    assert main([*args, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["feasible"] and res["method"].startswith("neural")
    from training.bench_compare import SB3_MODEL

    assert main(["rollout", "--policy", "sb3", "--model", str(SB3_MODEL), "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out
    assert main(["rollout", "--policy", "min-jerk", "--episodes", "1"]) == 0
    assert "success rate" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["train-regressor", "--db", str(db)])  # --out is required
