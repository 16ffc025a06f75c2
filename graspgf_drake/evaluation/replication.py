"""Does a run's success on one set of episodes repeat on another?

Every comparison of this project's policies was made on one fixed set of episodes, and choices (a
default, a decay, a gate length) were made by looking at it. Whether what it showed holds is asked
by evaluating the same checkpoints on episodes none of those choices saw (``python -m
graspgf_drake.evaluate --objects-from K``) and putting the two side by side: per run its success on
the first and the second set; per method its mean over runs on both; and Spearman's rho of the
runs' success on the two sets, over all runs and within methods (each run's success minus its
method's mean on that set: do a method's better seeds stay better?), with a two-sided permutation p.
The same command reads two evaluations of the same episodes in two configurations (e.g. two time
steps) as well: it says how many episodes the two sets share.

    python -m graspgf_drake.evaluation.replication \\
        "ILAD=docs/results:ilad,docs/results/fresh/main:ilad" \\
        "ILAD=docs/results/residual_120_ilad98_s2:ilad,docs/results/fresh/residual_120_ilad98_s2:ilad" ... \\
        --out docs/results/fresh/replication

Each run is ``LABEL=FIRST,SECOND``, FIRST and SECOND each as in ``evaluation.runs``
(``PATH[:METHOD][#CHECKPOINT]``); both must be of the same checkpoint (the episodes' sha256 is
checked). Runs with the same LABEL form one method, in the order given.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgf_drake.evaluation.compare import CompareError
from graspgf_drake.evaluation.runs import Run, check_same_episodes, load_run
from graspgf_drake.evaluation.stats import rho_over_and_within, wilson_interval


@dataclass
class Pair:
    """One run (one checkpoint) evaluated on two sets of episodes."""
    label: str
    first: Run
    second: Run

    def rate(self, which: str, split: str | None = None) -> float:
        k, n = getattr(self, which).rate(split)
        return k / n if n else float("nan")


def parse_pair(text: str) -> tuple[str, str, str]:
    """``LABEL=FIRST,SECOND`` -> (label, first, second)."""
    label, eq, rest = text.partition("=")
    parts = rest.split(",")
    if not eq or not label.strip() or len(parts) != 2 or not all(p.strip() for p in parts):
        raise CompareError(f"run {text!r}: expected LABEL=FIRST,SECOND (two evaluations as PATH[:METHOD][#CHECKPOINT], "
                           "separated by one comma)")
    return label.strip(), parts[0].strip(), parts[1].strip()


def load_pair(text: str) -> Pair:
    label, first, second = parse_pair(text)
    a, b = load_run(f"{label}={first}"), load_run(f"{label}={second}")
    if a.checkpoint != b.checkpoint:
        raise CompareError(f"run {text!r}: {a.source} was made with checkpoint {a.checkpoint or 'unnamed'}, "
                           f"{b.source} with {b.checkpoint or 'unnamed'}: not the same policy")
    return Pair(label, a, b)


def check_pairs(pairs: list[Pair]) -> int:
    """Every first set must cover the same episodes, and every second set (as in ``evaluation.runs``);
    returns how many episodes the two sets share."""
    if len(pairs) < 3:
        raise CompareError(f"{len(pairs)} run(s): a rank correlation needs 3 or more")
    check_same_episodes([p.first for p in pairs])
    check_same_episodes([p.second for p in pairs])
    return len(pairs[0].first.outcomes.keys() & pairs[0].second.outcomes.keys())


def splits_of(pairs: list[Pair]) -> list[str | None]:
    """The splits both sets have, then None (pooled)."""
    first = {k[0] for k in pairs[0].first.outcomes}
    second = {k[0] for k in pairs[0].second.outcomes}
    return [*sorted(first & second), None]


def correlations(pairs: list[Pair], permutations: int) -> list[dict]:
    """Per split (and pooled): rho of the runs' success on the two sets over all runs and within methods."""
    labels = [p.label for p in pairs]
    return [{"split": split, **rho_over_and_within([p.rate("first", split) for p in pairs],
                                                   [p.rate("second", split) for p in pairs], labels, permutations)}
            for split in splits_of(pairs)]


def _pct(run: Run, split: str | None) -> str:
    k, n = run.rate(split)
    return f"{100 * k / n:.1f}" if n else "-"


def _ci(run: Run) -> str:
    k, n = run.rate()
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _rho(v: float, p: float, n: int) -> str:
    if not np.isfinite(v):
        return f"- (a constant series), {n}"
    return f"{v:+.2f} ({'< 0.001' if p < 0.001 else f'{p:.3f}'}), {n}"


def markdown(pairs: list[Pair], rows: list[dict], shared: int, permutations: int) -> str:
    splits = splits_of(pairs)
    named = [s for s in splits if s]
    f, s = pairs[0].first, pairs[0].second
    n1, n2 = len(f.outcomes), len(s.outcomes)
    lines = [f"First set: {n1} episodes per run (as `{f.source}`); second set: {n2} episodes per run (as `{s.source}`); "
             f"episodes in both: {shared}.", ""]
    head = ["method", "checkpoint", *(f"{x}: first / second" for x in named), "pooled: first", "pooled: second",
            "second - first"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in pairs:
        cells = [f"{_pct(p.first, x)} / {_pct(p.second, x)}" for x in named]
        d = 100 * (p.rate("second") - p.rate("first"))
        lines.append(f"| {p.label} | {p.first.checkpoint or '-'} | " + " | ".join(cells)
                     + f" | {_ci(p.first)} | {_ci(p.second)} | {d:+.1f} |")
    lines += ["", "Per method, the mean of its runs (their number), first / second set, in %; methods in the order "
              "of the first set:", "", "| method | runs | " + " | ".join(f"{x or 'pooled'}: first / second" for x in splits)
              + " | rank, first / second |", "|" + "---|" * (3 + len(splits))]
    labels = list(dict.fromkeys(p.label for p in pairs))
    means = {m: {(w, x): 100 * np.mean([p.rate(w, x) for p in pairs if p.label == m]) for w in ("first", "second")
                 for x in splits} for m in labels}
    order1 = sorted(labels, key=lambda m: -means[m][("first", None)])
    order2 = sorted(labels, key=lambda m: -means[m][("second", None)])
    for m in order1:
        n = sum(p.label == m for p in pairs)
        cells = [f"{means[m][('first', x)]:.1f} / {means[m][('second', x)]:.1f}" for x in splits]
        lines.append(f"| {m} | {n} | " + " | ".join(cells) + f" | {order1.index(m) + 1} / {order2.index(m) + 1} |")
    lines += ["", "Spearman's rho of the runs' success on the first set against the second; p: two-sided, "
              f"{permutations} random permutations (within methods: each run minus its method's mean on that set, "
              "methods with 2 or more runs, permuted inside each method):", "",
              "| split | over all runs: rho (p), n | within methods: rho (p), n |", "|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['split'] or 'pooled'} | {_rho(row['rho'], row['p'], row['n'])} | "
                     f"{_rho(row['rho_within'], row['p_within'], row['n_within'])} |")
    return "\n".join(lines)


def figure(pairs: list[Pair], rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    splits = splits_of(pairs)
    labels = list(dict.fromkeys(p.label for p in pairs))
    fig, axes = plt.subplots(1, len(splits), figsize=(4.2 * len(splits), 4.3))
    for ax, split, row in zip(np.atleast_1d(axes), splits, rows):
        for i, m in enumerate(labels):
            mine = [p for p in pairs if p.label == m]
            ax.plot([100 * p.rate("first", split) for p in mine], [100 * p.rate("second", split) for p in mine], "o",
                    color=f"C{i % 10}", label=m, ms=6, alpha=0.85)
        ax.plot([0, 100], [0, 100], color="0.6", lw=1, ls="--")
        ax.set_xlim(0, 100)
        ax.set_ylim(0, 100)
        ax.set_aspect("equal")
        within = f"{row['rho_within']:+.2f}" if np.isfinite(row["rho_within"]) else "-"
        rho = f"rho {row['rho']:+.2f}, within {within}" if np.isfinite(row["rho"]) else "constant"
        ax.set_title(f"{split or 'pooled'}: {rho}", fontsize=10)
        ax.set_xlabel("success on the first set (%)")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("success on the second set (%)")
    np.atleast_1d(axes)[-1].legend(fontsize=7, loc="upper left")
    fig.suptitle("each run's success on two sets of episodes; dashed: equal", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.evaluation.replication",
                                 description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    ap.add_argument("runs", nargs="+", metavar="LABEL=FIRST,SECOND", help="one run (checkpoint) on two sets of episodes")
    ap.add_argument("--permutations", type=int, default=20_000, help="random permutations per p (default 20000)")
    ap.add_argument("--out", type=Path, default=None, help="write replication.md and replication.png here")
    args = ap.parse_args(argv)
    if args.permutations < 1:
        print("replication: --permutations must be >= 1", file=sys.stderr)
        return 2
    try:
        pairs = [load_pair(t) for t in args.runs]
        shared = check_pairs(pairs)
    except CompareError as e:
        print(f"replication: {e}", file=sys.stderr)
        return 2
    rows = correlations(pairs, args.permutations)
    text = markdown(pairs, rows, shared, args.permutations)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        cmd = ("python -m graspgf_drake.evaluation.replication " + " ".join(f'"{t}"' for t in args.runs)
               + (f" --permutations {args.permutations}" if args.permutations != 20_000 else "") + f" --out {args.out}")
        (args.out / "replication.md").write_text(f"Command: `{cmd}`\n\n{text}\n\n![replication](replication.png)\n")
        figure(pairs, rows, args.out / "replication.png")
        print(f"written {args.out / 'replication.md'} and {args.out / 'replication.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
