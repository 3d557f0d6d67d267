"""Database generation: resumable, deterministic, validated on load."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from planners import database as dbm
from planners.online import DEFAULT_DB

CONTENT = ("q0", "qc", "params", "cost", "tf", "power", "status")  # solve_ms is a wall time


def _same_content(a, b):
    for key in CONTENT:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.meta == b.meta


def test_build_and_load(tmp_path, planner):
    out = tmp_path / "db.npz"
    db = dbm.build(out, 4, 3, seed=3, workers=1, progress=False)
    assert db.shape == (4, 3)
    assert db.valid.all()
    back = dbm.load(out)
    _same_content(db, back)
    assert back.solve_ms.shape == (4, 3) and np.all(back.solve_ms > 0)
    # entries are the planner's global optima
    res = planner.solve(dbm.Problem.make(back.q0[1], back.qc[2]))
    np.testing.assert_allclose(back.params[1, 2], res.params, rtol=1e-5, atol=1e-6)  # same optimum
    assert not (tmp_path / "db.npz.parts").exists()


def test_interrupted_build_resumes_to_the_same_file(tmp_path, monkeypatch, planner):
    full = dbm.build(tmp_path / "full.npz", 5, 3, seed=7, workers=1, progress=False)
    calls = {"n": 0}
    real = dbm.solve_row

    def dying(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # Ctrl-C after two finished rows
        return real(*args, **kwargs)

    out = tmp_path / "resumed.npz"
    monkeypatch.setattr(dbm, "solve_row", dying)
    with pytest.raises(KeyboardInterrupt):
        dbm.build(out, 5, 3, seed=7, workers=1, progress=False)
    parts = sorted(p.name for p in (tmp_path / "resumed.npz.parts").glob("row*.npz"))
    assert parts == ["row00000.npz", "row00001.npz"]
    assert not out.exists()
    monkeypatch.setattr(dbm, "solve_row", real)
    calls["n"] = 0
    resumed = dbm.build(out, 5, 3, seed=7, workers=1, progress=False)
    _same_content(full, resumed)
    _same_content(full, dbm.load(out))


def test_killed_process_build_resumes(tmp_path, planner):
    """A build killed with SIGKILL (no clean-up at all) resumes from its finished rows."""
    import subprocess
    import sys
    import time

    out = tmp_path / "k.npz"
    cmd = [sys.executable, "-m", "training", "build-db", "--n0", "40", "--nc", "4", "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts = tmp_path / "k.npz.parts"
    deadline = time.time() + 60
    while time.time() < deadline and len(list(parts.glob("row*.npz"))) < 3:
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    if out.exists():
        pytest.skip("the build finished before it could be killed")
    done = len(list(parts.glob("row*.npz")))
    assert 3 <= done < 40
    resumed = dbm.build(out, 40, 4, seed=0, workers=1, progress=False)
    fresh = dbm.build(tmp_path / "fresh.npz", 40, 4, seed=0, workers=1, progress=False)
    _same_content(fresh, resumed)


def test_parallel_build_equals_serial(tmp_path, planner):
    a = dbm.build(tmp_path / "a.npz", 4, 3, seed=1, workers=1, progress=False)
    b = dbm.build(tmp_path / "b.npz", 4, 3, seed=1, workers=2, progress=False)
    _same_content(a, b)


def test_other_settings_refuse_to_resume(tmp_path, monkeypatch):
    out = tmp_path / "x.npz"
    parts = tmp_path / "x.npz.parts"
    parts.mkdir()
    (parts / "meta.json").write_text(json.dumps(dbm.make_meta(4, 3, seed=9)))
    with pytest.raises(ValueError, match=r"unfinished build with other settings.*seed"):
        dbm.build(out, 4, 3, seed=1, workers=1, progress=False)


def test_mismatched_model_is_refused(params):
    other = dataclasses.replace(params, qd_max=params.qd_max * 1.1)
    with pytest.raises(ValueError, match=r"db_20x5.npz' was built for model"):
        dbm.load(DEFAULT_DB.with_name("db_20x5.npz"), params=other)
    with pytest.raises(ValueError, match=r"built for beta = 0\.5, but the current one is 0\.9"):
        dbm.load(DEFAULT_DB.with_name("db_20x5.npz"), expect={"beta": 0.9})


def test_missing_and_truncated_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        dbm.load(tmp_path / "nope.npz")
    src = DEFAULT_DB.with_name("db_20x5.npz").read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(src[: len(src) // 2])
    with pytest.raises(ValueError, match=r"cut\.npz. is not a readable \.npz"):
        dbm.load(bad)
    partial = tmp_path / "partial.npz"
    np.savez(partial, q0=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="lacks the arrays"):
        dbm.load(partial)


@pytest.mark.parametrize("name", ["db_100x25.npz", "db_60x15.npz", "db_20x5.npz"])
def test_shipped_databases_load(name):
    db = dbm.load(DEFAULT_DB.with_name(name))
    n0, nc = (int(v) for v in name[3:-4].split("x"))
    assert db.shape == (n0, nc)
    assert db.valid.mean() > 0.99
    assert db.meta["beta"] == 0.5 and db.meta["t_max"] == 2.0
    assert DEFAULT_DB.with_name(name).stat().st_size < 400_000


@pytest.fixture(scope="session")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    yield ray
    ray.shutdown()


def test_ray_executor_equals_local(tmp_path, ray_cluster, planner):
    local = dbm.build(tmp_path / "l.npz", 5, 3, seed=4, workers=1, progress=False)
    remote = dbm.build(tmp_path / "r.npz", 5, 3, seed=4, executor="ray", batch=2, progress=False)
    _same_content(local, remote)


def test_unknown_executor(tmp_path):
    with pytest.raises(ValueError, match="executor must be one of"):
        dbm.build(tmp_path / "x.npz", 2, 2, executor="slurm", progress=False)
