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
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.figures import pyplot, save_figure
from planners.database import Database, load
from planners.neural import DEFAULT_MODEL, NeuralPredictor
from planners.online import DEFAULT_DB
from planners.optimal import OptimalPlanner, default_planner
from planners.problem import Problem
from planners.regression import CMLWR, CMkNN, Predictor
from training.bench_nlp import random_problems

SIZES = ("100x25", "60x15", "20x5")
#: the paper's Table 7 (eF %, best k) and LWR (eF %, lambda = 0.5); Table 8 (TR ms); Table 6
PAPER_T7 = {"100x25": (6.56, 6, 5.25), "60x15": (7.65, 10, 5.37), "20x5": (9.13, 4, 5.64)}
PAPER_T8 = {"100x25": (0.58, 9.87), "60x15": (0.60, 2.74), "20x5": (0.49, 0.71)}
PAPER_T6 = {"6-NN": (0.58, 12.45, 13.03), "LWR": (9.87, 12.81, 22.68)}
LAMBDAS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0)
MODES = ("none", "feasibility", "full")


@dataclass
class EF:
    """eF statistics (%) of one configuration, and the share of feasible results."""

    mean: float
    median: float
    p95: float
    feasible: float

    @classmethod
    def of(cls, fp: np.ndarray, fa: np.ndarray) -> EF:
        ok = np.isfinite(fp)
        if not ok.any():
            return cls(np.nan, np.nan, np.nan, 0.0)
        e = 100.0 * np.abs(fp[ok] - fa[ok]) / fa[ok]
        return cls(float(e.mean()), float(np.median(e)), float(np.percentile(e, 95)), float(100.0 * ok.mean()))


def _evaluate(planner: OptimalPlanner, pred: Predictor, problems: list[Problem], mode: str) -> np.ndarray:
    """Fp of each problem (NaN where the result is not feasible), no fallback."""
    q0 = np.array([p.q0 for p in problems])
    qc = np.array([p.qc for p in problems])
    guesses = pred.predict(q0, qc)
    out = np.full(len(problems), np.nan)
    for n, (pb, c) in enumerate(zip(problems, guesses, strict=True)):
        if not np.all(np.isfinite(c)) or c[-1] <= 0:
            continue
        if mode == "none":
            z = planner.family.from_params(c)
            ver = planner.verify(pb, z)
            if ver.feasible:
                out[n] = pb.beta * pb.alpha * z[-1] + (1 - pb.beta) * ver.power
            continue
        res = planner.refine(pb, c, mode="feasibility" if mode == "feasibility" else "warm")
        if res.feasible:
            out[n] = res.cost
    return out


def _timings(planner: OptimalPlanner, pred: Predictor, problems: list[Problem], mode: str) -> dict[str, np.ndarray]:
    """Per-input TR (one prediction), TO (refinement + verification) and TT, in ms."""
    tr, to, tt = [], [], []
    for pb in problems:
        t0 = time.perf_counter()
        c = pred.predict(pb.q0, pb.qc)
        t1 = time.perf_counter()
        if mode == "none":
            planner.verify(pb, planner.family.from_params(c))
        else:
            planner.refine(pb, c, mode="feasibility" if mode == "feasibility" else "warm")
        t2 = time.perf_counter()
        tr.append(1e3 * (t1 - t0))
        to.append(1e3 * (t2 - t1))
        tt.append(1e3 * (t2 - t0))
    return {"TR": np.array(tr), "TO": np.array(to), "TT": np.array(tt)}


def bench_paper(
    inputs: int = 500,
    out: str | pathlib.Path = "bench_paper",
    seed: int = 1000,
    k_max: int = 25,
    lambdas: tuple[float, ...] = LAMBDAS,
    neural: str | pathlib.Path | None = None,
) -> dict[str, Any]:
    """Run the evaluation; write ``out``/tables.md and figures; print the tables.

    ``neural``: a neural-regressor checkpoint evaluated on the same inputs (default: the
    shipped ``checkpoints/neural_100x25.safetensors``, when present).
    """
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    planner = default_planner()
    dbs: dict[str, Database] = {s: load(DEFAULT_DB.with_name(f"db_{s}.npz"), params=planner.params) for s in SIZES}
    # fresh inputs with their global optimum Fa
    problems, fa = [], []
    for pb in tqdm(random_problems(inputs, seed, moving=0.0), desc="Fa (global)", leave=False):
        res = planner.solve(pb)
        if res.feasible:
            problems.append(pb)
            fa.append(res.cost)
    fa_arr = np.array(fa)
    results: dict[str, Any] = {"n": len(problems), "knn": {}, "lwr": {}}
    for size in SIZES:
        db = dbs[size]
        ks = list(range(1, min(k_max, min(db.shape)) + 1))
        for mode in MODES:
            for k in tqdm(ks, desc=f"{size} k-NN {mode}", leave=False):
                fp = _evaluate(planner, CMkNN(k).fit(db), problems, mode)
                results["knn"][size, mode, k] = EF.of(fp, fa_arr)
            for lam in tqdm(lambdas, desc=f"{size} LWR {mode}", leave=False):
                fp = _evaluate(planner, CMLWR(lam).fit(db), problems, mode)
                results["lwr"][size, mode, lam] = EF.of(fp, fa_arr)
    # stage times on 100 x 25 (Table 6) and TR by size (Table 8)
    timing: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    db100 = dbs["100x25"]
    for mode in ("feasibility", "full"):
        timing["6-NN", mode] = _timings(planner, CMkNN(6).fit(db100), problems, mode)
        timing["LWR", mode] = _timings(planner, CMLWR(0.5).fit(db100), problems, mode)
    tr_size = {}
    for size in SIZES:
        db = dbs[size]
        k_best = _best(results["knn"], size, "feasibility")[0]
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
        for mode in MODES:
            results["neural"][mode] = EF.of(_evaluate(planner, nn, problems, mode), fa_arr)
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


def _tables(r: dict[str, Any], lambdas: tuple[float, ...]) -> str:
    lines = [f"Inputs: {r['n']} fresh seeded (q0 in SE, qc in SC, beta 0.5, t_max 2 s); Fa from the global solve.", ""]
    lines += ["### Table 7: eF (%) by database size, best k / lambda (mean; median; p95)", ""]
    lines += [
        "| size | mode | k-NN ours | best k | k-NN paper (k) | LWR ours (lambda) | LWR paper (0.5) | feasible raw |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for size in SIZES:
        for mode in MODES:
            k, ek = _best(r["knn"], size, mode)
            lam, el = _best(r["lwr"], size, mode)
            pk, pkk, pl = PAPER_T7[size]
            feas = f"{ek.feasible:.0f} % / {el.feasible:.0f} %" if mode == "none" else "-"
            lines.append(
                f"| {size} | {mode} | {ek.mean:.3f}; {ek.median:.3f}; {ek.p95:.3f} | {k} | {pk} ({pkk}) | "
                f"{el.mean:.3f}; {el.median:.3f}; {el.p95:.3f} ({lam:g}) | {pl} | {feas} |"
            )
    if r.get("neural"):
        lines += ["", f"### The neural regressor ({r['neural_file']}, trained on 100 x 25), same inputs", ""]
        lines += ["| mode | eF mean; median; p95 | feasible |", "|---|---|---|"]
        for mode, e in r["neural"].items():
            lines.append(f"| {mode} | {e.mean:.3f}; {e.median:.3f}; {e.p95:.3f} | {e.feasible:.0f} % |")
    lines += ["", "### Table 6: stage times on 100 x 25 (ms, median / p99)", ""]
    lines += [
        "| method | refinement | TR | TO | TT | paper TR | paper TO | paper TT |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (name, mode), t in r["timing"].items():
        p = PAPER_T6.get(name, ("-", "-", "-"))
        cells = " | ".join(f"{np.median(t[k]):.4f} / {np.percentile(t[k], 99):.4f}" for k in ("TR", "TO", "TT"))
        lines.append(f"| {name} | {mode} | {cells} | {p[0]} | {p[1]} | {p[2]} |")
    lines += ["", "### Table 8: TR by database size (ms, median / p99)", ""]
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
            extra = " (and the share of raw predictions that are feasible)" if mode == "none" else ""
            lines += ["", f"### eF (%) against {name} ({fig}), refinement {mode}: mean; median; p95{extra}", ""]
            lines += [f"| {name} | " + " | ".join(SIZES) + " |", "|---" * (len(SIZES) + 1) + "|"]
            for x in xs:
                cells = []
                for size in SIZES:
                    v = r[key].get((size, mode, x))
                    if v is None or not np.isfinite(v.mean):
                        cells.append("-")
                        continue
                    cell = f"{v.mean:.3f}; {v.median:.3f}; {v.p95:.3f}"
                    cells.append(cell + (f" ({v.feasible:.0f} %)" if mode == "none" else ""))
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
