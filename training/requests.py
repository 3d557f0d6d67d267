"""Request sets shared by benchmarks and calibrations (one home; more sets move here with issue 22).

Units: rad, s.
"""

from __future__ import annotations

import numpy as np

from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations


def draw_rest_to_rest(n: int, seed: int, t_max_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` seeded inputs: q0 (N, 3) from SE (seed), qc (N, 3) from SC (seed + 1), t_max (N,; s) uniform (seed + 2).

    ``hfm bench beta``'s held-out inputs and the conservative output's validation draws
    (:mod:`training.stretch`), on their own seeds.
    """
    q0 = sample_initial_configurations(n, seed)
    qc = sample_objective_configurations(n, seed + 1)
    t_max = np.random.default_rng(seed + 2).uniform(t_max_range[0], t_max_range[1], n)
    return q0, qc, t_max
