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
