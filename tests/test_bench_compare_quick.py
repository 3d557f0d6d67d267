"""``hfm bench compare --quick``, the README's main job: the preset, its sample and its headers.

The command line's defaults are the function's (the full comparison); ``--quick`` fills in
:data:`training.bench.compare_presets.QUICK` for the options not given; a small run says in
its headers how many requests the peers ran on and where the full comparison is.
"""

from __future__ import annotations

import argparse
import dataclasses
import os

import numpy as np
import pytest

from training import cli
from training.bench import compare, peer_rows
from training.bench.compare_presets import FULL_COMMAND, FULL_REPORT, QUICK, quick_flags
from training.cli.bench import compare_config

#: the config's fields that are options, and their defaults (the full comparison)
FULL = {f.name: f.default for f in dataclasses.fields(compare.CompareConfig) if "help" in f.metadata}


def _compare_parser() -> argparse.ArgumentParser:
    def sub(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
        (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        return action.choices[name]

    return sub(sub(cli.build_parser(), "bench"), "compare")


def _parse(*argv: str) -> argparse.Namespace:
    return cli.build_parser().parse_args(["bench", "compare", *argv])


def _options(*argv: str) -> dict:
    config = compare_config(_parse(*argv))
    return {name: getattr(config, name) for name in FULL}


def test_every_option_defaults_to_the_configs_default():
    parser = _compare_parser()
    parser.add_config_options()  # else added when the sub-command is first parsed
    actions = {a.dest: a for a in parser._actions}
    assert set(FULL) <= set(actions) and set(QUICK) <= set(FULL)
    help_text = " ".join(parser.format_help().split())
    for name, default in FULL.items():
        assert actions[name].default == default, name
        if "%(default)s" in actions[name].help:  # what --help says is the default it uses
            assert f"(default {default}" in help_text, name
    assert compare_config(_parse()) == compare.CompareConfig()


def test_quick_fills_in_the_preset_where_no_option_is_given():
    assert _options("--quick") == {**FULL, **QUICK}
    # an option given beside --quick wins, even one given at its default value
    got = _options("--quick", "--episodes", "7", "--inputs", str(FULL["inputs"]), "--out", "x")
    assert got == {**FULL, **QUICK, "episodes": 7, "inputs": FULL["inputs"], "out": "x"}
    assert _options("--no-spline-compile")["compile_spline"] is False
    # the help names the preset's options, and each of them is an option of the command
    assert quick_flags() in " ".join(_compare_parser().format_help().replace("-\n", "-").split()).replace("- ", "-")
    for flag in quick_flags().split():
        if flag.startswith("--"):
            _parse(flag, *(["1"] if flag != "--no-spline-compile" else []))


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--peer-inputs", "0"], "--peer-inputs"),
        (["--quick", "--episodes", "0"], "--episodes"),
        (["--inputs", "-3"], "--inputs"),
        (["--replan-episodes", "0"], "--replan-episodes"),
    ],
)
def test_a_bad_size_is_refused_with_exit_2(argv, option, capsys):
    assert cli.main(["bench", "compare", *argv]) == 2
    err = capsys.readouterr().err
    assert option in err and "[1, inf)" in err


def test_the_peers_sample_is_evenly_spaced_and_keeps_the_ends():
    for n in range(1, 40):
        assert compare.peer_sample(n, None).tolist() == list(range(n))
        for k in range(1, n + 3):
            idx = compare.peer_sample(n, k)
            assert len(idx) == min(k, n)
            assert idx[0] == 0 and np.all(np.diff(idx) >= 1) and idx[-1] <= n - 1
            if 2 <= k:
                assert idx[-1] == n - 1
            if 2 <= k <= n:  # evenly spaced: the gaps differ by at most one
                gaps = np.diff(idx)
                assert gaps.max() - gaps.min() <= 1
    with pytest.raises(ValueError, match="peer_inputs"):
        compare.peer_sample(5, 0)


def test_no_new_compile_loads_a_cached_library_and_compiles_none(tmp_path, monkeypatch, planner):
    from planners.optimal import OptimalPlanner

    monkeypatch.setenv("HFM_NO_COMPILE", "kept")
    with compare._no_new_compile():
        assert OptimalPlanner(planner.params, planner.config).nlp.compiled  # the quintic is cached: it loads
    assert os.environ["HFM_NO_COMPILE"] == "kept"  # restored
    monkeypatch.delenv("HFM_NO_COMPILE")
    monkeypatch.setenv("HFM_CACHE_DIR", str(tmp_path / "empty"))
    quintic_vm = OptimalPlanner(planner.params, planner.config, compile=False)
    spline = compare.spline_planner(quintic_vm, compile_spline=False)
    assert spline.config.family == "spline" and not spline.nlp.compiled
    assert not (tmp_path / "empty").exists() or not any((tmp_path / "empty").iterdir())  # nothing compiled
    assert "HFM_NO_COMPILE" not in os.environ


def test_the_run_note_marks_every_run_but_the_full_one():
    sizes = ("inputs", "episodes", "replan_episodes", "toppra_inputs", "peer_inputs", "seed", "env_seed", "replan_seed")
    full = compare.CompareConfig()
    assert compare._run_note(full) == "" == compare._run_note(dataclasses.replace(full, out="x", compile_spline=False))
    for k in sizes:
        note = compare._run_note(dataclasses.replace(full, **{k: 3}))
        assert FULL_COMMAND in note and FULL_REPORT in note


def test_a_small_run_shows_every_method_and_states_its_sample(tmp_path, capsys):
    config = compare.CompareConfig(
        inputs=4, episodes=1, replan_episodes=1, peer_inputs=2, toppra_inputs=1, compile_spline=False, out=tmp_path
    )
    res = compare.bench_compare(config)
    text = (tmp_path / "compare.md").read_text()
    printed = capsys.readouterr().out.strip().splitlines()
    assert FULL_COMMAND in printed[-1] and FULL_REPORT in printed[-1]  # it ends saying where the full one is
    assert text.startswith(f"Not the full comparison (that is `{FULL_COMMAND}`")
    n_replan = res["counts"]["re-planning"][0]
    assert res["peer_counts"] == {"paper": (2, 4), "re-planning": (2, n_replan)}
    assert f"A small sample: 2 of the 4 paper requests and 2 of the {n_replan} re-planning requests" in text
    # every method in the tables
    main = {r["method"] for r in res["rows"]}
    for name in ("global NLP", "CM-k-NN", "CM-LWR", "neural (100x25)", "neural (re-planning)", "min-jerk"):
        assert any(m.startswith(name) for m in main), name
    assert {k.split("|")[0].split(" (")[0] for k in res["env"]} >= {"CM-k-NN", "global NLP", "min-jerk", "neural"}
    for set_name in ("paper", "re-planning"):
        peers = {r["method"]: r for r in res["peers"] if r["set"] == set_name}
        assert {peer_rows.QUINTIC, peer_rows.SPLINE, peer_rows.RUCKIG, peer_rows.RUCKIG_SCALED} <= set(peers)
        assert peers[peer_rows.QUINTIC]["n"] == 2
        # the sample's Fa belongs to the sample's requests: the quintic's own F against it is exactly 0
        assert peers[peer_rows.QUINTIC]["rel_f"] == [0.0] * len(peers[peer_rows.QUINTIC]["rel_f"]) != []
        spline = peers[peer_rows.SPLINE]
        line = next(ln for ln in text.splitlines() if ln.startswith(f"| {set_name} | {peer_rows.SPLINE} |"))
        assert line.endswith("(VM) |") == spline["vm"]
    assert {r["method"] for r in res["peers"] if r["set"] == "paper"} == set(peer_rows.METHODS)
    assert set(res["seconds"]) >= {"peers", "env rollouts"} and all(v >= 0 for v in res["seconds"].values())
