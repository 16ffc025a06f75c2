"""The success-vs-agent-steps figure from the training CSVs (``progress.csv``, ``eval.csv``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from graspgf_drake.evaluation.stats import wilson_interval




def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def plot_curves(out: Path, title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    prog, ev = _read(out / "progress.csv"), _read(out / "eval.csv")
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    if prog:
        x = np.array([float(r["timesteps"]) for r in prog])
        y = np.array([float(r["success_recent"]) for r in prog])
        ax.plot(x, y, label="train rollouts (stochastic, last 50 episodes)")
    for split in sorted({r["split"] for r in ev}):
        rows = [r for r in ev if r["split"] == split]
        x = np.array([float(r["timesteps"]) for r in rows])
        k = np.array([int(r["successes"]) for r in rows])
        n = np.array([int(r["episodes"]) for r in rows])
        lo, hi = np.array([wilson_interval(int(a), int(b)) for a, b in zip(k, n)]).T
        p = k / np.maximum(n, 1)
        ax.errorbar(x, p, yerr=[p - lo, hi - p], marker="o", capsize=3, label=f"{split} (deterministic, 95 % CI)")
    ax.set_xlabel("agent steps")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or out.name)
    if prog:
        x = np.array([float(r["timesteps"]) for r in prog])
        rew = np.array([float(r["ep_reward"]) for r in prog])
        k = min(10, len(rew))
        ax2.plot(x, rew, alpha=0.3, label="per iteration")
        ax2.plot(x[k - 1:], np.convolve(rew, np.ones(k) / k, mode="valid"), label=f"mean of {k}")
        ax2.set_xlabel("agent steps")
        ax2.set_ylabel("episode reward (train rollouts)")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    fig.tight_layout()
    path = out / "success.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
