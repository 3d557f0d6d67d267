"""``hfm bench paper``: the paper's evaluation (Section 6.3-6.4) on fresh inputs.

For ``N`` fresh seeded inputs (q0 from SE, qc from SC, never database points;
Fa from the global solve) and each shipped database size it measures the cost
increase eF = |Fp - Fa| / Fa of CM-k-NN for k = 1..25 and of CM-LWR over a
range of lambda, under each refinement mode (``none``: the raw prediction where
it is feasible, with the feasibility rate; ``feasibility``: the paper's Eq. 27;
``full``: warm-started full objective), and the stage times TR, TO, TT. It writes
Markdown tables laid out as the paper's Tables 6, 7 and 8 (paper's figures in
adjacent columns) and figures like Figs 12-14, and prints the tables.
"""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from training.figures import pyplot, save_figure
from planners.database import Database, load
from planners.evaluate import evaluate
from planners.domain import Domain, domain_of, domain_of_database
from planners.predictors.neural import DEFAULT_MODEL, NeuralPredictor
from planners.online import DEFAULT_DB
from planners.optimal import OptimalPlanner, default_planner
from planners.problem import Problem
from planners.predictors.regression import CMLWR, CMkNN
from training.config import Checked, option
from training.requests import random_problems
from training.seeds import TEST_SEED, VALIDATION_SEED

SIZES = ("100x25", "60x15", "20x5")
#: the paper's Table 7 (eF %, best k) and LWR (eF %, lambda = 0.5); Table 8 (TR ms); Table 6
PAPER_T7 = {"100x25": (6.56, 6, 5.25), "60x15": (7.65, 10, 5.37), "20x5": (9.13, 4, 5.64)}
PAPER_T8 = {"100x25": (0.58, 9.87), "60x15": (0.60, 2.74), "20x5": (0.49, 0.71)}
PAPER_T6 = {"6-NN": (0.58, 12.45, 13.03), "LWR": (9.87, 12.81, 22.68)}
LAMBDAS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0)
MODES = ("none", "feasibility", "full")
#: the paper's number of random inputs per mean (Section 6.3)
N_PAPER = 20
#: bootstrap draws for the spread of N_PAPER-input means
BOOTSTRAP = 10_000


@dataclass
class EF:
    """eF statistics (%) over the results that pass verification, and the share of those.

    ``values``: the per-input eF (%) of the verified results, for the spread of
    small-sample means (:meth:`spread`).
    """

    mean: float
    median: float
    p95: float
    feasible: float
    values: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @classmethod
    def of(cls, fp: np.ndarray, fa: np.ndarray) -> EF:
        """From Fp (NaN where not verified) and Fa of the same inputs."""
        ok = np.isfinite(fp) & np.isfinite(fa)
        if not ok.any():
            return cls(np.nan, np.nan, np.nan, 0.0)
        e = 100.0 * np.abs(fp[ok] - fa[ok]) / fa[ok]
        share = float(100.0 * np.isfinite(fp).mean())
        return cls(float(e.mean()), float(np.median(e)), float(np.percentile(e, 95)), share, e)

    def spread(self, n: int = N_PAPER, draws: int = BOOTSTRAP, seed: int = 0) -> tuple[float, float]:
        """5 % and 95 % quantiles of the mean of ``n`` inputs drawn with replacement (bootstrap)."""
        if len(self.values) == 0:
            return (np.nan, np.nan)
        rng = np.random.default_rng(seed)
        means = self.values[rng.integers(0, len(self.values), (draws, n))].mean(axis=1)
        return float(np.percentile(means, 5)), float(np.percentile(means, 95))


def database_domain(dbs: dict[str, Database]) -> Domain:
    """The settings the databases were built for; ``ValueError`` if they differ."""
    doms = {size: domain_of_database(db) for size, db in dbs.items()}
    first = next(iter(doms.values()))
    for size, d in doms.items():
        if (d.beta, d.alpha, d.t_max) != (first.beta, first.alpha, first.t_max):
            raise ValueError(f"the databases differ in their settings: {first.describe()} vs {d.describe()} ({size})")
    return first


def global_optima(
    planner: OptimalPlanner, problems: list[Problem], desc: str = "Fa (global)"
) -> tuple[np.ndarray, np.ndarray]:
    """Fa (NaN where the global solve finds no verified optimum) and the time of every solve (ms)."""
    fa, ms = np.full(len(problems), np.nan), np.zeros(len(problems))
    for i, pb in enumerate(tqdm(problems, desc=desc, leave=False)):
        t0 = time.perf_counter()
        res = planner.solve(pb)
        ms[i] = 1e3 * (time.perf_counter() - t0)
        if res.feasible:
            fa[i] = res.cost
    return fa, ms


def draw_with_optimum(
    planner: OptimalPlanner, n: int, seed: int, dom: Domain, desc: str
) -> tuple[list[Problem], np.ndarray, int]:
    """``n`` rest-to-rest requests at the databases' beta, alpha and t_max, and their global optimum Fa.

    Returns the requests with a verified global optimum, their Fa and the number drawn
    without one (dropped: eF is undefined there; the count is reported).
    """
    assert dom.t_max is not None
    drawn = random_problems(n, seed, t_max=dom.t_max, moving=0.0, beta=dom.beta, alpha=dom.alpha)
    fa = global_optima(planner, drawn, desc)[0]
    problems = [pb for pb, f in zip(drawn, fa, strict=True) if np.isfinite(f)]
    return problems, fa[np.isfinite(fa)], n - len(problems)


def _ef(planner: OptimalPlanner, pred: Any, problems: list[Problem], mode: str, fa: np.ndarray) -> EF:
    """eF of a predictor on ``problems`` (one vectorised prediction, no fallback)."""
    return EF.of(evaluate(planner, pred, problems, mode, batch=True).cost, fa)


def _timings(planner: OptimalPlanner, pred: Any, problems: list[Problem], mode: str) -> dict[str, np.ndarray]:
    """Per-input TR (one prediction), TO (refinement + verification) and TT, in ms, failures included."""
    s = evaluate(planner, pred, problems, mode)
    return {"TR": s.predict_ms, "TO": s.refine_ms, "TT": s.total_ms}


@dataclass(frozen=True)
class PaperConfig(Checked):
    """``hfm bench paper``'s settings.

    Attributes
    ----------
    inputs : int
        Test inputs (drawn with ``seed``), at the databases' own beta, alpha and t_max.
    seed : int
        Seed of the test draw (default :data:`training.seeds.TEST_SEED`).
    lambdas : tuple of float
        The CM-LWR sweep.
    neural : str or pathlib.Path, optional
        A neural-regressor checkpoint evaluated on the same inputs (default: the
        shipped ``checkpoints/neural_100x25.safetensors``, when present); it must be
        trained for the databases' beta and alpha.
    val_inputs : int
        Inputs of the tuning draw: the best k and lambda of Table 7 are chosen on it,
        then scored on the test draw.
    val_seed : int
        Seed of the tuning draw (default :data:`training.seeds.VALIDATION_SEED`);
        must differ from ``seed``.
    """

    inputs: int = option(500, "fresh test inputs (default %(default)s)", lo=1)
    seed: int = option(TEST_SEED, "seed of the test draw (default %(default)s)")
    k_max: int = option(25, "largest k (default %(default)s)")
    val_inputs: int = option(200, f"inputs of the tuning draw, seed {VALIDATION_SEED} (default %(default)s)")
    out: str | pathlib.Path = option("bench_paper", "output folder (default %(default)s)")
    lambdas: tuple[float, ...] = LAMBDAS
    neural: str | pathlib.Path | None = None
    val_seed: int = VALIDATION_SEED

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.val_seed == self.seed:
            raise ValueError(f"val_seed must differ from seed (tuning on the test draw); got {self.seed!r} for both")


def bench_paper(config: PaperConfig) -> dict[str, Any]:
    """Run the evaluation of ``config``; write ``out``/tables.md and figures; print the tables."""
    inputs, seed, k_max, lambdas, neural = config.inputs, config.seed, config.k_max, config.lambdas, config.neural
    val_inputs, val_seed, out = config.val_inputs, config.val_seed, pathlib.Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    planner = default_planner()
    dbs: dict[str, Database] = {s: load(DEFAULT_DB.with_name(f"db_{s}.npz"), params=planner.params) for s in SIZES}
    dom = database_domain(dbs)
    problems, fa_arr, dropped = draw_with_optimum(planner, inputs, seed, dom, "Fa (test)")
    val_pb, fa_val, val_dropped = draw_with_optimum(planner, val_inputs, val_seed, dom, "Fa (tuning)")
    results: dict[str, Any] = {
        "n": len(problems),
        "drawn": inputs,
        "dropped": dropped,
        "seed": seed,
        "val": {"n": len(val_pb), "drawn": val_inputs, "dropped": val_dropped, "seed": val_seed},
        "domain": dom.describe(),
        "knn": {},
        "lwr": {},
        "knn_val": {},
        "lwr_val": {},
    }
    for size in SIZES:
        db = dbs[size]
        ks = list(range(1, min(k_max, min(db.shape)) + 1))
        for mode in MODES:
            for key, label, cls, xs in (("knn", "k-NN", CMkNN, ks), ("lwr", "LWR", CMLWR, lambdas)):
                for x in tqdm(xs, desc=f"{size} {label} {mode}", leave=False):
                    pred = cls(x).fit(db)
                    results[key][size, mode, x] = _ef(planner, pred, problems, mode, fa_arr)
                    results[f"{key}_val"][size, mode, x] = _ef(planner, pred, val_pb, mode, fa_val)
    # stage times on 100 x 25 (Table 6) and TR by size (Table 8)
    timing: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    db100 = dbs["100x25"]
    for mode in ("feasibility", "full"):
        timing["6-NN", mode] = _timings(planner, CMkNN(6).fit(db100), problems, mode)
        timing["LWR", mode] = _timings(planner, CMLWR(0.5).fit(db100), problems, mode)
    tr_size = {}
    for size in SIZES:
        db = dbs[size]
        k_best = _best(results["knn_val"], size, "feasibility")[0]
        tr_size[size] = (
            _timings(planner, CMkNN(k_best).fit(db), problems[:200], "none")["TR"],
            _timings(planner, CMLWR(0.5).fit(db), problems[:200], "none")["TR"],
            k_best,
        )
    results["timing"], results["tr_size"] = timing, tr_size
    ckpt = pathlib.Path(neural) if neural is not None else DEFAULT_MODEL
    results["neural"] = {}
    if ckpt.exists():
        nn = NeuralPredictor.load(ckpt, planner.params)
        nn_dom = domain_of(nn)
        assert nn_dom is not None
        nn_dom.check_objective(dom.beta, dom.alpha)  # a clear error for a network of another objective
        for mode in MODES:
            results["neural"][mode] = _ef(planner, nn, problems, mode, fa_arr)
            if mode != "none":
                timing["neural", mode] = _timings(planner, nn, problems, mode)
        results["neural_file"] = ckpt.name
    text = _tables(results, lambdas)
    (out / "tables.md").write_text(text)
    print(text)
    _figures(results, out)
    print(f"wrote {out / 'tables.md'} and {out}/fig12.png, fig13.png, fig14.png")
    return results


def _best(table: dict[Any, EF], size: str, mode: str) -> tuple[Any, EF]:
    rows = [(key[2], ef) for key, ef in table.items() if key[0] == size and key[1] == mode and np.isfinite(ef.mean)]
    return min(rows, key=lambda r: r[1].mean)


def _ef_cell(e: EF) -> str:
    return f"{e.mean:.3f}; {e.median:.3f}; {e.p95:.3f}"


def _spread_cell(e: EF) -> str:
    lo, hi = e.spread()
    return f"{lo:.2f} - {hi:.2f}"


def _paper_lines(r: dict[str, Any]) -> list[str]:
    """The comparison with the paper's Table 7: paper settings and tuned ones, with the 20-input spread."""
    lines: list[str] = []
    lines += [
        f"### Comparison with the paper (Table 7, feasibility refinement; the paper averages Nr = {N_PAPER} inputs)",
        "",
        f"Ours: mean over all {r['n']} test inputs (median; p95); beside it the 5-95 % range of the mean of "
        f"{N_PAPER} inputs drawn from them (bootstrap, {BOOTSTRAP} draws). Paper figures are the paper's.",
        "",
        f"| size | method | ours, eF mean; median; p95 (%) | {N_PAPER}-input means, 5-95 % | feasible | paper eF (%) |",
        "|---|---|---|---|---|---|",
    ]
    for size in SIZES:
        pk, pkk, pl = PAPER_T7[size]
        k_val = _best(r["knn_val"], size, "feasibility")[0]
        lam_val = _best(r["lwr_val"], size, "feasibility")[0]
        cand = [
            (f"CM-k-NN, the paper's k = {pkk}", r["knn"].get((size, "feasibility", pkk)), f"{pk}"),
            (f"CM-k-NN, tuned k = {k_val}", r["knn"][size, "feasibility", k_val], "-"),
            ("CM-LWR, the paper's lambda = 0.5", r["lwr"][size, "feasibility", 0.5], f"{pl}"),
            (f"CM-LWR, tuned lambda = {lam_val:g}", r["lwr"][size, "feasibility", lam_val], "-"),
        ]
        for name, e, paper in cand:
            if e is None:
                continue
            lines.append(f"| {size} | {name} | {_ef_cell(e)} | {_spread_cell(e)} | {e.feasible:.1f} % | {paper} |")
    if r.get("neural"):
        e = r["neural"]["feasibility"]
        lines.append(
            f"| 100x25 | neural ({r['neural_file']}) | {_ef_cell(e)} | {_spread_cell(e)} | {e.feasible:.1f} % | - |"
        )
    return [*lines, ""]


def _tables(r: dict[str, Any], lambdas: tuple[float, ...]) -> str:
    v = r["val"]
    lines = [
        f"Test inputs: {r['drawn']} drawn (seed {r['seed']}; q0 in SE, qc in SC, at rest) at the databases' own "
        f"settings ({r['domain']}); {r['n']} have a verified global optimum Fa (the reference of eF), "
        f"{r['dropped']} without one are left out. eF is over the results that pass verification; "
        "'feasible' is their share of the inputs. k and lambda in Table 7 are chosen on a separate tuning draw "
        f"({v['drawn']} drawn, seed {v['seed']}, {v['n']} with Fa) and scored on the test inputs.",
        "",
    ]
    lines += _paper_lines(r)
    lines += ["", "### Table 7: eF (%) by database size, k / lambda tuned on the tuning draw (mean; median; p95)", ""]
    lines += [
        "| size | mode | k-NN ours | tuned k | k-NN paper (k) | LWR ours (tuned lambda) | LWR paper (0.5) | feasible |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for size in SIZES:
        for mode in MODES:
            k = _best(r["knn_val"], size, mode)[0]
            lam = _best(r["lwr_val"], size, mode)[0]
            ek, el = r["knn"][size, mode, k], r["lwr"][size, mode, lam]
            pk, pkk, pl = PAPER_T7[size]
            lines.append(
                f"| {size} | {mode} | {_ef_cell(ek)} | {k} | {pk} ({pkk}) | {_ef_cell(el)} ({lam:g}) | {pl} "
                f"| {ek.feasible:.1f} % / {el.feasible:.1f} % |"
            )
    if r.get("neural"):
        lines += ["", f"### The neural regressor ({r['neural_file']}, trained on 100 x 25), same inputs", ""]
        lines += ["| mode | eF mean; median; p95 | feasible |", "|---|---|---|"]
        for mode, e in r["neural"].items():
            lines.append(f"| {mode} | {_ef_cell(e)} | {e.feasible:.1f} % |")
    lines += ["", "### Table 6: stage times on 100 x 25 (ms, median / p99, every input, failures included)", ""]
    lines += [
        "| method | refinement | TR | TO | TT | paper TR | paper TO | paper TT |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (name, mode), t in r["timing"].items():
        p = PAPER_T6.get(name, ("-", "-", "-"))
        cells = " | ".join(f"{np.median(t[k]):.4f} / {np.percentile(t[k], 99):.4f}" for k in ("TR", "TO", "TT"))
        lines.append(f"| {name} | {mode} | {cells} | {p[0]} | {p[1]} | {p[2]} |")
    lines += ["", "### Table 8: TR by database size (ms, median / p99; k tuned for feasibility refinement)", ""]
    lines += ["| size | k-NN ours (k) | k-NN paper | LWR ours (0.5) | LWR paper |", "|---|---|---|---|---|"]
    for size, (tk, tl, k) in r["tr_size"].items():
        pk, pl = PAPER_T8[size]
        lines.append(
            f"| {size} | {np.median(tk):.4f} / {np.percentile(tk, 99):.4f} ({k}) | {pk} | "
            f"{np.median(tl):.4f} / {np.percentile(tl, 99):.4f} | {pl} |"
        )
    ks = sorted({key[2] for key in r["knn"]})
    for key, name, xs in (("knn", "k", ks), ("lwr", "lambda", list(lambdas))):
        fig = "Fig. 13, CM-k-NN" if key == "knn" else "Fig. 14, CM-LWR"
        for mode in MODES:
            lines += [
                "",
                f"### eF (%) against {name} ({fig}), test inputs, refinement {mode}: mean; median; p95 (feasible)",
                "",
            ]
            lines += [f"| {name} | " + " | ".join(SIZES) + " |", "|---" * (len(SIZES) + 1) + "|"]
            for x in xs:
                cells = []
                for size in SIZES:
                    e = r[key].get((size, mode, x))
                    if e is None or not np.isfinite(e.mean):
                        cells.append("-")
                        continue
                    cells.append(f"{_ef_cell(e)} ({e.feasible:.0f} %)")
                lines.append(f"| {x:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _figures(r: dict[str, Any], out: pathlib.Path) -> None:
    plt = pyplot()

    db100 = load(DEFAULT_DB)
    problems = random_problems(200, 4242, moving=0.0)
    fig, ax = plt.subplots(figsize=(6, 4))
    ks = range(1, 26)
    tr = [np.median(_timings(default_planner(), CMkNN(k).fit(db100), problems, "none")["TR"]) for k in ks]
    ax.plot(list(ks), tr, "o-", label="ours (median)")
    ax.plot([6, 25], [0.58, 1.71], "r*", ms=10, label="paper: k = 6 (0.58 ms), k = 25 (1.71 ms)")
    ax.set(xlabel="k", ylabel="TR (ms)", yscale="log", title="Fig. 12: TR of CM-k-NN, 100 x 25")
    ax.legend(fontsize=8)
    save_figure(fig, out / "fig12.png")
    for name, key, fname, paper_idx in (("k", "knn", "fig13.png", 0), ("lambda", "lwr", "fig14.png", 2)):
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for ax, mode in zip(axes, ("feasibility", "full"), strict=True):
            for size, color in zip(SIZES, ("tab:blue", "tab:orange", "tab:green"), strict=True):
                pts = sorted((k[2], v.mean) for k, v in r[key].items() if k[0] == size and k[1] == mode)
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=color, ms=3, label=f"ours {size}")
                px = PAPER_T7[size][1] if key == "knn" else 0.5
                ax.plot([px], [PAPER_T7[size][paper_idx]], "*", color=color, ms=12, label=f"paper min {size}")
            ax.set(xlabel=name, ylabel="mean eF (%)", yscale="log", title=f"eF vs {name}, {mode} refinement")
            ax.legend(fontsize=7)
        fig.suptitle("Fig. 13: CM-k-NN" if key == "knn" else "Fig. 14: CM-LWR")
        save_figure(fig, out / fname)
