"""``hfm bench beta --output`` and ``--peer``: the conservative output on and off, and other checkpoints, on the
same requests (the validation of the beta networks' constants, docs/results/beta_validation.md)."""

from __future__ import annotations

import numpy as np
import pytest

from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.optimal import default_planner
from planners.predictors.neural import BETA_MODEL, REPLAN_BETA_MODEL
from training.bench.beta_network import BETAS, networks
from training.seeds import BETA_VALIDATION_SEED


def _rows(printed: str, prefix: str) -> list[list[str]]:
    return [[c.strip() for c in ln.split("|")] for ln in printed.splitlines() if ln.startswith(prefix)]


def test_both_outputs_are_scored_on_the_same_requests(capsys):
    from training.cli import main

    argv = ["bench", "beta", "--inputs", "2", "--seed", str(BETA_VALIDATION_SEED), "--no-compare", "--output", "both"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    rows = _rows(printed, "| t_max in range |")
    labels = {"neural (neural_beta.safetensors)", "neural (neural_beta.safetensors, plain output)"}
    assert {r[2] for r in rows} == labels
    for label in labels:  # one row per beta each
        assert [r[3] for r in rows if r[2] == label] == [f"{b:g}" for b in BETAS]
    assert f"seed {BETA_VALIDATION_SEED}" in printed and "conservative output off" in printed
    assert "meta['stretch'], hfm calibrate-stretch" in printed  # the conservative rows' calibration is named


def test_plain_output_alone_and_a_peer(capsys):
    from training.cli import main

    argv = ["bench", "beta", "--inputs", "1", "--seed", str(BETA_VALIDATION_SEED), "--no-compare", "--output", "plain"]
    assert main([*argv, "--peer", str(REPLAN_BETA_MODEL)]) == 0
    rows = _rows(capsys.readouterr().out, "| t_max in range |")
    assert {r[2] for r in rows} == {
        "neural (neural_beta.safetensors, plain output)",
        "neural (neural_replan_beta.safetensors, plain output)",
    }
    assert len(rows) == 2 * len(BETAS)


def test_the_plain_output_is_the_network_without_its_conservative_output():
    planner = default_planner()
    nets, dom, note = networks((BETA_MODEL,), planner, BETAS, "both")
    on, off = nets["neural (neural_beta.safetensors)"], nets["neural (neural_beta.safetensors, plain output)"]
    assert on.calibration is not None and dom.beta is None and "plain output" in note
    q0, qc = sample_initial_configurations(8, 41), sample_objective_configurations(8, 42)
    # at beta 1 the conservative output guards the end acceleration and the joint peaks: it changes predictions
    changed = [
        not np.allclose(on.predict(q0[i], qc[i], t_max=2.5, beta=1.0), off.predict(q0[i], qc[i], t_max=2.5, beta=1.0))
        for i in range(8)
    ]
    assert any(changed)
    # the conservative output default leaves the published header's sentence as it was
    _, _, default_note = networks((BETA_MODEL,), planner, BETAS, "conservative")
    assert default_note.startswith("Predictions: the checkpoint's conservative output")


def test_bad_outputs_and_peers_are_refused(capsys):
    from training.cli import main

    planner = default_planner()
    with pytest.raises(ValueError, match=r"output must be one of \['conservative', 'plain', 'both'\]; got 'raw'"):
        networks((BETA_MODEL,), planner, BETAS, "raw")
    assert main(["bench", "beta", "--inputs", "1", "--peer", str(BETA_MODEL)]) == 2
    assert "each checkpoint may be scored once" in capsys.readouterr().err
    # a network trained at rest is no re-planning network (refused before any request is drawn)
    assert main(["bench", "beta", "--replan", "--episodes", "1", "--peer", str(BETA_MODEL)]) == 2
    assert "was trained at rest; --replan needs a re-planning network" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bench", "beta", "--output", "raw"])
