"""Agent files of ``hfm train-rl``: a stable-baselines3 ``.zip`` loaded without running code from it.

A stable-baselines3 agent file is a zip archive: ``data`` (a JSON object of the algorithm's
attributes; those JSON cannot hold, such as the policy class, the spaces and the schedules, are
``{":serialized:": <base64 cloudpickle>}`` entries), ``policy.pth`` (the policy's weights), the
optimizers' ``*.pth`` and ``pytorch_variables.pth``. SB3's own ``load`` unpickles every
``:serialized:`` entry, so a crafted file runs any code it holds.

:func:`load_agent` never unpickles: it reads the JSON's plain fields (the hyperparameters, the
plain ``policy_kwargs``, the spaces' ``dtype``, ``_shape``, ``low`` and ``high`` text), builds a
PPO or SAC agent from scratch on the env's own spaces with SB3's ``MlpPolicy`` of the stored
``net_arch``, and loads the weights with ``torch.load(..., weights_only=True)``. The pickles
are only read as opcodes (:func:`pickle_globals`, :mod:`pickletools`, which imports and calls
nothing) to name the algorithm and to refuse a file whose pickles reference anything but the
names SB3 itself writes (:data:`KNOWN_GLOBALS`): such a file needs ``trust_model=True``
(``hfm rollout --trust-model``), SB3's plain load, which runs the file's code.

Hyperparameters SB3 stores only as pickles (schedules other than constants, SAC's
``train_freq``, a replay buffer class) take SB3's defaults in a safely loaded agent: they matter
to further training, not to its actions.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import math
import pathlib
import pickletools
import re
import zipfile
from typing import Any

import numpy as np


ALGOS = ("ppo", "sac")

#: the policy class pickled in ``data["policy_class"]`` -> the algorithm it belongs to
POLICY_CLASSES: dict[tuple[str, str], str] = {
    ("stable_baselines3.common.policies", "ActorCriticPolicy"): "ppo",
    ("stable_baselines3.ppo.policies", "MlpPolicy"): "ppo",
    ("stable_baselines3.sac.policies", "SACPolicy"): "sac",
    ("stable_baselines3.sac.policies", "MlpPolicy"): "sac",
}

#: the (module, name) globals that SB3 2.x writes into a PPO or SAC agent's pickles (numpy arrays,
#: deques, gymnasium Boxes and their random generators, SB3's buffers, schedules and policies);
#: a pickle referencing any other name is refused unless the file is trusted
KNOWN_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    set(POLICY_CLASSES)
    | {
        ("numpy", "dtype"),
        ("numpy", "ndarray"),
        ("numpy._core.numeric", "_frombuffer"),
        ("numpy.core.numeric", "_frombuffer"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy.core.multiarray", "scalar"),
        ("collections", "deque"),
        ("gymnasium.spaces.box", "Box"),
        ("numpy.random._pcg64", "PCG64"),
        ("numpy.random._pickle", "__bit_generator_ctor"),
        ("numpy.random._pickle", "__generator_ctor"),
        ("numpy.random.bit_generator", "SeedSequence"),
        ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
        ("stable_baselines3.common.buffers", "RolloutBuffer"),
        ("stable_baselines3.common.buffers", "ReplayBuffer"),
        ("stable_baselines3.common.utils", "ConstantSchedule"),
        ("stable_baselines3.common.utils", "FloatSchedule"),
        ("stable_baselines3.common.type_aliases", "TrainFreq"),
        ("stable_baselines3.common.type_aliases", "TrainFrequencyUnit"),
    }
)

#: ``policy_kwargs`` entries the safe loader rebuilds, with the JSON type each must have
POLICY_KWARGS: dict[str, tuple[type, ...]] = {
    "net_arch": (list, dict),
    "log_std_init": (int, float),
    "use_sde": (bool,),
    "ortho_init": (bool,),
    "squash_output": (bool,),
    "full_std": (bool,),
    "use_expln": (bool,),
    "share_features_extractor": (bool,),
    "normalize_images": (bool,),
    "n_critics": (int,),
    "clip_mean": (int, float),
    "optimizer_kwargs": (dict,),
}

#: the data fields never copied onto the rebuilt agent (set from the env, rebuilt, or irrelevant)
_NOT_RESTORED = frozenset({"policy_class", "policy_kwargs", "observation_space", "action_space", "device", "env"})
#: the attributes, None in a fresh agent, that take a plain value from the file
_MAY_BE_NONE = frozenset({"seed", "target_kl", "clip_range_vf", "tensorboard_log", "n_envs"})
#: upper bounds of the sizes that allocate buffers when the agent is rebuilt
_SIZE_LIMITS = {"n_envs": 10_000, "n_steps": 10_000_000, "batch_size": 10_000_000, "buffer_size": 100_000_000}
#: the largest member the loader reads (bytes): ``data``, and every ``.pth``
_MAX_DATA, _MAX_PTH = 64 << 20, 1 << 30


class UntrustedAgentError(ValueError):
    """An agent file that only SB3's plain load (which runs code from the file) could load."""


def _refuse(path: pathlib.Path, why: str) -> UntrustedAgentError:
    return UntrustedAgentError(
        f"agent file {str(path)!r} refused: {why}. The safe loader never unpickles; stable-baselines3's "
        "plain load would unpickle it, which runs any code the file holds. Load it with --trust-model "
        "(trust_model=True) only if you trust where the file comes from"
    )


def _damaged(path: pathlib.Path, what: str) -> ValueError:
    """The error of a file the loader cannot use: ``agent file 'PATH': what``."""
    return ValueError(f"agent file {str(path)!r}: {what}")


def _pop_operands(stack: list[Any], marks: list[int], name: str, before: list[Any]) -> list[Any]:
    """Pop what opcode ``name`` takes off the simulated stack (``before``: pickletools' stack_before)."""
    if pickletools.markobject in before:  # pops to the last mark, and the items below it
        below = before.index(pickletools.markobject)
        if not marks or marks[-1] < below:
            raise ValueError(f"{name} without its mark")
        start = marks.pop() - below
    else:
        if len(stack) < len(before):
            raise ValueError(f"{name} on a stack of {len(stack)}")
        start = len(stack) - len(before)
    popped = stack[start:]
    del stack[start:]
    return popped


def pickle_globals(blob: bytes) -> list[tuple[str, str]]:
    """The (module, name) globals a pickle references, read from its opcodes; nothing is unpickled.

    :mod:`pickletools` only decodes opcodes: no module is imported and nothing is called.

    Raises
    ------
    ValueError
        If ``blob`` is not a well-formed pickle, or names a global in a way this reader cannot
        follow (then the entry is not taken for a plain one).
    """
    found: list[tuple[str, str]] = []
    stack: list[Any] = []  # the pickle machine's stack, simulated: strings kept, other values as None
    marks: list[int] = []
    memo: dict[Any, Any] = {}
    strings = ("SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE")
    try:
        for op, arg, _ in pickletools.genops(blob):
            name, before = op.name, op.stack_before
            if name in ("MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT"):  # the top stays where it is
                if not stack:
                    raise ValueError(f"{name} on an empty stack")
                memo[len(memo) if name == "MEMOIZE" else arg] = stack[-1]
                continue
            if name == "MARK":
                marks.append(len(stack))
                continue
            popped = _pop_operands(stack, marks, name, before)
            if name == "STACK_GLOBAL":
                module, qual = popped
                if not (isinstance(module, str) and isinstance(qual, str)):
                    raise ValueError("a global whose name is not a plain string")
                found.append((module, qual))
            elif name in ("GLOBAL", "INST"):
                module, _, qual = str(arg).partition(" ")
                found.append((module, qual))
            elif name in ("EXT1", "EXT2", "EXT4"):
                raise ValueError("a copyreg extension code (a global by number)")
            if name in strings:
                stack.append(arg)
            elif name in ("GET", "BINGET", "LONG_BINGET"):
                if arg not in memo:
                    raise ValueError(f"{name} of a memo entry never stored")
                stack.append(memo[arg])
            else:  # any other value (a DUP's copy too: a name built from one is not followed)
                stack.extend([None] * len(op.stack_after))
    except ValueError as exc:
        raise ValueError(f"not a plain pickle ({exc})") from None
    except Exception as exc:  # pickletools' own errors on a malformed stream
        raise ValueError(f"not a well-formed pickle ({type(exc).__name__}: {exc})") from None
    return found


def _read_member(path: pathlib.Path, archive: zipfile.ZipFile, name: str, limit: int) -> bytes:
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise _damaged(path, f"member {name!r} holds {info.file_size} bytes, over {limit}")
    try:
        return archive.read(name)
    except Exception as exc:  # BadZipFile (CRC), zlib.error, EOFError of a truncated archive
        raise ValueError(
            f"agent file {str(path)!r} is corrupt: member {name!r} cannot be read ({type(exc).__name__}: {exc})"
        ) from None


def read_archive(path: str | pathlib.Path) -> tuple[dict[str, Any], dict[str, bytes]]:
    """The ``data`` JSON object and the ``.pth`` members (raw bytes) of an SB3 agent file.

    Raises
    ------
    ValueError
        Naming the file: missing, not a zip archive (or truncated), without ``data`` or
        ``policy.pth``, a member that cannot be read, or ``data`` not a JSON object.
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"agent file {str(path)!r} does not exist (or is not a file)")
    try:
        archive = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ValueError(
            f"agent file {str(path)!r} is not a zip archive, or is truncated ({exc}); a stable-baselines3 "
            "agent is the .zip that hfm train-rl writes"
        ) from None
    with archive:
        names = archive.namelist()
        for needed in ("data", "policy.pth"):
            if needed not in names:
                held = sorted(names)
                listed = ", ".join(held[:5]) + (f" and {len(held) - 5} more" if len(held) > 5 else "")
                raise ValueError(
                    f"agent file {str(path)!r} has no {needed!r} member (it holds {listed or 'nothing'}): not a "
                    "stable-baselines3 agent, or a damaged (e.g. truncated) one"
                )
        raw = _read_member(path, archive, "data", _MAX_DATA)
        pth = {n: _read_member(path, archive, n, _MAX_PTH) for n in names if n.endswith(".pth")}
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise _damaged(path, f"its 'data' member is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise _damaged(path, f"its 'data' member is a JSON {type(data).__name__}, not an object")
    return data, pth


def _serialized(data: dict[str, Any]) -> dict[str, bytes]:
    """The ``:serialized:`` entries of ``data``, base64-decoded (still pickles)."""
    out = {}
    for key, item in data.items():
        if isinstance(item, dict) and ":serialized:" in item:
            try:
                out[key] = base64.b64decode(str(item[":serialized:"]).encode(), validate=True)
            except (binascii.Error, ValueError):
                out[key] = b""  # not base64: pickle_globals refuses it as malformed
    return out


def inspect_agent(path: str | pathlib.Path) -> tuple[str, dict[str, Any], dict[str, bytes]]:
    """(algorithm, ``data``, ``.pth`` members) of an agent file the safe loader can rebuild.

    Raises
    ------
    UntrustedAgentError
        If a pickle in ``data`` references a name SB3 does not write (:data:`KNOWN_GLOBALS`), or
        the policy class is not SB3's PPO or SAC policy.
    ValueError
        For a damaged file (:func:`read_archive`, a malformed pickle).
    """
    path = pathlib.Path(path)
    data, pth = read_archive(path)
    found: dict[str, list[tuple[str, str]]] = {}
    for key, blob in _serialized(data).items():
        try:
            found[key] = pickle_globals(blob)
        except ValueError as exc:
            raise _refuse(path, f"data entry {key!r} is {exc}") from None
    for key, names in found.items():
        foreign = sorted({f"{m}.{n}" for m, n in names if (m, n) not in KNOWN_GLOBALS})
        if foreign:
            raise _refuse(path, f"data entry {key!r} is a pickle that references {', '.join(foreign)}")
    if "policy_class" not in found:
        raise _damaged(path, "'data' has no policy class: not a stable-baselines3 agent")
    classes = {POLICY_CLASSES[g] for g in found["policy_class"] if g in POLICY_CLASSES}
    if len(classes) != 1 or len(found["policy_class"]) != 1:
        raise _refuse(path, f"its policy class {found['policy_class']} is not stable-baselines3's PPO or SAC policy")
    algo = classes.pop()
    if algo == "ppo" and "clip_range" not in data:  # A2C shares the policy class
        raise _refuse(path, "it holds an ActorCriticPolicy agent without PPO's clip_range (A2C?)")
    return algo, data, pth


def _space_check(path: pathlib.Path, key: str, stored: Any, space: Any) -> None:
    """Refuse a stored space whose plain fields (dtype, shape, low, high) differ from the env's."""
    if not isinstance(stored, dict):
        return
    what = f"agent file {str(path)!r} was saved for another {key.replace('_', ' ')}"
    shape = stored.get("_shape")
    if isinstance(shape, list) and tuple(shape) != tuple(space.shape):
        raise ValueError(f"{what}: shape {tuple(shape)}, the env's is {tuple(space.shape)}")
    dtype = stored.get("dtype")
    if isinstance(dtype, str) and dtype != str(space.dtype):
        raise ValueError(f"{what}: dtype {dtype}, the env's is {space.dtype}")
    for bound in ("low", "high"):
        text = stored.get(bound)
        if not isinstance(text, str) or "..." in text:
            continue
        try:
            values = np.array([float(v) for v in text.replace("[", " ").replace("]", " ").split()])
        except ValueError:
            raise _damaged(path, f"{key}.{bound} {text!r} is not a list of numbers") from None
        ref = np.broadcast_to(np.asarray(getattr(space, bound), dtype=float), space.shape).ravel()
        if values.size == 1 and ref.size > 1:
            values = np.full(ref.shape, values[0])
        if values.shape != ref.shape or not np.allclose(values, ref, rtol=1e-6, atol=1e-7, equal_nan=True):
            raise ValueError(f"{what}: {bound} {values.tolist()}, the env's is {ref.tolist()}")


def _policy_kwargs(path: pathlib.Path, stored: Any) -> dict[str, Any]:
    """The plain ``policy_kwargs`` (:data:`POLICY_KWARGS`), checked; anything else is refused."""
    if stored is None:
        return {}
    if not isinstance(stored, dict) or ":serialized:" in stored:
        raise _refuse(path, "its policy_kwargs are a pickle (e.g. an activation or a feature-extractor class)")
    out: dict[str, Any] = {}
    for key, value in stored.items():
        types = POLICY_KWARGS.get(key)
        if types is None:
            raise _refuse(path, f"policy_kwargs {key!r} is not one the safe loader rebuilds ({sorted(POLICY_KWARGS)})")
        if not isinstance(value, types) or (bool not in types and isinstance(value, bool)):
            raise _damaged(path, f"policy_kwargs {key!r} = {value!r} has the wrong type")
        out[key] = value
    arch = out.get("net_arch")
    if isinstance(arch, list) and arch and isinstance(arch[0], dict):  # SB3 < 1.8's format, as SB3's load converts it
        arch = out["net_arch"] = arch[0]
    layers = list(arch.values()) if isinstance(arch, dict) else [arch] if arch is not None else []
    bad_keys = isinstance(arch, dict) and not set(arch) <= {"pi", "vf", "qf"}
    if bad_keys or not all(
        isinstance(w, list) and all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= 1 << 16 for h in w)
        for w in layers
    ):
        raise _damaged(path, f"policy_kwargs net_arch {arch!r} is not hidden widths in [1, 65536]")
    opt = out.get("optimizer_kwargs", {})
    if not all(isinstance(v, (int, float, bool)) for v in opt.values()):
        raise _refuse(path, f"policy_kwargs optimizer_kwargs {opt!r} holds more than numbers")
    if "n_critics" in out and not 1 <= out["n_critics"] <= 16:
        raise _damaged(path, f"policy_kwargs n_critics {out['n_critics']} is not in [1, 16]")
    return out


def _plain_fields(path: pathlib.Path, model: Any, data: dict[str, Any]) -> dict[str, Any]:
    """The JSON scalars of ``data`` that replace the fresh agent's attributes of the same kind."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key in _NOT_RESTORED or not (value is None or isinstance(value, (bool, int, float, str))):
            continue
        if key != "n_envs" and not hasattr(model, key):
            continue
        current = getattr(model, key, None)
        if current is None and value is not None and key not in _MAY_BE_NONE:
            continue  # an object SB3 sets later (a buffer, a normaliser): never a value from the file
        if current is not None and not isinstance(current, (bool, int, float, str)):
            continue  # a schedule, buffer class or other object: SB3's default
        if isinstance(current, bool) != isinstance(value, bool) and current is not None:
            continue
        if isinstance(current, (int, float)) and not isinstance(value, (int, float)):
            continue
        out[key] = value
    for key, limit in _SIZE_LIMITS.items():
        if key in out and not (isinstance(out[key], int) and not isinstance(out[key], bool) and 1 <= out[key] <= limit):
            raise _damaged(path, f"{key} = {out[key]!r} is not an integer in [1, {limit}]")
    for key in ("clip_range", "clip_range_vf"):  # a constant schedule's value is in its plain text
        text = data.get(key, {}).get("value_schedule") if isinstance(data.get(key), dict) else None
        match = re.fullmatch(r"ConstantSchedule\(val=([-+0-9.eE]+)\)", text) if isinstance(text, str) else None
        if match and math.isfinite(float(match.group(1))):
            out[key] = float(match.group(1))
    return out


def _check_finite(path: pathlib.Path, state: dict[str, Any]) -> None:
    """Refuse non-finite weights (NaN or inf), naming the first tensor that holds one."""
    import torch

    for name, tensor in state.items():
        if isinstance(tensor, torch.Tensor) and tensor.is_floating_point():
            bad = int((~torch.isfinite(tensor)).sum())
            if bad:
                raise _damaged(
                    path, f"weight {name!r} holds {bad} non-finite value(s) (NaN or inf) of {tensor.numel()}"
                )


def _torch_load(path: pathlib.Path, member: str, blob: bytes) -> Any:
    import torch

    try:
        return torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError (a refused global), RuntimeError/EOFError (damaged)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise _damaged(path, f"member {member!r} is not a plain PyTorch weights file ({first})") from None


def _load_policy_state(path: pathlib.Path, policy: Any, state: Any, algo: str, arch: Any) -> None:
    import torch

    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise _damaged(path, "policy.pth is not a mapping of names to tensors")
    expected = policy.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    shapes = [
        f"{k} {tuple(state[k].shape)} (the policy's {tuple(v.shape)})"
        for k, v in expected.items()
        if k in state and tuple(state[k].shape) != tuple(v.shape)
    ]
    if missing or unexpected or shapes:
        parts = [
            f"{label} {items[:3]}{' ...' if len(items) > 3 else ''}"
            for label, items in (("missing", missing), ("unexpected", unexpected), ("wrong shape", shapes))
            if items
        ]
        fit = f"a {algo.upper()} MlpPolicy with net_arch {arch if arch is not None else 'default'} on the env's spaces"
        raise _damaged(path, f"policy.pth does not fit {fit}: {'; '.join(parts)}")
    _check_finite(path, state)
    policy.load_state_dict(state, strict=True)


def safe_load(path: str | pathlib.Path, env: Any = None) -> Any:
    """A PPO or SAC agent rebuilt from an agent file without unpickling anything from it.

    Parameters
    ----------
    path : str or pathlib.Path
        The agent file (``hfm train-rl --out``).
    env : gymnasium.Env, optional
        Whose ``observation_space`` and ``action_space`` the agent gets (the file's own are
        pickles); default HFM-v0's (``gym.make("hfm_env/HFM-v0")``, the env ``train-rl`` trains on).
        The file's plain space fields (dtype, shape, low, high) must agree with them.

    Returns
    -------
    stable_baselines3.PPO or stable_baselines3.SAC
        With the file's weights, plain hyperparameters and counters; no env attached.

    Raises
    ------
    UntrustedAgentError
        A file only SB3's plain load could rebuild (see :func:`inspect_agent`).
    ValueError
        A damaged file, naming it and what is wrong: not a zip or truncated, a foreign ``.pth``
        member, weights that do not fit the stored architecture or the env's spaces, non-finite
        weights.
    """
    from stable_baselines3 import PPO, SAC

    path = pathlib.Path(path)
    algo, data, pth = inspect_agent(path)
    if env is None:
        import gymnasium as gym

        import hfm_env  # noqa: F401  (registers the env)

        with gym.make("hfm_env/HFM-v0") as made:
            spaces = (made.observation_space, made.action_space)
    else:
        spaces = (env.observation_space, env.action_space)
    for key, space in zip(("observation_space", "action_space"), spaces, strict=True):
        _space_check(path, key, data.get(key), space)
    kwargs = _policy_kwargs(path, data.get("policy_kwargs"))
    cls = PPO if algo == "ppo" else SAC
    model = cls("MlpPolicy", env=None, device="cpu", _init_setup_model=False)
    model.__dict__.update(_plain_fields(path, model, data))
    model.observation_space, model.action_space = spaces
    model.policy_kwargs = kwargs
    if not isinstance(getattr(model, "n_envs", None), int):
        model.n_envs = 1
    try:
        model._setup_model()
    except Exception as exc:  # the plain fields or policy_kwargs do not make an agent
        raise _damaged(path, f"its settings do not make a {algo.upper()} agent ({type(exc).__name__}: {exc})") from None
    state_names, variable_names = model._get_torch_save_params()
    allowed = {f"{n}.pth" for n in state_names} | {"pytorch_variables.pth"}
    foreign = sorted(set(pth) - allowed)
    if foreign:
        raise _damaged(path, f"member(s) {foreign} are not part of a {algo.upper()} agent (expected {sorted(allowed)})")
    state = _torch_load(path, "policy.pth", pth["policy.pth"])
    _load_policy_state(path, model.policy, state, algo, kwargs.get("net_arch"))
    _load_optimizers(path, model, pth, [n for n in state_names if n != "policy"])
    if "pytorch_variables.pth" in pth:
        _load_variables(
            path, model, _torch_load(path, "pytorch_variables.pth", pth["pytorch_variables.pth"]), variable_names
        )
    return model


def _load_optimizers(path: pathlib.Path, model: Any, pth: dict[str, bytes], names: list[str]) -> None:
    """The optimizers' state dicts (``<name>.pth``) of those the file holds, ``names`` the agent's own."""
    for name in names:
        member = f"{name}.pth"
        if member not in pth:
            continue
        state = _torch_load(path, member, pth[member])
        optimizer = model
        for part in name.split("."):  # names from the agent's own list, never from the file
            optimizer = getattr(optimizer, part)
        try:
            optimizer.load_state_dict(state)
        except (ValueError, KeyError, TypeError, RuntimeError) as exc:
            raise _damaged(path, f"{member} does not fit the agent's optimizer ({exc})") from None


def _load_variables(path: pathlib.Path, model: Any, variables: Any, names: list[str]) -> None:
    """``pytorch_variables.pth`` (SAC's entropy coefficient) onto the agent's own tensors of ``names``."""
    import torch

    if not isinstance(variables, dict) or not set(variables) <= set(names):
        held = sorted(map(str, variables)) if isinstance(variables, dict) else type(variables).__name__
        raise _damaged(path, f"pytorch_variables.pth holds {held}, expected among {names}")
    for name, value in variables.items():
        if value is None:
            continue
        target = getattr(model, name, None)
        fits = isinstance(value, torch.Tensor) and isinstance(target, torch.Tensor) and value.shape == target.shape
        if not fits:
            raise _damaged(path, f"pytorch variable {name!r} does not fit the agent's")
        _check_finite(path, {name: value})
        with torch.no_grad():
            target.data.copy_(value.data)


def trusted_load(path: str | pathlib.Path) -> Any:
    """SB3's plain load (PPO, else SAC), which runs any code the file holds: trusted files only.

    Raises
    ------
    ValueError
        Naming the file, when neither PPO nor SAC loads it, or its weights are not finite.
    """
    from stable_baselines3 import PPO, SAC

    path = pathlib.Path(path)
    data, _ = read_archive(path)  # a missing, truncated or non-zip file gets the same message as the safe path
    order = (PPO, SAC)
    try:  # the policy class named by the pickle's opcodes (nothing unpickled yet) decides which to try first
        if POLICY_CLASSES.get(next(iter(pickle_globals(_serialized(data)["policy_class"])), ("", ""))) == "sac":
            order = (SAC, PPO)
    except (KeyError, ValueError):
        pass
    errors = []
    for cls in order:
        try:
            model = cls.load(path, device="cpu")
        except Exception as exc:  # anything: the file's own code may raise what it likes
            errors.append(f"{cls.__name__}: {type(exc).__name__}: {exc}")
            continue
        _check_finite(path, model.policy.state_dict())
        return model
    raise ValueError(f"agent file {str(path)!r} is not a stable-baselines3 PPO or SAC agent ({'; '.join(errors)})")


def load_agent(path: str | pathlib.Path, env: Any = None, trust_model: bool = False) -> Any:
    """A saved PPO or SAC agent: :func:`safe_load`, or with ``trust_model`` :func:`trusted_load`.

    Parameters
    ----------
    path : str or pathlib.Path
        The agent file.
    env : gymnasium.Env, optional
        The env whose spaces a safely loaded agent gets (default HFM-v0's).
    trust_model : bool
        Load with stable-baselines3's plain ``load``, which unpickles the file and so runs any
        code in it; only for files from a trusted source that the safe loader refuses.
    """
    return trusted_load(path) if trust_model else safe_load(path, env)
