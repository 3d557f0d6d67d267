"""Agent files (training/agent_io.py): loaded without running code from them, damaged ones named, written atomically."""

from __future__ import annotations

import base64
import io
import json
import os
import pathlib
import pickle
import shlex
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch

import hfm_env  # noqa: F401  (registers the env)
from hfm_checkpoints import path as checkpoint
from planners.database import atomic_write
from training.agent_io import UntrustedAgentError, load_agent, pickle_globals
from training.cli import main

PPO_ZIP = checkpoint("ppo_hfm.zip")
SAC_ZIP = checkpoint("sac_hfm_shielded.zip")


class _Payload:
    """Unpickling it runs a shell command (creates the marker file)."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.command = f"touch {shlex.quote(str(marker))}"

    def __reduce__(self):
        return (os.system, (self.command,))


def _rewrite(src: pathlib.Path, dst: pathlib.Path, replace: dict | None = None, drop: tuple = ()) -> pathlib.Path:
    """A copy of the zip ``src`` with members replaced or added (name -> bytes) and ``drop`` left out."""
    replace = replace or {}
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name not in drop and name not in replace:
                zout.writestr(name, zin.read(name))
        for name, blob in replace.items():
            zout.writestr(name, blob)
    return dst


def _data(src: pathlib.Path) -> dict:
    with zipfile.ZipFile(src) as z:
        return json.loads(z.read("data"))


def _weights(src: pathlib.Path, member: str = "policy.pth") -> dict:
    with zipfile.ZipFile(src) as z:
        return torch.load(io.BytesIO(z.read(member)), weights_only=True)


def _pth(state: dict) -> bytes:
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()


def _with_payload(tmp_path: pathlib.Path, key: str, marker: pathlib.Path, protocol: int = 4) -> pathlib.Path:
    data = _data(PPO_ZIP)
    blob = base64.b64encode(pickle.dumps(_Payload(marker), protocol=protocol)).decode()
    data[key] = {":type:": "<class 'numpy.ndarray'>", ":serialized:": blob}
    return _rewrite(PPO_ZIP, tmp_path / f"evil_{key}.zip", {"data": json.dumps(data).encode()})


def _observations(n_random: int = 20) -> np.ndarray:
    env = gym.make("hfm_env/HFM-v0")
    obs = [env.reset(seed=s)[0] for s in (3, 4, 5)]
    env.close()
    rng = np.random.default_rng(0)
    box = env.observation_space
    obs += list(rng.uniform(box.low, box.high, (n_random, *box.shape)).astype(np.float32))
    return np.array(obs, dtype=np.float32)


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
def test_pickle_globals_reads_the_names_without_unpickling(tmp_path, protocol):
    marker = tmp_path / "ran"
    names = pickle_globals(pickle.dumps(_Payload(marker), protocol=protocol))
    assert (os.system.__module__, "system") in names
    assert not marker.exists()
    with pytest.raises(ValueError, match="pickle"):
        pickle_globals(b"\x80\x04not a pickle")
    # the stack is followed, not the last strings seen: "posix" "system", then "numpy" "dtype" popped again
    spoof = b"\x80\x04\x8c\x05posix\x8c\x06system\x8c\x05numpy\x8c\x05dtype00\x93."
    assert pickle_globals(spoof) == [("posix", "system")]


@pytest.mark.parametrize("key", ["policy_class", "_last_obs", "lr_schedule"])
def test_a_pickled_payload_is_refused_and_never_runs(tmp_path, key):
    marker = tmp_path / "code_ran"
    evil = _with_payload(tmp_path, key, marker)
    with pytest.raises(UntrustedAgentError, match=r"(?s)evil_.*refused.*system.*--trust-model"):
        load_agent(evil)
    assert not marker.exists()
    # the payload is live: the plain (trusted) load runs it
    try:
        load_agent(evil, trust_model=True)
    except ValueError:
        pass  # a payload in policy_class leaves no agent to build
    assert marker.exists()


def test_rollout_cli_refuses_the_payload_with_exit_2(tmp_path, capsys):
    marker = tmp_path / "code_ran"
    evil = _with_payload(tmp_path, "_last_obs", marker)
    assert main(["rollout", "--policy", "sb3", "--model", str(evil), "--episodes", "1", "--json"]) == 2
    err = capsys.readouterr().err
    assert str(evil) in err and "--trust-model" in err and "refused" in err
    assert not marker.exists()
    assert main(["rollout", "--policy", "reference", "--trust-model", "--episodes", "1"]) == 2
    assert "--trust-model applies to --policy sb3" in capsys.readouterr().err


def test_rollout_cli_loads_the_shipped_agent_safely(capsys):
    args = ["rollout", "--policy", "sb3", "--model", str(PPO_ZIP), "--episodes", "1", "--seed", "3", "--json"]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["model"] == str(PPO_ZIP) and doc["episodes"] == 1 and 0.0 <= doc["success_rate"] <= 1.0


def test_trust_model_loads_a_pickled_policy_kwargs_that_the_safe_loader_refuses(tmp_path):
    data = _data(PPO_ZIP)
    kwargs = {**data["policy_kwargs"], "activation_fn": torch.nn.Tanh}  # SB3's default: the weights still fit
    data["policy_kwargs"] = {
        ":type:": "<class 'dict'>",
        ":serialized:": base64.b64encode(pickle.dumps(kwargs)).decode(),
    }
    f = _rewrite(PPO_ZIP, tmp_path / "kwargs.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(UntrustedAgentError, match="policy_kwargs"):
        load_agent(f)
    agent = load_agent(f, trust_model=True)
    obs = _observations(5)
    np.testing.assert_allclose(
        agent.predict(obs, deterministic=True)[0], load_agent(PPO_ZIP).predict(obs, deterministic=True)[0]
    )


@pytest.mark.parametrize("path", [PPO_ZIP, SAC_ZIP], ids=["ppo", "sac"])
def test_shipped_agents_load_safely_with_the_plain_loads_actions(path):
    from stable_baselines3 import PPO, SAC

    safe = load_agent(path)
    plain = (PPO if safe.__class__.__name__ == "PPO" else SAC).load(path, device="cpu")
    assert type(safe) is type(plain)
    assert safe.observation_space == plain.observation_space and safe.action_space == plain.action_space
    assert (safe.num_timesteps, safe.n_envs, safe.gamma) == (plain.num_timesteps, plain.n_envs, plain.gamma)
    a, b = safe.policy.state_dict(), plain.policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    obs = _observations()
    x, y = safe.predict(obs, deterministic=True)[0], plain.predict(obs, deterministic=True)[0]
    assert x.shape == (len(obs), 7) and np.all(np.abs(x) <= 1.0)
    np.testing.assert_allclose(x, y, rtol=0, atol=1e-6)
    for o in obs[:3]:  # one observation at a time too, as the rollout asks
        np.testing.assert_allclose(
            safe.predict(o, deterministic=True)[0], plain.predict(o, deterministic=True)[0], rtol=0, atol=1e-6
        )


def test_the_default_algorithm_is_the_files_own():
    assert load_agent(PPO_ZIP).__class__.__name__ == "PPO"
    assert load_agent(SAC_ZIP).__class__.__name__ == "SAC"


def test_not_a_zip_or_truncated_names_the_file(tmp_path):
    blob = PPO_ZIP.read_bytes()
    cases = {
        "truncated.zip": blob[: len(blob) // 2],
        "text.zip": b"not an agent\n",
        "empty.zip": b"",
        "tail_cut.zip": blob[:-30],
    }
    for name, content in cases.items():
        f = tmp_path / name
        f.write_bytes(content)
        for trust in (False, True):
            with pytest.raises(
                ValueError, match=rf"{name}.*(not a zip archive, or is truncated|corrupt|has no 'data' member)"
            ):
                load_agent(f, trust_model=trust)
    with pytest.raises(ValueError, match="does not exist"):
        load_agent(tmp_path / "missing.zip")
    with pytest.raises(ValueError, match="does not exist"):
        load_agent(tmp_path)  # a folder


def test_a_damaged_member_names_the_file_and_member(tmp_path):
    f = _rewrite(PPO_ZIP, tmp_path / "nopolicy.zip", drop=("policy.pth",))
    with pytest.raises(ValueError, match=r"nopolicy\.zip.*no 'policy\.pth'"):
        load_agent(f)
    f = _rewrite(PPO_ZIP, tmp_path / "badjson.zip", {"data": b"{not json"})
    with pytest.raises(ValueError, match=r"badjson\.zip.*'data' member is not JSON"):
        load_agent(f)
    f = _rewrite(PPO_ZIP, tmp_path / "list.zip", {"data": b"[1, 2]"})
    with pytest.raises(ValueError, match=r"list\.zip.*JSON list, not an object"):
        load_agent(f)
    f = _rewrite(PPO_ZIP, tmp_path / "garbage.zip", {"policy.pth": b"\x00" * 100})
    with pytest.raises(ValueError, match=r"garbage\.zip.*'policy\.pth' is not a plain PyTorch weights file"):
        load_agent(f)
    with zipfile.ZipFile(PPO_ZIP) as z:
        raw = bytearray(z.read("policy.pth"))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:  # a stored member whose bytes are then damaged
        z.writestr("data", json.dumps(_data(PPO_ZIP)))
        z.writestr("policy.pth", bytes(raw))
    blob = bytearray(buf.getvalue())
    at = blob.find(b"mlp_extractor.policy_net")
    blob[at : at + 8] = b"XXXXXXXX"
    f = tmp_path / "crc.zip"
    f.write_bytes(bytes(blob))
    with pytest.raises(ValueError, match=r"crc\.zip.*corrupt.*policy\.pth"):
        load_agent(f)


def test_a_pickled_weights_file_never_runs(tmp_path):
    marker = tmp_path / "code_ran"
    f = _rewrite(PPO_ZIP, tmp_path / "evilpth.zip", {"policy.pth": pickle.dumps({"w": _Payload(marker)}, protocol=2)})
    for trust in (False, True):  # SB3's own load reads the weights with weights_only=True as well
        with pytest.raises(ValueError, match=r"evilpth\.zip"):
            load_agent(f, trust_model=trust)
    assert not marker.exists()


def test_a_ppo_zip_with_a_wrong_layer_names_it(tmp_path):
    state = _weights(PPO_ZIP)
    state["actor.mu.weight"] = state.pop("action_net.weight")
    f = _rewrite(PPO_ZIP, tmp_path / "layer.zip", {"policy.pth": _pth(state)})
    with pytest.raises(ValueError, match=r"layer\.zip.*PPO.*missing \['action_net\.weight'\].*unexpected \['actor"):
        load_agent(f)
    f = _rewrite(PPO_ZIP, tmp_path / "member.zip", {"actor.optimizer.pth": _pth({})})  # SB3: "...no attribute 'actor'"
    with pytest.raises(ValueError, match=r"member\.zip.*\['actor\.optimizer\.pth'\] are not part of a PPO agent"):
        load_agent(f)
    f = _rewrite(PPO_ZIP, tmp_path / "sacweights.zip", {"policy.pth": _pth(_weights(SAC_ZIP))})
    with pytest.raises(ValueError, match=r"sacweights\.zip.*does not fit a PPO MlpPolicy"):
        load_agent(f)


def test_weights_of_the_wrong_shape_name_the_tensor(tmp_path):
    state = _weights(PPO_ZIP)
    state["mlp_extractor.policy_net.0.weight"] = torch.zeros(64, 20)
    f = _rewrite(PPO_ZIP, tmp_path / "shape.zip", {"policy.pth": _pth(state)})
    with pytest.raises(ValueError, match=r"shape\.zip.*wrong shape.*policy_net\.0\.weight \(64, 20\).*\(64, 23\)"):
        load_agent(f)
    data = _data(PPO_ZIP)
    data["policy_kwargs"]["net_arch"] = [32, 32]  # the weights are 64, 64
    f = _rewrite(PPO_ZIP, tmp_path / "arch.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(ValueError, match=r"arch\.zip.*net_arch \[32, 32\].*wrong shape"):
        load_agent(f)
    data["policy_kwargs"]["net_arch"] = [64, -1]
    f = _rewrite(PPO_ZIP, tmp_path / "neg.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(ValueError, match=r"neg\.zip.*net_arch \[64, -1\] is not hidden widths"):
        load_agent(f)


def test_a_space_other_than_the_envs_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"ppo_hfm\.zip.*another action space: shape \(7,\), the env's is \(10,\)"):
        load_agent(PPO_ZIP, env=gym.make("hfm_env/HFM-v0", end="action"))
    data = _data(PPO_ZIP)
    data["observation_space"]["high"] = data["observation_space"]["high"].replace("10.", "20.")
    f = _rewrite(PPO_ZIP, tmp_path / "high.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(ValueError, match=r"high\.zip.*another observation space: high"):
        load_agent(f)


@pytest.mark.parametrize("path", [PPO_ZIP, SAC_ZIP], ids=["ppo", "sac"])
def test_non_finite_weights_are_refused(tmp_path, path):
    state = _weights(path)
    name = next(k for k, v in state.items() if v.is_floating_point() and v.ndim == 2)
    state[name][0, 0] = float("nan")
    f = _rewrite(path, tmp_path / "nan.zip", {"policy.pth": _pth(state)})
    for trust in (False, True):
        with pytest.raises(ValueError, match=rf"nan\.zip.*{name}.*1 non-finite"):
            load_agent(f, trust_model=trust)
    assert main(["rollout", "--policy", "sb3", "--model", str(f), "--episodes", "1"]) == 2


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_fresh_agent_is_written_atomically_and_loads_safely(tmp_path, algo):
    from stable_baselines3 import PPO, SAC

    from training.train_rl import TrainRLConfig, train_rl

    out = tmp_path / "agent"  # no .zip: the name as given
    res = train_rl(TrainRLConfig(
        algo, timesteps=0, out=out, n_envs=1, eval_episodes=1, progress=False, net_arch=(16, 8), seed=1
    ))  # fmt: skip
    assert res["out"] == str(out) and out.is_file() and sorted(p.name for p in tmp_path.iterdir()) == ["agent"]
    safe = load_agent(out)
    plain = (PPO if algo == "ppo" else SAC).load(out, device="cpu")
    assert safe.policy_kwargs["net_arch"] == [16, 8]
    obs = _observations(5)
    np.testing.assert_allclose(
        safe.predict(obs, deterministic=True)[0], plain.predict(obs, deterministic=True)[0], rtol=0, atol=1e-6
    )


def test_a_failed_save_leaves_the_previous_agent(tmp_path, monkeypatch):
    from stable_baselines3 import PPO

    from training.train_rl import TrainRLConfig, train_rl

    out = tmp_path / "agent.zip"
    out.write_bytes(PPO_ZIP.read_bytes())

    def broken_save(self, path, *args, **kwargs):
        path.write(b"PK\x03\x04 half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(PPO, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        train_rl(TrainRLConfig("ppo", timesteps=0, out=out, n_envs=1, eval_episodes=1, progress=False))
    assert out.read_bytes() == PPO_ZIP.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["agent.zip"]  # no temporary file left


def test_the_demonstrations_cache_is_rebuilt_when_damaged(tmp_path, monkeypatch):
    from training import train_rl as tr

    calls = []

    def fake_demos(episodes, seed, difficulty=1, gamma=0.99):
        calls.append(seed)
        n = 3 * episodes
        rng = np.random.default_rng(seed)
        return (
            rng.random((n, 23), dtype=np.float32),
            rng.random((n, 7), dtype=np.float32),
            rng.random(n, dtype=np.float32),
        )  # fmt: skip

    monkeypatch.setattr(tr, "reference_demonstrations", fake_demos)
    cache = tmp_path / "demos.npz"
    first = tr.cached_demonstrations(cache, 2, 5)
    assert calls == [5] and cache.is_file()
    again = tr.cached_demonstrations(cache, 2, 5)
    assert calls == [5] and all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    good = cache.read_bytes()
    for damaged in (good[: len(good) // 2], b"garbage", b""):
        cache.write_bytes(damaged)
        with pytest.warns(RuntimeWarning, match=r"demos\.npz.*unreadable.*rebuilding"):
            rebuilt = tr.cached_demonstrations(cache, 2, 5)
        assert all(np.array_equal(a, b) for a, b in zip(first, rebuilt, strict=True))
        assert cache.read_bytes() == good  # rewritten whole
    assert len(calls) == 4
    tr.cached_demonstrations(cache, 3, 5)  # other episodes: recomputed, no warning
    assert len(calls) == 5

    def broken_savez(fh, **arrays):
        fh.write(b"PK\x03\x04 half")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    before = cache.read_bytes()
    with pytest.raises(OSError, match="disk full"):
        tr.cached_demonstrations(cache, 4, 5)
    assert cache.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["demos.npz"]


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    f = tmp_path / "sub" / "x.bin"
    atomic_write(f, lambda fh: fh.write(b"one"))
    assert f.read_bytes() == b"one"

    def fail(fh):
        fh.write(b"tw")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        atomic_write(f, fail)
    assert f.read_bytes() == b"one" and [p.name for p in f.parent.iterdir()] == ["x.bin"]
