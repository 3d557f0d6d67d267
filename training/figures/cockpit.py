"""HFMCockpit-v0's figures: reach success against reach duration, and a reach's posterior over time."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from training.figures import pyplot, save_figure


def plot_success_by_duration(rows: dict[str, list[dict[str, Any]]], out: str | pathlib.Path) -> pathlib.Path:
    """Each row's share of successful reaches per bin of reach duration (onset to contact, s).

    Parameters
    ----------
    rows : dict of str to list of dict
        The reach records of ``hfm bench cockpit`` by row (keys ``duration`` and ``outcome``).
    out : str or pathlib.Path
        The image file.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    every = np.concatenate([[r["duration"] for r in recs] for recs in rows.values()])
    edges = np.quantile(every, np.linspace(0.0, 1.0, 7))
    mids = 0.5 * (edges[:-1] + edges[1:])
    for name, recs in rows.items():
        dur = np.array([r["duration"] for r in recs])
        ok = np.array([r["outcome"] == 0 for r in recs])
        k = np.clip(np.searchsorted(edges, dur, side="right") - 1, 0, len(mids) - 1)
        share = [ok[k == b].mean() if np.any(k == b) else np.nan for b in range(len(mids))]
        ax.plot(mids, 100.0 * np.array(share), marker="o", label=name)
    ax.set_xlabel("reach duration, onset to contact (s; bins of equal counts)")
    ax.set_ylabel("reaches met (%)")
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out)


def plot_posterior(seed: int, out: str | pathlib.Path, top: int = 4) -> pathlib.Path:
    """The goal inference's posterior over one HFMCockpit-v0 reach (the first of session ``seed``), the arm
    holding still: the ``top`` buttons of highest peak probability, against the share of the movement."""
    import gymnasium as gym

    import hfm_env  # noqa: F401

    env = gym.make("hfm_env/HFMCockpit-v0", session_reaches=1)
    env.reset(seed=seed)
    core = env.unwrapped.core
    reach = core.current(0)
    times, posts = [], []
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        times.append(float(core.t[0]))
        posts.append(info["posterior"])
        if terminated or truncated:
            break
    env.close()
    share = (np.array(times) - reach.onset) / (reach.contact_time - reach.onset)
    post = np.array(posts)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for b in np.argsort(post.max(axis=0))[::-1][:top]:
        label = f"button {b}" + (" (the one reached)" if b == reach.button else "")
        ax.plot(share, post[:, b], label=label, lw=2.0 if b == reach.button else 1.0)
    ax.axvline(0.0, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("share of the movement (0: onset, 1: contact)")
    ax.set_ylabel("posterior probability")
    ax.set_xlim(max(-0.3, share[0]), 1.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out)
