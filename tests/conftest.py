"""Shared fixtures: the shipped model, its parameters and dynamics, seeded states."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from hfm_env import default_params, load_model
from hfm_env.dynamics import dynamics


@pytest.fixture(scope="session")
def params():
    return default_params()


@pytest.fixture(scope="session")
def dyn(params):
    return dynamics(params)


@pytest.fixture()
def mj():
    """A fresh MuJoCo model and data of the scene, with constraints (contacts, limits) off."""
    model = load_model()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    return model, mujoco.MjData(model)


@pytest.fixture()
def rng():
    return np.random.default_rng(12345)


@pytest.fixture()
def random_states(params, rng):
    """1,000 random states: angles in the joint range, speeds and accelerations beyond the limits."""
    n = 1000
    q = rng.uniform(params.q_min, params.q_max, (n, 3))
    qd = rng.uniform(-1.5, 1.5, (n, 3)) * params.qd_max
    qdd = rng.uniform(-1.5, 1.5, (n, 3)) * params.qdd_max
    return q, qd, qdd


@pytest.fixture(scope="session")
def planner():
    """The shared default planner (its compiled code is built once per machine, then cached)."""
    from planners.optimal import default_planner

    return default_planner()


#: the reference policy's stages that answer a period (one per period; ``ReferencePolicy._first_answer``)
STAGE_ANSWERS = {"refine", "refine-late", "fallback-global", "continue"} | {
    f"{p}-{v}" for p in ("fallback", "invalid-state") for v in ("verified", "unverified")
}
#: its action-range repairs, counted besides the answering stage (``ReferencePolicy._within_action``)
STAGE_REPAIRS = {"stretched", "not-representable", "clipped-verified"}


def _check_stage_paths(paths: dict, periods: int) -> None:
    """Properties of an episode's stage counts (``ReferencePolicy.paths``) that hold on any machine:
    only known names, one answering stage per period, never an unverified one, the warm-started
    refinement answering most periods (>= 60 %; measured 86 % on the seeds tested) and the global
    solve few (<= 25 %; measured 1-12 %). Which periods need a repair, the late request or the global
    solve can change with the last bit of a result (a tf of 3 s + 1 ulp, which the action cannot
    carry), so no count is pinned."""
    assert set(paths) <= STAGE_ANSWERS | STAGE_REPAIRS, paths
    assert sum(v for k, v in paths.items() if k in STAGE_ANSWERS) == periods, (paths, periods)
    assert not any(k.endswith("-unverified") for k in paths), paths
    assert paths.get("refine", 0) >= 0.6 * periods, (paths, periods)
    assert paths.get("fallback-global", 0) <= 0.25 * periods, (paths, periods)


@pytest.fixture()
def check_stage_paths():
    """:func:`_check_stage_paths`, the properties of an episode's ``ReferencePolicy.paths``."""
    return _check_stage_paths


@pytest.fixture(scope="session")
def table5_case():
    from training.experiments.table5 import Q0, QC

    return np.array(Q0), np.array(QC)


# hypothesis profiles (tests/test_properties.py): "ci", the default, is bounded and deterministic;
# "long" explores more, e.g. HYPOTHESIS_PROFILE=long python -m pytest tests/test_properties.py
try:
    from hypothesis import HealthCheck, settings
except ImportError:  # hypothesis is a dev extra; test_properties.py skips without it
    pass
else:
    import os

    settings.register_profile(
        "ci",
        max_examples=40,
        deadline=None,
        derandomize=True,
        database=None,
        print_blob=True,
        suppress_health_check=[HealthCheck.too_slow],
    )
    settings.register_profile("long", max_examples=500, deadline=None, database=None, print_blob=True)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture()
def umask_022():
    """The usual umask 022 while a test writes files (their permissions must then be 0644)."""
    old = os.umask(0o022)
    yield
    os.umask(old)


@pytest.fixture
def interrupt_build(monkeypatch):
    """``interrupt_build(module, build, out) -> resume``: ``build(out)`` stopped by a Ctrl-C after its first chunk.

    ``module._solve_chunk`` raises ``KeyboardInterrupt`` on the second chunk; the finished chunk and the
    requests must be kept in ``out``'s ``.parts`` folder. ``resume()`` runs ``build(out)`` again and returns
    (its result, the indices of the chunks it solved).
    """

    def interrupt(module, build, out):
        solve, calls = module._solve_chunk, []

        def interrupted(args):
            calls.append(args[0])
            if len(calls) > 1:
                raise KeyboardInterrupt
            return solve(args)

        monkeypatch.setattr(module, "_solve_chunk", interrupted)
        with pytest.raises(KeyboardInterrupt):
            build(out)
        parts = out.with_name(out.name + ".parts")
        assert (parts / "c00000.npz").exists() and (parts / "requests.npz").exists()

        def resume():
            calls.clear()
            monkeypatch.setattr(module, "_solve_chunk", lambda args: (calls.append(args[0]), solve(args))[1])
            return build(out), calls

        return resume

    return interrupt


@pytest.fixture
def tiny_ppo(tmp_path):
    """``tiny_ppo(name, **kwargs)``: a smoke-test PPO run (:func:`training.train_rl.train_rl`) to ``tmp_path / name``.

    256 steps in one env, evaluated every 128 steps on one episode, no progress bar; ``kwargs`` override these
    or add others. Returns ``train_rl``'s result.
    """

    def train(name, **kwargs):
        from training.train_rl import TrainRLConfig, train_rl

        settings = {"timesteps": 256, "n_envs": 1, "eval_freq": 128, "eval_episodes": 1, "progress": False}
        return train_rl(TrainRLConfig("ppo", out=tmp_path / name, **{**settings, **kwargs}))

    return train
