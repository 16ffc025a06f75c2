"""How the blind-actor runs, the full method's four warm120 runs and the time-gated primitive fail, summed over runs
(graspgf_drake.evaluation.stats.failure_modes), on the first and the fresh set: `python docs/results/blind_actor/failures.py`
(writes failures.txt beside it). Seventeenth session."""
from pathlib import Path

from graspgf_drake.evaluation.stats import failure_modes
from graspgf_drake.evaluation.store import load_records

F, B = "docs/results/fresh", "docs/results/blind_actor"
BLIND = ["residual_120_blind"] + [f"residual_120_blind_s{s}" for s in (1, 2, 3)]
SETS = {
    "first": {"ours (full), warm120 s0-s3": [("docs/results", "residual")]
              + [(f"docs/results/residual_120_warm120_s{s}", "residual") for s in (1, 2, 3)],
              "ours, blind actor s0-s3": [(f"{B}/first/{r}", "residual") for r in BLIND],
              "time-gated primitive": [("docs/results", "primitive_timed")]},
    "fresh": {"ours (full), warm120 s0-s3": [(f"{F}/main", "residual")]
              + [(f"{F}/residual_120_warm120_s{s}", "residual") for s in (1, 2, 3)],
              "ours, blind actor s0-s3": [(f"{B}/fresh/{r}", "residual") for r in BLIND],
              "time-gated primitive": [(f"{F}/main", "primitive_timed")]},
}
lines = ["| set | policy | split | episodes | failures | knocked | never rose | dropped |", "|---|---|---|---|---|---|---|---|"]
for name, groups in SETS.items():
    for label, runs in groups.items():
        # one method label per group, so failure_modes over every run's records sums the runs
        recs = [{**r, "method": label} for path, method in runs
                for r in load_records(Path(path) / "episodes.jsonl") if r["method"] == method]
        for (_, split), c in failure_modes(recs).items():
            lines.append(f"| {name} | {label} | {split} | {c['episodes']} | {c['failures']} | {c['knocked']} | "
                         f"{c['never_rose']} | {c['dropped']} |")
Path(B, "failures.txt").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
