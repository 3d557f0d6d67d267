"""``hfm bench soak``: the seeded request generator, a tiny soak run and the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hfm_env.kinematics import tip_velocity
from training.bench import soak as bs
from training.bench.soak import planner_soak
from training.bench.soak.history import same_params
from training.bench.soak.long_run import fresh_indices
from training.requests import soak_requests


@pytest.fixture(scope="module")
def requests():
    return soak_requests(800, seed=3)


def test_requests_are_seeded_and_sliceable(requests):
    again = soak_requests(10, seed=3, start=400)
    for a, b in zip(requests[400:410], again, strict=True):
        assert np.array_equal(a.q0, b.q0) and np.array_equal(a.qc, b.qc) and np.array_equal(a.qd0, b.qd0)
        assert (a.beta, a.t_max) == (b.beta, b.t_max)
    other = soak_requests(10, seed=4, start=400)
    assert not any(np.array_equal(a.q0, b.q0) for a, b in zip(again, other, strict=True))
    with pytest.raises(ValueError, match="seed"):
        soak_requests(1, seed=-1)


def test_requests_follow_the_repro_distribution(requests, params):
    q0 = np.array([pb.q0 for pb in requests])
    qc = np.array([pb.qc for pb in requests])
    qd0 = np.array([pb.qd0 for pb in requests])
    beta = np.array([pb.beta for pb in requests])
    t_max = np.array([pb.t_max for pb in requests])
    assert q0.shape == qc.shape == qd0.shape == (800, 3)
    for q in (q0, qc):
        assert np.all(q >= params.q_min) and np.all(q <= params.q_max)
    assert np.all((beta >= 0) & (beta <= 1)) and np.all((t_max >= 0.3) & (t_max <= 3.0))
    on_limit = ((q0 == params.q_min) | (q0 == params.q_max)).sum(axis=1)
    assert on_limit.max() == 1 and 0.2 < np.mean(on_limit == 1) < 0.3
    assert np.all(qc != params.q_min) and np.all(qc != params.q_max)
    moving = np.any(qd0 != 0, axis=1)
    assert 0.44 < moving.mean() < 0.56
    assert np.all(np.abs(qd0) <= 0.9 * params.qd_max)
    assert np.abs(qd0).max() > 0.8 * params.qd_max.min()  # the range is used, not only its middle
    tip = np.linalg.norm(tip_velocity(q0, qd0, params), axis=-1)
    assert np.all(tip <= 0.9 * params.v_max_ee)


def test_fresh_indices_spread_over_the_run():
    assert fresh_indices(10, 1) == [9]
    assert fresh_indices(10, 2) == [0, 9]
    assert fresh_indices(10, 3) == [0, 4, 9] or fresh_indices(10, 3) == [0, 5, 9]
    assert fresh_indices(3, 7) == [0, 1, 2]
    assert fresh_indices(4, 0) == []


def test_same_params():
    assert same_params(None, None) == (True, 0.0)
    assert not same_params(None, [1.0])[0]
    assert same_params([1.0, 2.0], [1.0, 2.0 + 1e-12])[0]
    assert not same_params([1.0, 2.0], [1.0, 2.0 + 1e-6])[0]


def test_tiny_soak_is_well_formed_and_history_independent(tmp_path, capsys):
    out = tmp_path / "soak.json"
    res = bs.bench_soak(bs.SoakConfig(requests=40, block=20, seed=1, fresh_blocks=1, out=out, progress=False))
    r = res["planner"]
    assert r["qpsol"] == "daqp" and r["requests_done"] == 40 and not res["interrupted"]
    assert [b["requests"] for b in r["blocks"]] == [20, 20]
    for b in r["blocks"]:
        assert 0 <= b["feasible"] <= 20 and b["median_ms"] > 0 and b["p99_ms"] >= b["median_ms"]
        assert b["rss_mib"] > 0 and sum(b["statuses"].values()) == 20
    assert r["feasible"] == sum(b["feasible"] for b in r["blocks"]) > 0
    assert np.isfinite(r["memory_growth_mib"])
    (f,) = r["fresh"]
    assert f["block"] == 1 and f["compared"] == 20
    assert f["fresh_feasible"] == f["long_feasible"]
    assert r["history_failures"] == 0 and r["failures"] == []
    data = json.loads(out.read_text())  # strict JSON
    assert data["planner"]["blocks"][1]["feasible"] == r["blocks"][1]["feasible"]
    text = capsys.readouterr().out
    assert "40 of 40 requests" in text and "QP solver daqp" in text and "cores" in text
    assert "history independence: 0 failures in 20 compared requests" in text


def test_soak_json_is_strict():
    from hfm_env.strict_json import dumps

    x = {"a": float("nan"), "b": [np.float64(np.inf), np.int64(2)], "c": np.array([1.0, np.nan]), "d": np.bool_(True)}
    assert dumps(x) == '{"a": null, "b": [null, 2], "c": [1.0, null], "d": true}'


def test_cli_parses_and_dispatches(monkeypatch):
    from training import cli

    args = cli.build_parser().parse_args(["bench", "soak", "--requests", "20", "--block", "10", "--fresh-blocks", "1"])
    assert (args.what, args.requests, args.block, args.fresh_blocks) == ("soak", 20, 10, 1)
    assert (args.target, args.qpsol, args.out) == ("planner", "daqp", None)
    seen = {}

    def fake(config):
        seen["config"] = config
        return {"interrupted": seen.get("interrupt", False)}

    monkeypatch.setattr(bs, "bench_soak", fake)
    assert cli.main(["bench", "soak", "--requests", "20", "--block", "10", "--fresh-blocks", "1"]) == 0
    assert seen["config"] == bs.SoakConfig(requests=20, block=10, seed=0, fresh_blocks=1, qpsol="daqp", episodes=2000)
    seen["interrupt"] = True  # Ctrl-C: exit status 130
    assert cli.main(["bench", "soak", "--target", "policy", "--episodes", "7", "--qpsol", "qpoases"]) == 130
    c = seen["config"]
    assert (c.target, c.episodes, c.qpsol, c.block) == ("policy", 7, "qpoases", None)
    with pytest.raises(ValueError, match="--fresh-blocks must be an integer in \\[0, inf\\); got -1"):
        bs.SoakConfig(fresh_blocks=-1)
    with pytest.raises(ValueError, match="--target must be one of"):
        bs.SoakConfig(target="nope")
    compare = cli.build_parser().parse_args(["bench", "compare"])
    assert compare.episodes == 20  # each bench has its own options and defaults
    with pytest.raises(SystemExit):  # a soak option is not an option of compare
        cli.build_parser().parse_args(["bench", "compare", "--requests", "5"])


def test_ctrl_c_stops_between_requests(monkeypatch, capsys):
    import os
    import signal

    timed, calls = planner_soak.timed, []

    def interrupt_on_25th(solve, pb):
        calls.append(1)
        if len(calls) == 25:  # Ctrl-C in the middle of the 25th solve: it finishes, then the run stops
            os.kill(os.getpid(), signal.SIGINT)
        return timed(solve, pb)

    monkeypatch.setattr(planner_soak, "timed", interrupt_on_25th)
    before = signal.getsignal(signal.SIGINT)
    res = bs.bench_soak(bs.SoakConfig(requests=40, block=20, fresh_blocks=1, progress=False))
    r = res["planner"]
    assert res["interrupted"] and r["interrupted"] and r["requests_done"] == 25
    assert [b["requests"] for b in r["blocks"]] == [20, 5] and r["fresh"] == []
    assert signal.getsignal(signal.SIGINT) is before  # the handler is restored
    assert "interrupted (Ctrl-C)" in capsys.readouterr().out
