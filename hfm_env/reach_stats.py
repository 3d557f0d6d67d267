"""Kinematic statistics of a reach, measured as on recorded human pointing reaches.

The definitions follow the recorded data set that the human-like hand model
(:mod:`hfm_env.human`) is fitted to (1,540 VR pointing reaches of 13 people, a hand marker):

- the movement runs from the first sample before the speed peak where the speed exceeds
  5 % of the peak to the first sample after the peak where it falls below 5 % (onset, end);
- speeds are central differences of positions low-passed at 10 Hz (zero-phase 2nd-order
  Butterworth, :func:`scipy.signal.filtfilt`);
- distance: onset to end (m); path length: the polyline between them (m);
- the best minimum-jerk fit to the 3-D path: ``p(t) = a + (b - a) s((t - t0) / T)`` with
  a, b (m) linear in the data and t0, T (s) searched, R^2 over the three coordinates;
- the best minimum-jerk fit to the speed profile: ``A 30 u^2 (1 - u)^2`` with
  ``u = (t - t0) / T``, A linear, t0 and T searched;
- the reaction time is the onset's time after the reach's go signal (t = 0);
- homing: the end's time minus the first time the hand is within 10 mm of its end point (for
  good);
- the onset, end and homing times are interpolated linearly between the two samples on either
  side of their threshold;
- peaks: maxima of the speed between onset and end with a prominence of at least 10 % of
  the peak speed (:func:`scipy.signal.find_peaks`).

Units: m, s, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, filtfilt, find_peaks

from hfm_env.reach import min_jerk, min_jerk_rate

#: the recorded data set's figures (median, p10, p90; reaction time median only; the
#: multi-peak share as a fraction): the statistics a human-like hand must reproduce
RECORDED = {
    "duration": (0.94, 0.78, 1.26),  # s
    "distance": (0.65, 0.47, 0.79),  # m
    "peak_speed": (1.52, 1.08, 2.02),  # m/s
    "path_ratio": (1.08, 1.03, 1.16),
    "r2_path": (0.98, 0.96, None),
    "r2_speed": (0.955, 0.89, None),
    "reaction_time": (0.32, None, None),  # s
    "homing": (0.12, None, None),  # s
    "multi_peak": (0.14, None, None),
}

ONSET_FRACTION = 0.05
LOWPASS_HZ = 10.0
HOMING_RADIUS = 0.010  # m
PEAK_PROMINENCE = 0.10


@dataclass(frozen=True)
class ReachStats:
    """The statistics of one reach (see the module docstring for the definitions)."""

    duration: float
    distance: float
    peak_speed: float
    path_ratio: float
    r2_path: float
    r2_speed: float
    reaction_time: float
    homing: float
    peaks: int


def _grid_fit(t: np.ndarray, y: np.ndarray, basis, t_lo: float, t_hi: float) -> float:
    """Best R^2 of ``y ~ linear in [1, basis(u)]`` (``y`` (n, k)) over a (t0, T) grid, refined twice."""
    span = t_hi - t_lo
    best = (-np.inf, t_lo, span)
    t0s = np.linspace(t_lo - 0.4 * span, t_lo + 0.2 * span, 25)
    durations = np.linspace(0.6 * span, 1.8 * span, 25)
    yc = y - y.mean(axis=0)
    ss_tot = float((yc**2).sum())
    for _ in range(3):
        t0g, dg = np.meshgrid(t0s, durations, indexing="ij")
        u = (t[None, None, :] - t0g[..., None]) / dg[..., None]  # (g0, g1, n)
        s = basis(u)
        # least squares of y on [1, s] per grid point, closed form
        sm = s.mean(axis=-1)
        sc = s - sm[..., None]
        var = (sc * sc).sum(axis=-1)
        cov = np.einsum("abn,nk->abk", sc, yc)
        gain = np.where(var[..., None] > 0, cov / np.maximum(var[..., None], 1e-300), 0.0)
        ss_res = ss_tot - (gain * cov).sum(axis=-1)
        i, j = np.unravel_index(int(np.argmin(ss_res)), ss_res.shape)
        r2 = 1.0 - float(ss_res[i, j]) / ss_tot if ss_tot > 0 else 1.0
        if r2 > best[0]:
            best = (r2, float(t0g[i, j]), float(dg[i, j]))
        step0 = (t0s[1] - t0s[0]) if len(t0s) > 1 else 0.01
        step1 = (durations[1] - durations[0]) if len(durations) > 1 else 0.01
        t0s = np.linspace(best[1] - step0, best[1] + step0, 11)
        durations = np.linspace(max(best[2] - step1, 1e-3), best[2] + step1, 11)
    return best[0]


def _crossing(t: np.ndarray, y: np.ndarray, i: int, j: int, level: float) -> float:
    """The time between samples i and j = i + 1 where y crosses ``level`` (linear); t[j] without a sample i."""
    if i < 0 or j >= len(t) or y[i] == y[j]:
        return float(t[min(max(j, 0), len(t) - 1)])
    w = float(np.clip((level - y[i]) / (y[j] - y[i]), 0.0, 1.0))
    return float(t[i] + w * (t[j] - t[i]))


def lowpass(x: np.ndarray, rate: float, cutoff: float = LOWPASS_HZ) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass of ``x`` (along axis 0) sampled at ``rate`` (Hz)."""
    b, a = butter(2, cutoff / (0.5 * rate))
    return filtfilt(b, a, x, axis=0)


def reach_stats(t: np.ndarray, p: np.ndarray) -> ReachStats:
    """The statistics of one reach sampled at uniform times.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (s), uniform, shape (n,); t = 0 is the go signal.
    p : numpy.ndarray
        Hand positions (m), shape (n, 3).

    Returns
    -------
    ReachStats
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    if t.ndim != 1 or p.shape != (len(t), 3) or len(t) < 16:
        raise ValueError(f"need t (n,) and p (n, 3) with n >= 16; got {t.shape} and {p.shape}")
    dt = float(np.median(np.diff(t)))
    pf = lowpass(p, 1.0 / dt)
    v = np.linalg.norm(np.gradient(pf, dt, axis=0), axis=1)
    k = int(np.argmax(v))
    vmax = float(v[k])
    thr = ONSET_FRACTION * vmax
    below_before = np.nonzero(v[:k] < thr)[0]
    on = int(below_before[-1]) + 1 if len(below_before) else 0
    below_after = np.nonzero(v[k:] < thr)[0]
    end = k + int(below_after[0]) if len(below_after) else len(t) - 1
    seg = pf[on : end + 1]
    distance = float(np.linalg.norm(seg[-1] - seg[0]))
    path = float(np.linalg.norm(np.diff(seg, axis=0), axis=1).sum())
    ts = t[on : end + 1]
    r2_path = _grid_fit(ts, seg, min_jerk, ts[0], ts[-1])
    r2_speed = _grid_fit(ts, v[on : end + 1, None], min_jerk_rate, ts[0], ts[-1])
    dist = np.linalg.norm(pf[: end + 1] - pf[end], axis=1)
    far = np.nonzero(dist > HOMING_RADIUS)[0]
    inside = int(far[-1]) + 1 if len(far) else 0
    # the crossing times, interpolated linearly between the samples on either side (the sampling
    # period, 8 ms at 120 Hz, is not small against the homing time)
    t_on = _crossing(t, v, on - 1, on, thr)
    t_end = _crossing(t, v, end - 1, end, thr)
    t_in = _crossing(t, dist, inside - 1, inside, HOMING_RADIUS)
    peaks, _ = find_peaks(v[on : end + 1], prominence=PEAK_PROMINENCE * vmax)
    return ReachStats(
        duration=float(t_end - t_on),
        distance=distance,
        peak_speed=vmax,
        path_ratio=path / distance if distance > 0 else float("nan"),
        r2_path=r2_path,
        r2_speed=r2_speed,
        reaction_time=float(t_on),
        homing=float(t_end - t_in),
        peaks=max(len(peaks), 1),
    )


def summarize(stats: list[ReachStats]) -> dict[str, tuple[float, float, float]]:
    """Median, p10 and p90 of each statistic over reaches (``multi_peak``: the share with > 1 peak)."""
    out: dict[str, tuple[float, float, float]] = {}
    for name in RECORDED:
        if name == "multi_peak":
            share = float(np.mean([s.peaks > 1 for s in stats]))
            out[name] = (share, share, share)
            continue
        x = np.array([getattr(s, name) for s in stats])
        out[name] = (float(np.median(x)), float(np.percentile(x, 10)), float(np.percentile(x, 90)))
    return out
