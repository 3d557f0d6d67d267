"""The one env core (``hfm_env.core.HFMCore``): N arms are N one-arm cores.

On this CPU they agree bit for bit; the tolerances (1e-12 in float64, one float32 rounding in the
observation) leave room for a BLAS that rounds a batch of N and one of 1 differently."""

from __future__ import annotations

import numpy as np
import pytest

from hfm_env.core import HFMCore

N, STEPS = 3, 30


def _run(core: HFMCore, arms: list[int], rows_of: list[np.ndarray], actions: np.ndarray) -> dict:
    """Reset ``arms`` of ``core`` (arm i from a generator seeded i), then step the given rows each period."""
    for i in arms:
        core.reset(i, np.random.default_rng(i))
    out: dict[int, list] = {i: [] for i in arms}
    for k, rows in enumerate(rows_of):
        obs, reward, terminated, values = core.step(rows, actions[k, rows])
        for j, i in enumerate(rows):
            out[int(i)].append((obs[j], reward[j], terminated[j], values["prediction_error"][j]))
    return out


@pytest.mark.parametrize("kwargs", [{}, {"difficulty": 2, "trajectory": "spline"}, {"hand": "human"}])
def test_an_n_arm_core_is_n_one_arm_cores(kwargs):
    """Every arm stepped each period, or only some (a subset, as after an episode's end): each arm's
    observations, rewards, ends and info equal those of a lone one-arm core with its stream and actions."""
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (STEPS, N, HFMCore(1, **kwargs).action_map.n))
    schedule = [np.arange(N) if k % 3 else np.array([0, 2]) for k in range(STEPS)]
    together = _run(HFMCore(N, **kwargs), list(range(N)), schedule, actions)
    for i in range(N):
        lone_rows = [np.array([0]) for rows in schedule if i in rows]
        lone_actions = np.stack([actions[k, [i]] for k, rows in enumerate(schedule) if i in rows])
        core = HFMCore(1, **kwargs)
        core.reset(0, np.random.default_rng(i))
        alone = []
        for k, rows in enumerate(lone_rows):
            obs, reward, terminated, values = core.step(rows, lone_actions[k])
            alone.append((obs[0], reward[0], terminated[0], values["prediction_error"][0]))
        assert len(alone) == len(together[i])
        for a, b in zip(alone, together[i], strict=True):
            np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-6)  # float32
            assert abs(a[1] - b[1]) <= 1e-12 * max(1.0, abs(a[1])) and a[2] == b[2]
            assert abs(a[3] - b[3]) <= 1e-12


def test_rows_must_be_increasing_arm_indices():
    core = HFMCore(2)
    for i in range(2):
        core.reset(i, np.random.default_rng(i))
    for rows in ([1, 0], [0, 0], [0, 2], [-1, 0]):
        with pytest.raises(ValueError, match=r"rows must be increasing indices in \[0, 2\)"):
            core.step(np.array(rows), np.zeros((2, 7)))
