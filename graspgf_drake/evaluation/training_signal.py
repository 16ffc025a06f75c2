"""Does what a run shows while it trains predict how its policy scores in the evaluation?

Training shows two numbers: the success of its own (stochastic) rollouts in the training
configuration, and a small held-out check every few updates (``eval.csv``, 20 episodes by default).
Both are what a user would pick a checkpoint or a run by. Here every run's final policy is also
evaluated on the same episodes (``python -m graspgf_drake.evaluate``, at the accurate step), so one
can ask, over runs, whether a run that looked better in training scores better there. This command
puts each run's training signals beside its evaluated success and gives Spearman's rank correlation
per signal, over all runs and within methods (each value minus its method's mean over runs, for
methods with two runs or more: does the better-looking *seed* of a method score better?), each with
a two-sided permutation p (random permutations, seeded; within methods the values are permuted
inside each method).

    python -m graspgf_drake.evaluation.training_signal \\
        "docs/results:residual=checkpoints/residual_120_warm120" \\
        "docs/results/residual_120_ppo_s1:ppo=checkpoints/residual_120_ppo_s1" ... --out docs/results/training_signal

Each run is ``EVALUATION=CHECKPOINT_DIR``: EVALUATION as in ``evaluation.runs``
(``PATH[:METHOD][#CHECKPOINT]``), CHECKPOINT_DIR the folder of the policy it evaluated: its
``policy.pt`` must be the evaluated checkpoint (sha256 checked against the episodes') and its
``logs/progress.csv`` and ``logs/eval.csv`` the run's training logs. Signals:

* ``train_last``: training-rollout success over the last WINDOW agent steps (default 20 000);
* ``train_change``: ``train_last`` minus the success over the first WINDOW steps;
* ``heldout_last``: the last held-out check (the evaluated policy's own);
* ``heldout_last3``: the mean of the last three held-out checks (less noise; two of them are of
  earlier actors).
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgf_drake.atomic_file import sha256
from graspgf_drake.evaluation.compare import CompareError
from graspgf_drake.evaluation.runs import Run, check_same_episodes, load_run
from graspgf_drake.evaluation.stats import rho_over_and_within

SIGNALS = ("train_last", "train_change", "heldout_last", "heldout_last3")


class TrainingLogError(ValueError):
    """A run's training logs are missing, malformed or not of the evaluated policy (the message names the file)."""


@dataclass
class RunSignals:
    run: Run
    folder: Path
    signals: dict[str, float]           # SIGNALS -> value in [0, 1] (train_change in [-1, 1])

    @property
    def tested(self) -> float:
        k, n = self.run.rate()
        return k / n


def _rows(path: Path, need: tuple[str, ...]) -> list[dict]:
    if not path.is_file():
        raise TrainingLogError(f"{path}: no such file (the run's training log)")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in need if c not in (reader.fieldnames or [])]
        if missing:
            raise TrainingLogError(f"{path}: no column(s) {', '.join(missing)} (has {', '.join(reader.fieldnames or [])})")
        rows = list(reader)
    if not rows:
        raise TrainingLogError(f"{path}: no rows")
    return rows


def _num(path: Path, row: dict, column: str) -> float:
    try:
        v = float(row[column])
    except (TypeError, ValueError):
        raise TrainingLogError(f"{path}: {column} = {row[column]!r} is not a number") from None
    if not np.isfinite(v):
        raise TrainingLogError(f"{path}: {column} = {row[column]!r} is not finite")
    return v


def _window_success(path: Path, rows: list[dict], lo: float, hi: float) -> float:
    """Success over the episodes of the iterations whose last agent step lies in (lo, hi]."""
    k = n = 0.0
    for r in rows:
        if lo < _num(path, r, "timesteps") <= hi:
            e = _num(path, r, "episodes")
            k += round(_num(path, r, "success") * e)
            n += e
    if n == 0:
        raise TrainingLogError(f"{path}: no episodes between {lo:.0f} and {hi:.0f} agent steps")
    return k / n


def training_signals(folder: Path, window: float) -> dict[str, float]:
    """The SIGNALS of the run whose checkpoint folder is ``folder`` (see the module docstring)."""
    progress = folder / "logs" / "progress.csv"
    rows = _rows(progress, ("timesteps", "episodes", "success"))
    last = max(_num(progress, r, "timesteps") for r in rows)
    if last < 2 * window:
        raise TrainingLogError(f"{progress}: {last:.0f} agent steps, fewer than two windows of {window:.0f}")
    train_last = _window_success(progress, rows, last - window, last)
    train_first = _window_success(progress, rows, 0.0, window)
    ev_path = folder / "logs" / "eval.csv"
    ev = _rows(ev_path, ("timesteps", "episodes", "successes"))
    if "split" in ev[0]:  # the trainer's held-out checks are split "heldout"; other splits are not this signal
        ev = [r for r in ev if r["split"] == "heldout"]
        if not ev:
            raise TrainingLogError(f"{ev_path}: no rows of split 'heldout'")
    ev.sort(key=lambda r: _num(ev_path, r, "timesteps"))
    rates = []
    for r in ev:
        n = _num(ev_path, r, "episodes")
        if n <= 0:
            raise TrainingLogError(f"{ev_path}: a held-out check of {n:.0f} episodes")
        rates.append(_num(ev_path, r, "successes") / n)
    if len(rates) < 3:
        raise TrainingLogError(f"{ev_path}: {len(rates)} held-out checks, need 3")
    return {"train_last": train_last, "train_change": train_last - train_first,
            "heldout_last": rates[-1], "heldout_last3": float(np.mean(rates[-3:]))}


def parse_spec(text: str) -> tuple[str, Path]:
    """``EVALUATION=CHECKPOINT_DIR`` -> (evaluation, folder)."""
    evaluation, eq, folder = text.rpartition("=")
    if not eq or not evaluation or not folder:
        raise CompareError(f"run {text!r}: expected EVALUATION=CHECKPOINT_DIR (e.g. docs/results:ppo=checkpoints/residual_120_ppo)")
    return evaluation, Path(folder)


def load(text: str, window: float) -> RunSignals:
    evaluation, folder = parse_spec(text)
    policy = folder / "policy.pt"
    if not policy.is_file():
        raise TrainingLogError(f"run {text!r}: {policy}: no such file (CHECKPOINT_DIR must hold the evaluated policy.pt)")
    run = load_run(f"run={evaluation}")
    run.label = run.method
    digest = sha256(policy)[:12]
    if run.checkpoint is None:
        raise TrainingLogError(f"run {text!r}: the episodes of {run.source} name no checkpoint, so they cannot be "
                               f"matched to {policy}")
    if run.checkpoint != digest:
        raise TrainingLogError(f"run {text!r}: the episodes of {run.source} were made with checkpoint {run.checkpoint}, "
                               f"but {policy} is {digest}: not that run's logs")
    return RunSignals(run, folder, training_signals(folder, window))


def correlations(runs: list[RunSignals], permutations: int) -> list[dict]:
    y = [r.tested for r in runs]
    methods = [r.run.label for r in runs]
    return [{"signal": s, **rho_over_and_within([r.signals[s] for r in runs], y, methods, permutations)}
            for s in SIGNALS]


def _f(v: float, digits: int = 2) -> str:
    return "-" if not np.isfinite(v) else f"{v:+.{digits}f}"


def _p(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def markdown(runs: list[RunSignals], rows: list[dict], window: float, permutations: int) -> str:
    head = "| method | evaluation | checkpoint | evaluated success | " + " | ".join(SIGNALS) + " |"
    lines = [head, "|" + "---|" * (4 + len(SIGNALS))]
    for r in sorted(runs, key=lambda r: (r.run.label, -r.tested)):
        k, n = r.run.rate()
        cells = [f"{100 * r.signals[s]:+.1f}" if s == "train_change" else f"{100 * r.signals[s]:.1f}" for s in SIGNALS]
        lines.append(f"| {r.run.label} | `{r.run.source}` | {r.run.checkpoint} | {100 * k / n:.1f} % ({k} / {n}) | "
                     + " | ".join(cells) + " |")
    lines += ["", "Signals and success in %. Spearman's rho of each signal with the evaluated success (training windows of "
              f"{window:.0f} agent steps); p: two-sided, {permutations} random permutations (within methods: values "
              "centred on their method's mean and ranked together, so a method whose runs spread widely weighs more; "
              "permuted inside each method):", "",
              "| signal | over all runs: rho (p), n | within methods: rho (p), n |", "|---|---|---|"]
    for row in rows:
        cells = [f"{_f(rho)} ({_p(p)}), {n}" if np.isfinite(rho) else f"- (a constant signal), {n}"
                 for rho, p, n in ((row["rho"], row["p"], row["n"]), (row["rho_within"], row["p_within"], row["n_within"]))]
        lines.append(f"| {row['signal']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(runs: list[RunSignals], rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r.run.label for r in runs))
    fig, axes = plt.subplots(1, len(SIGNALS), figsize=(4.0 * len(SIGNALS), 4.0), sharey=True)
    for ax, s, row in zip(axes, SIGNALS, rows):
        for i, m in enumerate(methods):
            mine = [r for r in runs if r.run.label == m]
            ax.plot([100 * r.signals[s] for r in mine], [100 * r.tested for r in mine], "o", color=f"C{i % 10}",
                    label=m, ms=6)
        ax.set_title(f"{s}: rho {_f(row['rho'])} (p {_p(row['p'])})" if np.isfinite(row["rho"]) else f"{s}: constant",
                     fontsize=10)
        ax.set_xlabel(f"{s} (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("evaluated success (%)")
    axes[-1].legend(fontsize=8, loc="best")
    fig.suptitle("training signals against the evaluated success, one point per run", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.evaluation.training_signal",
                                 description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    ap.add_argument("runs", nargs="+", metavar="EVALUATION=CHECKPOINT_DIR", help="one evaluated run with its logs")
    ap.add_argument("--window", type=float, default=20_000, help="agent steps of the training windows (default 20000)")
    ap.add_argument("--permutations", type=int, default=20_000, help="random permutations per p (default 20000)")
    ap.add_argument("--out", type=Path, default=None, help="write training_signal.md and training_signal.png here")
    args = ap.parse_args(argv)
    if not (np.isfinite(args.window) and args.window > 0) or args.permutations < 1:
        print("training_signal: --window must be > 0 and --permutations >= 1", file=sys.stderr)
        return 2
    try:
        runs = [load(t, args.window) for t in args.runs]
        check_same_episodes([r.run for r in runs])
        if len(runs) < 3:
            raise CompareError(f"{len(runs)} run(s): a rank correlation needs 3 or more")
    except (CompareError, TrainingLogError) as e:
        print(f"training_signal: {e}", file=sys.stderr)
        return 2
    rows = correlations(runs, args.permutations)
    text = markdown(runs, rows, args.window, args.permutations)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        cmd = ("python -m graspgf_drake.evaluation.training_signal " + " ".join(f'"{t}"' for t in args.runs)
               + (f" --window {args.window:g}" if args.window != 20_000 else "")
               + (f" --permutations {args.permutations}" if args.permutations != 20_000 else "") + f" --out {args.out}")
        (args.out / "training_signal.md").write_text(f"Command: `{cmd}`\n\n{text}\n\n![signals](training_signal.png)\n")
        figure(runs, rows, args.out / "training_signal.png")
        print(f"written {args.out / 'training_signal.md'} and {args.out / 'training_signal.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
