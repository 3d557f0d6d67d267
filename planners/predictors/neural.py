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
  on a database sampled over beta (:mod:`training.data.beta`): one network for every beta
  in [0, 1]; :meth:`NeuralPredictor.predict` then needs ``beta``.

Outputs: the parameters of the trajectory family of the database it was trained on
(the checkpoint's ``meta["family"]``, ``"quintic"`` where absent, as in the shipped
checkpoints): the paper's C (c2_1, c3_1, c2_2, c3_2, c2_3, c3_3, tf) for the quintic,
that family's parameter vector otherwise (e.g. 16 numbers for ``"spline"``), SI, with tf
(the last) clipped to [``TF_MIN``, t_max]. A network whose ``meta["outputs"]`` is
``"time-scaled"`` (:data:`OUTPUTS`; the beta network) gives (c2_j tf^2, c3_j tf^3, tf): the
motion's shape in normalised time and its duration; :meth:`NeuralPredictor.predict` returns C,
dividing by the clipped tf (a tf clipped to t_max keeps the predicted shape).
"""

from __future__ import annotations

import json
import math
import os
import pathlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from hfm_checkpoints import path as checkpoint

from hfm_env import strict_json
from hfm_env.spec import T_MAX, TF_MIN
from hfm_env.validate import as_vectors, positive_array
from hfm_env.model import HFMParams, default_params
from hfm_env.trajectory import QUINTIC, make_family

#: feature sets and their sizes
INPUTS = {"q0,qc": 6, "q0,qd0,qc,t_max": 10, "q0,qd0,qc,t_max,beta": 11}
#: the feature sets that hold beta (-): predict() needs it
BETA_INPUTS = ("q0,qd0,qc,t_max,beta",)
#: what the network's last layer gives (checkpoint ``meta["outputs"]``): ``"params"``, the parameters
#: themselves; ``"time-scaled"`` (quintic only), the quintic's scaled vector z = (c2_j tf^2, c3_j tf^3, tf)
#: (:meth:`hfm_env.trajectory.Quintic.from_params`; rad: the motion's shape in normalised time
#: s = t / tf, which varies little with tf), and tf
OUTPUTS = ("params", "time-scaled")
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
        trajectory family of the outputs, ``"family"``: ``"quintic"`` where absent).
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

    def __post_init__(self) -> None:
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {list(INPUTS)}; got {self.inputs!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {list(ACTIVATIONS)}; got {self.activation!r}")
        n_out = make_family(self.family).n_vars
        if self.weights[0][0].shape[0] != INPUTS[self.inputs] or self.weights[-1][0].shape[1] != n_out:
            family = "" if self.family == "quintic" else f" of the {self.family} family"
            raise ValueError(
                f"the network maps {self.weights[0][0].shape[0]} features to {self.weights[-1][0].shape[1]} "
                f"outputs; inputs {self.inputs!r} need {INPUTS[self.inputs]} features to {n_out} outputs{family}"
            )
        if self.outputs not in OUTPUTS:
            raise ValueError(f"outputs must be one of {list(OUTPUTS)}; got {self.outputs!r}")
        if self.outputs == "time-scaled" and self.family != "quintic":
            raise ValueError(f"time-scaled outputs are the quintic's C; the network's family is {self.family!r}")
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

        ``qd0`` (rad/s, default zero) and ``t_max`` (s, default :data:`hfm_env.spec.T_MAX`)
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
        last = len(self._layers) - 1
        for k, (w, b) in enumerate(self._layers):
            h = h @ w + b
            if k < last:
                h = self._act(h)
        hi = T_MAX if t_max is None else t_max
        if one:
            h[-1] = min(max(h[-1], TF_MIN), float(hi))
            if self._time_scaled:  # Quintic.to_params in fewer array operations
                h[:-1] /= h[-1] ** self._tf_powers
            return h
        h[:, -1] = np.clip(h[:, -1], TF_MIN, np.broadcast_to(np.asarray(hi, dtype=float), (len(h),)))
        if self._time_scaled:
            h[:, :-1] /= h[:, -1:] ** self._tf_powers
        return h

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
        from safetensors.numpy import save_file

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
            "x_mean": self.x_mean.tolist(),
            "x_std": self.x_std.tolist(),
            "y_mean": self.y_mean.tolist(),
            "y_std": self.y_std.tolist(),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        save_file(tensors, str(tmp), metadata={"hfm": strict_json.dumps(header, sort_keys=True)})
        mask = os.umask(0)  # safetensors writes 0600; give the file the usual permissions
        os.umask(mask)
        tmp.chmod(0o666 & ~mask)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | pathlib.Path, params: HFMParams | None = None) -> NeuralPredictor:
        """Read a checkpoint; refuse one trained for another robot model or limits.

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.safetensors`` file.
        params : HFMParams, optional
            The model it must match (default: the shipped one).

        Raises
        ------
        ValueError
            A missing or unreadable file, or metadata that does not match the model.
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
        if raw is None:
            raise ValueError(f"checkpoint {str(path)!r} lacks the 'hfm' metadata")
        meta = json.loads(raw)
        if meta.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"checkpoint {str(path)!r} has format {meta.get('format')!r}; want {CHECKPOINT_FORMAT}")
        want = limits_hash(params or default_params())
        if meta.get("model") != want:
            raise ValueError(
                f"checkpoint {str(path)!r} was trained for model {meta.get('model')!r}, not this one ({want!r}): "
                "retrain it with hfm train-regressor"
            )
        n = int(meta["layers"])
        weights = [
            (tensors[f"layer{k}.weight"].astype(float), tensors[f"layer{k}.bias"].astype(float)) for k in range(n)
        ]
        extra = {k: v for k, v in meta.items() if k not in ("x_mean", "x_std", "y_mean", "y_std")}
        return cls(
            weights=weights,
            x_mean=np.array(meta["x_mean"]),
            x_std=np.array(meta["x_std"]),
            y_mean=np.array(meta["y_mean"]),
            y_std=np.array(meta["y_std"]),
            inputs=meta["inputs"],
            activation=meta["activation"],
            meta=extra,
        )
