"""Every request set, seeded from :mod:`training.seeds`: the paper's (:func:`random_problems`), rest to rest
(:func:`draw_rest_to_rest`, :func:`beta_requests`), re-planning (:func:`replan_request_arrays`,
:func:`replanning_requests`), soak (:func:`soak_requests`) and validation (:func:`validation_requests`).
Units: rad, rad/s, s."""

from __future__ import annotations

from typing import Any

import numpy as np

from hfm_env.kinematics import tip_velocity
from hfm_env.model import HFMParams, default_params
from hfm_env.workspace import sample_initial_configurations, sample_objective_configurations
from planners.domain import domain_of
from planners.predictors.neural import NeuralPredictor
from planners.problem import ALPHA, BETA, Problem
from training.data.beta_ranges import BETA_RANGE, T_MAX_RANGE, check_beta_range, check_count, check_ranges
from training.episode import run_episode
from training.seeds import BETA_DB_SEED, NLP_SEED, REPLAN_BETA_DB_SEED, REPLAN_DB_EPISODES, REPLAN_TEST_SEED, SOAK_SEED

#: the re-planning requests of the settle stage (beta 0) among :func:`replanning_requests`
SETTLE_SET = "re-planning, settle"
#: share of soak requests with one joint of q0 exactly on a limit
ON_LIMIT_SHARE = 0.25
#: share of soak requests that start in motion
MOVING_SHARE = 0.5
#: a moving start has |qd0_i| <= this share of qd_max ...
SPEED_SHARE = 0.9
#: ... and a tip speed <= this share of Vs
TIP_SHARE = 0.9
#: range of beta of the soak requests
SOAK_BETA_RANGE = (0.0, 1.0)
#: range of t_max (s) of the soak requests
SOAK_T_MAX_RANGE = (0.3, 3.0)
#: factor by which a too fast qd0 is shrunk, repeatedly
SHRINK = 0.8


def random_problems(
    n: int,
    seed: int = NLP_SEED,
    t_max: float = 2.0,
    moving: float = 0.5,
    beta: float | None = None,
    alpha: float | None = None,
) -> list[Problem]:
    """``n`` seeded requests: q0 from SE, qc from SC, beta ~ U[0, 1] unless ``beta`` is given.

    A share ``moving`` of them starts in motion, as re-planning does: qd0 uniform
    in +-50 % of the speed limit (scaled down if the tip would exceed Vs). ``alpha``
    (1/s): the time-term scale (default the paper's). q0 is drawn from seed ``seed``,
    qc from ``seed + 1``, beta and qd0 from ``seed + 2`` (the beta draw is made even
    when ``beta`` is fixed, so the rest of a draw does not depend on it).
    """
    q0 = sample_initial_configurations(n, seed)
    qc = sample_objective_configurations(n, seed + 1)
    rng = np.random.default_rng(seed + 2)
    drawn = rng.uniform(0.0, 1.0, n)
    betas = drawn if beta is None else np.full(n, float(beta))
    extra = {} if alpha is None else {"alpha": float(alpha)}
    out = []
    for i in range(n):
        pb = Problem.make(q0[i], qc[i], beta=float(betas[i]), t_max=t_max, **extra)
        qd0 = rng.uniform(-0.5, 0.5, 3) * pb.params.qd_max
        if rng.uniform() < moving:
            for scale in (1.0, 0.5, 0.25):
                try:
                    pb = pb.replace(qd0=scale * qd0)
                    break
                except ValueError:
                    continue
        out.append(pb)
    return out


def draw_rest_to_rest(n: int, seed: int, t_max_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` seeded inputs: q0 (N, 3) from SE (seed), qc (N, 3) from SC (seed + 1), t_max (N,; s) uniform (seed + 2).

    ``hfm bench beta``'s held-out inputs and the conservative output's validation draws
    (:mod:`training.conservative_output`), on their own seeds.
    """
    q0 = sample_initial_configurations(n, seed)
    qc = sample_objective_configurations(n, seed + 1)
    t_max = np.random.default_rng(seed + 2).uniform(t_max_range[0], t_max_range[1], n)
    return q0, qc, t_max


def beta_requests(
    n: int,
    seed: int = BETA_DB_SEED,
    beta_range: tuple[float, float] = BETA_RANGE,
    t_max_range: tuple[float, float] = T_MAX_RANGE,
) -> dict[str, np.ndarray]:
    """``n`` seeded rest-to-rest requests over beta and t_max (:mod:`training.data.beta_db`'s module docstring).

    Parameters
    ----------
    n : int
        Number of requests (>= 1).
    seed : int
        q0 from ``seed``, qc from ``seed + 1``, beta and t_max from ``seed + 2``.
    beta_range : (float, float)
        Interval of beta (-), within [0, 1].
    t_max_range : (float, float)
        Interval of t_max (s), within (0, 3] (the env's longest motion,
        :data:`hfm_env.settings.TF_RANGE`).

    Returns
    -------
    dict
        ``q0``, ``qd0`` (zero), ``qc`` (N, 3; rad, rad/s), ``t_max`` (N,; s), ``beta`` (N,),
        ``keep_out`` (N,; False).
    """
    n = check_count(n)
    (b_lo, b_hi), (t_lo, t_hi) = check_ranges(beta_range, t_max_range)
    q0 = sample_initial_configurations(n, seed)
    qc = sample_objective_configurations(n, seed + 1)
    rng = np.random.default_rng(seed + 2)
    beta = rng.uniform(b_lo, b_hi, n)
    t_max = rng.uniform(t_lo, t_hi, n)
    return {
        "q0": q0,
        "qd0": np.zeros((n, 3)),
        "qc": qc,
        "t_max": t_max,
        "beta": beta,
        "keep_out": np.zeros(n, dtype=bool),
    }


def replan_request_arrays(
    episodes: int,
    seed: int = REPLAN_DB_EPISODES.start,
    stride: int = 4,
    difficulty: int = 1,
    beta: float = BETA,
    beta_range: tuple[float, float] | None = None,
    beta_seed: int = REPLAN_BETA_DB_SEED,
) -> dict[str, np.ndarray]:
    """Record the reference policy's requests in HFM-v0 episodes (:mod:`training.data.replan`'s module docstring).

    Parameters
    ----------
    episodes : int
        Episodes (seeds ``seed ..``).
    seed : int
        First episode seed.
    stride : int
        Record every ``stride``-th period.
    difficulty : int
        Env difficulty.
    beta : float
        The env's time/power weight (the policy's, in the episodes).
    beta_range : (float, float), optional
        Sample the requests' beta: each request's beta uniform in this interval (within
        [0, 1]) instead of the one the policy asked; ``None`` (default) keeps the policy's.
    beta_seed : int
        Seed of the generator of those betas (one draw per request, in request order).

    Returns
    -------
    dict
        ``q0``, ``qd0``, ``qc`` (N, 3), ``t_max``, ``beta``, ``keep_out`` (N,).
    """
    import gymnasium as gym

    from planners.reference import ReferencePolicy

    if episodes < 1 or stride < 1:
        raise ValueError(f"episodes and stride must be integers in [1, inf); got {episodes}, {stride}")
    b_rng = None if beta_range is None else check_beta_range(beta_range)
    env = gym.make("hfm_env/HFM-v0", difficulty=difficulty, beta=beta)
    policy = ReferencePolicy.for_env(env)
    recorded: list[Problem] = []

    def record(period: int, *_: Any) -> None:
        if period % stride == 0 and policy.last_problem is not None:
            recorded.append(policy.last_problem)

    try:
        for ep in range(episodes):
            run_episode(env, policy, seed + ep, record)
    finally:
        env.close()
    keys = ("q0", "qd0", "qc", "t_max", "beta", "keep_out")
    req = {k: np.array([getattr(p, k) for p in recorded], dtype=bool if k == "keep_out" else float) for k in keys}
    req.update({k: req[k].reshape(-1, 3) for k in ("q0", "qd0", "qc")})
    if b_rng is not None:
        req["beta"] = np.random.default_rng(beta_seed).uniform(b_rng[0], b_rng[1], len(recorded))
    return req


def replanning_requests(episodes: int, seed: int = REPLAN_TEST_SEED) -> list[Problem]:
    """The reference policy's requests over held-out HFM-v0 episodes (every 4th period), as problems:
    the re-planning set of ``hfm bench compare`` and ``hfm bench beta --replan``."""
    return problems_of(replan_request_arrays(episodes, seed=seed, stride=4))


def problems_of(req: dict[str, np.ndarray], alpha: float = ALPHA) -> list[Problem]:
    """The requests ``req`` (``q0``, ``qd0``, ``qc``, ``t_max``, ``beta``, ``keep_out``: the arrays of
    :func:`replan_request_arrays` and :func:`beta_requests`) as problems at ``alpha`` (1/s)."""
    rows = zip(req["q0"], req["qd0"], req["qc"], req["t_max"], req["beta"], req["keep_out"], strict=True)
    return [
        Problem.make(q0, qc, qd0=qd0, beta=float(b), alpha=alpha, t_max=float(t), keep_out=bool(k))
        for q0, qd0, qc, t, b, k in rows
    ]


def soak_requests(n: int, seed: int = SOAK_SEED, start: int = 0, params: HFMParams | None = None) -> list[Problem]:
    """Requests ``start .. start + n - 1`` of the seeded soak sequence (``hfm bench soak``).

    Request ``i`` is drawn from its own generator ``numpy.random.default_rng([seed, i])``,
    so any slice can be regenerated on its own (a fresh process re-runs one block) and
    does not depend on ``n``. The distribution is the one of the reported 3,000-request input that
    broke the stateful qpOASES solver:

    * q0 and qc uniform over the joint box ``[q_min, q_max]`` (rad); with probability
      :data:`ON_LIMIT_SHARE` one random joint of q0 is set exactly to one of its limits;
    * beta ~ U[0, 1]; t_max ~ U[0.3, 3] s;
    * with probability :data:`MOVING_SHARE` the arm starts in motion: qd0 uniform in
      +-90 % of ``qd_max`` (rad/s), shrunk by :data:`SHRINK` until the tip speed is at
      most 90 % of Vs (``v_max_ee``, m/s); otherwise qd0 = 0.

    Parameters
    ----------
    n : int
        Number of requests (>= 0).
    seed : int
        Seed of the sequence (>= 0).
    start : int
        Index of the first request (>= 0).
    params : HFMParams, optional
        Robot parameters (default the shipped ones).

    Returns
    -------
    list of Problem
    """
    for name, v in (("n", n), ("seed", seed), ("start", start)):
        if not (isinstance(v, int | np.integer) and v >= 0):
            raise ValueError(f"{name} must be an integer in [0, inf); got {v!r}")
    prm = params or default_params()
    lo, hi = np.asarray(prm.q_min, float), np.asarray(prm.q_max, float)
    qd_max = np.asarray(prm.qd_max, float)
    v_lim = TIP_SHARE * prm.v_max_ee
    out = []
    for i in range(start, start + n):
        rng = np.random.default_rng([seed, i])
        q0 = rng.uniform(lo, hi)
        qc = rng.uniform(lo, hi)
        if rng.uniform() < ON_LIMIT_SHARE:
            j = int(rng.integers(3))
            q0[j] = lo[j] if rng.uniform() < 0.5 else hi[j]
        beta = float(rng.uniform(*SOAK_BETA_RANGE))
        t_max = float(rng.uniform(*SOAK_T_MAX_RANGE))
        qd0 = np.zeros(3)
        if rng.uniform() < MOVING_SHARE:
            qd0 = rng.uniform(-SPEED_SHARE, SPEED_SHARE, 3) * qd_max
            while np.linalg.norm(tip_velocity(q0, qd0, prm)) > v_lim:
                qd0 = SHRINK * qd0
        out.append(Problem.make(q0, qc, qd0=qd0, beta=beta, t_max=t_max, params=prm))
    return out


def validation_requests(pred: NeuralPredictor, n: int, seed: int, replan: bool) -> list[Problem]:
    """``hfm calibrate-stretch``'s requests (:mod:`training.conservative_output`; at the network's alpha, beta set
    per grid point later): :func:`replanning_requests` with ``replan``, else :func:`draw_rest_to_rest`."""
    dom = domain_of(pred)
    assert dom is not None
    if replan:
        return replanning_requests(n, seed=seed)
    q0, qc, t_max = draw_rest_to_rest(n, seed, dom.t_max_range or (2.0, 3.0))
    return [Problem.make(q0[i], qc[i], alpha=dom.alpha, t_max=float(t_max[i])) for i in range(n)]
