"""Property-based tests (hypothesis) of the public boundaries: requests, planner, predictors, batch CLI, env.

Each property draws random inputs and the boundary ones (joint limits exactly, speeds at
their limits, t_max of 1e-6 and 1e6 s, beta 0 and 1, NaN and infinities, wrong shapes,
non-numbers). Profiles are registered in ``conftest.py``: ``ci`` (default, bounded and
deterministic) and ``long`` (``HYPOTHESIS_PROFILE=long``).

Feasible trajectories are re-checked here, independently of :mod:`planners.verify`, on
20,001 uniform samples (20 times the verifier's 1,001): joint range, speed, acceleration,
torque (inverse dynamics), tip speed, tf <= t_max, |qdd(tf)| <= a_s and the boundary
conditions, each with the verifier's relative tolerance of 1e-9.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import pathlib
import re
import tempfile

import numpy as np
import pytest

pytest.importorskip("hypothesis")

from hypothesis import event, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hfm_env.dynamics import dynamics
from hfm_env.kinematics import tip_velocity
from hfm_env.model import default_params
from planners.problem import PlannerConfig, Problem
from hfm_env.trajectory import PolynomialTrajectory

PRM = default_params()
CFG = PlannerConfig()
DYN = dynamics(PRM)
ROOT = pathlib.Path(__file__).resolve().parents[1]
LO, HI = PRM.q_min.astype(float), PRM.q_max.astype(float)
QD_MAX, V_MAX = PRM.qd_max.astype(float), float(PRM.v_max_ee)
#: dense samples of the independent check: 20 times the verifier's 1,001
N_DENSE = 20_001
#: relative tolerance of every limit (the verifier's)
REL = 1e-9
NONFINITE = (math.nan, math.inf, -math.inf)
NAMES = ("q0", "qc", "qd0", "beta", "alpha", "t_max")


def strict_loads(text: str):
    """``json.loads`` that rejects NaN / Infinity / -Infinity (not JSON)."""

    def reject(const: str):
        raise ValueError(f"non-standard JSON constant {const}")

    return json.loads(text, parse_constant=reject)


def named(message: str) -> set[str]:
    """The request arguments a message names (as whole words)."""
    return {n for n in NAMES if re.search(rf"(?<![A-Za-z0-9_]){n}(?![A-Za-z0-9_])", message)}


# ------------------------------------------------------------------ strategies
def _joint(i: int) -> st.SearchStrategy[float]:
    lo, hi = float(LO[i]), float(HI[i])
    return st.one_of(st.sampled_from([lo, hi, 0.5 * (lo + hi)]), st.floats(lo, hi))


#: configurations inside the joint range, its corners included
CONFIG = st.tuples(_joint(0), _joint(1), _joint(2)).map(list)
#: values that are not numbers (for vectors and for scalars)
NON_NUMBERS = st.sampled_from(["abc", "1.5", "", None, b"1", {"x": 1}, object(), 1 + 2j, [], ["a"]])


def _with(q: list[float], i: int, v: float) -> list[float]:
    q = list(q)
    q[i] = v
    return q


def _outside(q: list[float], i: int, d: float, above: bool) -> list[float]:
    return _with(q, i, float(HI[i] + d) if above else float(LO[i] - d))


#: configurations any validator must reject (non-finite, out of range, wrong shape, not numbers)
BAD_CONFIG = st.one_of(
    st.builds(_with, CONFIG, st.integers(0, 2), st.sampled_from(NONFINITE)),
    st.builds(_outside, CONFIG, st.integers(0, 2), st.floats(1e-6, 10.0), st.booleans()),
    st.lists(st.floats(-1.0, 1.0), max_size=6).filter(lambda v: len(v) != 3),
    st.builds(lambda a, b: [a, b], CONFIG, CONFIG),  # a batch where one is wanted
    st.builds(lambda q, i, x: _with(q, i, x), CONFIG, st.integers(0, 2), NON_NUMBERS),
    st.floats(allow_nan=True),  # a scalar
    NON_NUMBERS,
)
#: configurations outside the range but finite and of the right shape
OUT_OF_RANGE = st.builds(_outside, CONFIG, st.integers(0, 2), st.floats(1e-6, np.pi), st.booleans())


@st.composite
def speeds(draw) -> list[float]:
    """Joint speeds within |qd| <= qd_max: zero, small, random, or some exactly at the limit."""
    kind = draw(st.sampled_from(["zero", "small", "random", "limit"]))
    if kind == "zero":
        return [0.0, 0.0, 0.0]
    u = [draw(st.floats(-1.0, 1.0)) * (0.2 if kind == "small" else 1.0) for _ in range(3)]
    if kind == "limit":
        u = [draw(st.sampled_from([-1.0, 1.0])) if draw(st.booleans()) else x for x in u]
    return [float(x * m) for x, m in zip(u, QD_MAX, strict=True)]


BAD_SPEEDS = st.one_of(
    st.builds(_with, speeds(), st.integers(0, 2), st.sampled_from(NONFINITE)),
    st.builds(
        lambda q, i, f: _with(q, i, float(QD_MAX[i] * f)), speeds(), st.integers(0, 2), st.floats(1.0 + 1e-6, 1e3)
    ),
    st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=6).filter(lambda v: len(v) != 3),
    NON_NUMBERS.filter(lambda v: v is not None),  # None means "zero"
)
BETA = st.one_of(st.sampled_from([0.0, 1.0, 0, 1]), st.floats(0.0, 1.0))
BAD_BETA = st.one_of(
    st.sampled_from([*NONFINITE, True, 10**400]),
    st.floats(1.0, 1e300, exclude_min=True),
    st.floats(-1e300, -1e-300),
    NON_NUMBERS,
)
# alpha in planners.problem.ALPHA_RANGE = [1e-3, 1e3] 1/s (where the NLP's scaling holds; written out here)
ALPHA = st.one_of(st.sampled_from([1e-3, 10.0, 1e3]), st.floats(1e-3, 1e3))
BAD_ALPHA = st.one_of(
    st.sampled_from([*NONFINITE, 0.0, -0.0, 10**400, 1e-6, 1e6, 5e-324, np.nextafter(1e3, 2e3)]),
    st.floats(-1e300, -1e-300),
    st.floats(1e3, 1e300, exclude_min=True),
    st.floats(5e-324, 1e-3, exclude_max=True),
    NON_NUMBERS,
)
T_MAX = st.one_of(st.sampled_from([1e-6, 1e6, 2.0]), st.floats(1e-6, 1e6))
BAD_T_MAX = st.one_of(st.sampled_from([*NONFINITE, 0.0, -0.0, 10**400]), st.floats(-1e300, -1e-300), NON_NUMBERS)
GOOD = {"q0": CONFIG, "qc": CONFIG, "qd0": st.one_of(st.none(), speeds()), "beta": BETA, "alpha": ALPHA, "t_max": T_MAX}
BAD = {"q0": BAD_CONFIG, "qc": BAD_CONFIG, "qd0": BAD_SPEEDS, "beta": BAD_BETA, "alpha": BAD_ALPHA, "t_max": BAD_T_MAX}


def _tip_speed(q0, qd0) -> float:
    return float(np.linalg.norm(tip_velocity(np.asarray(q0, float), np.asarray(qd0, float), PRM)))


# ------------------------------------------------------------------ dense check
def dense_failures(traj: PolynomialTrajectory, pb: Problem, n: int = N_DENSE) -> dict[str, float]:
    """Worst excess of each limit (in its unit) on ``n`` uniform samples; {} when all hold."""
    tf = traj.tf
    ts = np.linspace(0.0, tf, n)
    q, qd, qdd = traj.state(ts)
    tau = DYN.inverse_dynamics(q, qd, qdd)
    v = np.linalg.norm(tip_velocity(q, qd, PRM), axis=1)
    checks = {
        "q": (float(np.max(np.maximum(q - HI, LO - q))), 1.0),
        "qd": (float(np.max(np.abs(qd) - QD_MAX)), float(QD_MAX.max())),
        "qdd": (float(np.max(np.abs(qdd) - PRM.qdd_max)), float(PRM.qdd_max.max())),
        "tau": (float(np.max(np.abs(tau) - PRM.tau_max)), float(PRM.tau_max.max())),
        "v_ee": (float(v.max() - V_MAX), V_MAX),
        "tf": (tf - pb.t_max, pb.t_max),
        "qdd_end": (float(np.max(np.abs(qdd[-1])) - CFG.a_s), max(CFG.a_s, 1.0)),
    }
    out = {k: over for k, (over, scale) in checks.items() if not over <= REL * scale}
    bc = np.concatenate([q[0] - pb.q0, qd[0] - pb.qd0, q[-1] - pb.qc, qd[-1]])
    if not float(np.max(np.abs(bc))) <= 1e-7:
        out["boundary"] = float(np.max(np.abs(bc)))
    if not tf > 0:
        out["tf>0"] = tf
    return out


def _problem(q0, qc, qd0, beta, t_max) -> Problem:
    """A valid request; qd0 scaled down when its tip speed exceeds the ISO limit."""
    qd0 = np.asarray(qd0, dtype=float)
    v = _tip_speed(q0, qd0)
    if v > V_MAX:
        qd0 = qd0 * (V_MAX / v) * (1 - 1e-9)
    return Problem.make(q0, qc, qd0=qd0, beta=beta, t_max=t_max)


def _check_result(res, pb: Problem) -> None:
    event("feasible" if res.feasible else "infeasible")  # see pytest --hypothesis-show-statistics
    js = strict_loads(json.dumps(res.to_json(), allow_nan=True))  # NaN would be rejected here
    if res.feasible:
        assert res.trajectory is not None and res.params is not None and len(res.params) == 7
        assert np.all(np.isfinite(res.params)) and res.params[-1] == pytest.approx(res.tf)
        assert all(v <= 0 or v <= REL * 1e3 for v in res.violations.values()), res.violations
        bad = dense_failures(res.trajectory, pb)
        assert not bad, f"feasible result fails the dense check: {bad}; request {pb.as_dict()}, C {res.params}"
        assert js["feasible"] is True
    else:
        assert js["feasible"] is False and js["status"]


# ------------------------------------------------------------------ Problem.make
@given(data=st.data())
def test_problem_make_rejects_with_the_argument_name_or_returns_a_valid_problem(data):
    n_bad = data.draw(st.sampled_from([0, 0, 1, 1, 1, 2]), label="n_bad")
    bad = set(data.draw(st.permutations(NAMES), label="order")[:n_bad])
    args = {k: data.draw(BAD[k] if k in bad else GOOD[k], label=k) for k in NAMES}
    maybe: set[str] = set()
    if "qd0" not in bad and args["qd0"] is not None:  # within qd_max: the tip speed decides
        if "q0" in bad:
            maybe.add("qd0")
        else:
            v = _tip_speed(args["q0"], args["qd0"])
            if v > V_MAX * (1 + 1e-6):
                bad.add("qd0")
            elif v > V_MAX * (1 - 1e-6):
                maybe.add("qd0")
    try:
        pb = Problem.make(
            args["q0"], args["qc"], qd0=args["qd0"], beta=args["beta"], alpha=args["alpha"], t_max=args["t_max"]
        )
    except ValueError as exc:
        assert bad | maybe, f"a valid request was rejected: {exc}"
        assert named(str(exc)) & (bad | maybe), f"{exc!s} names none of the bad arguments {sorted(bad)}"
        return
    assert not bad, f"accepted although {sorted(bad)} are invalid: {args}"
    for name in ("q0", "qc", "qd0"):
        v = getattr(pb, name)
        assert v.shape == (3,) and v.dtype == float and np.all(np.isfinite(v)), name
        assert not v.flags.writeable
    np.testing.assert_array_equal(pb.q0, np.asarray(args["q0"], dtype=float))
    np.testing.assert_array_equal(pb.qc, np.asarray(args["qc"], dtype=float))
    for q in (pb.q0, pb.qc):
        assert np.all(q >= LO - 1e-9) and np.all(q <= HI + 1e-9)
    assert np.all(np.abs(pb.qd0) <= QD_MAX * (1 + 1e-9))
    assert _tip_speed(pb.q0, pb.qd0) <= V_MAX * (1 + 1e-9)
    assert isinstance(pb.beta, float) and 0.0 <= pb.beta <= 1.0
    assert isinstance(pb.alpha, float) and math.isfinite(pb.alpha) and pb.alpha > 0
    assert isinstance(pb.t_max, float) and math.isfinite(pb.t_max) and pb.t_max > 0
    strict_loads(json.dumps(pb.as_dict()))


# ------------------------------------------------------------------ planner
#: motion-time bounds of planner requests: the extremes, and the useful range (the paper's 2 s inside)
PLAN_T_MAX = st.one_of(st.sampled_from([1e-6, 1e6, 2.0, 3.0]), st.floats(0.05, 3.0), st.floats(1.0, 3.0))
#: strategies of a planner request's arguments (the ones of ``_problem``)
PLAN_REQUEST = {"q0": CONFIG, "qc": CONFIG, "qd0": speeds(), "beta": BETA, "t_max": PLAN_T_MAX}


@given(**PLAN_REQUEST)
def test_solve_feasible_results_pass_a_20x_denser_check(planner, q0, qc, qd0, beta, t_max):
    pb = _problem(q0, qc, qd0, beta, t_max)
    res = planner.solve(pb, starts=1)
    _check_result(res, pb)
    if t_max == 1e-6 and (q0 != qc or any(qd0)):
        assert not res.feasible  # shorter than any motion (standing still is the only 1 us "motion")


C2 = st.one_of(st.sampled_from([0.0, -7.5, 7.5]), st.floats(-10.0, 10.0))
C3 = st.one_of(st.sampled_from([0.0, -100.0, 100.0]), st.floats(-150.0, 150.0))
TF = st.one_of(st.sampled_from([1e-6, 0.05, 0.1, 3.0, 1e6]), st.floats(1e-3, 4.0))
GUESS = st.tuples(C2, C3, C2, C3, C2, C3, TF).map(list)


@given(
    **PLAN_REQUEST,
    guess=st.one_of(GUESS, st.just("min-jerk"), st.floats(-0.5, 0.5).map(lambda e: ("optimum", e))),
    mode=st.sampled_from(["feasibility", "full"]),
)
def test_refine_feasible_results_pass_a_20x_denser_check(planner, q0, qc, qd0, beta, t_max, guess, mode):
    """Random guesses, the min-jerk one, and the optimum scaled by 1 + e (what predictors give)."""
    from planners.predictors.min_jerk import MinJerkPredictor

    pb = _problem(q0, qc, qd0, beta, t_max)
    if guess == "min-jerk":
        guess = MinJerkPredictor().predict(q0, qc, t_max=min(t_max, 3.0))
    elif isinstance(guess, tuple):
        opt = planner.solve(pb, starts=1)
        if opt.params is None:
            return
        guess = opt.params * (1.0 + guess[1])
    res = planner.refine(pb, guess, mode=mode)
    _check_result(res, pb)


BAD_GUESS = st.one_of(
    st.builds(_with, GUESS, st.integers(0, 6), st.sampled_from(NONFINITE)),
    st.builds(lambda g, tf: _with(g, 6, tf), GUESS, st.sampled_from([0.0, -0.0, -1e-6, -1.0, -1e6])),
    st.lists(st.floats(-1.0, 1.0), max_size=10).filter(lambda v: len(v) != 7),
    st.builds(lambda g: [g], GUESS),  # shape (1, 7)
    st.floats(allow_nan=True),
    st.none(),
)


@given(q0=CONFIG, qc=CONFIG, guess=BAD_GUESS, mode=st.sampled_from(["feasibility", "full"]))
def test_refine_rejects_bad_guesses_naming_guess(planner, q0, qc, guess, mode):
    pb = Problem.make(q0, qc)
    with pytest.raises(ValueError, match=r"\bguess\b"):
        planner.refine(pb, guess, mode=mode)


@pytest.mark.parametrize("guess", [["a"] * 7, {"tf": 1.0}, [[1.0] * 3, [1.0] * 4]], ids=["strings", "dict", "ragged"])
def test_refine_rejects_non_numbers_naming_guess(planner, guess):
    pb = Problem.make([0.0, 0.0, -1.0], [0.5, 0.2, -0.8])
    with pytest.raises(ValueError, match=r"\bguess\b"):
        planner.refine(pb, guess)


# ------------------------------------------------------------------ predictors
PREDICTORS = ("knn", "k0kc", "lwr", "neural", "neural-replan", "min-jerk")


@pytest.fixture(scope="module")
def predictors():
    from planners.predictors.min_jerk import MinJerkPredictor
    from planners.database import load
    from planners.predictors.neural import DEFAULT_MODEL, REPLAN_MODEL, NeuralPredictor
    from planners.predictors.regression import CMLWR, CMkNN, K0KcNN

    db = load(ROOT / "checkpoints" / "db_20x5.npz")
    return _Quiet(
        {
            "knn": CMkNN(k=3).fit(db),
            "k0kc": K0KcNN(4, 2).fit(db),
            "lwr": CMLWR(0.5).fit(db),
            "neural": NeuralPredictor.load(DEFAULT_MODEL),
            "neural-replan": NeuralPredictor.load(REPLAN_MODEL),
            "min-jerk": MinJerkPredictor(),
        }
    )


class _Quiet(dict):
    """A dict with a short repr (hypothesis prints the fixtures of a failing example)."""

    def __repr__(self) -> str:
        return f"<{len(self)} predictors>"


def _assert_prediction(c, shape=(7,)) -> None:
    c = np.asarray(c)
    assert c.shape == shape, c.shape
    assert np.all(np.isfinite(c)), c
    assert np.all(c[..., 6] > 0), c


@pytest.mark.parametrize("name", PREDICTORS)
@given(q0=CONFIG, qc=CONFIG, qd0=speeds(), t_max=st.one_of(st.none(), T_MAX))
def test_predict_valid_inputs_give_seven_finite_numbers(predictors, name, q0, qc, qd0, t_max):
    pred = predictors[name]
    _assert_prediction(pred.predict(q0, qc))
    _assert_prediction(pred.predict(np.array(q0), np.array(qc), qd0=qd0, t_max=t_max))
    _assert_prediction(pred.predict(np.array([q0, qc]), np.array([qc, q0])), shape=(2, 7))


@pytest.mark.parametrize("name", PREDICTORS)
@given(data=st.data())
def test_predict_invalid_inputs_raise_naming_the_argument(predictors, name, data):
    pred = predictors[name]
    which = data.draw(st.sampled_from(["q0", "qc"]), label="which")
    bad = data.draw(BAD_CONFIG.filter(lambda v: not _finite_triple(v)), label="bad")  # out of range: below
    good = data.draw(CONFIG)
    q0, qc = (bad, good) if which == "q0" else (good, bad)
    with pytest.raises(ValueError) as info:
        pred.predict(q0, qc)
    assert named(str(info.value)) & {which}, f"{info.value!s} does not name {which}"


def _finite_triple(v) -> bool:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    return a.shape == (3,) and bool(np.all(np.isfinite(a)))


@pytest.mark.parametrize("name", ["neural", "neural-replan", "min-jerk"])
@given(q0=CONFIG, qc=CONFIG, t_max=BAD_T_MAX.filter(lambda v: v is not None))
def test_predict_bad_t_max_raises_naming_t_max(predictors, name, q0, qc, t_max):
    with pytest.raises(ValueError, match=r"\bt_max\b"):
        predictors[name].predict(q0, qc, t_max=t_max)


@pytest.mark.parametrize("name", PREDICTORS)
@given(q0=st.one_of(CONFIG, OUT_OF_RANGE), qc=st.one_of(CONFIG, OUT_OF_RANGE))
def test_predict_outside_the_joint_range_extrapolates_or_raises(predictors, name, q0, qc):
    """Predictors take raw observations (``hfm rollout``), so joint-range checks are Problem.make's."""
    try:
        c = predictors[name].predict(q0, qc)
    except ValueError as exc:
        assert named(str(exc)) & {"q0", "qc"}
        return
    _assert_prediction(c)


# ------------------------------------------------------------------ hfm solve --batch
def _dumps(obj) -> str:
    return json.dumps(obj, ensure_ascii=False)  # raw unicode in the file, as users write it


@st.composite
def valid_line(draw) -> tuple[str, dict]:
    req = {"q0": draw(CONFIG), "qc": draw(CONFIG)}
    for key, strat in (("qd0", st.one_of(st.none(), st.just([0.0, 0.0, 0.0]))), ("beta", BETA), ("t_max", T_MAX)):
        if draw(st.booleans()):
            req[key] = draw(strat)
    if draw(st.booleans()):
        req["alpha"] = draw(st.sampled_from([1.0, 10.0, 100.0]))
    return _dumps(req), req


TEXT = st.text(st.characters(blacklist_characters="\n\r", blacklist_categories=("Cs",)), max_size=30)


@st.composite
def invalid_line(draw) -> str:
    kind = draw(st.sampled_from(["value", "unknown", "missing", "broken", "non-object"]))
    _, req = draw(valid_line())
    if kind == "value":
        key = draw(st.sampled_from(NAMES))
        junk = st.one_of(
            TEXT, st.sampled_from([*NONFINITE, -1.0, 10**400, True, [], {}]), st.lists(st.floats(), max_size=4)
        )
        req[key] = draw(BAD[key].filter(lambda v: _json_able(v)) | junk)
        if key == "qd0" and req[key] is None:
            req[key] = "none"
        return json.dumps(req, ensure_ascii=draw(st.booleans()))  # allow_nan: writes NaN / Infinity tokens
    if kind == "unknown":
        req[draw(TEXT.filter(lambda k: k not in NAMES))] = draw(st.floats(allow_nan=False))
        return _dumps(req)
    if kind == "missing":
        del req[draw(st.sampled_from(["q0", "qc"]))]
        return _dumps(req)
    if kind == "broken":
        text = _dumps(req)
        return text[: draw(st.integers(1, len(text) - 1))] + draw(TEXT)
    return _dumps(draw(st.one_of(st.lists(st.integers(), max_size=3), st.floats(), TEXT, st.none(), st.booleans())))


def _json_able(v) -> bool:
    try:
        json.dumps(v)
    except (TypeError, ValueError):
        return False
    return True


@given(
    lines=st.lists(
        st.one_of(valid_line().map(lambda t: ("valid", t[0])), invalid_line().map(lambda s: ("invalid", s))),
        min_size=1,
        max_size=4,
    ),
    blank=st.booleans(),
)
def test_batch_lines_are_strict_json_results(planner, lines, blank):
    from training.cli import main

    text = [s for _, s in lines]
    if blank:
        text.insert(1, "   ")
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "requests.jsonl"
        path.write_text("\n".join(text) + "\n", encoding="utf-8")
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            rc = main(["solve", "--batch", str(path), "--starts", "1"])
    assert rc == 0
    results = out.getvalue().splitlines()
    assert len(results) == len(text), (text, results)  # one answer per input line, blank ones included
    if blank:
        assert strict_loads(results.pop(1))["status"].startswith("invalid: line 2")
    expected = list(lines)
    assert len(results) == len(expected), (text, results)
    for (kind, line), raw in zip(expected, results, strict=True):
        res = strict_loads(raw)
        assert isinstance(res, dict) and isinstance(res.get("status"), str)
        if kind == "invalid" or res["status"].startswith("invalid"):
            assert kind == "invalid", f"a valid request was reported invalid: {line!r} -> {res['status']}"
            assert res["feasible"] is False and re.match(r"invalid: line \d+: .+", res["status"]), res
            continue
        req = strict_loads(line)
        pb = Problem.make(
            req["q0"], req["qc"], qd0=req.get("qd0"), beta=req.get("beta", 0.5), t_max=req.get("t_max", 2.0)
        )
        assert res["q0"] == pb.q0.tolist() and res["qc"] == pb.qc.tolist() and res["t_max"] == pb.t_max
        event("batch: feasible" if res["feasible"] else "batch: infeasible")
        if res["feasible"]:
            coeffs = np.array(res["coeffs"], dtype=float)
            traj = PolynomialTrajectory(breaks=np.array([0.0, res["tf"]]), coeffs=coeffs[None])
            bad = dense_failures(traj, pb)
            assert not bad, f"feasible batch result fails the dense check: {bad}; line {line!r}"


# ------------------------------------------------------------------ HFM-v0
@pytest.fixture(scope="module")
def env():
    import gymnasium

    import hfm_env  # noqa: F401  (registers HFM-v0)

    e = gymnasium.make("hfm_env/HFM-v0")
    yield e
    e.close()


LOW, HIGH = -np.ones(7, dtype=np.float32), np.ones(7, dtype=np.float32)
NONFINITE_ST = st.sampled_from(NONFINITE)
ACTION = st.one_of(
    arrays(np.float32, 7, elements=st.floats(-1.0, 1.0, width=32)),
    st.sampled_from([LOW, HIGH, np.zeros(7, np.float32), np.where(np.arange(7) % 2, LOW, HIGH)]),
    arrays(np.float64, 7, elements=st.floats(-10.0, 10.0)),  # beyond the box: clipped
    st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7),
)


def _assert_obs(env, obs) -> None:
    assert obs.shape == env.observation_space.shape and np.all(np.isfinite(obs)), obs
    assert env.observation_space.contains(obs), obs


@given(seed=st.integers(0, 2**31 - 1), actions=st.lists(ACTION, min_size=1, max_size=3))
def test_env_steps_keep_observations_finite_and_in_the_space(env, seed, actions):
    assert np.array_equal(env.action_space.low, LOW) and np.array_equal(env.action_space.high, HIGH)
    obs, _ = env.reset(seed=seed)
    _assert_obs(env, obs)
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        _assert_obs(env, obs)
        assert math.isfinite(float(reward)) and isinstance(terminated, bool) and isinstance(truncated, bool)
        if terminated or truncated:
            break


BAD_ACTION = st.one_of(
    st.builds(_with, st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7), st.integers(0, 6), NONFINITE_ST),
    st.lists(st.floats(-1.0, 1.0), max_size=10).filter(lambda v: len(v) != 7),
    st.builds(lambda a: np.stack([a, a]), arrays(np.float32, 7, elements=st.floats(-1.0, 1.0, width=32))),
    st.floats(-1.0, 1.0),
)


@given(seed=st.integers(0, 2**31 - 1), action=BAD_ACTION)
def test_env_rejects_bad_actions_naming_action(env, seed, action):
    env.reset(seed=seed)
    with pytest.raises(ValueError, match=r"\baction\b"):
        env.step(action)
    obs2, *_ = env.step(np.zeros(7, np.float32))  # the env is still usable
    _assert_obs(env, obs2)


@pytest.mark.parametrize("action", [["a"] * 7, {"c": 1}, [[0.0] * 3, [0.0] * 4]], ids=["strings", "dict", "ragged"])
def test_env_rejects_non_numbers_naming_action(env, action):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"\baction\b"):
        env.step(action)
