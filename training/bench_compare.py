"""``hfm bench compare``: every method side by side, on the same inputs and seeds.

Two request sets, both with the global optimum Fa from the global solve:

* ``paper``: fresh inputs of the paper's setting (q0 from SE, qc from SC, at
  rest, t_max = 2 s);
* ``re-planning``: the requests HFM-v0's reference policy makes in held-out
  episodes (seeds from 100000; moving starts, shrinking t_max, keep-out), in the
  env's action space (tf >= 0.1 s).

Methods: the global NLP (cold multi-start, the reference of eF), CM-k-NN and
CM-LWR on the 100 x 25 database (k and lambda: the best of our Table 7 for
raw predictions), the neural regressors (trained on 100 x 25, and on the
re-planning database), and the naive fixed-time minimum-jerk quintic, each with
refinement ``none`` / ``feasibility`` / ``full``. Columns: eF mean and p95 over
the results that pass verification, the share of raw predictions that pass
(before refinement), the share after, and the stage times TR, TO, TT (median /
p99, ms, single input). In the env (HFM-v0, the same ``M`` seeds for every
policy): the reference policy built on each predictor (full refinement), the
global NLP solved every period, the naive quintic unverified, and the
stable-baselines3 agent: success rate, safety violations per episode (all
kinds, simulation steps) and mean cost F of the executed motion.
"""

from __future__ import annotations

import pathlib
import time
from typing import Any

import numpy as np
from tqdm import tqdm

from hfm_env.figures import pyplot, save_figure
from planners.baseline import MinJerkPredictor
from planners.database import load
from planners.neural import DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.online import DEFAULT_DB
from planners.optimal import OptimalPlanner, default_planner
from planners.problem import Problem
from planners.regression import CMLWR, CMkNN
from training.bench_nlp import random_problems
from training.bench_paper import EF

MODES = ("none", "feasibility", "full")
#: CM-k-NN and CM-LWR settings: the best of our Table 7 for raw predictions on 100 x 25
KNN_K, LWR_LAMBDA = 2, 0.1
REPLAN_SEED = 100_000
SB3_MODEL = pathlib.Path(__file__).resolve().parents[1] / "checkpoints" / "ppo_hfm.zip"


def _predict(pred: Any, pb: Problem) -> np.ndarray:
    c = np.array(pred.predict(pb.q0, pb.qc, qd0=pb.qd0, t_max=pb.t_max), dtype=float)
    if np.all(np.isfinite(c)):
        c[-1] = min(max(c[-1], 0.05), pb.t_max)
    return c


def evaluate(planner: OptimalPlanner, pred: Any, problems: list[Problem], mode: str) -> dict[str, np.ndarray]:
    """Per request: Fp (NaN unless verified), raw feasibility, and TR, TO, TT (ms)."""
    n = len(problems)
    fp, raw_ok = np.full(n, np.nan), np.zeros(n, dtype=bool)
    tr, to = np.zeros(n), np.zeros(n)
    for i, pb in enumerate(problems):
        t0 = time.perf_counter()
        c = _predict(pred, pb)
        t1 = time.perf_counter()
        if not np.all(np.isfinite(c)):
            tr[i] = 1e3 * (t1 - t0)
            continue
        z = planner.family.from_params(c)
        if mode == "none":
            ver = planner.verify(pb, z)
            t2 = time.perf_counter()
            raw_ok[i] = ver.feasible
            if ver.feasible:
                fp[i] = pb.beta * pb.alpha * z[-1] + (1 - pb.beta) * ver.power
        else:
            res = planner.refine(pb, c, mode="feasibility" if mode == "feasibility" else "warm")
            t2 = time.perf_counter()
            raw_ok[i] = planner.verify(pb, z).feasible  # not timed
            if res.feasible:
                fp[i] = res.cost
        tr[i], to[i] = 1e3 * (t1 - t0), 1e3 * (t2 - t1)
    return {"fp": fp, "raw": raw_ok, "TR": tr, "TO": to, "TT": tr + to}


def _global(planner: OptimalPlanner, problems: list[Problem]) -> tuple[np.ndarray, np.ndarray]:
    fa, tt = np.full(len(problems), np.nan), np.zeros(len(problems))
    for i, pb in enumerate(tqdm(problems, desc="Fa (global)", leave=False)):
        t0 = time.perf_counter()
        res = planner.solve(pb)
        tt[i] = 1e3 * (time.perf_counter() - t0)
        if res.feasible:
            fa[i] = res.cost
    return fa, tt


def replanning_requests(episodes: int, seed: int = REPLAN_SEED) -> list[Problem]:
    """The reference policy's requests over held-out HFM-v0 episodes (every 4th period)."""
    from planners.replan_db import sample_requests

    req = sample_requests(episodes, seed=seed, stride=4)
    return [
        Problem.make(
            req["q0"][i],
            req["qc"][i],
            qd0=req["qd0"][i],
            t_max=float(req["t_max"][i]),
            beta=float(req["beta"][i]),
            keep_out=bool(req["keep_out"][i]),
        )
        for i in range(len(req["t_max"]))
    ]


def global_policy(env: Any) -> Any:
    """The global NLP (cold multi-start, no database, no warm start) solved every period, as a policy.

    The reference policy's request building and safe fallbacks, with each refinement
    replaced by a global solve.
    """
    from planners.reference import ReferencePolicy

    class GlobalPolicy(ReferencePolicy):
        name = "global NLP"

        def _refine(self, pb: Problem, guess: Any) -> Any:
            return self._executable(self.planner.solve(pb))

    return GlobalPolicy(env)


def _env_row(policy: Any, episodes: int, seed: int) -> dict[str, float]:
    from training.rollout import rollout

    r = rollout(policy, episodes=episodes, seed=seed, quiet=True)
    return {
        "success": 100.0 * r["success"],
        "violations": float(sum(r["violations"].values())),
        "cost": r["cost"],
    }


def _stat(x: np.ndarray) -> str:
    return f"{np.median(x):.3f} / {np.percentile(x, 99):.3f}" if len(x) else "-"


def bench_compare(
    inputs: int = 200,
    episodes: int = 20,
    out: str | pathlib.Path = "bench_compare",
    seed: int = 0,
    replan_episodes: int = 20,
    sb3_model: str | pathlib.Path | None = None,
) -> dict[str, Any]:
    """Run the comparison; write ``out``/compare.md and ``out``/ef_vs_tt.png; print the table."""
    import gymnasium as gym

    import hfm_env  # noqa: F401  (registers the env)
    from planners.reference import ReferencePolicy
    from training.rollout import MinJerkPolicy, SB3Policy

    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from hfm_env.hfm_v0 import TF_RANGE
    from planners.problem import PlannerConfig

    planner = default_planner()
    # re-planning requests are answered in the env's action space: tf >= 0.1 s, as the policy plans
    replan_planner = OptimalPlanner(config=PlannerConfig(tf_min=TF_RANGE[0]))
    db = load(DEFAULT_DB, params=planner.params)
    predictors = {
        f"CM-k-NN (k={KNN_K})": CMkNN(KNN_K).fit(db),
        f"CM-LWR (lambda={LWR_LAMBDA})": CMLWR(LWR_LAMBDA).fit(db),
        "neural (100x25)": NeuralPredictor.load(DEFAULT_MODEL, planner.params),
        "neural (re-planning)": NeuralPredictor.load(REPLAN_MODEL, planner.params),
        "min-jerk (fixed time)": MinJerkPredictor(),
    }
    sets = {
        "paper": list(random_problems(inputs, seed + 1000, moving=0.0)),
        "re-planning": replanning_requests(replan_episodes),
    }
    rows: list[dict[str, Any]] = []
    points: dict[str, list[tuple[float, float, str]]] = {}
    for set_name, problems in sets.items():
        pl = planner if set_name == "paper" else replan_planner
        fa, t_glob = _global(pl, problems)
        ok = np.isfinite(fa)
        problems = [p for p, k in zip(problems, ok, strict=True) if k]
        fa, t_glob = fa[ok], t_glob[ok]
        rows.append(
            {
                "set": set_name,
                "method": "global NLP (cold, 4 starts)",
                "mode": "-",
                "n": len(problems),
                "ef": EF.of(fa, fa),
                "raw": 100.0,
                "after": 100.0,
                "TR": np.zeros(0),
                "TO": t_glob,
                "TT": t_glob,
            }
        )
        for name, pred in predictors.items():
            if set_name == "paper" and "re-planning" in name:
                continue  # trained for moving starts; on the paper's set neural (100x25) is the one
            for mode in MODES:
                r = evaluate(pl, pred, problems, mode)
                ef = EF.of(r["fp"], fa)
                rows.append(
                    {
                        "set": set_name,
                        "method": name,
                        "mode": mode,
                        "n": len(problems),
                        "ef": ef,
                        "raw": 100.0 * r["raw"].mean(),
                        "after": ef.feasible,
                        "TR": r["TR"],
                        "TO": r["TO"],
                        "TT": r["TT"],
                    }
                )
                if mode != "full":
                    points.setdefault(f"{set_name}, {mode}", []).append((float(np.median(r["TT"])), ef.mean, name))
    # the env
    env = gym.make("hfm_env/HFM-v0")
    env_rows: dict[str, dict[str, float]] = {}
    for name, pred in tqdm(predictors.items(), desc="env rollouts", leave=False):
        env_rows[f"{name}|full"] = _env_row(ReferencePolicy(env, predictor=pred), episodes, seed)
    env_rows["global NLP (cold, 4 starts)|-"] = _env_row(global_policy(env), episodes, seed)  # the online settings
    env_rows["min-jerk (fixed time), unverified|-"] = _env_row(MinJerkPolicy(env), episodes, seed)
    agent = pathlib.Path(sb3_model) if sb3_model else SB3_MODEL
    if agent.exists():
        env_rows[f"SB3 agent ({agent.name})|-"] = _env_row(SB3Policy(agent), episodes, seed)
    env.close()
    table = _markdown(rows, env_rows, inputs, episodes, seed)
    (out / "compare.md").write_text(table + "\n")
    print(table)
    _plot(points, out / "ef_vs_tt.png")
    print(f"\nwrote {out / 'compare.md'} and {out / 'ef_vs_tt.png'}")
    return {"rows": rows, "env": env_rows}


def _markdown(
    rows: list[dict[str, Any]], env_rows: dict[str, dict[str, float]], inputs: int, episodes: int, seed: int
) -> str:
    head = (
        f"eF (%) against the global optimum over the results that pass verification; paper set: {inputs} fresh "
        f"inputs (seed {seed + 1000}), re-planning set: the reference policy's requests in held-out episodes "
        f"(seeds {REPLAN_SEED}+); env: HFM-v0 difficulty 1, {episodes} episodes (seeds {seed}..{seed + episodes - 1}), "
        "violations = simulation steps per episode over all kinds; times in ms, median / p99, one input at a time.\n\n"
        "| requests | method | refinement | eF mean | eF p95 | feasible raw | feasible after | TR | TO | TT "
        "| env success | env violations / ep | env mean cost |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    used = set()
    for r in rows:
        key = f"{r['method']}|{r['mode']}"
        env = env_rows.get(key) if r["set"] == "re-planning" else None  # the env is re-planning
        if env is not None:
            used.add(key)
        env_txt = f"{env['success']:.0f} % | {env['violations']:.2f} | {env['cost']:.2f}" if env else "- | - | -"
        ef = r["ef"]
        lines.append(
            f"| {r['set']} ({r['n']}) | {r['method']} | {r['mode']} | {ef.mean:.2f} | {ef.p95:.2f} | {r['raw']:.1f} % "
            f"| {r['after']:.1f} % | {_stat(r['TR'])} | {_stat(r['TO'])} | {_stat(r['TT'])} | {env_txt} |"
        )
    for key, env in env_rows.items():
        if key in used:
            continue
        method, mode = key.split("|")
        lines.append(
            f"| env only | {method} | {mode} | - | - | - | - | - | - | - "
            f"| {env['success']:.0f} % | {env['violations']:.2f} | {env['cost']:.2f} |"
        )
    return "\n".join(lines)


def _plot(points: dict[str, list[tuple[float, float, str]]], path: pathlib.Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    markers = {"paper, none": "o", "paper, feasibility": "s", "re-planning, none": "^", "re-planning, feasibility": "D"}
    for label, pts in points.items():
        tt, ef, _ = zip(*pts, strict=True)
        ax.scatter(tt, ef, marker=markers.get(label, "x"), label=label)
        for x, y, n in pts:
            short = n.replace(" (fixed time)", "").replace(f" (k={KNN_K})", "").replace(f" (lambda={LWR_LAMBDA})", "")
            ax.annotate(short, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_xlabel("TT median (ms)")
    ax.set_ylabel("eF mean (%)")
    ax.set_title("cost increase against total time, by predictor")
    ax.legend(fontsize=8)
    save_figure(fig, path)
