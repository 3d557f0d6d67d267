"""``hfm bench beta``: one neural regressor for every beta, against the global optimum.

The network trained on the database sampled over beta and t_max (``hfm build-beta-db``,
:mod:`training.data.beta_db`; shipped as ``checkpoints/neural_beta.safetensors``) is scored on
fresh seeded rest-to-rest inputs (q0 from SE, seed ``seed``; qc from SC, seed ``seed + 1``;
t_max uniform in the network's trained range, seed ``seed + 2``; default
:data:`training.seeds.BETA_TEST_SEED`, disjoint from every seed that built or trained
anything), the same inputs at each beta of :data:`BETAS`. Fa is the global optimum
(:func:`planners.optimal.default_planner`, the same request); eF = |Fp - Fa| / Fa (%) over
the requests with Fa whose result passes verification.

Columns: eF mean, median and p95 of the raw prediction (verified as predicted), the share of
all requests whose raw prediction passes verification, eF mean and the verified share after
the feasibility refinement (the paper's Eq. 27), and TR, the time of one single-input
prediction (median and p99 over every call of both runs, microseconds; each call sits between
refinements and verifications, as on-line), and TR warm (the median of back-to-back calls on one
request).

A comparison at beta 0.5: the per-beta network ``neural_100x25.safetensors`` and CM-k-NN
(k = :data:`training.bench.compare.KNN_K`) on ``db_100x25.npz`` are built for beta 0.5,
t_max = 2 s and starts at rest, and a predictor is scored only on the requests it was
built for: the comparison rows are the beta-0.5 inputs (the same q0, qc) at t_max = 2 s
(their database's bound), with the beta network on the same requests.

Targets of each beta row (:data:`TARGETS`; the last column names the missed ones): raw eF
mean <= 1 %, raw feasibility >= 70 %, 100 % verified after the feasibility refinement with
eF mean <= 1 %, single-input TR median <= 30 us.

``hfm bench beta --replan`` (:func:`bench_beta_replan`): the re-planning network for every beta
(``hfm build-replan-db --beta-range 0,1``; shipped as
``checkpoints/neural_replan_beta.safetensors``) on the requests the reference policy makes in
held-out HFM-v0 episodes (:func:`training.requests.replanning_requests`, seeds from
:data:`training.seeds.REPLAN_TEST_SEED`; moving starts, shrinking deadlines, keep-out), split
as ``hfm bench compare`` splits them: 're-planning' (asked while approaching, at the env's
beta) and 're-planning, settle' (asked once arrived, at beta 0, t_max 0.3 s); each set at every
beta of :data:`BETAS` (the same requests, beta replaced). Fa and the refinement use the
planner of the re-planning database (tf >= 0.1 s, the env's action). The comparison rows are
the per-beta re-planning network ``neural_replan.safetensors`` (built for beta 0.5) and the
beta network on the same requests at beta 0.5. The same columns and targets, but 'feasible
after' is held to the share of requests with Fa (a request whose deadline no motion meets has
none).

Both take ``output`` (``hfm bench beta --output``): the checkpoint's conservative output
(``"conservative"``, the default: the published tables), the network's plain predictions
(``"plain"``: ``NeuralPredictor(..., stretch=False)``) or both on the same requests (``"both"``,
one Fa), and ``peers`` (``--peer FILE``): more checkpoints of the same kind scored on the same
requests (the validation of the beta networks' constants, docs/results/beta_validation.md).
"""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.database import load
from planners.domain import Domain, domain_of
from planners.evaluate import evaluate
from planners.online import DEFAULT_DB
from planners.optimal import OptimalPlanner, default_planner
from planners.predictors.neural import BETA_MODEL, DEFAULT_MODEL, REPLAN_BETA_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.predictors.regression import CMkNN
from planners.problem import PlannerConfig, Problem
from training.bench.paper import EF, global_optima
from training.config import check_range, option
from training.requests import SETTLE_SET, draw_rest_to_rest, replanning_requests
from training.seeds import BETA_TEST_SEED, REPLAN_BETA_DB_EPISODES, REPLAN_DB_EPISODES, REPLAN_TEST_SEED

#: the betas of the table (-)
BETAS = (0.0, 0.25, 0.5, 0.75, 1.0)
#: the beta of the comparison with the per-beta predictors (their database's)
COMPARE_BETA = 0.5
#: targets: raw eF mean (%, at most), raw feasible (%, at least), feasible after (%, at least),
#: eF mean after (%, at most), TR median (us, at most)
TARGETS = {"ef_raw": 1.0, "raw": 70.0, "after": 100.0, "ef_after": 1.0, "tr_us": 30.0}
#: the predictions scored (``output``): the checkpoint's conservative output, the network's plain
#: prediction (its conservative output off), or both, on the same requests
OUTPUTS = ("conservative", "plain", "both")


#: repeated single-input calls of the warm TR
WARM_CALLS = 2000


def warm_tr_us(pred: Any, pb: Problem, calls: int = WARM_CALLS) -> float:
    """Median time (us) of ``calls`` back-to-back single-input predictions of one request (warm caches)."""
    ts = np.empty(calls)
    for k in range(calls):
        t0 = time.perf_counter()
        pred.predict(pb.q0, pb.qc, qd0=pb.qd0, t_max=pb.t_max, beta=pb.beta)
        ts[k] = time.perf_counter() - t0
    return float(1e6 * np.median(ts))


def score(planner: OptimalPlanner, pred: Any, problems: list[Problem], fa: np.ndarray) -> dict[str, Any]:
    """eF raw and after the feasibility refinement, the feasible shares (%) and TR (us) of ``pred``.

    ``tr_median`` and ``tr_p99``: each request's one prediction inside the evaluation loop
    (between refinements and verifications, as on-line); ``tr_warm``: :func:`warm_tr_us`.
    """
    raw = evaluate(planner, pred, problems, "none")
    ref = evaluate(planner, pred, problems, "feasibility", raw=True)
    tr_us = 1e3 * np.concatenate([raw.predict_ms, ref.predict_ms])
    return {
        "raw": EF.of(raw.cost, fa),
        "after": EF.of(ref.cost, fa),
        "tr_median": float(np.median(tr_us)),
        "tr_p99": float(np.percentile(tr_us, 99)),
        "tr_warm": warm_tr_us(pred, problems[0]),
    }


def missed(row: dict[str, Any], after_target: float = TARGETS["after"]) -> list[str]:
    """The :data:`TARGETS` a row misses, each with its figure.

    ``after_target``: the least feasible share after the refinement (%; default
    ``TARGETS["after"]``, 100 %; the re-planning rows: the share of requests with Fa).
    """
    raw, after, out = row["raw"], row["after"], []
    if not raw.mean <= TARGETS["ef_raw"]:
        out.append(f"raw eF {raw.mean:.2f} % > {TARGETS['ef_raw']:g} %")
    if not raw.feasible >= TARGETS["raw"]:
        out.append(f"raw feasible {raw.feasible:.1f} % < {TARGETS['raw']:g} %")
    if not after.feasible >= after_target - 1e-9:
        out.append(f"feasible after {after.feasible:.1f} % < {after_target:.4g} %")
    if not after.mean <= TARGETS["ef_after"]:
        out.append(f"eF after {after.mean:.2f} % > {TARGETS['ef_after']:g} %")
    if not row["tr_median"] <= TARGETS["tr_us"]:
        out.append(f"TR {row['tr_median']:.1f} us > {TARGETS['tr_us']:g} us")
    return out


def _row(
    set_name: str, method: str, beta: float, scores: dict[str, Any], after_target: float = TARGETS["after"]
) -> dict[str, Any]:
    """A row of the table: its requests, method and beta, :func:`score`'s figures and the targets it :func:`missed`."""
    row = {"set": set_name, "method": method, "beta": float(beta), **scores}
    return {**row, "missed": missed(row, after_target)}


def _inside(pred: Any, problems: list[Problem], name: str) -> Domain:
    dom = domain_of(pred)
    assert dom is not None
    kinds = sorted({k for pb in problems for k in dom.outside(pb)})
    if kinds:
        raise ValueError(f"{name} ({dom.describe()}) would be scored outside what it was built for: {kinds}")
    return dom


@dataclass(frozen=True)
class BetaConfig:
    """``hfm bench beta``'s settings: :func:`bench_beta`, or with ``replan`` :func:`bench_beta_replan`.

    Attributes
    ----------
    inputs : int
        Fresh inputs (q0, qc, t_max), the same at every beta.
    seed : int, optional
        Seed of the draw (default :data:`training.seeds.BETA_TEST_SEED`); with ``replan`` the
        first episode seed (default :data:`training.seeds.REPLAN_TEST_SEED`).
    model : str or pathlib.Path, optional
        Checkpoint of a network with beta among its inputs (default
        ``checkpoints/neural_beta.safetensors``; with ``replan`` ``neural_replan_beta.safetensors``).
    replan : bool
        Score the re-planning network (:func:`bench_beta_replan`) instead.
    episodes : int
        With ``replan``: held-out HFM-v0 episodes (seeds ``seed ..``) whose reference-policy
        requests (every 4th period) are scored, each at every beta.
    betas : tuple of float
        The betas of the table (-), each in [0, 1].
    compare : bool
        Add the comparison rows at beta 0.5, t_max = 2 s (the per-beta network and CM-k-NN).
    output : {"conservative", "plain", "both"}
        The predictions scored (:data:`OUTPUTS`): the checkpoint's conservative output (default),
        the network's own (its conservative output off), or both on the same requests.
    peers : tuple of str or pathlib.Path
        More checkpoints with beta among their inputs, scored (as ``output`` says) on the same
        requests, one row per beta each.
    """

    inputs: int = option(200, "fresh inputs, the same at every beta (default %(default)s)")
    seed: int | None = option(
        None,
        f"seed of the inputs (default {BETA_TEST_SEED}: held out); --replan: first episode seed "
        f"(default {REPLAN_TEST_SEED}: held out)",
    )
    model: str | pathlib.Path | None = option(
        None, "checkpoint (default: checkpoints/neural_beta.safetensors; --replan: neural_replan_beta.safetensors)"
    )
    replan: bool = option(
        False,
        help="the re-planning network for every beta on the reference policy's requests in held-out HFM-v0 "
        "episodes, compared with neural_replan.safetensors at beta 0.5",
    )
    episodes: int = option(20, "--replan: held-out episodes whose requests are scored (default %(default)s)")
    compare: bool = option(
        True, "leave out the rows at beta 0.5, t_max 2 s with neural_100x25 and CM-k-NN (--replan: with neural_replan)"
    )
    output: str = option(
        "conservative",
        "the predictions scored: the checkpoint's conservative output (default), the network's plain "
        "predictions (conservative output off), or both on the same requests",
        choices=OUTPUTS,
    )
    peers: tuple[str | pathlib.Path, ...] = option(
        (),
        "another checkpoint of the same kind, scored on the same requests (repeatable)",
        flag="--peer",
        action="append",
        metavar="FILE",
    )
    betas: tuple[float, ...] = BETAS

    def __post_init__(self) -> None:
        check_range(self, "episodes" if self.replan else "inputs")

    @property
    def draw_seed(self) -> int:
        """``seed``, else the held-out default of the mode: BETA_TEST_SEED, with ``replan`` REPLAN_TEST_SEED."""
        if self.seed is not None:
            return self.seed
        return REPLAN_TEST_SEED if self.replan else BETA_TEST_SEED


def run(config: BetaConfig) -> dict[str, Any]:
    """:func:`bench_beta_replan` with ``config.replan``, else :func:`bench_beta`."""
    return (bench_beta_replan if config.replan else bench_beta)(config)


def bench_beta(config: BetaConfig) -> dict[str, Any]:
    """Score the beta network at each beta (and the comparison at beta 0.5); print the markdown table.

    Returns
    -------
    dict
        ``rows`` (per row: ``set``, ``method``, ``beta``, ``raw`` and ``after`` (:class:`EF`),
        ``tr_median``, ``tr_p99`` (us), ``missed``), ``counts`` (requests, with Fa) and ``table``.
    """
    from training.bench.compare import KNN_K

    inputs, seed = config.inputs, config.draw_seed
    model, betas, compare, output, peers = config.model, config.betas, config.compare, config.output, config.peers
    planner = default_planner()
    path = pathlib.Path(model) if model is not None else BETA_MODEL
    nets, dom, note = networks((path, *peers), planner, betas, output)
    t_range = dom.t_max_range or (2.0, 3.0)
    q0, qc, t_max = draw_rest_to_rest(inputs, seed, t_range)
    rows: list[dict[str, Any]] = []
    counts: dict[str, tuple[int, int]] = {}
    t0 = time.perf_counter()
    for b in betas:
        problems = [
            Problem.make(q0[i], qc[i], beta=float(b), alpha=dom.alpha, t_max=float(t_max[i])) for i in range(inputs)
        ]
        for name, pred in nets.items():
            _inside(pred, problems, name)
        fa = global_optima(planner, problems, f"Fa (beta {b:g})")[0]
        counts[f"{b:g}"] = (inputs, int(np.isfinite(fa).sum()))
        rows += [_row("t_max in range", name, b, score(planner, pred, problems, fa)) for name, pred in nets.items()]
    grid_t_max = None
    if compare:
        db = load(DEFAULT_DB, params=planner.params)
        grid_t_max = float(db.meta["t_max"])
        problems = [
            Problem.make(q0[i], qc[i], beta=COMPARE_BETA, alpha=dom.alpha, t_max=grid_t_max) for i in range(inputs)
        ]
        fa = global_optima(planner, problems, f"Fa (beta {COMPARE_BETA:g}, t_max {grid_t_max:g} s)")[0]
        counts["compare"] = (inputs, int(np.isfinite(fa).sum()))
        others: dict[str, Any] = {
            **nets,
            f"neural ({DEFAULT_MODEL.name})": NeuralPredictor.load(DEFAULT_MODEL, planner.params),
            f"CM-k-NN (k={KNN_K}, {DEFAULT_DB.name})": CMkNN(KNN_K).fit(db),
        }
        for method, p in others.items():
            _inside(p, problems, method)
            rows.append(_row(f"t_max {grid_t_max:g} s", method, COMPARE_BETA, score(planner, p, problems, fa)))
    head = _header(config, dom, path.name, counts, grid_t_max, time.perf_counter() - t0)
    table = _markdown(rows, _with_note(head, note))
    print(table)
    return {"rows": rows, "counts": counts, "table": table}


def _beta_network(path: pathlib.Path, planner: OptimalPlanner, betas: tuple[float, ...]) -> tuple[Any, Domain]:
    """The network of ``path`` and its domain; ValueError unless beta is an input that spans ``betas``."""
    pred = NeuralPredictor.load(path, planner.params)
    dom = domain_of(pred)
    if dom is None or dom.beta is not None:
        raise ValueError(
            f"{str(path)!r} is a network for one beta ({pred.inputs!r}); hfm bench beta needs beta as an input"
        )
    for b in betas:
        dom.check_objective(b, dom.alpha)
    return pred, dom


def networks(
    paths: tuple[str | pathlib.Path, ...], planner: OptimalPlanner, betas: tuple[float, ...], output: str
) -> tuple[dict[str, NeuralPredictor], Domain, str]:
    """The predictors a beta benchmark scores, by row label, the first checkpoint's domain and the header's note.

    Parameters
    ----------
    paths : tuple of str or pathlib.Path
        The checkpoints (the benchmark's network first, then its peers), each with beta among its
        inputs spanning ``betas``; no path twice.
    planner : OptimalPlanner
        Its parameters are the networks' (the conservative output's limits).
    betas : tuple of float
        The betas of the table (-).
    output : {"conservative", "plain", "both"}
        :data:`OUTPUTS`: per checkpoint, the conservative output (``neural (NAME)``), the
        plain prediction (``neural (NAME, plain output)``) or both, in this order.

    Returns
    -------
    tuple
        (label -> predictor, the first checkpoint's :class:`planners.domain.Domain`, the note on
        the predictions for the header).
    """
    from training.conservative_output import describe

    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {list(OUTPUTS)}; got {output!r}")
    paths = tuple(pathlib.Path(p) for p in paths)
    names = [p.name for p in paths]
    if len(set(map(str, paths))) < len(paths):
        raise ValueError(f"each checkpoint may be scored once; got {[str(p) for p in paths]}")
    if len(set(names)) < len(names):  # same file name in different folders: label by path
        names = [str(p) for p in paths]
    nets: dict[str, NeuralPredictor] = {}
    notes: list[str] = []
    first: Domain | None = None
    for path, name in zip(paths, names, strict=True):
        pred, dom = _beta_network(path, planner, betas)
        first = dom if first is None else first
        if output != "plain":
            nets[f"neural ({name})"] = pred
        if output != "conservative":
            nets[f"neural ({name}, plain output)"] = NeuralPredictor.load(path, planner.params, stretch=False)
        if output == "conservative" and len(paths) == 1:
            notes.append(describe(pred.calibration))  # the published tables' sentence
            continue
        if output != "plain":
            notes.append(f"Rows 'neural ({name})': " + describe(pred.calibration))
        if output != "conservative":
            notes.append(
                f"Rows 'neural ({name}, plain output)': the network's predictions as it gives them, its "
                "conservative output off (NeuralPredictor(..., stretch=False)). "
            )
    assert first is not None
    return nets, first, "".join(notes)


def bench_beta_replan(config: BetaConfig) -> dict[str, Any]:
    """Score the re-planning network for every beta at each beta on re-planning requests; print the table.

    ``config.compare`` adds the rows at the per-beta network's beta (``neural_replan.safetensors``,
    0.5): both networks on the same requests; ``config.peers`` are more re-planning checkpoints.

    Returns
    -------
    dict
        ``rows`` (as :func:`bench_beta`'s), ``counts`` ((set, beta) -> (requests, with Fa))
        and ``table``.
    """
    from hfm_env.settings import TF_RANGE

    episodes, seed = config.episodes, config.draw_seed
    model, betas, compare, output, peers = config.model, config.betas, config.compare, config.output, config.peers
    # re-planning requests are answered in the env's action space (tf >= 0.1 s), as the databases' optima
    planner = OptimalPlanner(config=PlannerConfig(tf_min=TF_RANGE[0]))
    path = pathlib.Path(model) if model is not None else REPLAN_BETA_MODEL
    nets, dom, note = networks((path, *peers), planner, betas, output)
    for label, net in nets.items():
        d = domain_of(net)
        assert d is not None
        if not d.moving:
            raise ValueError(f"{label} ({d.describe()}) was trained at rest; --replan needs a re-planning network")
    t0 = time.perf_counter()
    requests = replanning_requests(episodes, seed=seed)
    sets = {
        "re-planning": [pb for pb in requests if pb.beta > 0.0],
        SETTLE_SET: [pb for pb in requests if pb.beta == 0.0],
    }
    env_beta = sorted({pb.beta for pb in sets["re-planning"]})
    rows: list[dict[str, Any]] = []
    counts: dict[tuple[str, float], tuple[int, int]] = {}
    fas: dict[tuple[str, float], np.ndarray] = {}

    def scored(set_name: str, label: str, method: str, p: Any, b: float) -> dict[str, Any]:
        problems = [pb.replace(beta=float(b)) for pb in sets[set_name]]
        _inside(p, problems, method)
        if (set_name, b) not in fas:
            fas[set_name, b] = global_optima(planner, problems, f"Fa ({set_name}, beta {b:g})")[0]
            counts[set_name, b] = (len(problems), int(np.isfinite(fas[set_name, b]).sum()))
        n, with_fa = counts[set_name, b]
        return _row(label, method, b, score(planner, p, problems, fas[set_name, b]), 100.0 * with_fa / n)

    for set_name, problems in sets.items():
        if problems:
            rows += [scored(set_name, set_name, name, p, float(b)) for b in betas for name, p in nets.items()]
    per_beta = None
    if compare:
        per_beta = NeuralPredictor.load(REPLAN_MODEL, planner.params)
        per_dom = domain_of(per_beta)
        assert per_dom is not None and per_dom.beta is not None
        others = {**nets, f"neural ({REPLAN_MODEL.name})": per_beta}
        for set_name, problems in sets.items():
            if problems:
                label = f"{set_name}, beta {per_dom.beta:g}"
                rows += [scored(set_name, label, method, p, per_dom.beta) for method, p in others.items()]
    head = _replan_header(
        len(requests), episodes, seed, env_beta, dom, path.name, counts, per_beta, time.perf_counter() - t0
    )
    table = _markdown(rows, _with_note(head, note))
    print(table)
    return {"rows": rows, "counts": counts, "table": table}


def _with_note(head: str, note: str) -> str:
    """``head`` with the note on the predictions scored (:func:`networks`) before its targets."""
    at = head.index("Targets (")
    return head[:at] + note + head[at:]


def _replan_header(
    n: int,
    episodes: int,
    seed: int,
    env_beta: list[float],
    dom: Domain,
    model: str,
    counts: dict[tuple[str, float], tuple[int, int]],
    per_beta: Any,
    seconds: float,
) -> str:
    seen = set(range(seed, seed + episodes))
    built = set(REPLAN_DB_EPISODES) | set(REPLAN_BETA_DB_EPISODES)
    lo, hi = min(built), max(built)
    held = "disjoint from" if not seen & built else f"{len(seen & built)} of them among"
    sizes = {s: next((v[0] for k, v in counts.items() if k[0] == s), 0) for s in ("re-planning", SETTLE_SET)}
    with_fa = "; ".join(f"{s}, beta {b:g}: {v[1]} of {v[0]}" for (s, b), v in counts.items())
    betas = ", ".join(f"{b:g}" for b in env_beta) or "-"
    text = (
        f"The network {model} ({dom.describe()}) on all {n} requests the reference policy made in {episodes} "
        f"held-out HFM-v0 episodes (difficulty 1, env beta {betas}; seeds {seed}..{seed + episodes - 1}, every "
        f"4th period; {held} the episodes that built the re-planning databases, {lo}..{hi}): "
        f"{sizes['re-planning']} while approaching ('re-planning', asked at the env's beta) and "
        f"{sizes[SETTLE_SET]} once arrived ('{SETTLE_SET}', asked at beta 0, t_max 0.3 s), each set at every beta "
        "of the table (the same requests, beta replaced; q0, qd0, qc, t_max and keep-out as the policy asked). "
        "Fa: the global optimum of the same request in the env's action space (tf >= 0.1 s, 4 starts); "
        f"with Fa: {with_fa}. eF (%) = |Fp - Fa| / Fa over the requests with Fa whose result passes "
        "verification; 'feasible' shares are of all the set's requests. 'raw': the prediction verified as "
        "predicted; 'after': after the feasibility refinement (Eq. 27). TR: one single-input prediction, "
        "microseconds, median / p99 over every call of both runs (each between refinements and verifications, "
        f"as on-line); 'TR warm': median of {WARM_CALLS} back-to-back calls on the set's first request. "
    )
    if per_beta is not None:
        per_dom = domain_of(per_beta)
        assert per_dom is not None
        text += (
            f"Comparison at beta {per_dom.beta:g}: neural ({REPLAN_MODEL.name}) ({per_dom.describe()}) is built "
            f"for beta {per_dom.beta:g}; the rows 'beta {per_dom.beta:g}' score it and {model} on the same "
            f"requests of each set at beta {per_dom.beta:g} (the same Fa as the table's beta-{per_dom.beta:g} rows). "
        )
    text += (
        "Targets (the last column names the missed ones): "
        f"raw eF mean <= {TARGETS['ef_raw']:g} %, raw feasible >= {TARGETS['raw']:g} %, "
        f"feasible after = the share with Fa, with eF mean <= {TARGETS['ef_after']:g} %, "
        f"TR median <= {TARGETS['tr_us']:g} us. Run time {seconds:.0f} s.\n\n"
    )
    return text


def _header(
    c: BetaConfig, dom: Domain, model: str, counts: dict[str, tuple[int, int]], grid_t_max: float | None, seconds: float
) -> str:
    inputs, seed = c.inputs, c.draw_seed
    lo, hi = dom.t_max_range or (2.0, 3.0)
    with_fa = ", ".join(f"beta {k}: {v[1]}" for k, v in counts.items() if k != "compare")
    text = (
        f"The network {model} ({dom.describe()}) on {inputs} fresh rest-to-rest inputs (q0 from SE, seed {seed}; "
        f"qc from SC, seed {seed + 1}; t_max uniform in [{lo:g}, {hi:g}] s, seed {seed + 2}; disjoint from the "
        "seeds that built and trained it), the same inputs at every beta. Fa: the global optimum of the same "
        f"request (default planner, 4 starts); with Fa: {with_fa} of {inputs}. eF (%) = |Fp - Fa| / Fa over the "
        "requests with Fa whose result passes verification; 'feasible' shares are of all requests. 'raw': the "
        "prediction verified as predicted; 'after': after the feasibility refinement (Eq. 27). TR: one "
        "single-input prediction, microseconds, median / p99 over every call of both runs (each between "
        f"refinements and verifications, as on-line); 'TR warm': median of {WARM_CALLS} back-to-back calls on "
        "the first request (warm caches). "
    )
    if grid_t_max is not None:
        n, fa = counts["compare"]
        text += (
            f"Comparison at beta {COMPARE_BETA:g}: neural ({DEFAULT_MODEL.name}) and CM-k-NN on {DEFAULT_DB.name} "
            f"are built for beta {COMPARE_BETA:g}, t_max {grid_t_max:g} s, at rest, and a predictor is scored only "
            f"on the requests it was built for: these rows are the same beta-{COMPARE_BETA:g} inputs (q0, qc) at "
            f"t_max = {grid_t_max:g} s (with Fa: {fa} of {n}), every method on the same requests. "
        )
    text += (
        "Targets (the last column names the missed ones): "
        f"raw eF mean <= {TARGETS['ef_raw']:g} %, raw feasible >= {TARGETS['raw']:g} %, "
        f"feasible after = {TARGETS['after']:g} % with eF mean <= {TARGETS['ef_after']:g} %, "
        f"TR median <= {TARGETS['tr_us']:g} us. Run time {seconds:.0f} s.\n\n"
    )
    return text


def _markdown(rows: list[dict[str, Any]], head: str) -> str:
    lines = [
        head + "| requests | method | beta | eF mean raw | eF median raw | eF p95 raw | feasible raw | eF mean after "
        "| feasible after | TR median / p99 (us) | TR warm (us) | targets missed |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|"
    ]
    for r in rows:
        raw, after = r["raw"], r["after"]
        miss = "; ".join(r["missed"]) if r["missed"] else "none"
        lines.append(
            f"| {r['set']} | {r['method']} | {r['beta']:g} | {raw.mean:.2f} | {raw.median:.2f} | {raw.p95:.2f} "
            f"| {raw.feasible:.1f} % | {after.mean:.2f} | {after.feasible:.1f} % "
            f"| {r['tr_median']:.1f} / {r['tr_p99']:.1f} | {r['tr_warm']:.1f} | {miss} |"
        )
    return "\n".join(lines)
