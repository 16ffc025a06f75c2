"""The results report: Markdown + CSV + matplotlib figures from the per-episode records.

Tables (each with the paper's numbers beside ours, marked as the paper's: different data and
simulator): Success / Posture per split (mean +- std over seeds, 95 % Wilson interval of the pooled
success), Stability (translation cm, rotation), intent (share of objects grasped 1/R ... R/R times),
action modules, observation noise; training curves from CSV training logs.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np

from graspgf_drake.evaluation import paper
from graspgf_drake.evaluation.plan import SPLITS, Method
from graspgf_drake.evaluation.stats import (FAILURE_MODES, KNOCKED_CM, Cell, by_category, cells, failure_modes,
                                            intent_shares)

SPLIT_TITLE = {"train": "Training instances", "seen_unseen": "Seen category, unseen instances",
               "unseen_category": "Unseen category instances"}
PAPER_SPLIT = {"seen_unseen": "seen category", "unseen_category": "unseen category"}
X_COLUMNS = ("time/total_timesteps", "total_timesteps", "timesteps", "agent_steps", "global_step", "step", "epoch")


def _pct(x: float, digits: int = 1) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.{digits}f}"


def _pm(mean_std, scale: float = 1.0, digits: int = 3) -> str:
    m, s = mean_std
    if not math.isfinite(m):
        return "-"
    if not math.isfinite(s):  # one seed: no spread over seeds to give
        return f"{scale * m:.{digits}f}"
    return f"{scale * m:.{digits}f} ± {scale * s:.{digits}f}"


def _paper_name(method: str) -> str:
    m = Method.parse(method)
    return paper.PAPER_NAME.get(m.policy, "") if m.collision and not m.noise else ""


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _splits_of(cs: dict) -> list[str]:
    found = {s for _, s in cs}
    return [s for s in SPLITS if s in found] + sorted(found - set(SPLITS))


def _methods_of(cs: dict, noise: bool | None = False) -> list[str]:
    ms = sorted({m for m, _ in cs}, key=lambda m: (Method.parse(m).policy, not Method.parse(m).collision,
                                                    Method.parse(m).noise))
    if noise is None:
        return ms
    return [m for m in ms if (Method.parse(m).noise > 0) == noise]


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)


def read_training_log(path: Path) -> tuple[str, dict[str, np.ndarray]]:
    """(x column, {column: values}) of a CSV training log (stable-baselines3's progress.csv or any
    CSV with a step column); non-numeric cells become NaN."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: empty training log")
    cols = {}
    for k in rows[0]:
        try:
            cols[k] = np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows])
        except ValueError:
            continue
    x = next((c for c in X_COLUMNS if c in cols), None)
    if x is None:
        raise ValueError(f"{path}: no step column (one of {', '.join(X_COLUMNS)})")
    return x, cols


# what a training log's column holds, for the axis label (the column's own name where it is not listed)
CURVE_LABELS = {
    "success_recent": "training-rollout success, last 50 episodes",
    "success": "success rate",
    "rollout/ep_rew_mean": "mean episode reward",
    "ep_rew_mean": "mean episode reward",
    "ep_reward": "mean episode reward",
    "reward": "episode reward",
}


def _curve_axis_label(columns) -> str:
    """The y label of the training-curves figure: what the drawn columns hold, not their names."""
    return " / ".join(sorted({CURVE_LABELS.get(c, c) for c in columns}))


def _curve_columns(cols: dict) -> list[str]:
    def is_rate(c):  # success rates, not counts (eval.csv has both "successes" and "success")
        v = np.asarray(cols[c], float)
        v = v[np.isfinite(v)]
        return v.size > 0 and v.min() >= 0 and v.max() <= 1
    succ = [c for c in cols if "success" in c.lower() and is_rate(c)]
    smooth = [c for c in succ if any(k in c.lower() for k in ("recent", "rolling", "mean"))]
    if smooth:  # the trainer's progress.csv: the per-iteration rate of 20 episodes is noise beside its rolling one
        return smooth
    if succ:
        return succ
    for c in ("rollout/ep_rew_mean", "ep_rew_mean", "reward"):
        if c in cols:
            return [c]
    return [c for c in cols if "loss" in c.lower()][:2]


def _figures(cs: dict, intents: dict, out: Path, training_logs: dict[str, Path]) -> dict[str, Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs: dict[str, Path] = {}
    splits, methods = _splits_of(cs), _methods_of(cs)
    if methods:
        for what, fname in (("success", "success.png"), ("posture", "posture.png")):
            fig, ax = plt.subplots(figsize=(max(4.5, 1.6 + 0.7 * len(splits) * len(methods)), 3.4))
            w = 0.8 / len(methods)
            for i, m in enumerate(methods):
                xs, ys, lo, hi = [], [], [], []
                for j, s in enumerate(splits):
                    c = cs.get((m, s))
                    if c is None:
                        continue
                    xs.append(j + (i - (len(methods) - 1) / 2) * w)
                    if what == "success":
                        ys.append(100 * c.success[0])
                        lo.append(100 * (c.success[0] - c.wilson[0]))
                        hi.append(100 * (c.wilson[1] - c.success[0]))
                    else:
                        ys.append(c.posture[0])
                        lo.append(c.posture[1])
                        hi.append(c.posture[1])
                ax.bar(xs, ys, w, yerr=[np.maximum(lo, 0), np.maximum(hi, 0)], capsize=3, label=m)
            ax.set_xticks(range(len(splits)), splits)
            ax.set_ylabel("Success (%)" if what == "success" else "Posture (rad)")
            ax.set_title("Success: mean over seeds, 95 % Wilson interval" if what == "success"
                         else "Posture: mean ± std over seeds", fontsize=9)
            ax.legend(fontsize=7)
            fig.tight_layout()
            figs[what] = out / fname
            fig.savefig(figs[what], dpi=110)
            plt.close(fig)
    keys = [k for k in intents if not Method.parse(k[0]).noise]
    if keys:
        fig, ax = plt.subplots(figsize=(7, 1.2 + 0.4 * len(keys)))
        for i, k in enumerate(keys):
            shares = intents[k]["all"]
            left = 0.0
            for n, sh in enumerate(shares):
                ax.barh(i, 100 * sh, left=left, color=plt.cm.viridis(n / max(1, len(shares) - 1)),
                        label=f"{n}/{len(shares) - 1}" if i == 0 else None)
                left += 100 * sh
        ax.set_yticks(range(len(keys)), [f"{m} ({s})" for m, s in keys], fontsize=7)
        ax.set_xlabel("share of objects (%) by successes out of the rounds")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), title="successes", title_fontsize=7)
        fig.tight_layout()
        figs["intent"] = out / "intent.png"
        fig.savefig(figs["intent"], dpi=110)
        plt.close(fig)
    groups = _noise_groups(cs)
    if groups:
        fig, ax = plt.subplots(figsize=(4.5, 3.2))
        for (base, split), levels in groups.items():
            lv = sorted(levels)
            ax.errorbar(lv, [100 * levels[x].success[0] for x in lv], yerr=[100 * levels[x].success[1] for x in lv],
                        marker="o", capsize=3, label=f"{base} ({split})")
        ax.plot(sorted(paper.NOISE), [paper.NOISE[x] for x in sorted(paper.NOISE)], "k--", marker="s",
                label="paper's Ours (unseen cat., seed 0)")
        ax.set_xlabel("wrist noise (deg / cm)")
        ax.set_ylabel("Success (%)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        figs["noise"] = out / "noise.png"
        fig.savefig(figs["noise"], dpi=110)
        plt.close(fig)
    if training_logs:
        fig, ax = plt.subplots(figsize=(6.5, 3.6))
        colours = plt.get_cmap("tab10").colors  # one colour per method, its columns told apart by line style
        drawn: set[str] = set()
        for i, (label, path) in enumerate(training_logs.items()):
            x, cols = read_training_log(path)
            curves = _curve_columns(cols)
            drawn.update(curves)
            for c, style in zip(curves, ("-", "--", ":", "-.") * len(curves)):
                ok = np.isfinite(cols[c]) & np.isfinite(cols[x])
                ax.plot(cols[x][ok], cols[c][ok], style, color=colours[i % len(colours)],
                        label=label if len(curves) == 1 else f"{label}: {c}")
        ax.set_xlabel("agent steps" if "step" in x else x)
        ax.set_ylabel(_curve_axis_label(drawn), fontsize=8)
        ax.legend(fontsize=7)
        ax.set_title("Training curves", fontsize=9)
        fig.tight_layout()
        figs["training"] = out / "training_curves.png"
        fig.savefig(figs["training"], dpi=110)
        plt.close(fig)
    return figs


def _noise_groups(cs: dict) -> dict[tuple[str, str], dict[float, Cell]]:
    groups: dict[tuple[str, str], dict[float, Cell]] = {}
    for (m, s), c in cs.items():
        meth = Method.parse(m)
        groups.setdefault((meth.with_noise(0).label, s), {})[meth.noise] = c
    return {k: v for k, v in sorted(groups.items()) if any(x > 0 for x in v)}


def _per_category(records: list[dict], splits: list[str]) -> list[str]:
    """Markdown: per split, each method's successes / episodes per object category (categories as the default
    library names them, :func:`graspgf_drake.objects.library.default_category_of`): which shapes a split's mean
    hides. Noise variants and errored episodes are left out; a split whose every category is one object (a folder
    of meshes) gets no table."""
    from graspgf_drake.objects.library import default_category_of

    md = ["## Success per object category", "",
          "Successes / episodes of each method per object category (ours; the paper has no such table).", ""]
    kept = [r for r in records if not r.get("error") and not Method.parse(r["method"]).noise]
    counts = by_category(kept, default_category_of)
    tables = 0
    for s in splits:
        mine = {(m, cat): c for (m, split, cat), c in counts.items() if split == s}
        methods = list(dict.fromkeys(r["method"] for r in kept if r["split"] == s))
        objects: dict[str, set] = {}
        for (_, cat), c in mine.items():
            objects.setdefault(cat, set()).update(c["objects"])
        if not objects or all(len(v) == 1 for v in objects.values()):
            continue
        rows = [[cat, len(objects[cat])] + [f"{mine[(m, cat)]['successes']} / {mine[(m, cat)]['episodes']}"
                                            if (m, cat) in mine else "-" for m in methods] for cat in sorted(objects)]
        md += [f"**{SPLIT_TITLE.get(s, s)}**", "", _table(["category", "objects", *methods], rows), ""]
        tables += 1
    return md if tables else []


def write_report(records: list[dict], out: Path, markdown: Path | None = None, header: list[str] | None = None,
                 training_logs: dict[str, Path] | None = None, replays: list[Path] | None = None,
                 rounds: int | None = None) -> Path:
    """Write CSVs and figures under ``out`` and the Markdown report to ``markdown`` (default
    ``out/results.md``; figure links are relative to it). Returns the Markdown path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    markdown = Path(markdown) if markdown else out / "results.md"
    markdown.parent.mkdir(parents=True, exist_ok=True)
    training_logs = training_logs or {}
    cs = cells(records)
    intents = intent_shares(records, rounds)
    _write_csv(out / "episodes.csv", records)
    _write_csv(out / "summary.csv", [c.row() for c in cs.values()])
    _write_csv(out / "intent.csv", [{"method": m, "split": s, "rounds": v["rounds"],
                                     **{f"share_{k}_of_{v['rounds']}": x for k, x in enumerate(v["all"])}}
                                    for (m, s), v in intents.items()])
    figs = _figures(cs, intents, out, training_logs)
    rel = lambda p: os.path.relpath(p, markdown.parent)  # noqa: E731
    md: list[str] = ["# Evaluation results", ""]
    md += header or []
    md += ["", "Our numbers come from this project's own grasp data, trajectory patterns and Drake "
           "simulation; the paper's (Wu et al. 2023, Isaac Gym, UniDexGrasp grasps, HandoverSim patterns) are "
           "in the columns marked *paper's*, for orientation only. Success: mean ± std over seeds of the "
           "per-seed success rate (with one seed, the rate alone); *95 % CI*: Wilson score interval of the success pooled over all episodes. "
           "Raw data: [episodes.csv](" + rel(out / "episodes.csv") + "), [summary.csv](" + rel(out / "summary.csv") + ").", ""]
    splits = _splits_of(cs)
    md += ["## Success and Posture", "",
           f"The paper reports these as bar plots only (figure `{paper.MAIN_FIGURE}`), so its column shows the "
           f"one printed success of the full method where one exists (Table `{paper.NOISE_TABLE}`, unseen "
           "category, seed 0, no noise).", ""]
    for s in splits:
        rows = []
        for m in _methods_of(cs):
            c = cs.get((m, s))
            if c is None:
                continue
            pn = _paper_name(m)
            paper_s = f"{paper.NOISE[0.0]:.2f} % ({pn})" if pn == "Ours" and s == "unseen_category" else "plot only"
            rows.append([m, pn or "-", c.episodes, f"{_pm(c.success, 100, 1)} %",
                         f"[{_pct(c.wilson[0])}, {_pct(c.wilson[1])}] %", _pm(c.posture), paper_s])
        n_obj = len({r["object"] for r in records if r["split"] == s})
        title = f"{SPLIT_TITLE[s]} (`{s}`, " if s in SPLIT_TITLE else f"Split `{s}` ("
        md += [f"### {title}{n_obj} object{'s' if n_obj != 1 else ''})", "",
               _table(["method", "paper's name", "episodes", "Success", "95 % CI", "Posture (rad)",
                       "paper's Success"], rows), ""]
    for k in ("success", "posture"):
        if k in figs:
            md += [f"![{k}]({rel(figs[k])})", ""]
    rows = []
    for s in splits:
        for m in _methods_of(cs):
            c = cs.get((m, s))
            if c is None:
                continue
            ref = paper.STABILITY.get(s, {}).get(_paper_name(m))
            rows.append([m, s, _pm(c.translation_cm), _pm(c.rotation),
                         f"{ref[0][0]:.3f} ± {ref[0][1]:.3f}" if ref else "-",
                         f"{ref[1][0]:.3f} ± {ref[1][1]:.3f}" if ref else "-"])
    md += ["## Stability", "",
           "Object translation (cm) and rotation (1 - cos of the angle between the object's x axis at the start "
           "and at the end of the grasping phase) over the grasping phase; mean ± std over seeds. Paper: Table "
           f"`{paper.STABILITY_TABLE}` ({', '.join(f'{v} = `{k}`' for k, v in PAPER_SPLIT.items())}).", "",
           _table(["method", "split", "Tran (cm)", "Rot", "paper's Tran (cm)", "paper's Rot"], rows), ""]
    rows = []
    for (m, s), v in intents.items():
        if Method.parse(m).noise:
            continue
        R = v["rounds"]
        ref = paper.INTENT.get(_paper_name(m))
        rows.append([m, s, R, _pct(v["all"][0])] + [_pct(x) for x in v["grasped"]]
                    + [" / ".join(f"{x:.2f}" for x in ref) if ref and R == 5 else "-"])
    R = max((v["rounds"] for v in intents.values()), default=5)
    md += ["## Intent", "",
           "Per seed every object is visited once per round with grasp r mod n as the target; the table gives "
           "the share (%) of objects with k successes out of the R rounds, averaged over seeds: first the share "
           "never grasped (not in the paper), then k = 1..R among the objects grasped at least once (as in the "
           f"paper, whose shares add up to 100 % over 1/5..5/5). Paper: Table `{paper.INTENT_TABLE}` (1/5 ... 5/5).",
           "", _table(["method", "split", "R", "0/R (all objects)"] + [f"{k}/R" for k in range(1, R + 1)]
                      + ["paper's 1/5 ... 5/5"], rows), ""]
    if "intent" in figs:
        md += [f"![intent]({rel(figs['intent'])})", ""]
    rows = []
    for (m, s), f in failure_modes(records).items():
        if Method.parse(m).noise or not f["episodes"]:
            continue
        share = lambda k: _pct(f[k] / f["failures"]) if f["failures"] else "-"  # noqa: E731
        rows.append([m, s, f["episodes"], f"{f['failures']} ({_pct(f['failures'] / f['episodes'])} %)"]
                    + [share(k) for k in FAILURE_MODES])
    md += ["## Failures", "",
           "How the failed episodes failed (ours; the paper has no such table), one mode each, as shares (%) of the "
           f"failures: *knocked*: the object moved more than {KNOCKED_CM:g} cm during the grasping phase (pushed "
           "before the lift); *never rose*: otherwise, it rose less than the success height (the hand never held "
           "it); *dropped*: it rose that far but left the hand.", "",
           _table(["method", "split", "episodes", "failures", "knocked", "never rose", "dropped"], rows), ""]
    md += _per_category(records, splits)
    rows = []
    for row_name, label, ref in paper.ACTION_MODULES:
        found = [(s, cs[(label, s)]) for s in splits if (label, s) in cs]
        for s, c in found or [("-", None)]:
            rows.append([row_name, f"`{label}`", s, f"{_pm(c.success, 100, 1)} %" if c else "not run",
                         f"[{_pct(c.wilson[0])}, {_pct(c.wilson[1])}] %" if c else "-", f"{ref:.2f} %"])
    for s in splits:
        c = cs.get(("primitive_timed", s))
        if c:
            rows.append(["a^p over the last ticks only (ours: fixed 'when')", "`primitive_timed`", s,
                         f"{_pm(c.success, 100, 1)} %", f"[{_pct(c.wilson[0])}, {_pct(c.wilson[1])}] %", "-"])
    md += ["## Action modules", "",
           f"Paper: Table `{paper.ACTION_TABLE}` (the split is not stated there). a^p w/o coll: hand-object "
           "collision off until the lift test.", "",
           _table(["action module", "our method", "split", "Success", "95 % CI", "paper's Success"], rows), ""]
    groups = _noise_groups(cs)
    md += ["## Observation noise", ""]
    if groups:
        levels = sorted({x for v in groups.values() for x in v})
        rows = []
        for (base, s), v in groups.items():
            ours_paper = Method.parse(base).policy == "residual" and s == "unseen_category"
            rows.append([base, s] + [f"{_pm(v[x].success, 100, 1)} %" if x in v else "-" for x in levels]
                        + [" / ".join(f"{paper.NOISE[x]:.2f}" if x in paper.NOISE else "-" for x in levels)
                           if ours_paper else "-"])
        md += ["Gaussian noise on the policy's observed wrist position and orientation (std = the level, clipped "
               f"at it), every tick. Paper: Table `{paper.NOISE_TABLE}` (Ours, unseen category, seed 0: "
               + ", ".join(f"{k:g}: {v:.2f} %" for k, v in paper.NOISE.items()) + ").", "",
               _table(["method", "split"] + [f"{x:g} deg / {x:g} cm" for x in levels] + ["paper's (%)"], rows), ""]
        if "noise" in figs:
            md += [f"![noise]({rel(figs['noise'])})", ""]
    else:
        md += ["Not run (`--noise 0 2 5`).", ""]
    md += ["## Training curves", ""]
    if "training" in figs:
        md += ["From " + ", ".join(f"`{p}` ({k})" for k, p in training_logs.items()) + ".", "",
               f"![training curves]({rel(figs['training'])})", ""]
    else:
        md += ["No training logs given (`--training-logs LABEL=progress.csv`).", ""]
    if replays:
        md += ["## Replays", "", "Static Meshcat replays (open in a browser):", ""]
        md += [f"- [{p.stem}]({rel(p)})" for p in replays] + [""]
    markdown.write_text("\n".join(md))
    return markdown
