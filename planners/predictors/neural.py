"""The neural regressor: an MLP from the request to the paper's C, inferred in plain numpy.

An alternative to the classified regressions of :mod:`planners.predictors.regression`
with the same ``predict`` interface, so the online planner, ``hfm plan``,
``hfm bench`` and the reference policy take either. Unlike CMR it can use the
initial speed ``qd0`` and the time bound ``t_max`` of a re-planning request.

The network is trained by :mod:`training.train_regressor` (PyTorch) and
shipped as a ``safetensors`` file whose header metadata holds the JSON that
identifies it (inputs, normalisation, architecture, the database and the robot
model it was trained on). Inference does not use PyTorch: the weights are numpy
arrays, and one input costs a few matrix-vector products.

Inputs (features, in this order):

* ``"q0,qc"``: (q0, qc), rad, as the paper's database;
* ``"q0,qd0,qc,t_max"``: also the initial speeds (rad/s) and the bound on tf (s);
* ``"q0,qd0,qc,t_max,beta"``: also the objective's weight beta (-), for a network trained
  on a database sampled over beta (:mod:`training.data.beta_db`): one network for every beta
  in [0, 1]; :meth:`NeuralPredictor.predict` then needs ``beta``.

Outputs: the parameters of the trajectory family of the database it was trained on
(the checkpoint's ``meta["family"]``, ``"quintic"`` where absent, as in the shipped
checkpoints): the paper's C (c2_1, c3_1, c2_2, c3_2, c2_3, c3_3, tf) for the quintic,
that family's parameter vector otherwise (e.g. 16 numbers for ``"spline"``), SI, with tf
(the last) clipped to [``TF_MIN``, t_max]. A network whose ``meta["outputs"]`` is
``"time-scaled"`` (:data:`OUTPUTS`; the beta network) gives (c2_j tf^2, c3_j tf^3, tf): the
motion's shape in normalised time and its duration; :meth:`NeuralPredictor.predict` returns C,
dividing by the clipped tf (a tf clipped to t_max keeps the predicted shape).

A conservative output (``meta["stretch"]``, :data:`STRETCH_KEY`; written by ``hfm calibrate-stretch``,
:mod:`training.conservative_output`): a time-scaled quintic network may carry a calibration that runs each
prediction k times slower on the same normalised path (:meth:`hfm_env.trajectory.Quintic.stretched`:
c2 / k^2, c3 / k^3, tf k, tf still at most t_max). k is the larger of k(beta), a piecewise-linear
function of beta fitted on a validation draw of requests, and the least k that brings the
end acceleration |qdd(tf)| within the planner's bound a_s (closed form: the quintic's
qdd(tf) = (6 a2 + 2 a3 - 20 (qc - q0) + 12 qd0 tf) / tf^2 with a2 = c2 tf^2, a3 = c3 tf^3,
the normalised shape the stretch keeps). The optima of time-weighted objectives lie on the
limits, so an unstretched prediction lands just outside them about half of the time.
``NeuralPredictor(..., stretch=False)`` (or ``load(..., stretch=False)``) predicts without it; a
checkpoint without ``meta["stretch"]`` predicts as before.
"""

from __future__ import annotations

import bisect
import math
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hfm_checkpoints import path as checkpoint

from hfm_env import strict_json
from hfm_env.settings import T_MAX, TF_MIN
from hfm_env.validate import as_vectors, positive_array
from hfm_env.model import HFMParams, default_params
from hfm_env.trajectory import PAPER_FAMILY, QUINTIC, make_family
from planners.database import atomic_write, read_meta

#: feature sets and their sizes
INPUTS = {"q0,qc": 6, "q0,qd0,qc,t_max": 10, "q0,qd0,qc,t_max,beta": 11}
#: the feature sets that hold beta (-): predict() needs it
BETA_INPUTS = ("q0,qd0,qc,t_max,beta",)
#: what the network's last layer gives (checkpoint ``meta["outputs"]``): ``"params"``, the parameters
#: themselves; ``"time-scaled"`` (quintic only), the quintic's scaled vector z = (c2_j tf^2, c3_j tf^3, tf)
#: (:meth:`hfm_env.trajectory.Quintic.from_params`; rad: the motion's shape in normalised time
#: s = t / tf, which varies little with tf), and tf
OUTPUTS = ("params", "time-scaled")
#: the checkpoint metadata key of the conservative output (a dict: ``beta`` (grid, increasing, in
#: [0, 1]), ``k`` (the stretch at each, >= 1), ``end`` (:data:`END_GUARDS`), ``a_s`` (the
#: end-acceleration bound, rad/s^2), ``direction`` (of the end projection), ``settle`` (None, or
#: ``t_max``, ``dq`` and ``k``: k(beta) of the settle requests, t_max at most ``t_max`` and every joint
#: within ``dq`` of qc), ``kinematic`` (None, or ``qd_max`` and ``qdd_max``, rad/s and rad/s^2 per
#: joint, and ``from_beta``: the kinematic guard, applied at beta >= from_beta), and how it was
#: fitted, ``fit``)
STRETCH_KEY = "stretch"
#: how the conservative output keeps the end acceleration within a_s: ``"stretch"`` (run the
#: prediction slower until it is), ``"project"`` (move the shape's (a2, a3) onto the bound, the
#: duration kept), None (no end guard)
END_GUARDS = ("stretch", "project", None)
#: the default direction (u2, u3) of the end projection: the least change of (a2, a3)
END_DIRECTION = (0.15, 0.05)
#: hidden-layer activations
ACTIVATIONS = ("tanh", "silu")
#: format of the checkpoint metadata
CHECKPOINT_FORMAT = 1
#: the shipped checkpoints: trained on the 100 x 25 database, and on the re-planning one
DEFAULT_MODEL = checkpoint("neural_100x25.safetensors")
REPLAN_MODEL = checkpoint("neural_replan.safetensors")
#: the shipped checkpoint trained on the database sampled over beta and t_max (``hfm build-beta-db``)
BETA_MODEL = checkpoint("neural_beta.safetensors")
#: the shipped re-planning checkpoint for every beta: trained on re-planning requests with beta
#: sampled in [0, 1] (``hfm build-replan-db --beta-range 0,1``)
REPLAN_BETA_MODEL = checkpoint("neural_replan_beta.safetensors")


#: samples of s in [0, 1] of the kinematic guard, and its relative margin for what falls between them
KIN_SAMPLES = 32
KIN_MARGIN = 3e-3


def _kin_basis(n: int) -> np.ndarray:
    """(2 n, 4): q'(s) (rows :n) and q''(s) (rows n:) of the quintic in normalised time, per unit of
    (qc - q0, qd0 tf, a2, a3), on ``n`` values of s from 0 to 1 (the end conditions fix a4, a5)."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    d1 = [
        20 * s**3 - 20 * s**4,
        1 - 16 * s**3 + 15 * s**4,
        2 * s - 12 * s**3 + 10 * s**4,
        3 * s**2 - 8 * s**3 + 5 * s**4,
    ]
    d2 = [60 * s**2 - 80 * s**3, -48 * s**2 + 60 * s**3, 2 - 36 * s**2 + 40 * s**3, 6 * s - 24 * s**2 + 20 * s**3]
    return np.vstack([np.hstack(d1), np.hstack(d2)])


def _kin_map(qd_max: np.ndarray, qdd_max: np.ndarray, n: int = KIN_SAMPLES) -> np.ndarray:
    """(12 n, 15): u = (q0, qd0 tf, qc, a2_1, a3_1, a2_2, a3_2, a2_3, a3_3) -> +-q'(s) / qd_max (rows :6 n)
    and +-q''(s) / qdd_max (rows 6 n:), per sample of s and joint."""
    basis = _kin_basis(n)
    out = np.zeros((2 * n, 3, 15))
    for j in range(3):
        out[:, j, j] = -basis[:, 0]
        out[:, j, 6 + j] = basis[:, 0]
        out[:, j, 3 + j] = basis[:, 1]
        out[:, j, 9 + 2 * j] = basis[:, 2]
        out[:, j, 10 + 2 * j] = basis[:, 3]
    out[:n] /= qd_max[None, :, None]
    out[n:] /= qdd_max[None, :, None]
    out = out.reshape(2, 3 * n, 15)
    # both signs, so that one max (no abs) gives max |q'| / qd_max and max |q''| / qdd_max
    return np.ascontiguousarray(np.concatenate([out, -out], axis=1).reshape(12 * n, 15))


def _end_guard(b: np.ndarray, w: np.ndarray, a_s: float) -> Any:
    """The least T (s) from which |b + w T| <= a_s T^2 for every joint (the last axis) and every larger T.

    The end acceleration of a stretched quintic is qdd(T) = (b + w T) / T^2 (``b`` rad, ``w``
    = 12 qd0 rad/s): each sign of ``a_s T^2 -+ (b + w T) >= 0`` holds beyond its quadratic's larger
    root (always, without real roots). One request: ``b``, ``w`` (3,), a float; a batch: (N, 3), (N,).
    """
    out = 0.0
    for s in (1.0, -1.0):
        disc = w * w + 4.0 * a_s * s * b
        root = (s * w + np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a_s)
        out = np.maximum(out, np.where(disc >= 0.0, root, 0.0).max(axis=-1))
    return float(out) if np.ndim(out) == 0 else out


def _silu(x: np.ndarray) -> np.ndarray:
    return x / (1.0 + np.exp(-x))


@dataclass
class NeuralPredictor:
    """A trained MLP regressor (numpy inference).

    Attributes
    ----------
    weights : list of (numpy.ndarray, numpy.ndarray)
        (W (n_in, n_out), b (n_out,)) per layer; hidden layers use ``activation``,
        the last is linear.
    x_mean, x_std, y_mean, y_std : numpy.ndarray
        Normalisation of the features and of the outputs.
    inputs : str
        Feature set, a key of :data:`INPUTS`.
    activation : str
        ``"tanh"`` or ``"silu"``.
    meta : dict
        Metadata (training settings, database and model hashes, validation loss, and the
        trajectory family of the outputs, ``"family"``: ``"quintic"`` where absent; the
        conservative output's calibration, ``meta["stretch"]``, where fitted).
    stretch : bool
        Apply ``meta["stretch"]`` where the checkpoint has one (default True; False: the network's
        own prediction).
    """

    weights: list[tuple[np.ndarray, np.ndarray]]
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray
    inputs: str = "q0,qc"
    activation: str = "tanh"
    meta: dict[str, Any] = field(default_factory=dict)
    name: str = "neural"
    stretch: bool = True

    def __post_init__(self) -> None:
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {list(INPUTS)}; got {self.inputs!r}")
        if not isinstance(self.meta, dict):
            raise ValueError(f"meta must be a dict; got {type(self.meta).__name__}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {list(ACTIVATIONS)}; got {self.activation!r}")
        n_out = make_family(self.family).n_vars
        if self.weights[0][0].shape[0] != INPUTS[self.inputs] or self.weights[-1][0].shape[1] != n_out:
            family = "" if self.family == PAPER_FAMILY else f" of the {self.family} family"
            raise ValueError(
                f"the network maps {self.weights[0][0].shape[0]} features to {self.weights[-1][0].shape[1]} "
                f"outputs; inputs {self.inputs!r} need {INPUTS[self.inputs]} features to {n_out} outputs{family}"
            )
        if self.outputs not in OUTPUTS:
            raise ValueError(f"outputs must be one of {list(OUTPUTS)}; got {self.outputs!r}")
        if self.outputs == "time-scaled" and not make_family(self.family).time_scaled:
            raise ValueError(f"time-scaled outputs are the quintic's C; the network's family is {self.family!r}")
        self._check_arrays()
        if not isinstance(self.meta.get(STRETCH_KEY, {}), dict | type(None)):
            raise ValueError(f"meta['stretch'] must be a JSON object or null; got {self.meta[STRETCH_KEY]!r:.80}")
        self._time_scaled = self.outputs == "time-scaled"
        self._tf_powers = QUINTIC.tf_powers[:-1]  # z_i = C_i tf^k_i: C from z divides by tf^k_i
        self._act = np.tanh if self.activation == "tanh" else _silu
        # fold the input normalisation into the first layer and the output one into the last
        # C order first: the folding products must not depend on how the arrays were made
        layers = [(np.ascontiguousarray(w, dtype=float), np.ascontiguousarray(b, dtype=float)) for w, b in self.weights]
        w0, b0 = layers[0]
        layers[0] = (w0 / self.x_std[:, None], b0 - (self.x_mean / self.x_std) @ w0)
        wl, bl = layers[-1]
        layers[-1] = (wl * self.y_std, bl * self.y_std + self.y_mean)
        self._layers = [(np.ascontiguousarray(w), np.ascontiguousarray(b)) for w, b in layers]
        cal = self.calibration
        self._has_cal = cal is not None
        self._stretching = self.stretch and cal is not None
        self._settle: tuple[float, float, tuple[float, ...]] | None = None
        if cal is not None:
            self._read_calibration(cal)

    def _check_arrays(self) -> None:
        """Raise :class:`ValueError` unless the layers chain and every weight and normalisation is usable.

        Each layer k is (W (n_k, n_k+1), b (n_k+1,)), finite; the feature normalisation
        ``x_mean``, ``x_std`` has the first layer's width and the output one ``y_mean``,
        ``y_std`` the last layer's, finite, with every std > 0 (a zero std divides by zero).
        """
        if not isinstance(self.weights, list | tuple) or len(self.weights) == 0:
            raise ValueError("the network needs at least one layer (weights: a list of (W, b))")
        width = None
        for k, layer in enumerate(self.weights):
            if not (isinstance(layer, list | tuple) and len(layer) == 2):
                raise ValueError(f"layer {k} must be a pair (W, b)")
            w, b = (np.asarray(a) for a in layer)
            if w.dtype.kind not in "iuf" or b.dtype.kind not in "iuf":
                raise ValueError(f"layer {k} is not numeric (dtypes {w.dtype}, {b.dtype})")
            if w.ndim != 2 or b.shape != (w.shape[1],):
                raise ValueError(f"layer {k}: W has shape {w.shape} and b {b.shape}; want (n_in, n_out) and (n_out,)")
            if width is not None and w.shape[0] != width:
                raise ValueError(f"layer {k} takes {w.shape[0]} inputs but layer {k - 1} gives {width} outputs")
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise ValueError(f"layer {k} holds non-finite weights (NaN or inf)")
            width = w.shape[1]
        n_in, n_out = np.shape(self.weights[0][0])[0], width
        for name, n in (("x_mean", n_in), ("x_std", n_in), ("y_mean", n_out), ("y_std", n_out)):
            a = np.asarray(getattr(self, name))
            if a.dtype.kind not in "iuf" or a.shape != (n,):
                raise ValueError(f"{name} must hold {n} numbers (the network's width there); got shape {a.shape}")
            if not np.isfinite(a).all() or (name.endswith("std") and not (a > 0).all()):
                want = "finite and > 0" if name.endswith("std") else "finite"
                raise ValueError(f"{name} must be {want}; got {np.array2string(a, threshold=12)}")

    def _read_calibration(self, cal: dict[str, Any]) -> None:
        """Check ``meta["stretch"]`` and keep what :meth:`predict` needs of it (ValueError naming the problem)."""
        if not (self._time_scaled and self.uses_beta):
            raise ValueError("meta['stretch'] needs a time-scaled quintic network with beta among its inputs")
        grid, ks = np.asarray(cal["beta"], dtype=float), np.asarray(cal["k"], dtype=float)
        ordered = grid.ndim == 1 and len(grid) >= 1 and grid[0] == 0.0 and grid[-1] == 1.0 and np.all(np.diff(grid) > 0)
        if not (ordered and grid.shape == ks.shape and np.all(np.isfinite(ks)) and np.all(ks >= 1.0)):
            raise ValueError(
                f"meta['stretch'] must hold 'beta' (increasing from 0 to 1) and 'k' (each >= 1, as many); got {cal!r}"
            )
        end, a_s = cal.get("end", "stretch" if cal.get("a_s") is not None else None), cal.get("a_s")
        if end not in END_GUARDS:
            raise ValueError(f"meta['stretch']['end'] must be one of {list(END_GUARDS)}; got {end!r}")
        if end is not None and not (isinstance(a_s, float | int) and a_s > 0):
            raise ValueError(f"meta['stretch']['a_s'] must be a positive number; got {a_s!r}")
        u = np.asarray(cal.get("direction", END_DIRECTION), dtype=float)
        if u.shape != (2,) or not abs(6.0 * u[0] + 2.0 * u[1] - 1.0) < 1e-9:
            raise ValueError(f"meta['stretch']['direction'] must be (u2, u3) with 6 u2 + 2 u3 = 1; got {u!r}")
        self._k_grid, self._k_vals = grid, ks
        self._k_list = (tuple(grid.tolist()), tuple(ks.tolist()))
        self._end = end
        self._a_s = 0.0 if end is None or a_s is None else float(a_s)  # rad/s^2; read only with an end guard
        self._u2, self._u3 = float(u[0]), float(u[1])
        kin = cal.get("kinematic")
        self._kin = kin is not None
        if kin is not None:
            qd, qdd = np.asarray(kin["qd_max"], dtype=float), np.asarray(kin["qdd_max"], dtype=float)
            if qd.shape != (3,) or qdd.shape != (3,) or not (np.all(qd > 0) and np.all(qdd > 0)):
                raise ValueError(f"meta['stretch']['kinematic'] needs qd_max and qdd_max, 3 positive each; got {kin!r}")
            self._kin_map = _kin_map(qd, qdd)
            self._kin_from = float(kin.get("from_beta", 0.0))
        self._moving = bool(self.meta.get("moving", True))
        settle = cal.get("settle")
        if settle is not None:
            sk = np.asarray(settle["k"], dtype=float)
            if sk.shape != grid.shape or not (np.all(np.isfinite(sk)) and np.all(sk >= 1.0)):
                raise ValueError(f"meta['stretch']['settle']['k'] must hold {len(grid)} values >= 1; got {settle!r}")
            self._settle = (float(settle["t_max"]), float(settle["dq"]), tuple(sk.tolist()))
            self._k_settle = sk

    @property
    def calibration(self) -> dict[str, Any] | None:
        """The conservative output's calibration (``meta["stretch"]``), None where the checkpoint has none."""
        cal = self.meta.get(STRETCH_KEY)
        return None if cal is None else dict(cal)

    def stretch_of(self, beta: float, settle: bool = False) -> float:
        """k(beta) of the calibration (1 without one): the least stretch of a prediction at ``beta``.

        ``settle``: of a settle request (the calibration's ``settle`` table where it has one).
        """
        if not self._has_cal:
            return 1.0
        grid, ks = self._k_list
        if settle and self._settle is not None:
            ks = self._settle[2]
        if len(grid) == 1:
            return ks[0]
        i = min(bisect.bisect_right(grid, beta), len(grid) - 1)
        lo, hi = grid[i - 1], grid[i]
        return ks[i - 1] + (ks[i] - ks[i - 1]) * (beta - lo) / (hi - lo)

    @property
    def fitted(self) -> bool:
        """Always True (a network is used as loaded)."""
        return True

    @property
    def family(self) -> str:
        """The trajectory family of the outputs (``meta["family"]``; ``"quintic"`` where absent)."""
        return str(self.meta.get("family", "quintic"))

    @property
    def outputs(self) -> str:
        """What the network's outputs are (``meta["outputs"]``, a key of :data:`OUTPUTS`; ``"params"`` where absent)."""
        return str(self.meta.get("outputs", "params"))

    # ------------------------------------------------------------------ inference
    @property
    def uses_beta(self) -> bool:
        """Whether beta is an input (:data:`BETA_INPUTS`): then :meth:`predict` needs ``beta``."""
        return self.inputs in BETA_INPUTS

    def features(self, q0: Any, qc: Any, qd0: Any = None, t_max: Any = None, beta: Any = None) -> np.ndarray:
        """The feature matrix (N, n_features) of requests (rad, rad/s, s, -)."""
        a = np.atleast_2d(as_vectors(q0, "q0"))
        c = np.atleast_2d(as_vectors(qc, "qc"))
        if a.shape != c.shape:
            raise ValueError(f"q0 and qc must have the same shape; got {a.shape} and {c.shape}")
        if self.inputs == "q0,qc":
            return np.hstack([a, c])
        v = np.zeros_like(a) if qd0 is None else np.broadcast_to(np.atleast_2d(as_vectors(qd0, "qd0")), a.shape)
        t = np.broadcast_to(np.asarray(T_MAX if t_max is None else t_max, dtype=float).reshape(-1, 1), (len(a), 1))
        if not self.uses_beta:
            return np.hstack([a, v, c, t])
        b = np.asarray(self._beta(beta), dtype=float)
        if b.ndim == 1 and len(b) != len(a):
            raise ValueError(f"beta must be one number or one per request ({len(a)}); got {len(b)} values")
        return np.hstack([a, v, c, t, np.broadcast_to(b.reshape(-1, 1), (len(a), 1))])

    def _beta(self, beta: Any) -> Any:
        """``beta`` as a float (one number) or a float array ((N,)), each in [0, 1]; ValueError naming it otherwise."""
        if isinstance(beta, float | int) and 0.0 <= beta <= 1.0:  # the hot path: one request's beta
            return float(beta)
        if beta is None:
            raise ValueError(
                f"beta is an input of this network (inputs {self.inputs!r}): pass beta, a number in [0, 1] "
                "or one per request (e.g. beta=problem.beta)"
            )
        try:
            if isinstance(beta, str | bytes):
                raise TypeError("a string is not a number")
            b = np.asarray(beta, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"beta must be a number in [0, 1] or an (N,) array of them; got {beta!r}") from exc
        if b.ndim > 1 or b.size == 0 or not (np.isfinite(b).all() and (b >= 0.0).all() and (b <= 1.0).all()):
            raise ValueError(f"beta must be a number in [0, 1] or an (N,) array of them; got {beta!r}")
        return b

    def predict(self, q0: Any, qc: Any, qd0: Any = None, t_max: Any = None, beta: Any = None) -> np.ndarray:
        """Predicted parameters of one input, (n,), or of a batch, (N, n), tf last.

        See :class:`~planners.predictors.base.Predictor`; n is the length of :attr:`family`
        (7, the paper's C, for the quintic).

        ``qd0`` (rad/s, default zero) and ``t_max`` (s, default :data:`hfm_env.settings.T_MAX`)
        are inputs of the re-planning networks; ``t_max`` also clips tf to [``TF_MIN``, t_max].
        ``beta`` (-, in [0, 1]; one number, or (N,) for a batch) is an input of the networks
        trained over beta (:attr:`uses_beta`), which raise ``ValueError`` without it; the
        others ignore it (they predict for their database's beta only, see
        :func:`planners.domain.domain_of`).
        """
        if t_max is not None and not (isinstance(t_max, float) and 0.0 < t_max < math.inf):  # one number: valid
            t_max = positive_array(t_max, "t_max", "s")
        if self.uses_beta:
            beta = self._beta(beta)
        try:
            one = np.ndim(q0) == 1
        except ValueError:  # a ragged sequence: features() names it
            one = False
        if one:  # the hot path: no validation beyond shapes, no allocation of batches
            x = self._one_features(q0, qc, qd0, t_max, beta)
        else:
            x = self.features(q0, qc, qd0, t_max, beta)
        h = x
        for w, b in self._layers[:-1]:
            h = self._act(h @ w + b)
        w, b = self._layers[-1]  # linear
        h = h @ w + b
        hi = T_MAX if t_max is None else t_max
        if one:
            h[-1] = min(max(h[-1], TF_MIN), float(hi))
            if self._stretching:
                beta_f, t = float(beta), float(hi)
                st = self._settle
                settle = bool(st is not None and t <= st[0] and float(np.abs(x[6:9] - x[0:3]).max()) < st[1])
                self._conserve(h, x, self.stretch_of(beta_f, settle), t, self._kin and beta_f >= self._kin_from)
            if self._time_scaled:  # Quintic.to_params in fewer array operations
                h[:-1] /= h[-1] ** self._tf_powers
            return h
        hi = np.broadcast_to(np.asarray(hi, dtype=float), (len(h),))
        h[:, -1] = np.clip(h[:, -1], TF_MIN, hi)
        if self._stretching:
            k = np.interp(x[:, 10], self._k_grid, self._k_vals)
            if self._settle is not None:
                st = (x[:, 9] <= self._settle[0]) & (np.abs(x[:, 6:9] - x[:, 0:3]).max(axis=1) < self._settle[1])
                k[st] = np.interp(x[st, 10], self._k_grid, self._k_settle)
            self._conserve_batch(h, x, k, hi)
        if self._time_scaled:
            h[:, :-1] /= h[:, -1:] ** self._tf_powers
        return h

    # ------------------------------------------------------------------ the conservative output
    def _conserve(self, z: np.ndarray, x: np.ndarray, k: float, hi: float, kin: bool) -> None:
        """Make one time-scaled prediction ``z`` (7,; in place) of features ``x`` (11,) conservative.

        Stretched by ``k``; the end acceleration brought within a_s (:data:`END_GUARDS`); then,
        with the kinematic guard (``kin``: the calibration has one and beta is at least its
        ``from_beta``), stretched further until the sampled joint speed and acceleration
        peaks are within their limits (the end guard applied again); tf at most ``hi``.
        """
        z[-1] = self._stretched_tf(z, x, k, hi)
        if self._end == "project":
            self._project_end(z, x)
        if kin:
            t = min(self._kinematic_tf(z, x), hi)
            if t > z[-1]:
                z[-1] = t
                if not self._moving:  # at rest a slower run only lowers the end acceleration
                    return
                if self._end == "project":
                    self._project_end(z, x)
                elif self._end == "stretch":
                    z[-1] = self._stretched_tf(z, x, 1.0, hi)

    def _conserve_batch(self, z: np.ndarray, x: np.ndarray, k: np.ndarray, hi: np.ndarray) -> None:
        """:meth:`_conserve` of a batch: ``z`` (N, 7; in place), ``x`` (N, 11), ``k`` and ``hi`` (N,)."""
        z[:, -1] = self._stretched_tfs(z, x, k, hi)
        if self._end == "project":
            self._project_end(z, x)
        if self._kin:
            t = np.minimum(self._kinematic_tf(z, x), hi)
            more = (t > z[:, -1]) & (x[:, 10] >= self._kin_from)
            if more.any():
                z[more, -1] = t[more]
                if self._end == "project":
                    self._project_end(z, x)
                elif self._end == "stretch":
                    z[:, -1] = self._stretched_tfs(z, x, np.ones(len(z)), hi)

    def _kinematic_tf(self, z: np.ndarray, x: np.ndarray) -> Any:
        """The least tf (s) at which the sampled |qd| and |qdd| of the shape ``z`` ((7,) or (N, 7)) are within limits.

        In normalised time s = t / tf, q'(s) and q''(s) are linear in (qc - q0, qd0 tf, a2, a3)
        (:func:`_kin_basis`, on :data:`KIN_SAMPLES` values of s); qd = q' / tf and qdd = q'' / tf^2,
        so tf >= max |q'| / qd_max and tf^2 >= max |q''| / qdd_max (exact for starts at rest, the
        qd0 tf term taken at the current tf otherwise), times 1 + :data:`KIN_MARGIN` for the sampling.
        """
        m = 6 * KIN_SAMPLES
        if z.ndim == 1:
            u = np.concatenate((x[:9], z[:6]))
            if self._moving:  # a network at rest has qd0 = 0
                u[3:6] *= z[6]
            t_qd, t_qdd2 = (self._kin_map @ u).reshape(2, m).max(axis=1).tolist()
            return max(t_qd, math.sqrt(max(t_qdd2, 0.0))) * (1.0 + KIN_MARGIN)
        u = np.concatenate((x[:, :9], z[:, :6]), axis=1)
        u[:, 3:6] *= z[:, 6:7]
        r = (u @ self._kin_map.T).reshape(len(u), 2, m).max(axis=2)
        return np.maximum(r[:, 0], np.sqrt(np.maximum(r[:, 1], 0.0))) * (1.0 + KIN_MARGIN)

    def _stretched_tf(self, z: np.ndarray, x: np.ndarray, k: float, hi: float) -> float:
        """The tf of one time-scaled prediction ``z`` (7,) of features ``x`` (11,) stretched by ``k`` (end guard
        ``"stretch"`` included), at most ``hi``."""
        tf = z[-1] * k
        if self._end == "stretch":
            # qdd(tf) tf^2 = b + 12 qd0 tf, b = 6 a2 + 2 a3 - 20 (qc - q0), per joint
            a2, a3, _ = QUINTIC.split(z)  # views of the interleaved (a2, a3) per joint
            b = 6.0 * a2 + 2.0 * a3 - 20.0 * (x[6:9] - x[0:3])
            w = 12.0 * x[3:6]
            if float(np.abs(b + w * tf).max()) > self._a_s * tf * tf:
                tf = max(tf, _end_guard(b, w, self._a_s))
        return min(tf, hi)

    def _project_end(self, z: np.ndarray, x: np.ndarray) -> None:
        """Move the shape (a2, a3) of time-scaled predictions ``z`` ((7,) or (N, 7); in place) onto |qdd(tf)| <= a_s.

        Per joint, the end acceleration's excess e (qdd(tf) tf^2 = 6 a2 + 2 a3 - 20 (qc - q0) + 12 qd0 tf,
        beyond +-a_s tf^2) is removed along (u2, u3) (6 u2 + 2 u3 = 1; default the least change,
        (6, 2) / 40): a2 -= u2 e, a3 -= u3 e. Joints within the bound are untouched.
        """
        a2, a3, _ = QUINTIC.split(z)  # views of the interleaved (a2, a3) per joint: written in place
        if z.ndim == 1:  # one request: float arithmetic, fewer array calls
            a2l, a3l, xl = a2.tolist(), a3.tolist(), x.tolist()
            tf = float(z[-1])
            lim = self._a_s * (1.0 - 1e-9) * tf * tf
            for j in range(3):
                e = 6.0 * a2l[j] + 2.0 * a3l[j] - 20.0 * (xl[6 + j] - xl[j]) + 12.0 * xl[3 + j] * tf
                over = e - lim if e > lim else (e + lim if e < -lim else 0.0)
                if over:
                    a2[j] = a2l[j] - self._u2 * over
                    a3[j] = a3l[j] - self._u3 * over
            return
        tf_col = z[:, -1:]
        e = 6.0 * a2 + 2.0 * a3 - 20.0 * (x[:, 6:9] - x[:, 0:3]) + 12.0 * x[:, 3:6] * tf_col
        lim = (self._a_s * (1.0 - 1e-9)) * tf_col * tf_col
        over = e - np.clip(e, -lim, lim)
        a2 -= self._u2 * over
        a3 -= self._u3 * over

    def _stretched_tfs(self, z: np.ndarray, x: np.ndarray, k: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:meth:`_stretched_tf` of a batch: ``z`` (N, 7), ``x`` (N, 11), ``k`` and ``hi`` (N,)."""
        tf = z[:, -1] * k
        if self._end == "stretch":
            a2, a3, _ = QUINTIC.split(z)
            b = 6.0 * a2 + 2.0 * a3 - 20.0 * (x[:, 6:9] - x[:, 0:3])
            w = 12.0 * x[:, 3:6]
            bad = np.abs(b + w * tf[:, None]).max(axis=1) > self._a_s * tf * tf
            if bad.any():
                tf[bad] = np.maximum(tf[bad], _end_guard(b[bad], w[bad], self._a_s))
        return np.minimum(tf, hi)

    def _one_features(self, q0: Any, qc: Any, qd0: Any, t_max: Any, beta: Any = None) -> np.ndarray:
        replan = self.inputs != "q0,qc"
        try:
            a, c = np.asarray(q0, dtype=float), np.asarray(qc, dtype=float)
            v = np.asarray(qd0, dtype=float) if replan and qd0 is not None else np.zeros(3)
        except (TypeError, ValueError, OverflowError):
            self.features(q0, qc, qd0, t_max, beta)  # raises, naming the argument
            raise
        if a.shape != (3,) or c.shape != (3,):
            raise ValueError(f"q0 and qc must have shape (3,); got {a.shape} and {c.shape}")
        if v.shape != (3,):
            raise ValueError(f"qd0 must have shape (3,); got {v.shape}")
        if not replan:
            x = np.concatenate([a, c])
        elif self.uses_beta:
            if np.ndim(beta) != 0:
                raise ValueError(f"beta of one request must be one number in [0, 1]; got shape {np.shape(beta)}")
            x = np.concatenate([a, v, c, [T_MAX if t_max is None else float(t_max), float(beta)]])
        else:
            x = np.concatenate([a, v, c, [T_MAX if t_max is None else float(t_max)]])
        if not np.isfinite(x).all():
            self.features(q0, qc, qd0, t_max, beta)  # raises, naming the non-finite argument
            raise ValueError(f"q0, qc and qd0 must be finite; got {q0!r}, {qc!r}, {qd0!r}")
        return x

    # ------------------------------------------------------------------ files
    def save(self, path: str | pathlib.Path) -> pathlib.Path:
        """Write the checkpoint (``.safetensors``, metadata in its header)."""
        from safetensors.numpy import save

        path = pathlib.Path(path)
        tensors = {}
        for k, (w, b) in enumerate(self.weights):
            tensors[f"layer{k}.weight"] = np.ascontiguousarray(w, dtype=np.float32)
            tensors[f"layer{k}.bias"] = np.ascontiguousarray(b, dtype=np.float32)
        header = {
            **self.meta,
            "format": CHECKPOINT_FORMAT,
            "inputs": self.inputs,
            "activation": self.activation,
            "layers": len(self.weights),
            **{key: getattr(self, key).tolist() for key in ("x_mean", "x_std", "y_mean", "y_std")},
        }
        blob = save(tensors, metadata={"hfm": strict_json.dumps(header, sort_keys=True)})
        atomic_write(path, lambda fh: fh.write(blob))  # with the usual permissions
        return path

    @classmethod
    def load(cls, path: str | pathlib.Path, params: HFMParams | None = None, stretch: bool = True) -> NeuralPredictor:
        """Read a checkpoint; refuse one trained for another robot model or limits.

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.safetensors`` file.
        params : HFMParams, optional
            The model it must match (default: the shipped one).
        stretch : bool
            Apply the checkpoint's conservative output (``meta["stretch"]``) where it has one
            (default True).

        Raises
        ------
        ValueError
            Naming the file: a missing or unreadable file, metadata that is not a JSON object
            or does not match the model, layers that do not match the tensors or do not chain,
            normalisations of the wrong size, non-finite weights, or a zero std.
        """
        from safetensors import safe_open

        from hfm_env.model import limits_hash

        path = pathlib.Path(path)
        if not path.is_file():
            raise ValueError(f"checkpoint {str(path)!r} does not exist")
        try:
            with safe_open(str(path), framework="numpy") as f:
                raw = (f.metadata() or {}).get("hfm")
                tensors = {k: f.get_tensor(k) for k in f.keys()}
        except Exception as exc:  # safetensors raises its own error types
            raise ValueError(f"checkpoint {str(path)!r} is not a readable safetensors file ({exc})") from exc
        where = f"checkpoint {str(path)!r}"
        if raw is None:
            raise ValueError(f"{where} lacks the 'hfm' metadata")
        meta = read_meta(raw, where, "'hfm' metadata")
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{where} has format {meta.get('format')!r}; want {CHECKPOINT_FORMAT}")
        want = limits_hash(params or default_params())
        if meta.get("model") != want:
            raise ValueError(
                f"{where} was trained for model {meta.get('model')!r}, not this one ({want!r}): "
                "retrain it with hfm train-regressor"
            )
        missing = [k for k in ("layers", "inputs", "activation", "x_mean", "x_std", "y_mean", "y_std") if k not in meta]
        if missing:
            raise ValueError(f"{where}: its metadata lacks {missing}")
        n = meta["layers"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"{where}: its metadata's 'layers' must be an integer >= 1; got {n!r}")
        names = [f"layer{k}.{part}" for k in range(n) for part in ("weight", "bias")]
        absent = [k for k in names if k not in tensors]
        if absent:
            raise ValueError(
                f"{where}: its metadata says {n} layers but the file lacks the tensors {absent[:4]}"
                f"{' ...' if len(absent) > 4 else ''} (it holds {len(tensors)} tensors)"
            )
        extra = sorted(set(tensors) - set(names))
        if extra:
            raise ValueError(f"{where}: it holds tensors outside its {n} layers: {extra[:4]}")
        weights = [
            (tensors[f"layer{k}.weight"].astype(float), tensors[f"layer{k}.bias"].astype(float)) for k in range(n)
        ]
        norms: dict[str, Any] = {}
        for key in ("x_mean", "x_std", "y_mean", "y_std"):
            try:
                norms[key] = np.asarray(meta.pop(key), dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{where}: its metadata's {key} must be a list of numbers ({exc})") from None
        try:
            return cls(
                weights, **norms, inputs=meta["inputs"], activation=meta["activation"], meta=meta, stretch=stretch
            )
        except (ValueError, TypeError, KeyError, IndexError, AttributeError) as exc:
            # the network's own checks, and those of its calibration (meta["stretch"])
            raise ValueError(f"{where}: {exc}") from exc
