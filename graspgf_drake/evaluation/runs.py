"""Several training runs per method: each run's success on the same episodes, and the spread of the runs.

One PPO run is one draw: on this task two seeds of the same command have differed by 13 points on the
same 160 episodes (docs/results_log.md), more than most gaps between methods. So a method's row
should be several runs, and a reader should see them side by side before reading any ordering into
the means. This command takes one evaluation per run, all over the same episodes (as
``evaluation.compare`` pairs them), and writes a table (each run per split with its 95 % Wilson
interval; per method the mean over its runs and their range), for every two methods with two or more
runs each an exact rank test over their runs (pooled success per run: does one method's runs rank above
the other's, whatever the episode-level noise?), how each method's failed episodes failed (knocked, never
rose, dropped; summed over its runs), and a figure of every run. ``--categories`` adds each method's success per
object category, summed over its runs. ``--against LABEL`` adds each other run
paired episode by episode with LABEL's one run (exact McNemar, as ``evaluation.compare``).

    python -m graspgf_drake.evaluation.runs \\
        "full method=docs/results:residual" "full method=docs/results/residual_120_warm120_s1:residual" \\
        "PPO=docs/results:ppo" "PPO=docs/results/residual_120_ppo_s1:ppo" --out docs/results/runs

Each run is ``LABEL=PATH[:METHOD][#CHECKPOINT]``: PATH a run folder or a results file, METHOD one of
its methods (needed where the file holds several), CHECKPOINT a checkpoint file or sha256 prefix
that picks one generation out of an ``episodes.replaced.jsonl``. Runs with the same LABEL form one
method's row, in the order given.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

from graspgf_drake.evaluation.compare import (CompareError, checkpoint_prefix, episode_of, exact_mcnemar_p,
                                              of_checkpoint, read_records, split_side)
from graspgf_drake.evaluation.stats import (FAILURE_MODES, by_category, failure_modes, rank_sum_exact_p,
                                            wilson_interval)
from graspgf_drake.objects.library import default_category_of


@dataclass
class Run:
    label: str
    source: str
    checkpoint: str | None                 # sha256 (12 digits) of the episodes' checkpoint, when named
    outcomes: dict[tuple, bool]            # (split, seed, object, round) -> success
    method: str = ""                       # the evaluated method's name in the records
    records: list[dict] = field(default_factory=list)  # the run's episode records (failure modes)

    def rate(self, split: str | None = None) -> tuple[int, int]:
        vals = [s for k, s in self.outcomes.items() if split is None or k[0] == split]
        return sum(vals), len(vals)


def parse_run(text: str) -> tuple[str, str, str | None]:
    """``LABEL=PATH[:METHOD][#CHECKPOINT]`` -> (label, ``PATH[:METHOD]``, checkpoint or None)."""
    label, eq, rest = text.partition("=")
    if not eq or not label.strip() or not rest:
        raise CompareError(f"run {text!r}: expected LABEL=PATH[:METHOD][#CHECKPOINT]")
    rest, _, checkpoint = rest.partition("#")
    return label.strip(), rest, checkpoint or None


def load_run(text: str) -> Run:
    label, where, checkpoint = parse_run(text)
    path, method = split_side(where)
    records = read_records(path)
    methods = sorted({r["method"] for r in records})
    if method is None:
        if len(methods) != 1:
            raise CompareError(f"run {text!r}: {path} holds methods {', '.join(methods)}; name one as PATH:METHOD")
        method = methods[0]
    if method not in methods:
        raise CompareError(f"run {text!r}: {path} has no episodes of method {method!r} "
                           f"(it has {', '.join(methods)})")
    prefix = checkpoint_prefix(checkpoint) if checkpoint else None
    mine = [r for r in of_checkpoint(records, method, prefix, f"run {text!r}", "PATH:METHOD#CHECKPOINT")
            if r["method"] == method]
    shas = {r.get("checkpoint_sha256") for r in mine}
    return Run(label, f"{path}:{method}", next(iter(shas))[:12] if len(shas) == 1 and None not in shas else None,
               {episode_of(r): bool(r["success"]) for r in mine}, method, mine)


def check_same_episodes(runs: list[Run]) -> None:
    """Every run must cover the same episodes (a mean over runs of different episodes mixes in the
    difference of the episodes), and no run may be given twice (it would count twice in a mean)."""
    first, given = runs[0], set()
    for r in runs:
        if (r.source, r.checkpoint) in given:
            raise CompareError(f"{r.source} (checkpoint {r.checkpoint or 'unnamed'}) is given twice")
        given.add((r.source, r.checkpoint))
        if r.outcomes.keys() != first.outcomes.keys():
            only_first = len(first.outcomes.keys() - r.outcomes.keys())
            only_this = len(r.outcomes.keys() - first.outcomes.keys())
            raise CompareError(f"{first.source} and {r.source} do not cover the same episodes "
                               f"({only_first} only in the first, {only_this} only in the second): evaluate "
                               f"every run with the same --splits, --objects, --seeds and --rounds")


def _pct(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{100 * k / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]" if n else "-"


def table(runs: list[Run]) -> str:
    splits = sorted({k[0] for r in runs for k in r.outcomes})
    head = ["method", "run", "checkpoint", *splits, "pooled"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    labels = list(dict.fromkeys(r.label for r in runs))
    for label in labels:
        mine = [r for r in runs if r.label == label]
        for r in mine:
            cells = [_pct(*r.rate(s)) for s in splits] + [_pct(*r.rate())]
            lines.append(f"| {label} | `{r.source}` | {r.checkpoint or '-'} | " + " | ".join(cells) + " |")
        if len(mine) > 1:
            cells = []
            for s in [*splits, None]:
                rates = [100 * k / n for k, n in (r.rate(s) for r in mine) if n]
                cells.append(f"**{sum(rates) / len(rates):.1f} %** ({min(rates):.1f}-{max(rates):.1f})")
            lines.append(f"| **{label}** | mean of {len(mine)} runs (range) | | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def between_methods(runs: list[Run]) -> str:
    """Every two methods with >= 2 runs each, per split and pooled: the difference of their mean success
    over runs and the exact two-sided rank-sum p over runs (each run one value). Empty when fewer than
    two such methods."""
    labels = list(dict.fromkeys(r.label for r in runs))
    splits = [*sorted({k[0] for r in runs for k in r.outcomes}), None]

    def rates(label, split):
        return [100 * k / n for k, n in (r.rate(split) for r in runs if r.label == label) if n]

    many = [lab for lab in labels if len(rates(lab, None)) > 1]
    if len(many) < 2:
        return ""
    head = ["A", "B", "runs A / B", "floor", *(f"{s}: A - B (p)" for s in splits[:-1]), "pooled: A / B, A - B (p)"]
    lines = ["Between methods over runs (each run's success; exact two-sided rank-sum test, ties mid-ranked; a "
             "method's runs are its draws, so p says whether its runs rank apart from the other's; the floor is the "
             "smallest p these run counts can give, all of one side above all of the other):", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for a, b in itertools.combinations(many, 2):
        na, nb = len(rates(a, None)), len(rates(b, None))
        cells = []
        for split in splits:
            ra, rb = rates(a, split), rates(b, split)
            ma, mb = sum(ra) / len(ra), sum(rb) / len(rb)
            diff = f"{ma - mb:+.1f} ({rank_sum_exact_p(ra, rb):.3f})"
            cells.append(diff if split else f"{ma:.1f} / {mb:.1f} %, {diff}")
        floor = min(1.0, 2 / math.comb(na + nb, na))
        lines.append(f"| {a} | {b} | {na} / {nb} | {floor:.3f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failures(runs: list[Run]) -> str:
    """Per method and split, how its failed episodes failed, summed over its runs
    (:func:`graspgf_drake.evaluation.stats.failure_modes`: knocked before the lift, never rose, dropped)."""
    labels = list(dict.fromkeys(r.label for r in runs))
    head = ["method", "runs", "split", "episodes", "failures", *(m.replace("_", " ") for m in FAILURE_MODES)]
    rows = []
    for label in labels:
        mine = [r for r in runs if r.label == label]
        recs = [{**rec, "method": label} for r in mine for rec in r.records]
        for (_, split), c in failure_modes(recs).items():
            rows.append(f"| {label} | {len(mine)} | {split} | {c['episodes']} | {c['failures']} | "
                        + " | ".join(str(c[m]) for m in FAILURE_MODES) + " |")
    if not rows:  # records without lift heights (older files): no modes to give
        return ""
    return "\n".join(["How the failed episodes failed, summed over each method's runs (one mode each; *knocked*: the "
                      "object pushed before the lift):", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                      *rows])


def categories(runs: list[Run], category_of=default_category_of) -> str:
    """Per method, success per object category (within each split), summed over the method's runs
    (:func:`graspgf_drake.evaluation.stats.by_category`): which shapes a method fails on, where a split's mean
    hides it. Cells: successes / episodes and the rate."""
    labels = list(dict.fromkeys(r.label for r in runs))
    counts = by_category([{**rec, "method": r.label} for r in runs for rec in r.records], category_of)
    cols = sorted({(split, cat) for _, split, cat in counts})
    head = ["method", "runs", *(f"{split}: {cat}" for split, cat in cols)]
    lines = ["Success per object category, summed over each method's runs (successes / episodes):", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label in labels:
        cells = [f"{c['successes']} / {c['episodes']} ({100 * c['successes'] / c['episodes']:.0f} %)"
                 if (c := counts.get((label, *col))) else "-" for col in cols]
        lines.append(f"| {label} | {sum(r.label == label for r in runs)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def against(runs: list[Run], reference: str) -> str:
    """Each run of the other methods paired episode by episode with the one run labelled ``reference``:
    per split and pooled, the episodes only the run won / only the reference won and the exact two-sided
    McNemar p."""
    refs = [r for r in runs if r.label == reference]
    if len(refs) != 1:
        raise CompareError(f"--against {reference!r}: expected one run with that label, found {len(refs)}")
    ref = refs[0]
    splits = [*sorted({k[0] for r in runs for k in r.outcomes}), None]
    head = ["method", "run", *(f"{s or 'pooled'}: only run / only ref (p)" for s in splits)]
    lines = [f"Each run paired with `{ref.source}` ({reference}) on the same episodes (exact two-sided McNemar):", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        if r is ref:
            continue
        cells = []
        for split in splits:
            keys = [k for k in r.outcomes if split is None or k[0] == split]
            a = sum(r.outcomes[k] and not ref.outcomes[k] for k in keys)
            b = sum(ref.outcomes[k] and not r.outcomes[k] for k in keys)
            cells.append(f"{a} / {b} ({exact_mcnemar_p(a, b):.3f})")
        lines.append(f"| {r.label} | `{r.source}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(runs: list[Run], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(r.label for r in runs))
    splits = [*sorted({k[0] for r in runs for k in r.outcomes}), None]
    fig, axes = plt.subplots(1, len(splits), figsize=(4.2 * len(splits), 0.55 * len(labels) + 1.6), sharey=True)
    for ax, split in zip(axes, splits):
        for y, label in enumerate(labels):
            mine = [r for r in runs if r.label == label]
            rates = []
            for j, r in enumerate(mine):
                k, n = r.rate(split)
                lo, hi = wilson_interval(k, n)
                dy = (j - (len(mine) - 1) / 2) * 0.15
                ax.errorbar(100 * k / n, y + dy, xerr=[[max(0.0, 100 * (k / n - lo))], [max(0.0, 100 * (hi - k / n))]], fmt="o",
                            color=f"C{y % 10}", ms=5, capsize=2, lw=1)
                rates.append(100 * k / n)
            if len(rates) > 1:
                ax.plot([sum(rates) / len(rates)] * 2, [y - 0.3, y + 0.3], color="k", lw=2)
        ax.set_title(split or "pooled")
        ax.set_xlabel("success (%)")
        ax.set_xlim(0, 100)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(range(len(labels)), labels)
    axes[0].invert_yaxis()
    fig.suptitle("each training run on the same episodes, with its 95 % Wilson interval; black bar: mean of the runs",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m graspgf_drake.evaluation.runs", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    ap.add_argument("runs", nargs="+", metavar="LABEL=PATH[:METHOD][#CHECKPOINT]", help="one evaluation per run")
    ap.add_argument("--out", type=Path, default=None, help="write runs.md and runs.png into this folder")
    ap.add_argument("--against", metavar="LABEL", default=None,
                    help="pair every other run with the one run of this label, episode by episode")
    ap.add_argument("--categories", action="store_true",
                    help="add each method's success per object category (summed over its runs)")
    args = ap.parse_args(argv)
    try:
        runs = [load_run(t) for t in args.runs]
        check_same_episodes(runs)
        paired = against(runs, args.against) if args.against else ""
        per_category = categories(runs) if args.categories else ""
    except CompareError as e:
        print(f"runs: {e}", file=sys.stderr)
        return 2
    text = table(runs) + "\n" + "".join(f"\n{part}\n" for part in (between_methods(runs), paired, failures(runs),
                                                                           per_category)
                                        if part)
    print(text, end="")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "runs.md").write_text(f"Command: `python -m graspgf_drake.evaluation.runs "
                                          + " ".join(f'"{t}"' for t in args.runs)
                                          + (f' --against "{args.against}"' if args.against else "")
                                          + (" --categories" if args.categories else "")
                                          + f" --out {args.out}`\n\n" + text + "\n![every run](runs.png)\n")
        figure(runs, args.out / "runs.png")
        print(f"written {args.out / 'runs.md'} and {args.out / 'runs.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
