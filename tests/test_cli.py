"""The ``hfm`` command line: info, sample, workspace."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from training.cli import main


def test_help_lists_subcommands(capsys):
    import argparse

    from training.cli import build_parser

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    commands = set(sub.choices)
    assert commands == {
        "info", "sample", "workspace", "solve", "build-db", "build-replan-db", "build-beta-db", "plan", "table5",
        "calibrate", "curves", "bench", "rollout", "train-regressor", "calibrate-stretch", "train-rl",
    }  # fmt: skip
    listed = {line.split()[0] for line in out.splitlines() if line.startswith("    ") and line.split()}
    assert commands <= listed  # each command has its own help line


def test_info_json_fields(capsys, params):
    assert main(["info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["joints"] == ["waist", "shoulder", "elbow"]
    assert info["dh"] == {"l1": 0.4, "l2": 0.3, "l3": 0.4}
    assert set(info["limits"]) == {"q_min", "q_max", "qd_max", "qdd_max", "tau_max"}
    assert info["limits"]["tau_max"] == [180.0] * 3
    assert info["v_max_ee"] == pytest.approx(1.866, abs=1e-3)
    assert info["masses"]["panel"] > 0
    corners = np.array(info["panel"])
    assert corners.shape == (4, 3)
    np.testing.assert_allclose(np.linalg.norm(corners[1] - corners[0]), 0.6)
    np.testing.assert_allclose(np.linalg.norm(corners[2] - corners[1]), 0.5)
    # the path is absolute and opens in MuJoCo (what `python -m mujoco.viewer --mjcf=` does)
    assert mujoco.MjModel.from_xml_path(info["mjcf"]).njnt == 3
    assert mujoco.MjModel.from_xml_path(info["scene"]).nsite == 2


def test_info_text(capsys, params):
    assert main(["info"]) == 0
    lines = {ln.split()[0]: ln.split()[1:] for ln in capsys.readouterr().out.splitlines() if ln.strip()}
    assert float(lines["v_max_ee"][0]) == pytest.approx(params.v_max_ee, abs=5e-5)
    for j, name in enumerate(("waist", "shoulder", "elbow")):
        lo, hi, speed, accel, torque = (float(v) for v in lines[name] if v != "..")
        np.testing.assert_allclose(
            [lo, hi, speed, accel, torque],
            [
                np.degrees(params.q_min[j]),
                np.degrees(params.q_max[j]),
                np.degrees(params.qd_max[j]),
                np.degrees(params.qdd_max[j]),
                params.tau_max[j],
            ],
            atol=0.05,
        )


def test_sample_json_is_seeded_and_valid(capsys, params):
    assert main(["sample", "--region", "SC", "--n", "5", "--seed", "4", "--json"]) == 0
    q = np.array(json.loads(capsys.readouterr().out))
    assert q.shape == (5, 3)
    assert np.all((q >= params.q_min) & (q <= params.q_max))
    assert main(["sample", "--region", "SC", "--n", "5", "--seed", "4", "--json"]) == 0
    np.testing.assert_array_equal(q, np.array(json.loads(capsys.readouterr().out)))


def test_sample_bad_n_is_a_clean_error(capsys):
    assert main(["sample", "--region", "SE", "--n", "0"]) == 2
    err = capsys.readouterr().err
    assert "n must be an integer in [1, inf); got 0" in err
    assert "Traceback" not in err


def test_workspace_writes_the_figure(tmp_path, capsys):
    out = tmp_path / "ws.png"
    assert main(["workspace", "--out", str(out), "--n", "5000"]) == 0
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_console_script_runs():
    res = subprocess.run(
        [sys.executable, "-m", "training", "info", "--json"], capture_output=True, text=True, check=True
    )
    assert json.loads(res.stdout)["dh"]["l2"] == 0.3


def test_each_bench_is_a_subcommand_with_its_own_options(capsys):
    import argparse

    from training.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    bench = sub.choices["bench"]
    benches = next(a for a in bench._actions if isinstance(a, argparse._SubParsersAction)).choices
    assert set(benches) == {
        "nlp",
        "paper",
        "compare",
        "time",
        "reach",
        "hand",
        "goal",
        "cockpit",
        "env",
        "soak",
        "beta",
    }
    for p in benches.values():
        p.add_config_options()  # added when the sub-command is parsed (the bench's module imported then)
    options = {name: {o for a in p._actions for o in a.option_strings} for name, p in benches.items()}
    assert "--inputs" in options["paper"] and "--inputs" not in options["nlp"]
    assert "--requests" in options["soak"] and not any("--requests" in options[b] for b in ("nlp", "paper", "env"))
    assert "--steps" in options["env"] and "--steps" not in options["compare"]
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--help"])
    assert exc.value.code == 0
    listed = {line.split()[0] for line in capsys.readouterr().out.splitlines() if line.startswith("    ")}
    assert set(benches) <= listed


def test_bench_report_writes_what_it_prints(tmp_path, capsys):
    out = tmp_path / "docs" / "env.md"
    assert main(["bench", "env", "--steps", "20", "--report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert out.read_text() == printed and "| random |" in printed
