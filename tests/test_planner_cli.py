"""``hfm solve``, ``hfm table5``, ``hfm curves``, ``hfm bench nlp`` and the planner's ``hfm info`` fields."""

from __future__ import annotations

import json

import numpy as np
import pytest

from training.cli import main

Q0, QC = "-0.3,-0.2,-1.7", "1.3,0.5,-0.9"
KEYS = {
    "q0",
    "qd0",
    "qc",
    "beta",
    "alpha",
    "t_max",
    "tf",
    "power",
    "cost",
    "params",
    "coeffs",
    "feasible",
    "violations",
    "status",
    "timing_ms",
    "method",
}


def _json(capsys):
    out = capsys.readouterr().out
    try:
        return json.loads(out)
    except json.JSONDecodeError as exc:
        raise AssertionError(f"stdout is not one JSON object: {out!r}") from exc


def test_solve_json(capsys, planner):
    assert main(["solve", "--q0", Q0, "--qc", QC, "--beta", "0.6", "--json"]) == 0
    out = _json(capsys)
    assert KEYS <= set(out)
    assert out["feasible"] is True and out["status"] == "optimal"
    assert set(out["violations"]) == {"q", "qd", "qdd", "tau", "v_ee", "qdd_end", "tf"}
    assert all(v <= 0 for v in out["violations"].values())
    assert len(out["params"]) == 7 and np.array(out["coeffs"]).shape == (3, 6)
    assert out["params"][-1] == pytest.approx(out["tf"])
    assert out["timing_ms"]["total"] > 0
    c = np.array(out["coeffs"])
    np.testing.assert_allclose(c[:, 0], [-0.3, -0.2, -1.7])  # c0 = q0, ascending powers
    np.testing.assert_allclose(c @ out["tf"] ** np.arange(6), [1.3, 0.5, -0.9], atol=1e-9)


def test_solve_single_start_and_initial_speed(capsys, planner):
    assert main(["solve", "--q0", Q0, "--qc", QC, "--qd0", "0.2,-0.1,0", "--starts", "1", "--json"]) == 0
    out = _json(capsys)
    assert out["method"] == "single start" and out["qd0"] == [0.2, -0.1, 0.0]


def test_solve_text(capsys, planner):
    from planners.problem import Problem

    assert main(["solve", "--q0", Q0, "--qc", QC]) == 0
    rows = {ln.split()[0]: ln.split()[1:] for ln in capsys.readouterr().out.splitlines() if ln.strip()}
    ref = planner.solve(Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9]))
    assert rows["status"] == ["optimal"]
    assert rows["tf"] == [f"{ref.tf:.4f}", "s"] and rows["P"] == [f"{ref.power:.4f}"]
    np.testing.assert_allclose([float(c.rstrip(",")) for c in rows["C"]], ref.params, rtol=1e-5)


def test_solve_infeasible_exits_non_zero(capsys, planner):
    rc = main(["solve", "--q0", "-1.5,0,-1", "--qc", "1.5,0,-1", "--t-max", "0.3", "--json"])
    assert rc == 1
    out = _json(capsys)
    assert out["feasible"] is False and out["status"].startswith("infeasible")


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--qc", "1.3,0.5,0.9"], "qc = [1.3, 0.5, 0.9] rad is outside the allowed range"),
        (["--beta", "2"], "beta must be in [0, 1]; got 2.0"),
        (["--t-max", "0"], "t_max must be in (0, inf) s; got 0.0"),
    ],
)
def test_solve_invalid(capsys, planner, argv, match):
    base = {"--q0": Q0, "--qc": QC}
    for k, v in zip(argv[::2], argv[1::2], strict=True):
        base[k] = v
    args = [x for kv in base.items() for x in kv]
    assert main(["solve", *args]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
    assert main(["solve", *args, "--json"]) == 2
    out = _json(capsys)
    assert out["feasible"] is False and match in out["status"]


def test_solve_batch(tmp_path, capsys, planner):
    lines = [
        json.dumps({"q0": [-0.3, -0.2, -1.7], "qc": [1.3, 0.5, -0.9]}),
        "not json",
        json.dumps({"q0": [-0.3, -0.2, -1.7], "qc": [1.3, 0.5, 0.9]}),
        json.dumps({"q0": [-0.3, -0.2, -1.7], "qc": [0.8, 0.3, -1.0], "qd0": [0.1, 0, 0], "beta": 1.0, "t_max": 1.8}),
        json.dumps({"q0": [-0.3, -0.2, -1.7]}),
    ]
    f = tmp_path / "req.jsonl"
    f.write_text("\n".join(lines) + "\n")
    assert main(["solve", "--batch", str(f)]) == 0
    out = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(out) == 5
    assert out[0]["feasible"] and out[3]["feasible"]
    assert out[3]["beta"] == 1.0 and out[3]["t_max"] == 1.8
    assert out[1]["status"].startswith("invalid: line 2")
    assert "qc = [1.3, 0.5, 0.9] rad is outside" in out[2]["status"]
    assert "needs 'qc'" in out[4]["status"]


def test_info_has_planner_fields(capsys):
    assert main(["info", "--json"]) == 0
    info = _json(capsys)
    assert {"a_s", "Ts", "t_max", "alpha", "beta"} <= set(info)
    assert info["alpha"] == 10.0 and info["t_max"] == 2.0


def test_table5_prints(capsys, planner):
    from training.experiments.table5 import FITTED, fig10_case, table5

    assert main(["table5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Table 5:") and "In-sample: a_s, the armature and the mass scale were fitted" in out
    rows = {float(ln.split("|")[0]): ln for ln in out.splitlines() if ln[:5].strip().replace(".", "").isdigit()}
    for r in table5(planner):
        cells = rows[r.beta].split("|")
        tf_cell, p_cell = cells[1].split(), cells[2].split()
        assert tf_cell[1] == f"{r.result.tf:.4f}" and p_cell[1] == f"{r.result.power:.3f}"
        want = ["fit" if f else "held" for f in FITTED[r.beta]]
        assert [tf_cell[2], p_cell[3]] == want
    fig = fig10_case(planner)
    assert f"tf {fig['tf']:.4f} s, P {fig['P']:.3f}" in out and fig["qd"] < 1 and fig["tau"] < 1
    assert "Requesting t_max = 1.33 s (the paper's beta = 1 time) under all limits: feasible" in out


def test_curves_writes_png(tmp_path, capsys, planner):
    out = tmp_path / "c.png"
    assert main(["curves", "--q0", "-0.53,-0.13,-1.71", "--qc", "-0.23,-0.40,-1.12", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_bench_nlp_runs_small(capsys, planner):
    from training.requests import random_problems

    assert main(["bench", "nlp", "--n", "3", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    solved = sum(planner.solve(pb).feasible for pb in random_problems(3, 5))
    head = (
        "problems: 3 drawn (seed 5; q0 from SE, qc from SC, beta ~ U[0, 1], t_max 2 s, alpha 10; each starts in "
        "motion with probability 0.5, qd0 ~ U[-0.5, 0.5] x the speed limit, scaled down if the tip would pass Vs), "
        f"every one in every row; the global solve finds a verified optimum for {solved}"
    )
    assert head in " ".join(out.split())
    rows = {ln[:34].strip(): ln[34:].split() for ln in out.splitlines() if len(ln) > 40}
    assert rows["multi-start x4 (global)"][5:7] == [f"{100 * solved / 3:.1f}", "%"]
    for name in ("cold single start", "warm refine (full objective)", "feasibility-only refine (Eq. 27)"):
        assert float(rows[name][0]) > 0  # median time (ms)
    assert "SLSQP + finite differences" in rows and "speed-up: ratio of medians" in out


def test_bench_nlp_counts_an_unsolved_problem(capsys, planner):
    """Seed 35 draws one problem without a verified trajectory: it stays in every row as a failure."""
    assert main(["bench", "nlp", "--n", "2", "--seed", "35", "--no-slsqp"]) == 0
    out = capsys.readouterr().out
    assert "the global solve finds a verified optimum for 1 (1 without)" in out
    rows = {ln[:34].strip(): ln[34:].split() for ln in out.splitlines() if len(ln) > 40}
    assert rows["multi-start x4 (global)"][5:7] == ["50.0", "%"]
    assert "share of the 1 problems with a global optimum" in out
