"""``hfm train-regressor``: fit the neural regressor (PyTorch MLP) to a database of optima.

Data: the verified entries of a paper database (``hfm build-db``; features
(q0, qc)), of a re-planning database (``training.data.replan``; features
(q0, qd0, qc, t_max)) or of a database sampled over beta (``hfm build-beta-db``,
``training.data.beta_db``; features (q0, qd0, qc, t_max, beta): one network for every
beta). Features and outputs (the optima's parameters in the database's
trajectory family: the paper's C for the quintic) are standardised;
the loss is the mean squared error of the standardised outputs. A seeded
split holds out ``val_frac`` of the entries; Adam with mini-batches, early
stopping on the validation loss (the best epoch's weights are kept). On the
CPU a fixed seed gives the same network (deterministic algorithms, one
thread). The result is saved as a ``safetensors`` checkpoint with JSON
metadata (:class:`planners.predictors.neural.NeuralPredictor`), the database's family among it.
"""

from __future__ import annotations

import hashlib
import pathlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hfm_env.model import limits_hash
from hfm_env.trajectory import QUINTIC, make_family
from planners.database import Database, ReplanDatabase, load_any
from planners.predictors.neural import OUTPUTS, NeuralPredictor
from training.config import option, widths
from training.seeds import REGRESSOR_SEED


def samples_beta(db: Database | ReplanDatabase) -> bool:
    """Whether the database's beta varies by design: it was sampled over beta (``meta["kind"] == "beta"``).

    Only such a database teaches a network the dependence on beta: ``hfm build-beta-db`` (at rest)
    and ``hfm build-replan-db --beta-range`` (re-planning requests, beta drawn per request). The
    re-planning database of one beta also holds two betas (the env's, and 0 for the settle
    requests), but its network is built for the env's beta and keeps the features (q0, qd0, qc, t_max).
    """
    from training.data.beta_db import is_beta_database

    return isinstance(db, ReplanDatabase) and is_beta_database(db)


def dataset(db: Database | ReplanDatabase) -> tuple[np.ndarray, np.ndarray, str]:
    """Features X (N, d), outputs Y (N, n) of the verified entries (n: the family's length), and the feature set.

    The feature set: ``"q0,qd0,qc,t_max,beta"`` (11) for a database sampled over beta
    (:func:`samples_beta`), ``"q0,qd0,qc,t_max"`` (10) for a re-planning database,
    ``"q0,qc"`` (6) for the paper's grid.
    """
    if isinstance(db, ReplanDatabase):
        ok = db.valid
        if samples_beta(db):
            x = np.hstack([db.q0, db.qd0, db.qc, db.t_max[:, None], db.beta[:, None]])[ok]
            return x, db.params[ok], "q0,qd0,qc,t_max,beta"
        x = np.hstack([db.q0, db.qd0, db.qc, db.t_max[:, None]])[ok]
        return x, db.params[ok], "q0,qd0,qc,t_max"
    i, j = np.nonzero(db.valid)
    return np.hstack([db.q0[i], db.qc[j]]), db.params[i, j], "q0,qc"


def time_scale(params: np.ndarray) -> np.ndarray:
    """Quintic C (N, 7) -> the ``"time-scaled"`` outputs z = (c2_j tf^2, c3_j tf^3, tf) (rad, rad, s).

    The quintic's scaled vector (:meth:`hfm_env.trajectory.Quintic.from_params`).
    """
    return QUINTIC.from_params(params)


def _outputs(db: Database | ReplanDatabase, outputs: str | None, y: np.ndarray) -> tuple[str, np.ndarray]:
    """The outputs setting of :func:`train` (its default resolved) and the training targets for it."""
    if outputs is None:
        outputs = "time-scaled" if samples_beta(db) and make_family(db.family).time_scaled else "params"
    if outputs not in OUTPUTS:
        raise ValueError(f"outputs must be one of {list(OUTPUTS)}; got {outputs!r}")
    if outputs == "params":
        return outputs, y
    if not make_family(db.family).time_scaled:
        raise ValueError(f"time-scaled outputs are the quintic's C; the database's family is {db.family!r}")
    return outputs, time_scale(y)


def _objective_meta(db: Database | ReplanDatabase, inputs: str) -> dict[str, Any]:
    """The objective (and, for rest-to-rest inputs, the bound) the database's optima are for.

    A network of one beta records ``beta``; one with beta among its inputs records the
    intervals its database was sampled over (``beta_range``, ``t_max_range``) and whether its
    starts move (``moving``); ``t_max`` where it is not an input.
    """
    out: dict[str, Any] = {}
    if "beta" in inputs.split(","):
        assert isinstance(db, ReplanDatabase)
        out["beta_range"] = [float(v) for v in db.meta["beta_range"]]
        out["t_max_range"] = [float(v) for v in db.meta["t_max_range"]]
        out["moving"] = bool(np.any(db.qd0 != 0.0))
    else:
        out["beta"] = float(db.meta["beta"])
    if "t_max" not in inputs:
        out["t_max"] = float(db.meta["t_max"])
    return out


#: the settle requests of a re-planning database (:func:`settle_rows`): t_max at most this (s) ...
SETTLE_T_MAX = 0.3
#: ... and every joint within this of its goal (rad)
SETTLE_DQ = 0.05


def settle_rows(x: np.ndarray, inputs: str) -> np.ndarray:
    """Which rows of the features ``x`` (:func:`dataset`) are settle requests (the arm at its goal, t_max 0.3 s)."""
    if "t_max" not in inputs:
        return np.zeros(len(x), dtype=bool)
    dq = np.abs(x[:, 6:9] - x[:, 0:3]).max(axis=1)
    return (x[:, 9] <= SETTLE_T_MAX + 1e-9) & (dq < SETTLE_DQ)


def _loss_weights(x: np.ndarray, inputs: str, tr: np.ndarray, settle_weight: float) -> np.ndarray:
    """Per-row loss weights: ``settle_weight`` on the settle rows, 1 elsewhere, scaled to mean 1 over ``tr``."""
    if not (settle_weight > 0.0 and np.isfinite(settle_weight)):
        raise ValueError(f"settle_weight must be a positive number; got {settle_weight!r}")
    w = np.ones(len(x))
    w[settle_rows(x, inputs)] = settle_weight
    return w / w[tr].mean()


def file_hash(path: str | pathlib.Path) -> str:
    """SHA-256 (first 20 hex digits) of a file."""
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()[:20]


@dataclass(frozen=True)
class RegressorConfig:
    """``hfm train-regressor``'s settings.

    Attributes
    ----------
    db : str or pathlib.Path
        Database file (paper or re-planning).
    seed : int
        Seed of the split, the initialisation and the batches.
    activation : {"tanh", "silu"}
        Hidden activation.
    lr : float
        Adam learning rate (halved on validation plateaus).
    batch : int
        Mini-batch size.
    val_frac : float
        Share of the entries held out for validation, in (0, 0.5].
    weight_decay : float
        Adam weight decay.
    progress : bool
        Show a tqdm progress bar.
    outputs : {"params", "time-scaled"}, optional
        What the network learns (:data:`planners.predictors.neural.OUTPUTS`): the parameters,
        or (quintic only) C with c2_j scaled by tf^2 and c3_j by tf^3 (the motion's shape in
        normalised time). Default: ``"time-scaled"`` for a database sampled over beta (its tf
        spans 0.25-3 s, so C spans two orders of magnitude while the shape varies little),
        ``"params"`` otherwise (the shipped networks of one beta).
    settle_weight : float
        Weight, in the training and validation losses, of the re-planning database's settle
        requests (:func:`settle_rows`: t_max at most :data:`SETTLE_T_MAX`, the arm within
        :data:`SETTLE_DQ` of its goal), the others 1 (default 1: the plain mean squared error).
        Their motions are a hundred times smaller than the approaches', so an error the loss
        hardly sees is large for them.
    """

    db: str | pathlib.Path = option(
        help="database (.npz from hfm build-db, build-replan-db or build-beta-db)", required=True
    )
    out: str | pathlib.Path | None = option(None, "checkpoint to write (.safetensors)", required=True)
    epochs: int = option(3000, "largest number of epochs (default %(default)s)")
    seed: int = option(REGRESSOR_SEED, "seed of the split, initialisation and batches (default %(default)s)")
    hidden: tuple[int, ...] = option((128, 128), "hidden widths (default 128,128)", type=widths, nargs=None)
    patience: int = option(200, "early-stopping patience in epochs (default %(default)s)")
    lr: float = option(3e-3, "Adam learning rate (default 3e-3)")
    settle_weight: float = option(
        1.0, "loss weight of a re-planning database's settle requests (t_max 0.3 s, at the goal; default 1)"
    )
    activation: str = "tanh"
    batch: int = 256
    val_frac: float = 0.1
    weight_decay: float = 0.0
    progress: bool = True
    outputs: str | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.val_frac <= 0.5:
            raise ValueError(f"val_frac must be in (0, 0.5]; got {self.val_frac!r}")
        if self.epochs < 1 or self.batch < 1 or self.patience < 1:
            raise ValueError(
                "epochs, batch and patience must be integers in [1, inf); "
                f"got {self.epochs}, {self.batch}, {self.patience}"
            )
        if self.activation not in ("tanh", "silu"):
            raise ValueError(f"activation must be one of ['tanh', 'silu']; got {self.activation!r}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"--hidden must be comma-separated widths >= 1; got {self.hidden!r}")


def _data(config: RegressorConfig) -> dict[str, Any]:
    """Set-up: the database's features and outputs, the seeded split and the standardisation."""
    db = load_any(config.db)
    x, y, inputs = dataset(db)
    outputs, y = _outputs(db, config.outputs, y)
    n = len(x)
    if n < 10:
        raise ValueError(f"database {str(config.db)!r} has {n} verified entries; training needs at least 10")
    perm = np.random.default_rng(config.seed).permutation(n)
    n_val = max(1, round(config.val_frac * n))
    val, tr = perm[:n_val], perm[n_val:]
    x_sd = x[tr].std(axis=0)
    # a constant feature (qd0 of a database of rest starts) is centred, not scaled: its weights stay finite
    norm = {
        "x_mean": x[tr].mean(axis=0),
        "x_std": np.where(x_sd > 0.0, x_sd + 1e-8, 1.0),
        "y_mean": y[tr].mean(axis=0),
        "y_std": y[tr].std(axis=0) + 1e-8,
    }
    return {"db": db, "x": x, "y": y, "inputs": inputs, "outputs": outputs, "tr": tr, "val": val, "norm": norm}


def _fit(config: RegressorConfig, data: dict[str, Any]) -> dict[str, Any]:
    """Run: Adam on the standardised data, one thread, deterministic; the best epoch's float32 weights."""
    import torch
    from tqdm import tqdm

    x, y, tr, val, norm = data["x"], data["y"], data["tr"], data["val"], data["norm"]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    deterministic = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(config.seed)
        act = torch.nn.Tanh if config.activation == "tanh" else torch.nn.SiLU
        widths = [x.shape[1], *config.hidden, y.shape[1]]
        layers: list[Any] = []
        for k in range(len(widths) - 1):
            layers.append(torch.nn.Linear(widths[k], widths[k + 1]))
            if k < len(widths) - 2:
                layers.append(act())
        net = torch.nn.Sequential(*layers)
        xs = torch.tensor((x - norm["x_mean"]) / norm["x_std"], dtype=torch.float32)
        ys = torch.tensor((y - norm["y_mean"]) / norm["y_std"], dtype=torch.float32)
        xt, yt, xv, yv = xs[tr], ys[tr], xs[val], ys[val]
        w_all = torch.tensor(_loss_weights(x, data["inputs"], tr, config.settle_weight), dtype=torch.float32)[:, None]
        wt, wv = w_all[tr], w_all[val]
        opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=config.patience // 4)
        gen = torch.Generator().manual_seed(config.seed)
        best, best_epoch, best_state = float("inf"), -1, None
        history: list[tuple[float, float]] = []
        t0 = time.perf_counter()
        desc = f"train regressor ({len(tr)} / {len(val)})"
        bar = tqdm(range(config.epochs), desc=desc, disable=not config.progress, leave=False)
        for epoch in bar:
            net.train()
            order = torch.randperm(len(tr), generator=gen)
            total = 0.0
            for k in range(0, len(tr), config.batch):
                idx = order[k : k + config.batch]
                opt.zero_grad()
                loss = torch.mean(wt[idx] * (net(xt[idx]) - yt[idx]) ** 2)
                loss.backward()
                opt.step()
                total += loss.detach().item() * len(idx)
            net.eval()
            with torch.no_grad():
                v = float(torch.mean(wv * (net(xv) - yv) ** 2))
            history.append((total / len(tr), v))
            sched.step(v)
            if v < best:
                best, best_epoch = v, epoch
                best_state = {k: t.detach().clone() for k, t in net.state_dict().items()}
            bar.set_postfix(train=f"{total / len(tr):.4f}", val=f"{v:.4f}", best=f"{best:.4f}")
            if epoch - best_epoch >= config.patience:
                break
        bar.close()
        if best_state is None:
            raise ValueError(f"training diverged (validation loss {history[-1][1]!r}); lower lr = {config.lr!r}")
        net.load_state_dict(best_state)
        weights = [
            (
                m.weight.detach().numpy().T.astype(np.float32).astype(float),
                m.bias.detach().numpy().astype(np.float32).astype(float),
            )
            for m in net
            if isinstance(m, torch.nn.Linear)
        ]
    finally:
        torch.use_deterministic_algorithms(deterministic)
        torch.set_num_threads(threads)
    return {
        "weights": weights,
        "train_loss": [h[0] for h in history],
        "val_loss": [h[1] for h in history],
        "best_epoch": best_epoch,
        "best_val_loss": best,
        "epochs_run": len(history),
        "n_train": len(tr),
        "n_val": len(val),
        "seconds": time.perf_counter() - t0,
    }


def _predictor(config: RegressorConfig, data: dict[str, Any], rec: dict[str, Any]) -> NeuralPredictor:
    """The network of a fit, with its metadata (what it was trained on and how)."""
    db, inputs = data["db"], data["inputs"]
    meta = {
        "model": limits_hash(_params()),
        "database": str(pathlib.Path(config.db).name),
        "database_sha256": file_hash(config.db),
        "hidden": list(config.hidden),
        "seed": int(config.seed),
        **{k: rec[k] for k in ("epochs_run", "best_epoch", "best_val_loss", "n_train", "n_val")},
        "lr": float(config.lr),
        "batch": int(config.batch),
        "patience": int(config.patience),
        "alpha": float(db.meta["alpha"]),
        # the trajectory family of the outputs
        "family": db.family,
    }
    if data["outputs"] != "params":
        meta["outputs"] = data["outputs"]
    if config.settle_weight != 1.0:
        meta["settle_weight"] = float(config.settle_weight)
        meta["n_settle"] = int(settle_rows(data["x"], inputs).sum())
    meta.update(_objective_meta(db, inputs))
    return NeuralPredictor(
        weights=rec["weights"], **data["norm"], inputs=inputs, activation=config.activation, meta=meta
    )


def train(config: RegressorConfig) -> tuple[NeuralPredictor, dict[str, Any]]:
    """Train the regressor of ``config``; write ``config.out`` if given.

    Returns
    -------
    (NeuralPredictor, dict)
        The network (as saved: float32 weights) and the training record (losses per
        epoch, best epoch, sizes, time).
    """
    data = _data(config)
    record = _fit(config, data)
    predictor = _predictor(config, data, record)
    if config.out is not None:
        predictor.save(config.out)
    del record["weights"]
    return predictor, record


def report(config: RegressorConfig, predictor: NeuralPredictor, record: dict[str, Any]) -> None:
    """Print what :func:`train` wrote (``hfm train-regressor``'s line)."""
    size = pathlib.Path(config.out).stat().st_size
    print(
        f"wrote {config.out} ({size / 1024:.0f} KiB): inputs {predictor.inputs}, hidden {list(config.hidden)}, "
        f"{record['n_train']} train / {record['n_val']} validation entries, best validation loss "
        f"{record['best_val_loss']:.5f} at epoch {record['best_epoch'] + 1} of {record['epochs_run']}, "
        f"{record['seconds']:.1f} s"
    )


def run(config: RegressorConfig) -> None:
    """``hfm train-regressor``: :func:`train`, then :func:`report`."""
    report(config, *train(config))


def _params() -> Any:
    from hfm_env.model import default_params

    return default_params()
