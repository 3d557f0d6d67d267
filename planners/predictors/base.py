"""The contract every predictor of the optimal C meets.

A predictor maps a request (q0, qc, and for the re-planning ones qd0 and t_max; for one
trained over the objective's weight, beta) to the
paper's C = (c2_1, c3_1, ..., c2_3, c3_3, tf) in SI units, for one request ((3,) inputs,
(7,) output) or a batch ((N, 3) inputs, (N, 7) output); a predictor built on a database of
another trajectory family (``hfm build-db --family``) gives that family's parameter vector
instead ((n,) and (N, n), tf last; :class:`planners.domain.Domain` records the family). The online planner, the
reference policy and the benchmarks accept any object that satisfies :class:`Predictor`:

* :class:`planners.predictors.regression.CMkNN`, ``K0KcNN``, ``CMLWR`` (the paper's
  database regression),
* :class:`planners.predictors.neural.NeuralPredictor` (an MLP fitted to a database),
* :class:`planners.predictors.min_jerk.MinJerkPredictor` (no database).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Predictor(Protocol):
    """What the online planner needs of a predictor.

    Attributes
    ----------
    name : str
        Short name, used in result labels (e.g. ``"knn"``).
    fitted : bool
        Whether it can predict (a regression needs a database first).
    """

    name: str

    @property
    def fitted(self) -> bool:
        """Whether :meth:`predict` may be called."""
        ...

    def predict(self, q0: Any, qc: Any, qd0: Any = None, t_max: Any = None, beta: Any = None) -> np.ndarray:
        """The paper's C (SI) of one request, (7,), or of a batch, (N, 7).

        Parameters
        ----------
        q0, qc : array_like
            Initial and objective joint angles (rad), (3,) or (N, 3).
        qd0 : array_like, optional
            Initial joint speeds (rad/s); predictors built from rest ignore it.
        t_max : float or array_like, optional
            Bound on tf (s); predictors built for one t_max ignore it or clip tf to it.
        beta : float or array_like, optional
            The objective's weight of the time term (-, in [0, 1]; one number, or (N,) for a
            batch). Predictors built for one beta ignore it (their
            :func:`planners.domain.domain_of` names it); those trained over beta need it.
        """
        ...


def check_predictor(predictor: Any) -> Predictor:
    """``predictor`` if it satisfies :class:`Predictor` and is fitted (ValueError otherwise)."""
    if not isinstance(predictor, Predictor):
        raise ValueError(
            f"predictor must have name, fitted and predict(q0, qc, qd0=, t_max=, beta=); got {type(predictor).__name__}"
        )
    if not predictor.fitted:
        raise ValueError("the predictor must be fitted on a database first")
    return predictor
