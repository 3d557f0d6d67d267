"""``hfm bench compare``: every method side by side, on the same inputs and seeds.

Two request sets, every request kept, each with the global optimum Fa where the
global solve finds one:

* ``paper``: fresh inputs at the 100 x 25 database's own settings (q0 from SE,
  qc from SC, at rest, its beta, alpha and t_max, read from its metadata);
* ``re-planning``: all the requests HFM-v0's reference policy makes in held-out
  episodes (seeds from :data:`training.seeds.REPLAN_TEST_SEED`; moving starts,
  shrinking t_max, keep-out), in the env's action space (tf >= 0.1 s).

Methods: the global NLP (cold multi-start, the reference of eF; its row gives its
own success rate and times, failures included), CM-k-NN and CM-LWR on the
100 x 25 database (k and lambda chosen by ``hfm bench paper`` on its tuning draw),
the neural regressors (trained on 100 x 25, and on the re-planning database), and
the naive fixed-time minimum-jerk quintic, each with refinement ``none`` /
``feasibility`` / ``full``. Columns: whether the requests lie inside what the
predictor was built for, eF mean and p95 over the requests with Fa whose result
passes verification, the share of all requests whose raw prediction passes and
whose refined result passes, and the stage times TR, TO, TT (median / p99, ms,
single input, every request). In the env (HFM-v0, the same held-out seeds for
every policy, :data:`training.seeds.ENV_TEST_SEED` on): the reference policy built
on each predictor (full refinement), the global NLP solved every period, the naive
quintic unverified, and the stable-baselines3 agent: success rate, simulation steps
per episode in violation of any limit (each step once) and mean cost F of the
executed motion. The peers' table (:mod:`training.bench.peer_rows`): both families, Ruckig and
TOPP-RA on the paper and re-planning sets (every request, or ``peer_inputs`` of each set).

:data:`training.bench.compare_presets.QUICK` is the README's main job (``hfm bench compare
--quick``): every method and every table on a small sample, stated in the headers; the defaults
are the full comparison, :data:`~training.bench.compare_presets.FULL_COMMAND`, committed in
:data:`~training.bench.compare_presets.FULL_REPORT`.
"""

from __future__ import annotations

import collections
import contextlib
import os
import pathlib
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from hfm_checkpoints import path as checkpoint
from tqdm import tqdm

from training.figures import pyplot, save_figure
from planners.predictors.min_jerk import MinJerkPredictor
from planners.database import atomic_write_text, load
from planners.predictors.neural import DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
from planners.online import DEFAULT_DB
from planners.optimal import OptimalPlanner, default_planner
from planners.problem import Problem
from planners.predictors.regression import CMLWR, CMkNN
from planners.domain import domain_of
from planners.evaluate import evaluate
from training.bench import peer_rows
from training.config import Checked, option
from training.bench.compare_presets import FULL_COMMAND, FULL_REPORT
from training.bench.paper import EF, database_domain, global_optima
from training.requests import SETTLE_SET, random_problems, replanning_requests
from training.seeds import ENV_TEST_SEED, REPLAN_TEST_SEED, TEST_SEED, VALIDATION_SEED

MODES = ("none", "feasibility", "full")
#: CM-k-NN and CM-LWR settings: the best for feasibility refinement on 100 x 25 on the tuning draw of
#: ``hfm bench paper`` (seed training.seeds.VALIDATION_SEED), never on the inputs scored here
KNN_K, LWR_LAMBDA = 3, 0.2
SB3_MODEL = checkpoint("ppo_hfm.zip")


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

    return GlobalPolicy.for_env(env)


def _env_row(policy: Any, episodes: int, seed: int) -> dict[str, float]:
    from training.rollout import RolloutConfig, rollout

    r = rollout(RolloutConfig(policy, episodes=episodes, seed=seed, quiet=True))
    return {"success": 100.0 * r["success"], "unsafe_steps": r["unsafe_steps"], "cost": r["cost"]}


def _stat(x: np.ndarray) -> str:
    return f"{np.median(x):.3f} / {np.percentile(x, 99):.3f}" if len(x) else "-"


def _outside(pred: Any, problems: list[Problem]) -> dict[str, int] | None:
    """Per input kind, how many requests lie outside the predictor's database (None: it has none)."""
    dom = domain_of(pred)
    return None if dom is None else dict(collections.Counter(k for pb in problems for k in dom.outside(pb)))


def _domain_cell(kinds: dict[str, int] | None) -> str:
    if kinds is None:
        return "no database"
    if not kinds:
        return "inside"
    return "outside: " + ", ".join(f"{k} ({v})" for k, v in sorted(kinds.items()))


def peer_sample(n: int, peer_inputs: int | None) -> np.ndarray:
    """Indices of the peers' requests in a set of ``n``: every one, or ``peer_inputs`` evenly spaced.

    Parameters
    ----------
    n : int
        Requests in the set.
    peer_inputs : int or None
        How many; ``None`` (or ``>= n``): every request.

    Returns
    -------
    numpy.ndarray
        Increasing distinct indices ``i (n - 1) // (peer_inputs - 1)``, i = 0 .. peer_inputs - 1 (the
        first and the last request included; ``[0]`` for one).

    Examples
    --------
    >>> peer_sample(10, 4).tolist()
    [0, 3, 6, 9]
    >>> peer_sample(3, None).tolist()
    [0, 1, 2]
    """
    if peer_inputs is not None and peer_inputs < 1:
        raise ValueError(f"peer_inputs must be None or an integer in [1, inf); got {peer_inputs}")
    if peer_inputs is None or peer_inputs >= n:
        return np.arange(n)
    if peer_inputs == 1:
        return np.zeros(1, dtype=int)
    return (np.arange(peer_inputs) * (n - 1)) // (peer_inputs - 1)


@contextlib.contextmanager
def _no_new_compile() -> Iterator[None]:
    """Within the block, planners load cached C libraries but compile none (casadi's VM instead, silently)."""
    old = os.environ.get("HFM_NO_COMPILE")
    os.environ["HFM_NO_COMPILE"] = "1"  # hfm_env.codegen.compile_cached: a cached library still loads
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="no C compiler found", category=RuntimeWarning)
            yield
    finally:
        if old is None:
            del os.environ["HFM_NO_COMPILE"]
        else:
            os.environ["HFM_NO_COMPILE"] = old


def spline_planner(quintic: OptimalPlanner, compile_spline: bool = True) -> OptimalPlanner:
    """The quintic B-spline family's planner with ``quintic``'s settings (model, limits, tf_min).

    Parameters
    ----------
    quintic : OptimalPlanner
        The quintic planner whose config the spline's copies (family replaced).
    compile_spline : bool
        False: when the spline NLP's C library is not cached yet, run it in casadi's virtual
        machine instead of compiling it (about 2 min of one core, once per machine); its
        ``nlp.compiled`` then is False and its planning times are the VM's.

    Returns
    -------
    OptimalPlanner
    """
    config = quintic.config.replace(family="spline")
    if compile_spline:
        return OptimalPlanner(quintic.params, config)
    with _no_new_compile():
        return OptimalPlanner(quintic.params, config)


@dataclass(frozen=True)
class CompareConfig(Checked):
    """``hfm bench compare``'s settings; every default is the full comparison's.

    Attributes
    ----------
    inputs : int
        Paper-set requests (drawn with ``seed`` at the database's beta, alpha, t_max).
    episodes : int
        HFM-v0 episodes per policy (seeds ``env_seed ..``).
    replan_episodes : int
        Held-out episodes (seeds ``replan_seed ..``) whose reference-policy requests form
        the re-planning set.
    sb3_model : str or pathlib.Path, optional
        The SB3 agent (default ``checkpoints/ppo_hfm.zip`` when present).
    env_seed, replan_seed : int
        First seeds of the env episodes and of the re-planning episodes (defaults in
        :mod:`training.seeds`, disjoint from every seed used to build or train).
    toppra_inputs : int
        The peers' table (:mod:`training.bench.peer_rows`): TOPP-RA on the first this many
        rest-to-rest requests of each set's peers' requests; -1 leaves the peers' table out.
    peer_inputs : int, optional
        The peers' table on this many requests of each set, evenly spaced over it
        (:func:`peer_sample`); ``None`` (default): on every request.
    compile_spline : bool
        False: the spline family (peers' table) runs in casadi's VM unless its C library is
        already cached (:func:`spline_planner`); the table marks its planning times.
    """

    inputs: int = option(500, "requests of the paper set (default %(default)s)", lo=1)
    seed: int = option(TEST_SEED, "seed of the paper set (default %(default)s)")
    episodes: int = option(20, "HFM-v0 episodes per policy (default %(default)s)", lo=1)
    replan_episodes: int = option(
        20, "held-out episodes whose re-planning requests are evaluated (default %(default)s)", lo=1
    )
    out: str | pathlib.Path = option("bench_compare", "output folder (default %(default)s)")
    toppra_inputs: int = option(
        100,
        "peers' table: TOPP-RA on the first N rest-to-rest requests of each set's peer requests; -1 drops the "
        "table (default %(default)s)",
    )
    peer_inputs: int | None = option(
        None,
        "peers' table on N requests of each set, evenly spaced, the first included (default %(default)s: every "
        "request)",
        metavar="N",
        lo=1,
    )
    compile_spline: bool = option(
        True,
        "peers' table: run the spline family in casadi's VM unless its C library is already cached, instead of "
        "compiling it (about 2 min of one core, once per machine; default: compile)",
        flag="--no-spline-compile",
    )
    sb3_model: str | pathlib.Path | None = None
    env_seed: int = ENV_TEST_SEED
    replan_seed: int = REPLAN_TEST_SEED


def _setup(config: CompareConfig) -> dict[str, Any]:
    """Set-up: the planners, the database's domain, the predictors and the three request sets."""
    from hfm_env.settings import TF_RANGE
    from planners.problem import PlannerConfig

    planner = default_planner()
    # re-planning requests are answered in the env's action space: tf >= 0.1 s, as the policy plans
    replan_planner = OptimalPlanner(config=PlannerConfig(tf_min=TF_RANGE[0]))
    db = load(DEFAULT_DB, params=planner.params)
    dom = database_domain({"100x25": db})
    predictors = {
        f"CM-k-NN (k={KNN_K})": CMkNN(KNN_K).fit(db),
        f"CM-LWR (lambda={LWR_LAMBDA})": CMLWR(LWR_LAMBDA).fit(db),
        "neural (100x25)": NeuralPredictor.load(DEFAULT_MODEL, planner.params),
        "neural (re-planning)": NeuralPredictor.load(REPLAN_MODEL, planner.params),
        "min-jerk (fixed time)": MinJerkPredictor(),
    }
    assert dom.t_max is not None
    replan = replanning_requests(config.replan_episodes, seed=config.replan_seed)
    # the policy asks at the env's beta while it approaches, and at beta 0 (least power) once
    # it has arrived and settles: two objectives, two sets
    sets = {
        "paper": random_problems(
            config.inputs, config.seed, t_max=dom.t_max, moving=0.0, beta=dom.beta, alpha=dom.alpha
        ),
        "re-planning": [pb for pb in replan if pb.beta == dom.beta],
        SETTLE_SET: [pb for pb in replan if pb.beta == 0.0],
    }
    if sum(len(v) for k, v in sets.items() if k != "paper") != len(replan):
        raise ValueError(f"re-planning requests of a beta other than {dom.beta} or 0: the sets would drop some")
    planners = {"paper": planner, "re-planning": replan_planner, SETTLE_SET: replan_planner}
    return {"planners": planners, "dom": dom, "predictors": predictors, "sets": sets}


def _score(s: dict[str, Any]) -> dict[str, Any]:
    """Run: every set's global optimum (Fa, the reference of eF) and every predictor on it, in each mode."""
    skipped: list[str] = []
    rows: list[dict[str, Any]] = []
    points: dict[str, list[tuple[float, float, str]]] = {}
    counts: dict[str, tuple[int, int]] = {}
    fas: dict[str, np.ndarray] = {}
    for set_name, problems in s["sets"].items():
        pl = s["planners"][set_name]
        fa, t_glob = global_optima(pl, problems)
        fas[set_name] = fa
        counts[set_name] = (len(problems), int(np.isfinite(fa).sum()))
        # a row: what, eF (None: the global NLP, its reference) and the feasible shares, the stage times
        row = {"set": set_name, "method": "global NLP (cold, 4 starts)", "mode": "-", "domain": "no database"}
        row |= {"ef": None, "raw": np.nan, "after": 100.0 * float(np.isfinite(fa).mean())}
        rows.append({**row, "TR": np.zeros(0), "TO": t_glob, "TT": t_glob})
        for name, pred in s["predictors"].items():
            if set_name == "paper" and "re-planning" in name:
                continue  # trained for moving starts; on the paper's set neural (100x25) is the one
            kinds = _outside(pred, problems)
            if kinds is not None and ("beta" in kinds or "alpha" in kinds):
                skipped.append(f"{name} on {set_name} (built for beta {domain_of(pred).beta:g})")
                continue  # never scored on another objective
            where = _domain_cell(kinds)
            for mode in MODES:
                r = evaluate(pl, pred, problems, mode, raw=True)
                ef = EF.of(r.cost, fa)
                row = {"set": set_name, "method": name, "mode": mode, "domain": where}
                row |= {"ef": ef, "raw": 100.0 * r.raw_feasible.mean(), "after": ef.feasible}
                rows.append({**row, "TR": r.predict_ms, "TO": r.refine_ms, "TT": r.total_ms})
                if mode != "full":
                    points.setdefault(f"{set_name}, {mode}", []).append((float(np.median(r.total_ms)), ef.mean, name))
    return {"rows": rows, "points": points, "counts": counts, "fas": fas, "skipped": skipped}


def _env_rows(config: CompareConfig, predictors: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Run: each policy's HFM-v0 episodes (seeds ``env_seed ..``), the predictors through the reference policy."""
    import gymnasium as gym

    import hfm_env  # noqa: F401  (registers the env)
    from planners.reference import ReferencePolicy
    from training.policies import MinJerkPolicy, SB3Policy

    episodes, seed = config.episodes, config.env_seed
    env = gym.make("hfm_env/HFM-v0")
    rows: dict[str, dict[str, float]] = {}
    for name, pred in tqdm(predictors.items(), desc="env rollouts", leave=False):
        rows[f"{name}|full"] = _env_row(ReferencePolicy.for_env(env, predictor=pred), episodes, seed)
    rows["global NLP (cold, 4 starts)|-"] = _env_row(global_policy(env), episodes, seed)  # the online settings
    rows["min-jerk (fixed time), unverified|-"] = _env_row(MinJerkPolicy(env), episodes, seed)
    agent = pathlib.Path(config.sb3_model) if config.sb3_model else SB3_MODEL
    if agent.exists():
        rows[f"SB3 agent ({agent.name})|-"] = _env_row(SB3Policy(agent), episodes, seed)
    env.close()
    return rows


def report(config: CompareConfig, res: dict[str, Any], domain: str) -> None:
    """Write ``out``/compare.md (the tables, printed too) and ``out``/ef_vs_tt.png."""
    c = config
    table = _markdown(res["rows"], res["env"], _run_note(c) + _header(res["counts"], c, domain, res["skipped"]))
    if res["peers"]:
        table += "\n\n" + peer_rows.markdown(res["peers"], c.toppra_inputs, res["peer_counts"])
    out = pathlib.Path(c.out)
    atomic_write_text(out / "compare.md", table + "\n")
    print(table)
    _plot(res["points"], out / "ef_vs_tt.png")


def bench_compare(config: CompareConfig) -> dict[str, Any]:
    """Run the comparison of ``config``; write ``out``/compare.md and ``out``/ef_vs_tt.png; print the table.

    Returns
    -------
    dict
        ``rows``, ``env``, ``counts``, ``skipped``, ``peers`` (the tables' contents) and
        ``seconds`` (wall time of each stage).
    """
    t_start = time.perf_counter()
    seconds: dict[str, float] = {}

    def lap(stage: str) -> None:
        seconds[stage] = time.perf_counter() - t_start - sum(seconds.values())

    out = pathlib.Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    s = _setup(config)
    lap("set-up and re-planning requests")
    res = _score(s)
    lap("global solve and predictors")
    # the peers (time-optimal: the approach sets only, not the least-power settle set)
    res["peers"], res["peer_counts"] = [], {}
    if config.toppra_inputs >= 0:
        approach = {k: s["planners"][k] for k in ("paper", "re-planning")}
        res["peers"], res["peer_counts"] = _peers(s["sets"], res["fas"], approach, config)
    lap("peers")
    res["env"] = _env_rows(config, s["predictors"])
    lap("env rollouts")
    report(config, res, s["dom"].describe())
    lap("tables and figure")
    total = sum(seconds.values())
    print(f"\nwrote {out / 'compare.md'} and {out / 'ef_vs_tt.png'}")
    print(f"bench compare took {total:.0f} s: " + ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items()))
    print(
        f"The full comparison (every option at its default: the peers on every request): `{FULL_COMMAND}`; "
        f"its committed results: {FULL_REPORT}"
    )
    res["seconds"] = seconds
    return {k: res[k] for k in ("rows", "env", "counts", "skipped", "peers", "peer_counts", "seconds")}


def _peers(
    sets: dict[str, list[Problem]], fas: dict[str, np.ndarray], planners: dict[str, OptimalPlanner], c: CompareConfig
) -> tuple[list[dict[str, Any]], dict[str, tuple[int, int]]]:
    """The peers' rows on each set of ``planners`` (its sample, :func:`peer_sample`) and (used, total) per set."""
    table: list[dict[str, Any]] = []
    counts: dict[str, tuple[int, int]] = {}
    for set_name, pl in planners.items():
        idx = peer_sample(len(sets[set_name]), c.peer_inputs)
        counts[set_name] = (len(idx), len(sets[set_name]))
        problems = [sets[set_name][i] for i in idx]
        spline = spline_planner(pl, c.compile_spline)
        table += peer_rows.score(set_name, problems, fas[set_name][idx], pl, spline, c.toppra_inputs)
    return table, counts


def _run_note(config: CompareConfig) -> str:
    """The first line of a run other than the full comparison (its sizes, seeds); '' for the full one."""
    sizes = ("inputs", "episodes", "replan_episodes", "seed", "env_seed", "replan_seed", "toppra_inputs", "peer_inputs")
    if all(getattr(config, k) == getattr(CompareConfig(), k) for k in sizes):
        return ""
    return (
        f"Not the full comparison (that is `{FULL_COMMAND}`, every option at its default, results in "
        f"{FULL_REPORT}): this run's sizes and seeds are stated below.\n\n"
    )


def _header(counts: dict[str, tuple[int, int]], config: CompareConfig, domain: str, skipped: list[str]) -> str:
    seed, replan_seed, replan_episodes = config.seed, config.replan_seed, config.replan_episodes
    env_seed, episodes = config.env_seed, config.episodes
    (n_p, fa_p), (n_r, fa_r), (n_s, fa_s) = counts["paper"], counts["re-planning"], counts[SETTLE_SET]
    not_scored = "; ".join(skipped) if skipped else "none"
    return (
        f"Paper set: {n_p} requests drawn (seed {seed}) at the database's own settings ({domain}). "
        f"Re-planning: all {n_r + n_s} requests the reference policy made in {replan_episodes} held-out HFM-v0 "
        f"episodes (seeds {replan_seed}..{replan_seed + replan_episodes - 1}, every 4th period), answered in "
        f"the env's action space (tf >= 0.1 s): {n_r} while approaching, at the env's beta ('re-planning'), and "
        f"{n_s} once arrived, at beta 0 (least power, t_max 0.3 s: '{SETTLE_SET}'). The global solve finds a "
        f"verified optimum Fa for {fa_p} of {n_p}, {fa_r} of {n_r} and {fa_s} of {n_s}; eF (%) is over the "
        "requests with Fa whose result passes verification. 'feasible raw' and 'feasible after' are shares of "
        "all the set's requests (for the global NLP: its own success rate). Times: ms, median / p99 over all "
        "requests, failures included, one input at a time. 'built for': whether the requests lie inside what the "
        "predictor's database holds (outside: the number of requests with another t_max or a start in motion). "
        f"Not scored, because built for another objective: {not_scored}. "
        f"k = {KNN_K} and lambda = {LWR_LAMBDA} were chosen by `hfm bench paper` on its tuning draw "
        f"(seed {VALIDATION_SEED}), not on these inputs. Env: HFM-v0 difficulty 1, {episodes} held-out episodes "
        f"per policy (seeds {env_seed}..{env_seed + episodes - 1}); 'unsafe steps / ep': simulation steps per "
        "episode in violation of any limit (a step that breaks two counts once).\n\n"
    )


def _markdown(rows: list[dict[str, Any]], env_rows: dict[str, dict[str, float]], head: str) -> str:
    lines = [
        head
        + "| requests | method | refinement | built for | eF mean | eF p95 | feasible raw | feasible after | TR | TO "
        "| TT | env success | env unsafe steps / ep | env mean cost |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    ]
    used = set()
    for r in rows:
        key = f"{r['method']}|{r['mode']}"
        env = env_rows.get(key) if r["set"] == "re-planning" else None  # the env is re-planning (its beta)
        if env is not None:
            used.add(key)
        env_txt = f"{env['success']:.0f} % | {env['unsafe_steps']:.2f} | {env['cost']:.2f}" if env else "- | - | -"
        ef = r["ef"]
        ef_txt = "reference | reference" if ef is None else f"{ef.mean:.2f} | {ef.p95:.2f}"
        raw = "-" if not np.isfinite(r["raw"]) else f"{r['raw']:.1f} %"
        lines.append(
            f"| {r['set']} | {r['method']} | {r['mode']} | {r['domain']} | {ef_txt} | {raw} "
            f"| {r['after']:.1f} % | {_stat(r['TR'])} | {_stat(r['TO'])} | {_stat(r['TT'])} | {env_txt} |"
        )
    for key, env in env_rows.items():
        if key in used:
            continue
        method, mode = key.split("|")
        lines.append(
            f"| env only | {method} | {mode} | - | - | - | - | - | - | - | - "
            f"| {env['success']:.0f} % | {env['unsafe_steps']:.2f} | {env['cost']:.2f} |"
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
