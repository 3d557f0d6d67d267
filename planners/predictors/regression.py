"""Classified multivariate regression over the database (paper Section 5.2, Eq. 32-44).

The input x = (q0, qc) is split into two classes with their own 2-norm
similarity, Sim1(i) = ||q0_i - q0||^-2 and Sim2(j) = ||qc_j - qc||^-2
(Eq. 34, 42). The grid structure of the database is used throughout: the
neighbours of q0 are searched among the Np0 initial and those of qc among the
Npc objective configurations, and every weight matrix is a sum or an outer
product of two vectors.

* :class:`CMkNN` (Eq. 35-36): k nearest of each class,
  w(i, j) = Sim1(i) / (2k sum Sim1) + Sim2(j) / (2k sum Sim2).
* :class:`K0KcNN` (Eq. 44): k0 initial and kc objective neighbours,
  w(i, j) = Sim1(i) / (2 kc sum Sim1) + Sim2(j) / (2 k0 sum Sim2).
* :class:`CMLWR` (Eq. 38-40): every pair,
  w(i, j) = exp(-(Sim1(i)^-1 + Sim2(j)^-1) / (2 lambda^2)) / W.

Exact hits: a distance 0 makes a similarity infinite; the normalised similarity
of that class becomes the indicator of the hit(s) (the limit of the formula),
and an input equal to a database pair returns that entry exactly. Entries
without a verified optimum carry no weight (the rest are renormalised); when
every neighbour is such an entry the prediction is NaN (no prediction), which
the online planner answers with its fallback.

Predictions are in the database's trajectory family (:attr:`planners.database.Database.family`):
the paper's C (7 numbers) for the quintic, the family's parameter vector (n numbers,
e.g. 16 for ``"spline"``) otherwise; every equation acts on each number alike.
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from hfm_env.trajectory import PAPER_FAMILY
from hfm_env.validate import as_vectors, positive_scalar
from planners.database import Database, check_grid


def _normalised_similarity(d2: np.ndarray) -> np.ndarray:
    """Sim = d^-2 normalised over the last axis; an exact hit (d = 0) takes all the weight."""
    hit = d2 <= 0.0
    with np.errstate(divide="ignore"):
        sim = np.where(hit, 0.0, 1.0 / np.where(hit, 1.0, d2))
    any_hit = hit.any(axis=-1, keepdims=True)
    sim = np.where(any_hit, hit.astype(float), sim)
    return sim / sim.sum(axis=-1, keepdims=True)


class RegressionPredictor(abc.ABC):
    """Predicts the optimum's parameters for a new (q0, qc) from a database (in its family).

    Use ``CMkNN(...).fit(db)`` (or another subclass) then :meth:`predict`.
    """

    name: str = "predictor"

    def fit(self, db: Database) -> RegressionPredictor:
        """Attach a database (no training: the methods are local and non-parametric).

        Raises
        ------
        ValueError
            An empty or inconsistent database, entries marked optimal with non-finite values
            (:func:`planners.database.check_grid`, naming the file), or hyper-parameters
            larger than the database.
        """
        check_grid(db, "database" if db.path is None else f"database {str(db.path)!r}")
        self.db = db
        self._q0, self._qc = np.ascontiguousarray(db.q0), np.ascontiguousarray(db.qc)
        valid = db.valid
        self._all_valid = bool(valid.all())
        self._bad = [tuple(int(v) for v in ij) for ij in np.argwhere(~valid)]  # usually none or a few
        self._valid = valid.astype(float)
        self._c = np.where(valid[..., None], db.params, 0.0)
        self._check(db)
        return self

    @abc.abstractmethod
    def _check(self, db: Database) -> None:
        """Validate hyper-parameters against the database size."""

    @property
    def fitted(self) -> bool:
        """Whether a database is attached."""
        return hasattr(self, "db")

    @property
    def family(self) -> str:
        """The trajectory family of the predictions: the database's (``"quintic"`` before :meth:`fit`)."""
        return self.db.family if hasattr(self, "db") else PAPER_FAMILY

    def predict(self, q0: Any, qc: Any, qd0: Any = None, t_max: Any = None, beta: Any = None) -> np.ndarray:
        """Predicted parameters for one input (shape (n,)) or a batch ((N, n)); n = 7 for the quintic.

        Parameters
        ----------
        q0, qc : array_like
            Initial and objective joint angles (rad), (3,) or (N, 3).
        qd0, t_max, beta : optional
            Accepted for a common interface with :class:`planners.predictors.neural.NeuralPredictor`
            and ignored: the database regression knows only (q0, qc), at its database's beta
            (:func:`planners.domain.domain_of`).

        Returns
        -------
        numpy.ndarray
            The parameters in the database's family, SI: for the quintic the paper's C
            (c2_1, c3_1, ..., tf); always with tf last.
        """
        if not hasattr(self, "db"):
            raise ValueError(f"{self.name}: call fit(database) before predict")
        a, b = as_vectors(q0, "q0"), as_vectors(qc, "qc")
        if a.shape != b.shape:
            raise ValueError(f"q0 and qc must have the same shape; got {a.shape} and {b.shape}")
        if a.ndim == 1:
            return self._predict_one(a, b)
        d1 = ((a[:, None, :] - self._q0[None]) ** 2).sum(-1)  # (N, Np0): Sim1^-1; a batch, as (N, 3)
        d2 = ((b[:, None, :] - self._qc[None]) ** 2).sum(-1)  # (N, Npc): Sim2^-1
        out = self._predict(d1, d2)
        # an input equal to a database pair returns that entry
        i_hit, j_hit = d1.argmin(axis=1), d2.argmin(axis=1)
        rows = np.arange(len(a))
        exact = (d1[rows, i_hit] == 0.0) & (d2[rows, j_hit] == 0.0) & (self._valid[i_hit, j_hit] > 0)
        if np.any(exact):
            out[exact] = self.db.params[i_hit[exact], j_hit[exact]]
        return out

    def _combine(self, w1: np.ndarray, w2: np.ndarray, c: np.ndarray, valid: np.ndarray, mode: str) -> np.ndarray:
        """sum_ij w(i, j) C_ij for w = (w1_i + w2_j) ("sum") or w1_i w2_j ("outer"), batched.

        w1 (N, a), w2 (N, b), c (N, a, b, n), valid (N, a, b).
        """
        if self._all_valid:
            if mode == "sum":
                # sum_ij (w1_i + w2_j) C_ij = sum_i w1_i sum_j C_ij + sum_j w2_j sum_i C_ij
                return np.einsum("ni,nik->nk", w1, c.sum(axis=2)) + np.einsum("nj,njk->nk", w2, c.sum(axis=1))
            return np.einsum("nij,nijk->nk", w1[:, :, None] * w2[:, None, :], c)
        w = w1[:, :, None] + w2[:, None, :] if mode == "sum" else w1[:, :, None] * w2[:, None, :]
        w = w * valid
        total = w.sum(axis=(1, 2), keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.einsum("nij,nijk->nk", w / total, c)  # NaN where no neighbour is valid

    @abc.abstractmethod
    def _predict(self, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        """Batched prediction from squared distances d1 (N, Np0) and d2 (N, Npc)."""

    def _distances(self, q0: np.ndarray, qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Squared distances of one input to the database's q0 (Np0,) and qc (Npc,): Sim1^-1 and Sim2^-1."""
        e1, e2 = self._q0 - q0, self._qc - qc
        e1 *= e1
        e2 *= e2
        return e1.sum(axis=1), e2.sum(axis=1)

    def _predict_one(self, q0: np.ndarray, qc: np.ndarray) -> np.ndarray:
        """One input: the same equations without batch overhead (the hot path)."""
        d1, d2 = self._distances(q0, qc)
        i, j = int(d1.argmin()), int(d2.argmin())
        if d1[i] == 0.0 and d2[j] == 0.0 and self._valid[i, j] > 0:
            return self.db.params[i, j].copy()
        return self._one(d1, d2)

    def _one(self, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        return self._predict(d1[None], d2[None])[0]


def _positive_int(value: Any, name: str, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= hi:
        raise ValueError(f"{name} must be an integer in [1, {hi}] (the database size); got {value!r}")
    return int(value)


class K0KcNN(RegressionPredictor):
    """k0-kc-NN, Eq. (44): k0 nearest initial and kc nearest objective configurations.

    Parameters
    ----------
    k0 : int
        Initial-configuration neighbours, 1 <= k0 <= Np0.
    kc : int
        Objective-configuration neighbours, 1 <= kc <= Npc.
    """

    name = "k0kc"

    def __init__(self, k0: int, kc: int) -> None:
        self.k0, self.kc = k0, kc

    def _check(self, db: Database) -> None:
        n0, nc = db.shape
        self.k0 = _positive_int(self.k0, "k0", n0)
        self.kc = _positive_int(self.kc, "kc", nc)

    @staticmethod
    def _nearest(d: np.ndarray, k: int) -> np.ndarray:
        if k >= d.shape[1]:
            return np.broadcast_to(np.arange(d.shape[1]), (d.shape[0], d.shape[1]))
        return np.argpartition(d, k - 1, axis=1)[:, :k]

    def _predict(self, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        i1 = self._nearest(d1, self.k0)  # (N, k0)
        i2 = self._nearest(d2, self.kc)  # (N, kc)
        rows = np.arange(len(d1))[:, None]
        s1 = _normalised_similarity(d1[rows, i1])
        s2 = _normalised_similarity(d2[rows, i2])
        w1, w2 = s1 / (2 * self.kc), s2 / (2 * self.k0)
        c = self._c[i1[:, :, None], i2[:, None, :]]  # (N, k0, kc, n)
        valid = self._valid[i1[:, :, None], i2[:, None, :]]
        return self._combine(w1, w2, c, valid, "sum")

    def _predict_one(self, q0: np.ndarray, qc: np.ndarray) -> np.ndarray:
        """One input, Eq. (44) with the fewest array operations (the hot path)."""
        d1, d2 = self._distances(q0, qc)
        i1 = np.argpartition(d1, self.k0 - 1)[: self.k0] if self.k0 < len(d1) else np.arange(len(d1))
        i2 = np.argpartition(d2, self.kc - 1)[: self.kc] if self.kc < len(d2) else np.arange(len(d2))
        s1, s2 = d1[i1], d2[i2]
        a1, a2 = int(s1.argmin()), int(s2.argmin())
        if s1[a1] == 0.0 and s2[a2] == 0.0 and self._valid[i1[a1], i2[a2]] > 0:
            return self.db.params[i1[a1], i2[a2]].copy()  # an exact database pair
        s1 = 1.0 / s1 if s1[a1] > 0 else (s1 == 0).astype(float)  # exact hit of one class: all its weight
        s2 = 1.0 / s2 if s2[a2] > 0 else (s2 == 0).astype(float)
        w = s1[:, None] * (0.5 / (self.kc * s1.sum())) + s2[None, :] * (0.5 / (self.k0 * s2.sum()))
        c = self._c[i1[:, None], i2[None, :]]  # (k0, kc, n)
        if any((i1 == bi).any() and (i2 == bj).any() for bi, bj in self._bad):
            w = w * self._valid[i1[:, None], i2[None, :]]
            if w.sum() <= 0:
                return np.full(c.shape[-1], np.nan)  # no valid neighbour: no prediction
            w /= w.sum()
        return w.ravel() @ c.reshape(-1, c.shape[-1])


class CMkNN(K0KcNN):
    """CM-k-NN, Eq. (35)-(36): k nearest initial and k nearest objective configurations.

    Parameters
    ----------
    k : int
        Neighbours per class, 1 <= k <= min(Np0, Npc).
    """

    name = "knn"

    def __init__(self, k: int = 6) -> None:
        super().__init__(k, k)
        self.k = k

    def _check(self, db: Database) -> None:
        self.k = _positive_int(self.k, "k", min(db.shape))
        self.k0 = self.kc = self.k


class CMLWR(RegressionPredictor):
    """CM-LWR, Eq. (38)-(40): every pair, Gaussian weights of bandwidth lambda.

    The weight exp(-(d1_i^2 + d2_j^2) / (2 lambda^2)) factors into an outer product.

    Parameters
    ----------
    lam : float
        Bandwidth lambda (rad), > 0.
    """

    name = "lwr"

    def __init__(self, lam: float = 0.5) -> None:
        self.lam = positive_scalar(lam, "lam", "rad")

    def _check(self, db: Database) -> None:
        """Any database size works."""

    def _predict(self, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        s = 2.0 * self.lam**2
        # shifting by the smallest distance only rescales, which the normalisation removes
        u = np.exp(-(d1 - d1.min(axis=1, keepdims=True)) / s)
        v = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / s)
        u /= u.sum(axis=1, keepdims=True)
        v /= v.sum(axis=1, keepdims=True)
        if self._all_valid:
            n0, nc, k = self._c.shape
            uc = (u @ self._c.reshape(n0, nc * k)).reshape(len(u), nc, k)
            return np.einsum("nj,njk->nk", v, uc)
        c = np.broadcast_to(self._c, (len(d1), *self._c.shape))
        valid = np.broadcast_to(self._valid, (len(d1), *self._valid.shape))
        return self._combine(u, v, c, valid, "outer")

    def _one(self, d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
        s = 2.0 * self.lam**2
        u = np.exp((d1.min() - d1) / s)
        v = np.exp((d2.min() - d2) / s)
        n0, nc, k = self._c.shape
        num = v @ (u @ self._c.reshape(n0, nc * k)).reshape(nc, k)
        den = u.sum() * v.sum() if self._all_valid else u @ self._valid @ v
        return num / den


def make_predictor(
    method: str, k: int = 6, k0: int | None = None, kc: int | None = None, lam: float = 0.5
) -> RegressionPredictor:
    """Regression predictor by name: ``"knn"`` (k), ``"k0kc"`` (k0, kc) or ``"lwr"`` (lam)."""
    if method == "knn":
        return CMkNN(k)
    if method == "k0kc":
        if k0 is None or kc is None:
            raise ValueError("method 'k0kc' needs both k0 and kc")
        return K0KcNN(k0, kc)
    if method == "lwr":
        return CMLWR(lam)
    raise ValueError(f"method must be one of ['k0kc', 'knn', 'lwr']; got {method!r}")
