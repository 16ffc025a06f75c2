"""The success-vs-agent-steps figures from the training CSVs (``progress.csv``, ``eval.csv``): one
run's (written by the trainer) and several runs side by side (the methods at one budget):

    python -m graspgf_drake.residual.plots out/rl_ours out/rl_ppo --labels ours PPO --out curves.png
"""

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


def _eval_curve(rows: list[dict]) -> tuple[np.ndarray, ...]:
    x = np.array([float(r["timesteps"]) for r in rows])
    k = np.array([int(r["successes"]) for r in rows])
    n = np.array([int(r["episodes"]) for r in rows])
    lo, hi = np.array([wilson_interval(int(a), int(b)) for a, b in zip(k, n)]).reshape(-1, 2).T
    return x, k / np.maximum(n, 1), lo, hi


def _steps_axis(ax) -> None:
    """Agent steps in thousands (``200k``): six-digit tick labels run into each other past 100 000."""
    from matplotlib.ticker import FuncFormatter
    ax.set_xlabel("agent steps")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k" if v else "0"))


def plot_curves(out: Path, title: str = "") -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out)
    prog, ev = _read(out / "progress.csv"), _read(out / "eval.csv")
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    if prog:
        x = np.array([float(r["timesteps"]) for r in prog])
        ax.plot(x, _rolling_success(prog), label="train rollouts (stochastic, last 50 episodes)")
    for split in sorted({r["split"] for r in ev}):
        x, p, lo, hi = _eval_curve([r for r in ev if r["split"] == split])
        ax.errorbar(x, p, yerr=[p - lo, hi - p], marker="o", capsize=3, label=f"{split} (deterministic, 95 % CI)")
    _steps_axis(ax)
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
        _steps_axis(ax2)
        ax2.set_ylabel("episode reward (train rollouts)")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    fig.tight_layout()
    path = out / "success.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _rolling_success(prog: list[dict], episodes: int = 50) -> np.ndarray:
    """Success over the last ``episodes`` finished episodes at each iteration, from the per-iteration
    columns (a resumed run's ``success_recent`` restarts its window; this does not)."""
    if "episodes" not in prog[0] or "success" not in prog[0]:
        return np.array([float(r["success_recent"]) for r in prog])
    n = np.array([float(r["episodes"]) for r in prog])
    k = np.array([float(r["success"]) for r in prog]) * n
    cn, ck = np.concatenate([[0], np.cumsum(n)]), np.concatenate([[0], np.cumsum(k)])
    start = np.searchsorted(cn, cn[1:] - episodes, side="left")
    start = np.minimum(start, np.arange(len(n)))  # at least the current iteration
    return (ck[1:] - ck[start]) / np.maximum(cn[1:] - cn[start], 1)


def compare_runs(runs: list[Path], labels: list[str], path: Path, title: str = "") -> Path:
    """Held-out success (deterministic, 95 % band) and the train rollouts' rolling success of each run
    against agent steps, on shared axes; the x axis ends at the shortest run (one budget for all)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if len(labels) != len(runs):
        raise ValueError(f"{len(runs)} runs but {len(labels)} labels")
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    ends = []
    for run, label in zip(runs, labels):
        prog, ev = _read(Path(run) / "progress.csv"), _read(Path(run) / "eval.csv")
        if not prog and not ev:
            raise FileNotFoundError(f"{run}: no progress.csv or eval.csv (not a training run folder?)")
        if ev:
            x, p, lo, hi = _eval_curve(ev)
            (line,) = ax.plot(x, p, marker="o", ms=3, label=label)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15)
        if prog:
            x = np.array([float(r["timesteps"]) for r in prog])
            ax2.plot(x, _rolling_success(prog), label=label)
            ends.append(x[-1])
    for a, name in ((ax, "held-out objects, deterministic policy (95 % band)"),
                    (ax2, "train rollouts, stochastic (success over the last 50 episodes)")):
        _steps_axis(a)
        a.set_title(name, fontsize=10)
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
        if ends:
            a.set_xlim(0, min(ends))
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path, help="training output folders (--out of residual.train)")
    ap.add_argument("--labels", nargs="+", default=None, help="one per run (default: the folder names)")
    ap.add_argument("--out", type=Path, required=True, help="PNG to write")
    ap.add_argument("--title", default="")
    args = ap.parse_args(argv)
    try:
        path = compare_runs(args.runs, args.labels or [r.name for r in args.runs], args.out, args.title)
    except (FileNotFoundError, ValueError) as e:
        ap.exit(1, f"error: {e}\n")
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
