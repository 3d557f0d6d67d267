"""Print a few of the project's computations to the last bit, to compare numeric settings.

``.ci/run`` runs the tests marked ``recorded`` a second time under another numeric setting
(numpy's CPU dispatch, OpenBLAS's kernel and PyTorch's CPU kernels). Run this script under both settings and compare
its output: a line that differs shows that the setting changes the last bits of that
computation. Each line is ``name: value`` with floats as ``float.hex`` (exact) and a checksum
(SHA-256 of the raw bytes) for arrays. Usage::

    python .ci/numeric_variant_probe.py
    NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX512_ICL AVX512_SPR" OPENBLAS_CORETYPE=Sandybridge \
        ATEN_CPU_CAPABILITY=default python .ci/numeric_variant_probe.py

Nothing here is trained or downloaded: the planner, the kinematics, the shipped re-planning
network, the shipped SAC agent and the reference policy on one easy env seed.
"""

from __future__ import annotations

import hashlib
import os
import sys

import numpy as np


def _hex(x: float) -> str:
    return float(x).hex()


def _digest(a: np.ndarray) -> str:
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    return hashlib.sha256(a.tobytes()).hexdigest()[:16]


def main() -> int:
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    import gymnasium as gym

    import hfm_env  # noqa: F401  (registers the env)
    from hfm_env.kinematics import forward_kinematics, jacobian
    from planners.optimal import OptimalPlanner
    from planners.predictors.neural import REPLAN_MODEL, NeuralPredictor
    from planners.problem import Problem
    from planners.reference import ReferencePolicy

    keys = ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "ATEN_CPU_CAPABILITY")
    print("setting:", {k: os.environ.get(k) for k in keys})
    rng = np.random.default_rng(20261221)

    # numpy itself: a BLAS matrix product (OpenBLAS dgemm), and element-wise transcendental loops
    a, b = rng.standard_normal((64, 64)), rng.standard_normal((64, 64))
    ab = a @ b
    print("blas dgemm 64x64 [0,0]:", _hex(ab[0, 0]), "sha:", _digest(ab))
    x = rng.uniform(-3.0, 3.0, 4096)
    print("np.sin/np.exp 4096 sum:", _hex(np.sin(x).sum()), _hex(np.exp(x).sum()), "sha:", _digest(np.sin(x)))
    x32 = x.astype(np.float32)
    print("np.sin float32 4096 sha:", _digest(np.sin(x32)))

    # the kinematics (numpy)
    q = np.array([0.3, -0.4, -1.2])
    print("forward_kinematics:", [_hex(v) for v in forward_kinematics(q)])
    print("jacobian @ qd:", [_hex(v) for v in jacobian(q) @ np.array([0.5, -0.2, 0.7])])

    # the planner (generated C) and its verifier (numpy): the README's request
    planner = OptimalPlanner()
    res = planner.solve(Problem.make(q0=[-0.3, -0.2, -1.7], qc=[0.3, 0.2, -1.0], beta=0.5))
    print("plan: feasible", res.feasible, "cost", _hex(res.cost), "power", _hex(res.power), "sha:", _digest(res.params))
    print("verify violations:", {k: _hex(v) for k, v in sorted(res.violations.items())})

    # the shipped re-planning network (numpy matrix products)
    net = NeuralPredictor.load(REPLAN_MODEL)
    n = 256
    q0 = np.tile([-0.3, -0.2, -1.7], (n, 1)) + rng.normal(0.0, 0.05, (n, 3))
    qc = np.tile([0.3, 0.2, -1.0], (n, 1)) + rng.normal(0.0, 0.05, (n, 3))
    c = net.predict(q0=q0, qc=qc, qd0=np.zeros((n, 3)), t_max=np.full(n, 1.5), beta=0.5)
    print("replanning network, 256 inputs:", "sha:", _digest(c), "c[0]:", [_hex(v) for v in np.asarray(c)[0][:3]])

    # the shipped shielded SAC agent (PyTorch): its actions on 64 observations of the env
    try:
        from hfm_checkpoints import path as checkpoint
        from training.policies import SB3Policy

        agent = SB3Policy(checkpoint("sac_hfm_shielded.zip"))
        space = gym.make("hfm_env/HFM-v0").observation_space
        space.seed(7)
        acts = [agent.predict(space.sample())[0] for _ in range(64)]
        print("SAC agent, 64 observations: sha:", _digest(acts))
    except Exception as exc:  # the probe reports what it can; the tests are the judge
        print("SAC agent: not run:", type(exc).__name__, exc)

    # the reference policy on an easy seed: its actions over the episode and its stage counts
    env = gym.make("hfm_env/HFM-v0", difficulty=0)
    policy = ReferencePolicy.for_env(env, planner=OptimalPlanner())
    obs, _ = env.reset(seed=1)
    actions, done = [], False
    while not done:
        action, _ = policy.predict(obs)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    print("policy seed 1: periods", len(actions), "success", info["is_success"], "actions sha:", _digest(actions))
    print("policy seed 1 paths:", dict(sorted(policy.paths.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
