"""HFM-v0's golden episodes: a fixed set of episodes whose observations, rewards and infos are recorded.

``python tests/golden_episodes.py OUT.npz`` records them (with whatever ``hfm_env`` is importable:
the file in ``tests/data/`` was recorded with the code before the env's hand became a part, commit
``f619361``); ``tests/test_golden_episodes.py`` replays them on the current code. The episodes: each
difficulty 0-3 with the default hand, for the quintic, the spline family and ``end="action"``, two
seeds each, 40 steps of seeded random actions (or to the episode's end); and a 3-arm vector env per
difficulty, 60 steps.
"""

from __future__ import annotations

import sys

import numpy as np

CONFIGS = ({}, {"trajectory": "spline"}, {"end": "action"})
SEEDS = (3, 600_001)
STEPS, VECTOR_STEPS, VECTOR_SEEDS = 40, 60, (5, 6, 7)


def _flat(info: dict, prefix: str = "") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for k in sorted(info):
        v = info[k]
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = np.asarray(v, dtype=float)
    return out


def record() -> dict[str, np.ndarray]:
    """Every golden episode's arrays, keyed ``<episode>/<what>`` (float64)."""
    import gymnasium as gym

    import hfm_env  # noqa: F401
    from hfm_env.vector import HFMVectorEnv

    out: dict[str, np.ndarray] = {}
    for d in range(4):
        for c, kw in enumerate(CONFIGS):
            env = gym.make("hfm_env/HFM-v0", difficulty=d, **kw)
            for s in SEEDS:
                name = f"d{d}c{c}s{s}"
                rows: dict[str, list] = {"obs": [], "reward": [], "end": []}
                infos: list[dict] = []
                o, i = env.reset(seed=s)
                rows["obs"].append(o)
                infos.append(_flat(i))
                rng = np.random.default_rng(s)
                for _ in range(STEPS):
                    o, r, te, tr, i = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
                    rows["obs"].append(o)
                    rows["reward"].append(r)
                    rows["end"].append((te, tr))
                    infos.append(_flat(i))
                    if te or tr:
                        break
                for k, v in rows.items():
                    out[f"{name}/{k}"] = np.asarray(v, dtype=float)
                for k in infos[-1]:
                    out[f"{name}/info.{k}"] = np.array([inf.get(k, np.nan) for inf in infos], dtype=float)
        vec = HFMVectorEnv(num_envs=len(VECTOR_SEEDS), difficulty=d)
        o, _ = vec.reset(seed=list(VECTOR_SEEDS))
        obs, rew, ends, infos = [o], [], [], []
        rng = np.random.default_rng(d)
        for _ in range(VECTOR_STEPS):
            o, r, te, tr, i = vec.step(rng.uniform(-1, 1, (len(VECTOR_SEEDS), 7)).astype(np.float32))
            obs.append(o)
            rew.append(r)
            ends.append(np.stack([te, tr], axis=1))
            infos.append({k: v for k, v in _flat(i).items() if not k.split(".")[-1].startswith("_")})
        out[f"vec{d}/obs"], out[f"vec{d}/reward"] = np.asarray(obs, float), np.asarray(rew, float)
        out[f"vec{d}/end"] = np.asarray(ends, float)
        for k in infos[0]:
            out[f"vec{d}/info.{k}"] = np.array([np.asarray(inf[k], float) for inf in infos])
    return out


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], **record())
