"""Goal inference: a posterior over a panel's buttons from the tracked hand.

When the buttons are known, the question is which of a few points the hand goes to, not where
on a plane. :class:`GoalInference` answers it for N hands at once from their noisy positions,
with a path model that does not depend on the reach's timing (a speed profile, a homing tail
or a pause change nothing in it):

For a candidate button g, with S the hand's first observed position (the rest point, or
wherever the hand was when the tracker's clock started), chord d = g - S and progress
s = (y - S) . d / |d|^2 of each observation y, the hand's offset from the chord is modelled as

    r(s) = a x(s) + c phi(s) + noise,  x = u - w,  phi = 4 u (1 - u),
    u = min(s / share, 1),  w = clip((s - share) / (1 - share), 0, 1),

a primary stroke that covers ``share`` of the chord with an aiming error a (growing with its
progress u), bowed by a bulge c (a curved path, largest at the primary's middle), and a
correction that takes the aiming error back out over the rest of the chord (Meyer et al. 1988;
Elliott et al. 2001). a and c are vectors perpendicular to the chord with Gaussian priors
(sd ``aim_sd |d|`` and ``bulge_sd |d|``); integrating them out gives each button's marginal
likelihood in closed form (a 2 x 2 Bayesian linear regression per axis); overshooting the
button along the chord is penalised as a residual. The log likelihoods are scaled by a
``temperature`` (< 1: the residuals of one path are correlated, not independent) and added to
the log prior (uniform, or an application's cue). While no observation has left the mean
of those before it by ``rest`` the posterior is the prior.

The predicted contact point is the posterior's mean button position (the button once the
posterior is sure); the contact time follows from the progress towards the most probable button
through a template of a reach's progress over its normalised time (the
human-like model's mean reach, :func:`progress_template`), fitted for the reach's duration
under a Fitts-law prior.

The defaults (``share``, ``aim_sd``, ``bulge_sd``: the human-like model's constants;
``model_sd`` 4 mm and ``temperature`` 0.3: the least log loss of the true button over the
movement) were chosen on development reaches (``training.seeds.GOAL_DEV_REACHES``).

Units: m, s.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.special import betainc

from hfm_env.human import HumanHandParams

_HP = HumanHandParams()


@lru_cache(maxsize=4)
def progress_template(params: HumanHandParams = _HP, points: int = 201) -> tuple[np.ndarray, np.ndarray, float]:
    """The mean human-like reach's progress along its chord over normalised time.

    Returns ``(u, s, scale)``: u in [0, 1] (time since the onset over the time to contact), the
    progress s(u) (0 to 1, increasing), and ``scale``, the time to contact over the Fitts-law
    time :meth:`HumanHandParams.duration` (dimensionless; the mean reach's strokes scale with
    it).
    """
    hp = params
    t1 = hp.primary_scale  # the primary's time, per unit of the law's time
    c0, t2 = float(np.mean(hp.correction_start)) * t1, float(np.mean(hp.correction_duration)) * t1
    end = max(t1, c0 + hp.touch * t2)
    reached = float(betainc(hp.correction_a + 1.0, hp.correction_b + 1.0, min((end - c0) / t2, 1.0)))
    u = np.linspace(0.0, 1.0, points)
    t = u * end
    primary = betainc(hp.primary_a + 1.0, hp.primary_b + 1.0, np.clip(t / t1, 0.0, 1.0))
    correction = betainc(hp.correction_a + 1.0, hp.correction_b + 1.0, np.clip((t - c0) / t2, 0.0, 1.0)) / reached
    s = hp.primary_share * primary + (1.0 - hp.primary_share) * correction
    return u, np.maximum.accumulate(s), end


class GoalInference:
    """A posterior over B buttons for each of N tracked hands, with contact point and time.

    Parameters
    ----------
    buttons : numpy.ndarray
        (B, 3) button centres (m).
    size : int
        Number of rows N (hands).
    noise : float
        Standard deviation of the observed positions (m), per axis.
    model_sd : float
        Standard deviation of the path's departures from the model (m), added to ``noise``.
    temperature : float
        Scale of the log likelihoods (dimensionless, in (0, 1]).
    rest : float
        Travel (m) from the first observation below which the hand has not started.
    params : HumanHandParams, optional
        Supplies ``share`` (``primary_share``), ``aim_sd`` (``aim_sd / primary_share``), the
        bulge's sd (``hypot(bulge_mean, bulge_sd) / sqrt(2)`` per axis), the progress template and
        the Fitts law of the duration prior.
    duration_log_sd : float
        Log-sd of the reach duration's prior around the law (the recorded spread, about 0.15).

    Attributes
    ----------
    posterior : numpy.ndarray
        (N, B) probabilities of each button.
    pc, tc : numpy.ndarray
        (N, 3) predicted contact points (m: the posterior's mean button position, on the panel; the
        button itself once the posterior is sure) and (N,) times (s, the observations' clock: from
        the progress towards the most probable button; at rest, now plus a reaction time and the
        law's expected duration; nan before the first observation).
    moving_since : numpy.ndarray
        (N,) time (s) at which each hand left its first position (nan before).
    committed : numpy.ndarray
        (N,) int: the button each row has committed to (-1 before): the most probable one once
        its probability has stayed >= ``COMMIT`` for ``COMMIT_COUNT`` observations in a row.
    switched_at : numpy.ndarray
        (N,) time (s) of the last target switch detected: a commitment to another button (nan
        before). After a real switch the path from the start fits no button well: the switch is
        detected, but the button committed to then need not be the new target (the fit of a
        switched reach is not yet modelled).
    """

    #: the commitment rule: the most probable button's probability at least COMMIT for
    #: COMMIT_COUNT observations in a row (on development reaches 0.9 x 1 committed wrongly in
    #: 3.5 % of reaches, 0.99 x 5 in 0.5 %)
    COMMIT = 0.99
    COMMIT_COUNT = 5

    #: candidate reach durations (s) of the contact-time fit, log-spaced
    DURATIONS = np.geomspace(0.25, 4.0, 64)

    def __init__(
        self,
        buttons: np.ndarray,
        size: int = 1,
        noise: float = 0.002,
        model_sd: float = 0.004,
        temperature: float = 0.3,
        rest: float = 0.01,
        params: HumanHandParams | None = None,
        duration_log_sd: float = 0.15,
    ) -> None:
        b = np.asarray(buttons, dtype=float)
        if b.ndim != 2 or b.shape[1] != 3 or len(b) < 1:
            raise ValueError(f"buttons must have shape (B, 3) with B >= 1; got {b.shape}")
        if not 0.0 < temperature <= 1.0:
            raise ValueError(f"temperature must be in (0, 1]; got {temperature!r}")
        if not (noise >= 0.0 and model_sd >= 0.0 and noise + model_sd > 0.0 and rest > 0.0):
            raise ValueError(
                f"noise and model_sd must be >= 0 (not both 0) and rest > 0 (m); got {noise!r}, {model_sd!r}, {rest!r}"
            )
        hp = params or _HP
        self.buttons, self.size = b, int(size)
        self.var = noise**2 + model_sd**2
        self.temperature, self.rest, self.share = float(temperature), float(rest), hp.primary_share
        self.aim_sd = hp.aim_sd / hp.primary_share
        self.bulge_sd = math.hypot(hp.bulge_mean, hp.bulge_sd) / math.sqrt(2.0)
        self._u, self._s, scale = progress_template(hp)
        self._law = lambda dist: scale * (hp.fitts_a + hp.fitts_b * np.log2(dist / hp.width + 1.0))
        self.duration_log_sd = float(duration_log_sd)
        self._reaction = hp.reaction_median
        self._log_prior = np.full((self.size, len(b)), -math.log(len(b)))
        self._t, self._y = np.zeros((self.size, 0)), np.zeros((self.size, 0, 3))
        self._n = np.zeros(self.size, dtype=int)
        self._start = np.zeros((self.size, 3))
        self._pending, self._rest_n = np.zeros(self.size, dtype=bool), np.zeros(self.size, dtype=int)
        self.posterior = np.full((self.size, len(b)), 1.0 / len(b))
        self.pc, self.tc = np.zeros((self.size, 3)), np.full(self.size, np.nan)
        self.moving_since = np.full(self.size, np.nan)
        self.committed, self._streak = np.full(self.size, -1), np.zeros(self.size, dtype=int)
        self._leader = np.full(self.size, -1)
        self.switched_at = np.full(self.size, np.nan)
        self.reset()

    @property
    def start(self) -> np.ndarray:
        """Each row's start (m), (N, 3): the mean of its observations before it moved."""
        return self._start.copy()

    def reset(self, rows: np.ndarray | None = None, prior: np.ndarray | None = None) -> None:
        """Start ``rows`` (default: all) afresh, with ``prior`` (R, B) or (B,) (default uniform)."""
        rows = np.arange(self.size) if rows is None else np.asarray(rows)
        self._set_log_prior(rows, prior)
        self._n[rows], self._rest_n[rows], self._pending[rows] = 0, 0, False
        self.posterior[rows] = np.exp(self._log_prior[rows])
        self.pc[rows] = self.posterior[rows] @ self.buttons
        self.tc[rows], self.moving_since[rows] = np.nan, np.nan
        self.committed[rows], self._streak[rows], self._leader[rows], self.switched_at[rows] = -1, 0, -1, np.nan

    def _set_log_prior(self, rows: np.ndarray, prior: np.ndarray | None) -> None:
        if prior is None:
            self._log_prior[rows] = -math.log(len(self.buttons))
            return
        p = np.broadcast_to(np.asarray(prior, dtype=float), (len(rows), len(self.buttons)))
        if not (np.all(np.isfinite(p)) and np.all(p >= 0.0) and np.all(p.sum(axis=1) > 0.0)):
            raise ValueError("prior must be finite and >= 0 with a positive sum per row")
        with np.errstate(divide="ignore"):
            self._log_prior[rows] = np.log(p / p.sum(axis=1, keepdims=True))

    def set_prior(self, rows: np.ndarray, prior: np.ndarray | None) -> None:
        """Replace the prior of ``rows`` (R, B) or (B,) (None: uniform), keeping their observations
        (an application's cue that comes during a reach); the posteriors follow at once."""
        rows = np.asarray(rows)
        self._set_log_prior(rows, prior)
        live = ~np.isnan(self.moving_since[rows])
        if live.any():
            self._update(rows[live])
        still = rows[~live]
        self.posterior[still] = np.exp(self._log_prior[still])
        self.pc[still] = self.posterior[still] @ self.buttons

    def observe(self, t: np.ndarray, p: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Add one observed position p (m), (R, 3), per row at times t (s), (R,); update the posteriors."""
        rows = np.arange(self.size) if rows is None else np.asarray(rows)
        t, p = np.asarray(t, dtype=float).reshape(len(rows)), np.asarray(p, dtype=float).reshape(len(rows), 3)
        n = self._n[rows]
        if n.max() >= self._t.shape[1]:
            grow = max(64, self._t.shape[1])
            self._t = np.concatenate([self._t, np.zeros((self.size, grow))], axis=1)
            self._y = np.concatenate([self._y, np.zeros((self.size, grow, 3))], axis=1)
        self._t[rows, n], self._y[rows, n] = t, p
        self._n[rows] = n + 1
        # at rest the start is the mean of the observations so far; the hand has begun to move
        # when an observation lies farther than ``rest`` from it
        # (two in a row: one noisy observation does not start a reach)
        resting = np.isnan(self.moving_since[rows])
        out = resting & (self._rest_n[rows] > 0) & (np.linalg.norm(p - self._start[rows], axis=1) > self.rest)
        began = out & self._pending[rows]
        self.moving_since[rows[began]] = self._t[rows[began], n[began] - 1]
        self._pending[rows] = out & ~began
        calm = rows[resting & ~out]
        k = self._rest_n[calm, None]
        self._start[calm] = (self._start[calm] * k + p[resting & ~out]) / (k + 1)
        self._rest_n[calm] += 1
        live = ~np.isnan(self.moving_since[rows])
        if live.any():
            self._update(rows[live])
        if not live.all():  # at rest: the reach is expected after a reaction time, of the law's duration
            still = rows[~live]
            dist = np.linalg.norm(self.buttons[None] - self._start[still, None], axis=-1)
            self.tc[still] = t[~live] + self._reaction + (self.posterior[still] * self._law(dist)).sum(axis=1)
        self._commit(rows, t)

    def _commit(self, rows: np.ndarray, t: np.ndarray) -> None:
        """The commitment rule (``COMMIT``, ``COMMIT_COUNT``) and the switches it detects."""
        post = self.posterior[rows]
        lead = np.argmax(post, axis=1)
        sure = post[np.arange(len(rows)), lead] >= self.COMMIT
        self._streak[rows] = np.where(sure, np.where(lead == self._leader[rows], self._streak[rows] + 1, 1), 0)
        self._leader[rows] = np.where(sure, lead, -1)
        now = self._streak[rows] >= self.COMMIT_COUNT
        switch = now & (self.committed[rows] >= 0) & (lead != self.committed[rows])
        self.switched_at[rows[switch]] = t[switch]
        self.committed[rows[now]] = lead[now]

    def _update(self, rows: np.ndarray) -> None:
        """The posteriors, contact points and times of ``rows`` (moving hands) from their histories."""
        h = int(self._n[rows].max())
        y = self._y[rows, :h] - self._start[rows, None]  # (R, H, 3) from each start
        valid = np.arange(h)[None, :] < self._n[rows, None]  # (R, H)
        d = self.buttons[None] - self._start[rows, None]  # (R, B, 3) chords
        dist2 = np.maximum((d * d).sum(axis=-1), 1e-12)
        dist = np.sqrt(dist2)
        s = np.einsum("rhk,rbk->rhb", y, d) / dist2[:, None]  # (R, H, B) progress
        res = y[:, :, None, :] - s[..., None] * d[:, None]  # (R, H, B, 3) offsets from the chord
        u = np.clip(s / self.share, 0.0, 1.0)
        x = np.stack([u - np.clip((s - self.share) / (1.0 - self.share), 0.0, 1.0), 4.0 * u * (1.0 - u)], axis=-1)
        x = x * valid[:, :, None, None]
        res = res * valid[:, :, None, None]
        prior_sd = np.stack([self.aim_sd * dist, self.bulge_sd * dist], axis=-1)  # (R, B, 2)
        a = np.einsum("rhbi,rhbj->rbij", x, x) / self.var
        a[..., 0, 0] += 1.0 / prior_sd[..., 0] ** 2
        a[..., 1, 1] += 1.0 / prior_sd[..., 1] ** 2
        rhs = np.einsum("rhbi,rhbk->rbik", x, res) / self.var  # (R, B, 2, 3)
        quad = np.einsum("rbik,rbik->rb", rhs, np.linalg.solve(a, rhs))
        rr = np.einsum("rhbk,rhbk->rb", res, res) / self.var
        over = (np.clip(s - 1.0, 0.0, None) ** 2 * valid[..., None]).sum(axis=1) * dist2 / self.var
        log_det = np.linalg.slogdet(a)[1]
        log_lik = -0.5 * (rr - quad + over) - 1.5 * log_det - 3.0 * np.log(prior_sd).sum(axis=-1)
        log_post = self._log_prior[rows] + self.temperature * log_lik
        log_post -= log_post.max(axis=1, keepdims=True)
        post = np.exp(log_post)
        self.posterior[rows] = post = post / post.sum(axis=1, keepdims=True)
        best = np.argmax(post, axis=1)
        self.pc[rows] = post @ self.buttons  # the expected contact point: the button once it is sure
        r = np.arange(len(rows))
        self.tc[rows] = self._contact_time(rows, s[r, :, best], valid, dist[r, best])

    def _contact_time(self, rows: np.ndarray, s: np.ndarray, valid: np.ndarray, dist: np.ndarray) -> np.ndarray:
        """Contact times (s) from the progress s (R, H) towards the chosen buttons at distance ``dist`` (m)."""
        t = self._t[rows, : s.shape[1]]
        since = self.moving_since[rows]
        # the template's time at the progress where the hand was seen to start (rest / dist)
        u_start = np.interp(self.rest / dist, self._s, self._u)
        dur = self.DURATIONS  # (D,)
        t0 = since[:, None] - u_start[:, None] * dur  # (R, D) onsets
        uu = (t[:, :, None] - t0[:, None, :]) / dur  # (R, H, D)
        model = np.interp(np.clip(uu, 0.0, 1.0), self._u, self._s)
        use = (valid & (t >= since[:, None]))[..., None]
        cost = (((model - s[..., None]) * dist[:, None, None]) ** 2 * use).sum(axis=1) / self.var
        law = self._law(dist)
        cost = self.temperature * cost + (np.log(dur[None] / law[:, None]) / self.duration_log_sd) ** 2
        k = np.argmin(cost, axis=1)
        r = np.arange(len(rows))
        return np.maximum(t0[r, k] + dur[k], self._t[rows, self._n[rows] - 1])
