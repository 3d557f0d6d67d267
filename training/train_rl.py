"""``hfm train-rl``: a stable-baselines3 agent (PPO or SAC) on HFM-v0.

The agent sees the env's observation and answers with the paper's 7
parameters, like the reference policy, but learns from the reward alone
(optionally after behaviour cloning of the reference policy, whose actions are
SB3-shaped; with ``dagger_iterations``, the clone is then improved by DAgger, :func:`dagger`).
Training runs on ``n_envs`` vectorised envs with an evaluation
callback (success rate, mean reward; the best model is kept next to ``out``),
an optional TensorBoard log, and a tqdm progress bar.
"""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

import hfm_env  # noqa: F401  (registers the env)
from training.agent_io import ALGOS
from training.config import option, widths
from training.episode import run_episode
from training.seeds import SB3_BC_SEED, SB3_EVAL_SEED, SB3_SEED

ENV_ID = "hfm_env/HFM-v0"
#: how the training envs are vectorised: SB3's ``make_vec_env`` over single envs, or the native
#: vector env (:mod:`hfm_env.vector`, all sub-envs' physics in one batched call) through
#: :class:`training.sb3_vec_env.SB3VecEnv` (unshielded only: the shield wraps single envs)
VEC_MODES = ("sb3", "native")


def algo_class(algo: str) -> Any:
    """The stable-baselines3 class of ``algo``."""
    from stable_baselines3 import PPO, SAC

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}; got {algo!r}")
    return PPO if algo == "ppo" else SAC


def reference_demonstrations(
    episodes: int, seed: int, difficulty: int = 1, gamma: float = 0.99
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(observations, actions, discounted returns) of the reference policy over seeded episodes."""
    import gymnasium as gym

    from planners.reference import ReferencePolicy

    env = gym.make(ENV_ID, difficulty=difficulty)
    policy = ReferencePolicy.for_env(env)
    obs_list, act_list, ret_list = [], [], []

    def record(step: int, obs: np.ndarray, action: np.ndarray, *_: Any) -> None:
        obs_list.append(obs)
        act_list.append(action)

    for ep in range(episodes):
        rewards = run_episode(env, policy, seed + ep, record).rewards
        g, returns = 0.0, []
        for r in reversed(rewards):  # episodes end at contact: no bootstrap
            g = r + gamma * g
            returns.append(g)
        ret_list.extend(reversed(returns))
    env.close()
    as32 = [np.array(v, dtype=np.float32) for v in (obs_list, act_list, ret_list)]
    return as32[0], as32[1], as32[2]


def _read_demonstrations(path: pathlib.Path, meta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The cache's (observations, actions, returns) when it holds the episodes of ``meta``; None when it
    holds others; a warning and None when it cannot be read (truncated, not an ``.npz``, inconsistent)."""
    import warnings

    try:
        with np.load(path, allow_pickle=False) as f:
            if "meta" not in f.files or f["meta"].shape != meta.shape or not np.array_equal(f["meta"], meta):
                return None
            obs, actions, returns = f["obs"], f["actions"], f["returns"]
        n = len(obs)
        if not (obs.ndim == 2 and actions.ndim == 2 and returns.ndim == 1 and len(actions) == n == len(returns)):
            raise ValueError(
                f"arrays of shapes obs {obs.shape}, actions {actions.shape}, returns {returns.shape} do not pair up"
            )
        if not (np.all(np.isfinite(obs)) and np.all(np.isfinite(actions)) and np.all(np.isfinite(returns))):
            raise ValueError("non-finite values")
    except Exception as exc:  # BadZipFile, OSError, EOFError, KeyError, ValueError of a damaged cache
        warnings.warn(
            f"demonstrations cache {str(path)!r} is unreadable ({type(exc).__name__}: {exc}); rebuilding it",
            RuntimeWarning,
            stacklevel=3,
        )
        return None
    return obs, actions, returns


def cached_demonstrations(
    path: str | pathlib.Path | None, episodes: int, seed: int, difficulty: int = 1, gamma: float = 0.99
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`reference_demonstrations`, read from ``path`` (``.npz``) when it holds the same episodes,
    seed, difficulty and gamma, else computed (and written there when ``path`` is given).

    A cache that cannot be read (truncated, not an ``.npz``) is rebuilt with a ``RuntimeWarning``;
    the cache is written atomically (a temporary file in its folder, then ``os.replace``).
    """
    from planners.database import atomic_write

    meta = np.array([episodes, seed, difficulty, gamma], dtype=float)
    if path is not None and pathlib.Path(path).is_file():
        cached = _read_demonstrations(pathlib.Path(path), meta)
        if cached is not None:
            return cached
    obs, actions, returns = reference_demonstrations(episodes, seed, difficulty, gamma)
    if path is not None:  # the name as given (np.savez would append .npz to a name)
        atomic_write(path, lambda fh: np.savez(fh, obs=obs, actions=actions, returns=returns, meta=meta))
    return obs, actions, returns


def behaviour_clone(
    model: Any,
    obs: np.ndarray,
    actions: np.ndarray,
    returns: np.ndarray | None = None,
    epochs: int = 50,
    seed: int = SB3_SEED,
) -> float:
    """Fit the agent's deterministic action to demonstrations (MSE); returns the final action loss.

    With ``returns`` (PPO), the value function is fitted to the demonstrations' discounted
    returns too, so that the first policy-gradient updates do not run on a random critic.
    """
    import torch

    policy = model.policy
    device = policy.device
    x = torch.tensor(obs, device=device)
    y = torch.tensor(actions, device=device)
    g = None if returns is None else torch.tensor(returns, device=device)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(seed)
    loss_value = float("nan")
    policy.set_training_mode(True)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=gen)
        for k in range(0, len(x), 256):
            idx = order[k : k + 256]
            obs_t = policy.obs_to_tensor(x[idx].cpu().numpy())[0]
            if hasattr(policy, "actor"):  # SAC: the squashed deterministic action
                pred = policy.actor(obs_t, deterministic=True)
            else:  # PPO: the Gaussian's mean
                pred = policy.get_distribution(obs_t).distribution.mean
            loss = torch.mean((pred - y[idx]) ** 2)
            total = loss
            if g is not None and hasattr(policy, "predict_values"):
                total = total + 1e-3 * torch.mean((policy.predict_values(obs_t).flatten() - g[idx]) ** 2)
            opt.zero_grad()
            total.backward()
            opt.step()
            loss_value = loss.detach().item()
    policy.set_training_mode(False)
    return loss_value


class _Labelled:
    """The agent acting (deterministically) through the shield ``env``, the labeller asked first on
    every observation (:func:`_dagger_collect`); ``obs`` and ``labels`` collect both."""

    def __init__(self, model: Any, env: Any, labeller: Any) -> None:
        self.model, self.env, self.labeller, self.reset = model, env, labeller, labeller.reset
        self.obs, self.labels = [], []  # the observations and the labels, in order

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, Any]:
        if self.env.executed_plan is not None:  # continue the executed motion, not the labeller's own
            self.labeller.adopt(self.env.executed_plan)
        self.obs.append(obs)
        self.labels.append(self.labeller.predict(obs, deterministic=True)[0])
        return self.model.predict(obs, deterministic=True)


def _dagger_collect(model: Any, env: Any, labeller: Any, seeds: range) -> tuple[np.ndarray, np.ndarray]:
    """(observations, reference labels) of the agent's episodes ``seeds`` through the shield ``env``.

    The agent acts (deterministically) through the shield; the labeller, a reference policy on the
    default env (the paper's 7-number action), is asked every period on the same observation, in
    order, with the motion the shield executed last as its plan in progress (as the shield hands it
    to its fallback): the label is what the reference policy would command from the visited state.
    """
    agent = _Labelled(model, env, labeller)
    for s in seeds:
        run_episode(env, agent, s)
    return np.array(agent.obs, dtype=np.float32), np.array(agent.labels, dtype=np.float32)


def dagger(model: Any, obs: np.ndarray, actions: np.ndarray, config: TrainRLConfig) -> list[dict[str, Any]]:
    """DAgger (Ross, Gordon and Bagnell 2011) for a behaviour-cloned agent, through the safety shield.

    Iteration 0 is ``model`` as it is (the clone of ``obs``, ``actions``). Each of ``config``'s
    ``dagger_iterations`` iterations then rolls the current agent out through
    :meth:`training.shield.SafetyShield.make` (at ``config.difficulty``) on ``dagger_episodes`` fresh
    episodes (:data:`training.seeds.SB3_DAGGER_EPISODES`), labels every visited observation with the
    reference policy's action (:func:`_dagger_collect`), aggregates them with all the data so far
    and fits the actor to the aggregate again (:func:`behaviour_clone`, ``bc_epochs`` epochs, from the
    current weights, seed ``seed`` + the iteration). Every iteration is evaluated through the shield on
    the same ``eval_episodes`` episodes (the second range of :data:`training.seeds.SB3_DAGGER_EPISODES`);
    ``model`` ends with the best iteration's weights (success, then fewer episodes with a violation,
    then lower cost).

    Returns
    -------
    list of dict
        Per iteration: ``iteration``, ``samples`` (the aggregate's size), ``bc_loss``, ``success``,
        ``episodes_with_violations``, ``unsafe_steps``, ``cost``, ``interventions``, ``seconds``
        and ``best`` (True for the iteration kept).
    """
    import copy

    import gymnasium as gym
    from tqdm import tqdm

    from planners.reference import ReferencePolicy
    from training.policies import SB3Policy
    from training.rollout import RolloutConfig, rollout
    from training.seeds import SB3_DAGGER_EPISODES
    from training.shield import SafetyShield

    c = config
    iterations, episodes, difficulty, epochs = c.dagger_iterations, c.dagger_episodes, c.difficulty, c.bc_epochs
    eval_episodes, seed, progress = c.eval_episodes, c.seed, c.progress
    train_seeds, eval_seeds = SB3_DAGGER_EPISODES
    if iterations * episodes > len(train_seeds) or eval_episodes > len(eval_seeds):
        raise ValueError(
            f"DAgger draws its episodes from {train_seeds} (iterations x episodes) and evaluates on up to "
            f"{len(eval_seeds)}; got {iterations} x {episodes} and {eval_episodes}"
        )
    env = SafetyShield.make(difficulty=difficulty)
    labeller = ReferencePolicy.for_env(gym.make(ENV_ID, difficulty=difficulty))
    agent = SB3Policy(model)
    history: list[dict[str, Any]] = []
    best_key, best_state, best_row = None, None, {}
    t0 = time.perf_counter()
    for it in tqdm(range(iterations + 1), desc="dagger", unit="iteration", disable=not progress):
        loss = None
        if it:
            first = train_seeds.start + (it - 1) * episodes
            new_obs, new_actions = _dagger_collect(model, env, labeller, range(first, first + episodes))
            obs, actions = np.concatenate([obs, new_obs]), np.concatenate([actions, new_actions])
            loss = behaviour_clone(model, obs, actions, epochs=epochs, seed=seed + it)
        ev = rollout(
            RolloutConfig(
                agent, episodes=eval_episodes, seed=eval_seeds.start, difficulty=difficulty, quiet=True, shield=True
            )
        )
        row = {"iteration": it, "samples": len(obs), "bc_loss": loss}
        row |= {k: ev[k] for k in ("success", "episodes_with_violations", "unsafe_steps", "cost", "interventions")}
        row |= {"seconds": time.perf_counter() - t0, "best": False}
        history.append(row)
        key = (ev["success"], -ev["episodes_with_violations"], -ev["cost"])
        if best_key is None or key > best_key:
            best_key, best_state, best_row = key, copy.deepcopy(model.policy.state_dict()), row
    env.close()
    best_row["best"] = True
    model.policy.load_state_dict(best_state)
    return history


def _progress_callback(total: int) -> Any:
    """A plain-tqdm progress bar callback (SB3's own needs the ``rich`` package)."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class TqdmCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, desc="train-rl", unit="step")

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmCallback()


def _eval_callback(eval_env: Any, at_start: bool, **kwargs: Any) -> Any:
    """SB3's ``EvalCallback``; with ``at_start``, it evaluates once more before the first step
    (the behaviour-cloned policy: the curve's 0 steps, and the best model if nothing beats it)."""
    from stable_baselines3.common.callbacks import EvalCallback

    class StartEvalCallback(EvalCallback):
        def _on_training_start(self) -> None:
            super()._on_training_start()
            if at_start:
                self._on_step()  # n_calls == 0: an evaluation at num_timesteps 0

    return StartEvalCallback(eval_env, **kwargs)


def _train_envs(n_envs: int, seed: int, difficulty: int, shield: bool, penalty: float, vec: str) -> Any:
    """The training VecEnv (see :data:`VEC_MODES`); with one env, no penalty and ``"sb3"``, the evaluation env."""
    from stable_baselines3.common.env_util import make_vec_env

    kwargs = {"difficulty": difficulty}
    if vec == "native":
        import gymnasium as gym
        from stable_baselines3.common.vec_env import VecMonitor

        from training.sb3_vec_env import SB3VecEnv

        venv = SB3VecEnv(gym.make_vec(ENV_ID, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs))
        venv.seed(seed)  # sub-envs seed, seed + 1, ... like make_vec_env's
        return VecMonitor(venv)
    wrapper: Any = None
    if shield:
        from training.shield import InterventionPenalty, SafetyShield

        def wrapper(env: Any) -> Any:
            shielded = SafetyShield(env, agent_end="target")  # the env below carries the end (the way out)
            return InterventionPenalty(shielded, penalty) if penalty else shielded

        kwargs["end"] = "action"
    return make_vec_env(ENV_ID, n_envs=n_envs, seed=seed, env_kwargs=kwargs, wrapper_class=wrapper)


@dataclass(frozen=True)
class TrainRLConfig:
    """``hfm train-rl``'s settings.

    Attributes
    ----------
    algo : {"ppo", "sac"}
        Algorithm (:data:`ALGOS`).
    timesteps : int
        Environment steps of RL training (periods of 20 ms, summed over the envs); 0: none (the
        saved agent is the clone, or DAgger's best iteration).
    out : str or pathlib.Path
        Where to save the final agent (written atomically: a temporary file in its folder, then
        ``os.replace``); the best evaluated one goes to ``<out stem>_best.zip`` (likewise).
    seed : int
        Seed of the agent, the envs and the demonstrations.
    eval_freq : int
        Evaluate every this many steps (summed over envs).
    demos : str or pathlib.Path, optional
        A ``.npz`` cache of the behaviour-cloning demonstrations (:func:`cached_demonstrations`).
    shield : bool
        Train and evaluate through :class:`training.shield.SafetyShield`: every action the agent
        takes is verified, and an unsafe one replaced by a verified motion before the env runs it
        (the agent learns from the rewards of what was executed).
    dagger_iterations : int
        With ``bc_episodes`` and ``shield``: DAgger iterations after the cloning (:func:`dagger`; 0:
        none); RL then starts from the best iteration, evaluated on ``eval_episodes`` episodes.
    dagger_episodes : int
        Agent episodes (through the shield) labelled by the reference policy per DAgger iteration.
    intervention_penalty : float
        With ``shield``: subtracted from the training reward of every step whose action the shield
        replaced (:class:`training.shield.InterventionPenalty`), so that the agent learns that its
        action was not safe; the evaluations' rewards are the env's own.
    vec : {"sb3", "native"}
        How the training envs are vectorised (:data:`VEC_MODES`); ``"native"`` needs ``shield=False``.
        The evaluation env is a single env either way.
    learning_rate : float, optional
        The algorithm's learning rate; default PPO 3e-4 (1e-4 after behaviour cloning), SAC 3e-4.
    net_arch : tuple of int, optional
        Hidden widths of the policy's (and critic's) MLP; default SB3's (PPO 64, 64; SAC 256, 256).
    difficulty : int
        Env difficulty.
    progress : bool
        tqdm progress bar.
    """

    algo: str = option("ppo", choices=ALGOS)
    timesteps: int = option(100_000, "RL environment steps (default 100000; 0: none)")
    out: str | pathlib.Path = option("checkpoints/ppo_hfm.zip", "agent file to write (.zip)", required=True)
    seed: int = option(SB3_SEED, "seed (default %(default)s)")
    n_envs: int = option(4, "vectorised envs (default %(default)s)")
    eval_freq: int = option(10_000, "steps between evaluations")
    eval_episodes: int = option(10, "episodes per evaluation")
    tensorboard: str | None = option(None, "TensorBoard log folder (optional)")
    bc_episodes: int = option(0, "behaviour-clone the reference policy first")
    bc_epochs: int = option(50, "behaviour-cloning epochs (default %(default)s)")
    demos: str | pathlib.Path | None = option(
        None, "behaviour-cloning demonstrations cache (.npz; read when it matches, else written)"
    )
    shield: bool = option(False, "train and evaluate through the safety shield")
    dagger_iterations: int = option(
        0, "with --bc-episodes and --shield: DAgger iterations after the cloning (default %(default)s)"
    )
    dagger_episodes: int = option(
        50, "agent episodes through the shield labelled by the reference policy per DAgger iteration (default 50)"
    )
    intervention_penalty: float = option(
        0.0, "with --shield: reward penalty per shield intervention in training (default 0)"
    )
    vec: str = option(
        "sb3",
        "training envs: SB3's make_vec_env (default) or the native vector env (hfm_env/vector.py; no --shield)",
        choices=VEC_MODES,
    )
    learning_rate: float | None = option(None, "learning rate (default: the algorithm's)")
    net_arch: tuple[int, ...] | None = option(
        None, "hidden widths of the MLPs, e.g. 256,256 (default SB3's)", type=widths, nargs=None
    )
    difficulty: int = 1
    progress: bool = True

    def __post_init__(self) -> None:
        if self.dagger_iterations < 0 or self.dagger_episodes < 1:
            raise ValueError(
                "dagger_iterations must be an integer in [0, inf) and dagger_episodes in [1, inf); "
                f"got {self.dagger_iterations}, {self.dagger_episodes}"
            )
        if self.dagger_iterations and not (self.bc_episodes and self.shield):
            raise ValueError("dagger_iterations needs bc_episodes >= 1 (it starts from the clone) and shield")
        counts = (self.timesteps, self.n_envs, self.eval_freq, self.eval_episodes, self.bc_epochs, self.bc_episodes)
        if min(counts[1:5]) < 1 or min(counts[0], counts[5]) < 0:
            raise ValueError(
                "n_envs, eval_freq, eval_episodes and bc_epochs must be integers in [1, inf) and timesteps and "
                f"bc_episodes in [0, inf); got {', '.join(map(str, counts))}"
            )
        if self.vec not in VEC_MODES:
            raise ValueError(f"vec must be one of {list(VEC_MODES)}; got {self.vec!r}")
        if self.vec == "native" and self.shield:
            raise ValueError("vec 'native' trains without the shield (it wraps single envs): use vec 'sb3' with shield")
        penalty = self.intervention_penalty
        if not (penalty >= 0.0 and np.isfinite(penalty)):
            raise ValueError(f"intervention_penalty must be a finite number >= 0; got {penalty!r}")
        if penalty and not self.shield:
            raise ValueError("intervention_penalty needs shield (it penalises the shield's interventions)")
        if self.learning_rate is not None and not (0.0 < self.learning_rate < np.inf):
            raise ValueError(f"learning_rate must be a number in (0, inf); got {self.learning_rate!r}")
        if self.net_arch is not None and (not self.net_arch or min(self.net_arch) < 1):
            raise ValueError(f"net_arch must be hidden widths >= 1; got {self.net_arch!r}")
        algo_class(self.algo)  # a ValueError for an unknown algorithm


def _model(config: TrainRLConfig, env: Any) -> Any:
    """Set-up: the agent of ``config`` on the training envs ``env``, with its hyper-parameters."""
    c = config
    hyper: dict[str, Any] = (
        {"n_steps": 512, "batch_size": 256, "learning_rate": 1e-4 if c.bc_episodes else 3e-4, "ent_coef": 0.0}
        if c.algo == "ppo"
        else {"buffer_size": 200_000, "learning_starts": 1000, "batch_size": 256}
    )
    if c.learning_rate is not None:
        hyper["learning_rate"] = c.learning_rate
    policy_kwargs: dict[str, Any] = {}
    if c.algo == "ppo" and c.bc_episodes:
        # after cloning, explore around the cloned mean (the default std of 1 on [-1, 1] actions
        # would bury it in noise) and fine-tune slowly (learning rate 1e-4 instead of 3e-4)
        policy_kwargs["log_std_init"] = -2.0
    if c.net_arch is not None:
        policy_kwargs["net_arch"] = list(c.net_arch)
    if policy_kwargs:
        hyper["policy_kwargs"] = policy_kwargs
    return algo_class(c.algo)(
        "MlpPolicy", env, seed=c.seed, verbose=0, tensorboard_log=c.tensorboard, device="cpu", **hyper
    )


def _evaluations(log: pathlib.Path) -> list[dict[str, Any]]:
    """The evaluation callback's log: per evaluation the timesteps, the mean reward and the success rate."""
    if not log.exists():
        return []
    with np.load(log) as f:
        succ = f["successes"].mean(axis=1) if "successes" in f.files and f["successes"].size else None
        return [
            {
                "timesteps": int(t),
                "mean_reward": float(f["results"][k].mean()),
                "success": None if succ is None else float(succ[k]),
            }
            for k, t in enumerate(f["timesteps"])
        ]


def train_rl(config: TrainRLConfig) -> dict[str, Any]:
    """Train the agent of ``config`` and save it to ``config.out`` (a stable-baselines3 ``.zip``).

    Returns
    -------
    dict
        ``out``, ``best``, ``seconds``, ``bc_loss``, the evaluations (timesteps, mean reward,
        success rate) and ``dagger`` (:func:`dagger`'s per-iteration rows; empty without DAgger).
    """
    import shutil

    from planners.database import atomic_write

    c = config
    out = pathlib.Path(c.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    env = _train_envs(c.n_envs, c.seed, c.difficulty, c.shield, c.intervention_penalty, c.vec)
    eval_env = _train_envs(1, SB3_EVAL_SEED + c.seed, c.difficulty, c.shield, 0.0, "sb3")  # the env's own rewards
    model = _model(c, env)
    t0 = time.perf_counter()
    bc_loss = None
    if c.bc_episodes:
        first = SB3_BC_SEED + c.seed
        obs, actions, returns = cached_demonstrations(c.demos, c.bc_episodes, first, c.difficulty, model.gamma)
        returns = returns if c.algo == "ppo" else None
        bc_loss = behaviour_clone(model, obs, actions, returns, epochs=c.bc_epochs, seed=c.seed)
    dagger_rows: list[dict[str, Any]] = []
    if c.dagger_iterations:
        dagger_rows = dagger(model, obs, actions, c)
    best_dir = out.parent / f".{out.stem}_eval"
    best = out.with_name(f"{out.stem}_best.zip")
    best.unlink(missing_ok=True)  # never report an earlier run's best as this one's
    shutil.rmtree(best_dir, ignore_errors=True)
    callback = _eval_callback(
        eval_env,
        at_start=bool(c.bc_episodes),
        n_eval_episodes=c.eval_episodes,
        eval_freq=max(1, c.eval_freq // c.n_envs),
        best_model_save_path=str(best_dir),
        log_path=str(best_dir),
        deterministic=True,
        verbose=0,
    )
    callbacks: list[Any] = [callback] + ([_progress_callback(c.timesteps)] if c.progress else [])
    if c.timesteps:
        model.learn(total_timesteps=c.timesteps, callback=callbacks)
    atomic_write(out, model.save)  # the name as given (SB3 would append .zip to a name without it)
    if (best_dir / "best_model.zip").exists():
        with open(best_dir / "best_model.zip", "rb") as src:
            atomic_write(best, lambda fh: shutil.copyfileobj(src, fh))
    evaluations = _evaluations(best_dir / "evaluations.npz")
    shutil.rmtree(best_dir, ignore_errors=True)
    env.close()
    eval_env.close()
    return {
        "out": str(out),
        "best": str(best) if best.exists() else None,
        "seconds": time.perf_counter() - t0,
        "bc_loss": bc_loss,
        "evaluations": evaluations,
        "dagger": dagger_rows,
    }


def report(res: dict[str, Any]) -> None:
    """Print :func:`train_rl`'s results: what it wrote, the cloning loss, DAgger's and the evaluations' tables."""
    print(f"wrote {res['out']} (best evaluated: {res['best']}), {res['seconds']:.0f} s")
    if res["bc_loss"] is not None:
        print(f"behaviour cloning loss (MSE of actions in [-1, 1]): {res['bc_loss']:.4f}")
    if res["dagger"]:
        print("| DAgger iteration | samples | BC loss | eval success | episodes with a violation | mean cost |")
        print("|---|---|---|---|---|---|")
        for r in res["dagger"]:
            loss = "-" if r["bc_loss"] is None else f"{r['bc_loss']:.4f}"
            mark = " (kept)" if r["best"] else ""
            print(
                f"| {r['iteration']}{mark} | {r['samples']} | {loss} | {100 * r['success']:.1f} % | "
                f"{r['episodes_with_violations']} | {r['cost']:.3f} |"
            )
    print("| timesteps | mean eval reward | eval success |\n|---|---|---|")
    for e in res["evaluations"]:
        succ = "-" if e["success"] is None else f"{100 * e['success']:.0f} %"
        print(f"| {e['timesteps']} | {e['mean_reward']:.2f} | {succ} |")


def run(config: TrainRLConfig) -> None:
    """``hfm train-rl``: :func:`train_rl`, then :func:`report`."""
    report(train_rl(config))
