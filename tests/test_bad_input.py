"""Bad input gives a clear error and loses nothing (issue 21, section 6).

* batch mode answers every input line with exactly one strict-JSON line, whatever the line
  holds, and refuses unusable input (a missing file, a directory) with exit 2;
* ``hfm build-db`` locks its output, refuses results it cannot check against its settings,
  writes every file atomically, and its workers die with it;
* corrupted checkpoints and databases give a ValueError naming the file and the defect
  (the command line: exit 2, no traceback);
* alpha and ``--starts`` are validated against a stated range.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners import database as dbm
from planners import problem as pdefs
from training.cli import main, planning
from training.data import grid

GOOD = '{"q0": [-0.3, -0.2, -1.7], "qc": [1.3, 0.5, -0.9]}'


def strict_loads(text: str):
    """``json.loads`` that raises on NaN, Infinity and -Infinity (not JSON)."""
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"not JSON: {c}")))


def _answers(capsys) -> list[dict]:
    out = capsys.readouterr().out
    assert out.endswith("\n") or out == ""
    return [strict_loads(line) for line in out.split("\n")[:-1]]


# ------------------------------------------------------------------ batch mode
def test_a_deep_line_and_blank_lines_each_get_one_answer_and_the_batch_goes_on(tmp_path, capsys, planner):
    lines = [
        '{"q0": ' + "[" * 500 + "]" * 500 + ', "qc": [1.3, 0.5, -0.9]}',  # numpy's depth limit, then the echo's
        '{"q0": [-0.3, -0.2, -1.7], "qc": [1.3, 0.5, -0.9], "x": ' + "[" * 900 + "]" * 900 + "}",
        "[" * 100_000,  # deeper than the JSON parser goes
        "",
        "   \t",
        GOOD + "\r",  # a CRLF file
        '{"q0": [' + ", ".join(["0.5"] * 100_000) + '], "qc": [1.3, 0.5, -0.9]}',  # a huge value
        GOOD,
    ]
    f = tmp_path / "req.jsonl"
    f.write_text("\n".join(lines))  # no newline after the last line: it is a line all the same
    assert main(["solve", "--batch", str(f), "--starts", "1"]) == 0
    out = _answers(capsys)
    assert len(out) == len(lines)
    for n in (1, 2, 3, 4, 5, 7):
        res = out[n - 1]
        assert res["feasible"] is False and res["status"].startswith(f"invalid: line {n}: "), res
        assert len(res["status"]) <= planning.REASON_CHARS + len("invalid: ")
    assert "empty line" in out[3]["status"] and "empty line" in out[4]["status"]
    assert "nested too deeply" in out[2]["status"]
    assert out[0]["qc"] == [1.3, 0.5, -0.9] and out[0]["q0"] is None  # echoed where small and flat
    assert out[5]["feasible"] is True and out[7]["feasible"] is True
    assert out[5]["q0"] == out[7]["q0"] == [-0.3, -0.2, -1.7]


def test_batch_from_standard_input(monkeypatch, capsys, planner):
    data = (GOOD + "\n\nnot json\n").encode()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))
    assert main(["solve", "--batch", "-", "--starts", "1"]) == 0
    out = _answers(capsys)
    assert [r["feasible"] for r in out] == [True, False, False]
    assert out[1]["status"].startswith("invalid: line 2: empty line")
    assert out[2]["status"].startswith("invalid: line 3: not JSON")
    assert not sys.stdin.closed  # standard input is left open


@pytest.mark.parametrize("command", ["solve", "plan"])
@pytest.mark.parametrize(("make", "match"), [(None, "does not exist"), ("dir", "is a directory")])
def test_unusable_batch_input_exits_2_with_a_message(tmp_path, capsys, command, make, match):
    target = tmp_path / "in.jsonl"
    if make == "dir":
        target.mkdir()
    assert main([command, "--batch", str(target)]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and match in cap.err and str(target) in cap.err and "Traceback" not in cap.err


class _Stub:
    """A planner result that answers any valid request (the batch framing is under test, not the planner)."""

    def __init__(self, pb):
        self.pb = pb

    def to_json(self):
        return {**self.pb.as_dict(), "feasible": True, "status": "optimal"}


def _json_text(depth: int = 3):
    leaves = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(),
        st.sampled_from([2**53 + 1, 10**400, -(10**400)]),
        st.floats(allow_nan=True),
        st.text(max_size=8),
    )
    values = st.recursive(
        leaves,
        lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=4), kids, max_size=4),
        max_leaves=20,
    )
    keys = st.sampled_from(["q0", "qc", "qd0", "beta", "alpha", "t_max", "x"])
    fields = st.one_of(leaves, st.lists(leaves, max_size=4), st.lists(st.floats(-2, 2), min_size=3, max_size=3), values)
    req = st.dictionaries(keys, fields, max_size=6)
    return st.one_of(req, values).map(lambda v: json.dumps(v, allow_nan=True))


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(st.one_of(st.text(alphabet=st.characters(blacklist_characters="\n")), _json_text()), max_size=8))
def test_any_text_gets_exactly_one_strict_json_answer_per_line(tmp_path, capsys, lines):
    f = tmp_path / "any.jsonl"
    f.write_bytes("".join(line + "\n" for line in lines).encode("utf-8", errors="surrogatepass"))
    capsys.readouterr()
    assert planning._batch(str(f), _Stub) == 0
    out = _answers(capsys)
    assert len(out) == len(lines)
    for n, res in enumerate(out, 1):
        assert isinstance(res["feasible"], bool)
        # the stub never fails: an "error:" answer would be a defect of the batch code itself
        assert res["feasible"] or res["status"].startswith(f"invalid: line {n}: "), res


def test_a_planner_failure_is_answered_and_the_batch_goes_on(tmp_path, capsys):
    def run(pb):
        if pb.qc[0] > 1.0:
            raise RuntimeError("solver crashed")
        return _Stub(pb)

    f = tmp_path / "r.jsonl"
    f.write_text(GOOD + "\n" + GOOD.replace("1.3", "0.3") + "\n")
    assert planning._batch(str(f), run) == 0
    out = _answers(capsys)
    assert out[0]["status"] == "error: line 1: RuntimeError: solver crashed" and out[1]["feasible"] is True


# ------------------------------------------------------------------ build-db: lock, settings, atomic, workers
def test_a_second_build_of_the_same_output_is_refused(tmp_path, capsys):
    out = tmp_path / "db.npz"
    with grid.output_lock(out) as lock:
        assert lock.read_text().strip() == str(os.getpid())
        with pytest.raises(ValueError, match=rf"another build is writing .*db\.npz.*pid {os.getpid()}"):
            grid.build(out, 1, 1, workers=1, progress=False)
        argv = ["build-db", "--out", str(out), "--n0", "1", "--nc", "1", "--workers", "1"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "another build is writing" in err and "Traceback" not in err
        assert not out.exists() and not (tmp_path / "db.npz.parts").exists()
    assert not lock.exists()  # released and removed
    with grid.output_lock(out):  # and free again
        pass


def test_results_without_settings_are_refused_not_adopted(tmp_path):
    out = tmp_path / "m.npz"
    parts = tmp_path / "m.npz.parts"
    parts.mkdir()
    dbm.atomic_savez(parts / "row00000.npz", params=np.zeros((1, 7)))
    with pytest.raises(ValueError, match=r"holds 1 result file\(s\) .*row00000\.npz.* but no settings file"):
        grid.build(out, 1, 1, workers=1, progress=False)
    assert sorted(p.name for p in parts.iterdir()) == ["row00000.npz"] and not out.exists()
    (parts / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"settings file .*meta\.json.* is unreadable"):
        grid.build(out, 1, 1, workers=1, progress=False)


def test_settings_are_written_first_and_a_killed_writes_leftovers_removed(tmp_path):
    out = tmp_path / "o.npz"
    parts = tmp_path / "o.npz.parts"
    parts.mkdir()
    (parts / "row00003.npzab12.tmp").write_bytes(b"half a row")  # what kill -9 during a write leaves
    meta = dbm.make_meta(4, 2, 7)
    with grid.output_lock(out):
        assert grid.open_parts(out, meta) == parts
        assert sorted(p.name for p in parts.iterdir()) == ["meta.json"]
        assert json.loads((parts / "meta.json").read_text()) == meta
        other = dbm.make_meta(4, 2, 8)
        with pytest.raises(ValueError, match=r"other settings \(seed: 7 vs 8\)"):
            grid.open_parts(out, other)


def test_an_interrupted_write_leaves_the_old_file(tmp_path):
    path = tmp_path / "meta.json"
    dbm.atomic_write_text(path, "old")

    def fail(fh):
        fh.write(b"new, but only half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dbm.atomic_write(path, fail)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["meta.json"]


def _state(pid: int) -> str:
    """The process state letter of ``pid`` ("" when it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return ""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["prctl", "poll"])
def test_workers_die_when_the_build_is_killed(tmp_path, how):
    ready = tmp_path / "ready"
    script = textwrap.dedent(
        f"""
        import multiprocessing as mp, pathlib, time
        from training.data import grid

        def child():
            if {how == "poll"!r}:
                grid.PR_SET_PDEATHSIG = -1  # an invalid prctl option: only the polling thread remains
            grid.die_with_parent()
            pathlib.Path({str(ready)!r}).write_text("ok")
            time.sleep(120)

        if __name__ == "__main__":
            p = mp.get_context("fork").Process(target=child)
            p.start()
            print(p.pid, flush=True)
            time.sleep(120)
        """
    )
    build = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(build.stdout.readline())
        t0 = time.monotonic()
        while not ready.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.05)
        assert ready.exists() and _state(worker) not in ("", "Z")
        build.kill()  # SIGKILL: no cleanup runs in the build
        build.wait()
        t0 = time.monotonic()
        while _state(worker) not in ("", "Z") and time.monotonic() - t0 < 10 * grid.PARENT_POLL_S + 5:
            time.sleep(0.05)
        assert _state(worker) in ("", "Z"), f"worker {worker} outlived the build"
    finally:
        build.kill()
        if _state(worker) not in ("", "Z"):
            os.kill(worker, 9)


# ------------------------------------------------------------------ corrupted checkpoints
def _network(tmp_path):
    from planners.predictors.neural import NeuralPredictor

    rng = np.random.default_rng(0)
    w = [(rng.normal(size=(6, 5)), rng.normal(size=5)), (rng.normal(size=(5, 7)), rng.normal(size=7))]
    nn = NeuralPredictor(w, np.zeros(6), np.ones(6), np.zeros(7), np.ones(7), meta={"model": _model_hash()})
    path = nn.save(tmp_path / "good.safetensors")
    return path


def _model_hash():
    from hfm_env.model import default_params, limits_hash

    return limits_hash(default_params())


def _rewrite(src, dst, meta=None, tensors=None, raw=None):
    """Copy the checkpoint ``src`` to ``dst`` with its metadata or tensors changed."""
    from safetensors import safe_open
    from safetensors.numpy import save_file

    with safe_open(str(src), framework="numpy") as f:
        header = json.loads(f.metadata()["hfm"])
        arrays = {k: f.get_tensor(k) for k in f.keys()}
    if meta is not None:
        header = meta(header)
    if tensors is not None:
        arrays = tensors(arrays)
    save_file(arrays, str(dst), metadata={"hfm": raw if raw is not None else json.dumps(header)})
    return dst


def _nan(a):
    a = dict(a)
    w = a["layer1.weight"].copy()
    w[2, 3] = np.nan
    a["layer1.weight"] = w
    return a


CHECKPOINT_DEFECTS = {
    "layers larger than the tensors": ({"meta": lambda h: {**h, "layers": 3}}, r"says 3 layers but the file lacks"),
    "layers missing": ({"meta": lambda h: {k: v for k, v in h.items() if k != "layers"}}, r"lacks \['layers'\]"),
    "layers not a number": ({"meta": lambda h: {**h, "layers": "2"}}, r"'layers' must be an integer"),
    "extra tensors": ({"meta": lambda h: {**h, "layers": 1}}, r"the file lacks|outside its 1 layers|maps 6 features"),
    "metadata a JSON list": ({"raw": "[1, 2]"}, r"metadata must be a JSON object; got a JSON list"),
    "metadata not JSON": ({"raw": "{oops"}, r"metadata is not JSON"),
    "layer shapes do not chain": (
        {"tensors": lambda a: {**a, "layer1.weight": np.zeros((4, 7), np.float32)}},
        r"layer 1 takes 4 inputs but layer 0 gives 5 outputs",
    ),
    "x_mean of another size": ({"meta": lambda h: {**h, "x_mean": [0.0] * 5}}, r"x_mean must hold 6 numbers"),
    "x_mean not numbers": ({"meta": lambda h: {**h, "x_mean": {"a": 1}}}, r"x_mean must be a list of numbers"),
    "NaN weights": ({"tensors": _nan}, r"layer 1 holds non-finite weights"),
    "x_std = 0": ({"meta": lambda h: {**h, "x_std": [1.0, 0.0, 1.0, 1.0, 1.0, 1.0]}}, r"x_std must be finite and > 0"),
    "stretch a list": ({"meta": lambda h: {**h, "stretch": [1]}}, r"meta\['stretch'\] must be a JSON object or null"),
}


@pytest.mark.parametrize("defect", list(CHECKPOINT_DEFECTS))
def test_a_corrupted_checkpoint_is_refused_naming_the_file(tmp_path, defect):
    from planners.predictors.neural import NeuralPredictor

    good = _network(tmp_path)
    assert NeuralPredictor.load(good).predict([0.0, 0.0, -1.0], [0.0, 0.0, -0.5]).shape == (7,)
    change, match = CHECKPOINT_DEFECTS[defect]
    bad = _rewrite(good, tmp_path / "bad.safetensors", **change)
    with pytest.raises(ValueError, match=match) as err:
        NeuralPredictor.load(bad)
    assert str(bad) in str(err.value)


@pytest.mark.parametrize("defect", ["layers larger than the tensors", "metadata a JSON list", "x_std = 0"])
def test_plan_with_a_corrupted_checkpoint_exits_2(tmp_path, capsys, defect):
    change, _ = CHECKPOINT_DEFECTS[defect]
    bad = _rewrite(_network(tmp_path), tmp_path / "bad.safetensors", **change)
    argv = ["plan", "--method", "neural", "--model", str(bad), "--q0", "0,0,-1", "--qc", "0,0,-0.5"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "Traceback" not in err


def test_a_file_that_is_not_safetensors_is_refused(tmp_path):
    from planners.predictors.neural import NeuralPredictor

    bad = tmp_path / "x.safetensors"
    bad.write_bytes(b"\x00" * 40)
    with pytest.raises(ValueError, match=r"is not a readable safetensors file") as err:
        NeuralPredictor.load(bad)
    assert str(bad) in str(err.value)


# ------------------------------------------------------------------ corrupted databases
def _grid_arrays(n0=2, nc=3):
    z = np.zeros((n0, nc))
    return {
        "q0": np.tile([-0.3, -0.2, -1.7], (n0, 1)),
        "qc": np.tile([1.3, 0.5, -0.9], (nc, 1)),
        "params": np.ones((n0, nc, 7)),
        "cost": z + 1,
        "tf": z + 1.5,
        "power": z + 3,
        "status": np.zeros((n0, nc), dtype=np.int8),
        "solve_ms": np.ones((n0, nc), dtype=np.float32),
    }


def _save_grid(path, meta=None, **over):
    arrays = {**_grid_arrays(), **over}
    meta = json.dumps(dbm.make_meta(2, 3, 0)) if meta is None else meta
    np.savez(path, meta=np.array(meta), **arrays)
    return path


def _nan_row():
    p = np.ones((2, 3, 7))
    p[1] = np.nan  # a whole row of NaN optima, marked optimal
    return p


GRID_DEFECTS = {
    "q0 of shape (N, 2)": ({"q0": np.zeros((2, 2))}, r"q0 has shape \(2, 2\), expected \(N, 3\)"),
    "qc not finite": ({"qc": np.full((3, 3), np.nan)}, r"qc holds non-finite"),
    "empty": (
        {"q0": np.zeros((0, 3)), "params": np.zeros((0, 3, 7)), "cost": np.zeros((0, 3))},
        r"q0 is empty",
    ),
    "all-NaN rows marked optimal": ({"params": _nan_row()}, r"3 entries marked optimal have non-finite params"),
    "no verified optimum": (
        {"status": np.ones((2, 3), np.int8), "params": np.full((2, 3, 7), np.nan)},
        r"holds no verified optimum",
    ),
    "status out of range": ({"status": np.full((2, 3), 7, np.int8)}, r"status must hold only 0"),
    "metadata a JSON list": ({"meta": "[1, 2]"}, r"metadata must be a JSON object; got a JSON list"),
    "metadata not JSON": ({"meta": "{oops"}, r"metadata is not JSON"),
}


@pytest.mark.parametrize("defect", list(GRID_DEFECTS))
def test_a_corrupted_database_is_refused_naming_the_file(tmp_path, defect):
    assert dbm.load(_save_grid(tmp_path / "good.npz")).shape == (2, 3)
    over, match = GRID_DEFECTS[defect]
    bad = _save_grid(tmp_path / "bad.npz", **over)
    for load in (dbm.load, dbm.load_any):
        with pytest.raises(ValueError, match=match) as err:
            load(bad)
        assert str(bad) in str(err.value)


@pytest.mark.parametrize("defect", ["q0 of shape (N, 2)", "empty", "all-NaN rows marked optimal"])
def test_plan_with_a_corrupted_database_exits_2(tmp_path, capsys, defect):
    over, _ = GRID_DEFECTS[defect]
    bad = _save_grid(tmp_path / "bad.npz", **over)
    assert main(["plan", "--db", str(bad), "--q0", "-0.3,-0.2,-1.7", "--qc", "1.3,0.5,-0.9"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "Traceback" not in err


def test_a_predictor_refuses_a_database_it_cannot_use():
    from planners.predictors.regression import CMkNN

    good = {**_grid_arrays(), "meta": dbm.make_meta(2, 3, 0)}
    assert CMkNN(k=1).fit(dbm.Database(**good)).predict([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9]).shape == (7,)
    for over, match in [
        ({"params": _nan_row()}, r"^database: 3 entries marked optimal have non-finite params"),
        ({"q0": np.zeros((0, 3))}, r"^database: q0 is empty"),
        ({"qc": np.zeros((3, 2))}, r"^database: qc has shape \(3, 2\)"),
    ]:
        with pytest.raises(ValueError, match=match):
            CMkNN(k=1).fit(dbm.Database(**{**good, **over}))


def test_a_corrupted_replanning_database_is_refused_naming_the_file(tmp_path):
    n = 3
    meta = {"format": dbm.REPLAN_FORMAT, "model": _model_hash(), "alpha": 10.0}
    arrays = {
        "q0": np.zeros((n, 3)),
        "qd0": np.zeros((n, 3)),
        "qc": np.ones((n, 3)),
        "t_max": np.ones(n),
        "beta": np.full(n, 0.5),
        "keep_out": np.zeros(n, bool),
        "params": np.ones((n, 7)),
        "cost": np.ones(n),
        "tf": np.ones(n),
        "status": np.zeros(n, np.int8),
        "solve_ms": np.ones(n, np.float32),
    }
    good = tmp_path / "good.npz"
    np.savez(good, meta=np.array(json.dumps(meta)), **arrays)
    assert len(dbm.load_replan(good)) == n
    for over, match in [
        ({"q0": np.zeros((n, 2))}, r"q0 has shape \(3, 2\)"),
        ({"t_max": np.ones(n + 1)}, r"t_max has shape \(4,\), expected \(3,\)"),
        ({"params": np.full((n, 7), np.nan)}, r"3 entries marked optimal have non-finite params"),
        ({"meta": np.array("[]")}, r"metadata must be a JSON object"),
    ]:
        bad = tmp_path / "bad.npz"
        np.savez(bad, **{"meta": np.array(json.dumps(meta)), **arrays, **over})
        with pytest.raises(ValueError, match=match) as err:
            dbm.load_any(bad)
        assert str(bad) in str(err.value)


# ------------------------------------------------------------------ alpha and --starts
@pytest.mark.parametrize("alpha", [1e6, 1e4, 2e3, 1e-6, 0.0, -1.0])
def test_alpha_outside_its_range_is_refused(alpha):
    lo, hi = pdefs.ALPHA_RANGE
    with pytest.raises(ValueError, match=rf"^alpha must be in \[{lo:g}, {hi:g}\] 1/s .*; got {alpha!r}$"):
        pdefs.Problem.make([-0.3, -0.2, -1.7], [1.3, 0.5, -0.9], alpha=alpha)


def test_the_ends_of_the_alpha_range_still_give_the_optimum(planner):
    """At beta = 1 the cost is alpha tf: the optimum does not depend on alpha, at either end of the range."""
    q0, qc = [-0.3, -0.2, -1.7], [1.3, 0.5, -0.9]
    ref = planner.solve(pdefs.Problem.make(q0, qc, beta=1.0))
    assert ref.feasible
    for alpha in pdefs.ALPHA_RANGE:
        res = planner.solve(pdefs.Problem.make(q0, qc, beta=1.0, alpha=alpha))
        assert res.feasible and abs(res.tf - ref.tf) < 1e-5, (alpha, res.tf, ref.tf)
    assert planner.solve(pdefs.Problem.make(q0, qc, beta=0.9, alpha=pdefs.ALPHA_RANGE[1])).feasible


def test_alpha_in_a_batch_line_is_refused_with_its_range(tmp_path, capsys):
    f = tmp_path / "a.jsonl"
    f.write_text(GOOD[:-1] + ', "alpha": 1e6}\n')
    assert planning._batch(str(f), _Stub) == 0
    (res,) = _answers(capsys)
    assert res["status"].startswith("invalid: line 1: alpha must be in [0.001, 1000] 1/s") and res["alpha"] == 1e6


@pytest.mark.parametrize("starts", ["0", "-3", "1001", "1000000"])
def test_starts_outside_its_range_exits_2_before_solving(capsys, starts):
    t0 = time.perf_counter()
    assert main(["solve", "--q0", "-0.3,-0.2,-1.7", "--qc", "1.3,0.5,-0.9", "--starts", starts]) == 2
    err = capsys.readouterr().err
    assert f"--starts must be an integer in [1, 1000]; got {int(starts)}" in err
    assert time.perf_counter() - t0 < 30


def test_check_starts():
    assert pdefs.check_starts(1) == 1 and pdefs.check_starts(np.int64(1000)) == 1000
    for bad in (0, 1001, True, 2.0, "4"):
        with pytest.raises(ValueError, match=r"^starts must be an integer in \[1, 1000\]"):
            pdefs.check_starts(bad)
