"""A naive baseline predictor: the fixed-time minimum-jerk quintic.

No database and no optimisation: from rest, the minimum-jerk motion (Flash and
Hogan 1985) ``q(t) = q0 + (qc - q0) (10 s^3 - 15 s^4 + 6 s^5)``, s = t / tf, with
tf fixed to the time bound t_max. In the paper's C that is c2 = 0,
c3 = 10 (qc - q0) / tf^3, tf = t_max (with qd0 != 0 the end conditions then fix
c4, c5, so the motion still ends at rest at qc). It shows what the optimisation
and the regression add.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hfm_env.settings import T_MAX
from hfm_env.trajectory import QUINTIC
from hfm_env.validate import as_vectors, positive_array, positive_scalar


class MinJerkPredictor:
    """Fixed-time minimum-jerk quintic in the predictor interface (``predict(q0, qc, qd0=, t_max=, beta=)``).

    Parameters
    ----------
    t_fixed : float, optional
        Motion time (s); default: the request's t_max.
    """

    name = "min-jerk"
    fitted = True

    def __init__(self, t_fixed: float | None = None) -> None:
        self.t_fixed = None if t_fixed is None else positive_scalar(t_fixed, "t_fixed", "s")

    def predict(self, q0: Any, qc: Any, qd0: Any = None, t_max: Any = None, beta: Any = None) -> np.ndarray:
        """The paper's C (SI) of the minimum-jerk quintic, (7,) or (N, 7) (see :class:`.base.Predictor`).

        ``qd0`` and ``beta`` are ignored (the shape is the rest-to-rest one, whatever the
        objective); ``t_max`` (s, default :data:`hfm_env.settings.T_MAX`) is the motion time when
        ``t_fixed`` is not set.
        """
        a, c = as_vectors(q0, "q0"), as_vectors(qc, "qc")
        if a.shape != c.shape:
            raise ValueError(f"q0 and qc must have the same shape; got {a.shape} and {c.shape}")
        a2, c2 = np.atleast_2d(a), np.atleast_2d(c)
        t: float | np.ndarray = self.t_fixed if self.t_fixed is not None else T_MAX
        if self.t_fixed is None and t_max is not None:
            t = positive_array(t_max, "t_max", "s")
        tf = np.broadcast_to(np.asarray(t, dtype=float), (len(a2),))
        out = QUINTIC.join(np.zeros_like(a2), 10.0 * (c2 - a2) / tf[:, None] ** 3, tf)
        return out if a.ndim == 2 else out[0]
