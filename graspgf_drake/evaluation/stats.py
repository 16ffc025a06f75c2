"""Statistics of episode records: per-seed means, mean +- std over seeds, Wilson intervals, intent, and an
exact rank test between methods over their training runs, and Spearman's rho with a permutation p."""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from graspgf_drake.task.config import LiftTest


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion; (nan, nan) for n = 0."""
    if n <= 0:
        return float("nan"), float("nan")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mid_ranks(values) -> np.ndarray:
    """Ranks 1..n of ``values``, ties given their mean rank (scipy's ``rankdata``, method "average")."""
    from scipy.stats import rankdata
    return rankdata(np.asarray(values, float), method="average")


def _ranks(x: np.ndarray) -> np.ndarray:
    """Mid-ranks of ``x`` with values equal to 12 decimals as ties (centring k/n fractions must not
    break a tie by float noise)."""
    return mid_ranks(np.round(x, 12))


def _pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pearson correlation of ``a`` (n,) with each row of ``b`` (..., n); nan where either is constant."""
    a = a - a.mean()
    b = b - b.mean(axis=-1, keepdims=True)
    den = np.sqrt((a * a).sum() * (b * b).sum(axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, (b * a).sum(axis=-1) / np.where(den > 0, den, 1.0), np.nan)


def spearman(x, y, groups=None, permutations: int = 20_000, seed: int = 0) -> tuple[float, float]:
    """Spearman's rho of x and y and its two-sided permutation p ((1 + #|rho*| >= |rho|) / (1 + P)).
    With ``groups`` the permutations shuffle y only inside each group. (nan, nan) when x or y is constant."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape != y.shape or x.ndim != 1 or len(x) < 3:
        raise ValueError(f"spearman needs two equal-length series of >= 3 values, got {x.shape} and {y.shape}")
    rx, ry = _ranks(x), _ranks(y)
    rho = float(_pearson(rx, ry[None])[0])
    if not np.isfinite(rho):
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    groups = np.zeros(len(x), int) if groups is None else np.unique(np.asarray(groups), return_inverse=True)[1]
    perm = np.tile(ry, (permutations, 1))
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        perm[:, idx] = rng.permuted(perm[:, idx], axis=1)
    null = _pearson(rx, perm)
    hits = np.sum(np.abs(np.nan_to_num(null, nan=0.0)) >= abs(rho) - 1e-12)
    return rho, float((1 + hits) / (1 + permutations))


def centred_within(values, groups) -> np.ndarray:
    """``values`` minus the mean of their group (e.g. each run's success minus its method's mean over runs):
    what is left is the spread inside the groups, to be compared across them."""
    v, g = np.asarray(values, float), np.asarray(groups)
    if v.shape != g.shape or v.ndim != 1:
        raise ValueError(f"centred_within: values {v.shape} and groups {g.shape} must be one equal-length series")
    out = v.copy()
    for k in np.unique(g):
        out[g == k] -= v[g == k].mean()
    return out


def rho_over_and_within(x, y, groups, permutations: int = 20_000) -> dict:
    """Spearman's rho of ``x`` and ``y`` (one value per run) over all runs, and within groups (methods): over the
    runs of groups with 2 or more, each value minus its group's mean, permuted inside each group. Keys: n, rho,
    p, n_within, rho_within, p_within (nan where fewer than 3 runs are in groups of 2 or more)."""
    x, y, groups = np.asarray(x, float), np.asarray(y, float), np.asarray(groups)
    rho, p = spearman(x, y, permutations=permutations)
    labels, counts = np.unique(groups, return_counts=True)
    keep = np.isin(groups, labels[counts > 1])
    row = {"n": len(x), "rho": rho, "p": p, "n_within": int(keep.sum()), "rho_within": float("nan"),
           "p_within": float("nan")}
    if keep.sum() >= 3:
        g = groups[keep]
        row["rho_within"], row["p_within"] = spearman(centred_within(x[keep], g), centred_within(y[keep], g), groups=g,
                                                      permutations=permutations)
    return row


def rank_sum_exact_p(a: list[float], b: list[float], max_splits: int = 2_000_000) -> float:
    """Two-sided exact p of the Wilcoxon-Mann-Whitney rank sum: do the values of ``a`` rank apart from ``b``'s?

    Over training runs (one success rate per run) a method is a handful of draws, too few for a normal
    approximation; so every split of the pooled values into groups of ``len(a)`` and ``len(b)`` is
    enumerated, ties get mid-ranks, and p is the share of splits whose rank sum lies at least as far from
    its mean as the observed one (scipy's ``method="exact"`` assumes no ties; this handles them).
    """
    if len(a) < 1 or len(b) < 1:
        raise ValueError(f"rank_sum_exact_p: both groups need a value (got {len(a)} and {len(b)})")
    values = np.asarray([*a, *b], float)
    if not np.all(np.isfinite(values)):
        raise ValueError("rank_sum_exact_p: a value is NaN or infinite")
    n, k = len(values), len(a)
    if math.comb(n, k) > max_splits:
        raise ValueError(f"rank_sum_exact_p: {math.comb(n, k)} splits of {n} values exceed {max_splits}")
    ranks = mid_ranks(values)
    centre = k * (n + 1) / 2
    observed = abs(ranks[:k].sum() - centre)
    sums = np.fromiter((ranks[list(c)].sum() for c in itertools.combinations(range(n), k)), float)
    return float(np.mean(np.abs(sums - centre) >= observed - 1e-9))


def _num(v) -> float:
    return float("nan") if v is None else float(v)


def _mean_std(values: list[float]) -> tuple[float, float]:
    a = np.array([v for v in values if np.isfinite(v)], float)
    if not len(a):
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std())


def _over_seeds(per_seed: list[float]) -> tuple[float, float]:
    """Mean and std of per-seed values; one seed has no spread over seeds: its std is NaN, not 0."""
    m, sd = _mean_std(per_seed)
    return (m, sd) if len(per_seed) > 1 else (m, float("nan"))


@dataclass
class Cell:
    """One method on one split: per-seed means, then mean and std over seeds; pooled success."""

    method: str
    split: str
    seeds: int
    episodes: int
    successes: int
    errors: int
    success: tuple[float, float]       # mean, std over seeds (fraction; std NaN for one seed)
    wilson: tuple[float, float]        # 95 % interval of the pooled success
    posture: tuple[float, float]       # rad
    translation_cm: tuple[float, float]
    rotation: tuple[float, float]

    def row(self) -> dict:
        return {"method": self.method, "split": self.split, "seeds": self.seeds, "episodes": self.episodes,
                "successes": self.successes, "errors": self.errors,
                "success_mean": self.success[0], "success_std": self.success[1],
                "wilson_low": self.wilson[0], "wilson_high": self.wilson[1],
                "posture_mean": self.posture[0], "posture_std": self.posture[1],
                "translation_cm_mean": self.translation_cm[0], "translation_cm_std": self.translation_cm[1],
                "rotation_mean": self.rotation[0], "rotation_std": self.rotation[1]}


def cells(records: list[dict]) -> dict[tuple[str, str], Cell]:
    """(method, split) -> Cell."""
    by: dict[tuple[str, str], dict[int, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        by[(r["method"], r["split"])][int(r["seed"])].append(r)
    out = {}
    for (method, split), seeds in sorted(by.items()):
        per = {k: [] for k in ("success", "posture", "translation_cm", "rotation")}
        for rs in seeds.values():
            for k in per:
                vals = [float(bool(r["success"])) if k == "success" else _num(r.get(k)) for r in rs]
                per[k].append(_mean_std(vals)[0])
        allr = [r for rs in seeds.values() for r in rs]
        k = sum(bool(r["success"]) for r in allr)
        sd = {key: _over_seeds(v) for key, v in per.items()}
        out[(method, split)] = Cell(method, split, len(seeds), len(allr), k, sum(bool(r.get("error")) for r in allr),
                                    sd["success"], wilson_interval(k, len(allr)),
                                    sd["posture"], sd["translation_cm"], sd["rotation"])
    return out


def intent_shares(records: list[dict], rounds: int | None = None) -> dict[tuple[str, str], dict]:
    """(method, split) -> per-object success counts out of ``rounds`` visits per seed.

    Returns ``{"rounds": R, "all": [share of objects with k/R successes, k = 0..R], "grasped":
    [share among objects grasped at least once, k = 1..R] (the paper's table: its shares sum to
    100 % over 1/5..5/5)}``, each averaged over seeds. Objects visited fewer than R times in a seed
    (an unfinished run) are left out."""
    by: dict[tuple[str, str], dict[int, dict[str, list[bool]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for r in records:
        by[(r["method"], r["split"])][int(r["seed"])][r["object"]].append(bool(r["success"]))
    out = {}
    for key, seeds in sorted(by.items()):
        R = rounds or max(len(v) for objs in seeds.values() for v in objs.values())
        all_, grasped = [], []
        for objs in seeds.values():
            counts = np.array([sum(v) for v in objs.values() if len(v) == R], int)
            if not len(counts):
                continue
            hist = np.bincount(counts, minlength=R + 1)[: R + 1]
            all_.append(hist / hist.sum())
            g = hist[1:]
            grasped.append(g / g.sum() if g.sum() else np.full(R, np.nan))
        if all_:
            out[key] = {"rounds": R, "all": np.nanmean(all_, axis=0).tolist(),
                        "grasped": np.nanmean(grasped, axis=0).tolist() if not np.all(np.isnan(grasped)) else [float("nan")] * R}
    return out


#: an object that moved more than this over the grasping phase was pushed before the lift began
KNOCKED_CM = 2.0
FAILURE_MODES = ("knocked", "never_rose", "dropped")


def failure_modes(records: list[dict], success_height: float | None = None) -> dict[tuple[str, str], dict]:
    """(method, split) -> how its failed episodes failed, one mode each, in this order: ``knocked``
    (the object moved > KNOCKED_CM during the grasping phase: the hand pushed it before the lift),
    ``never_rose`` (not knocked; it rose less than ``success_height``, default the task's
    ``LiftTest.success_height``: the hand never held it), ``dropped`` (it rose that far, but the distance to the wrist grew too much: it slipped out).
    Returns ``{"failures": n, "episodes": N, mode: count, ...}``; errored episodes, and records without a
    lift height (older files), count as neither."""
    if success_height is None:
        success_height = LiftTest().success_height
    out: dict[tuple[str, str], dict] = {}
    for r in records:
        if r.get("error") or not math.isfinite(_num(r.get("lift_height"))):
            continue
        c = out.setdefault((r["method"], r["split"]), {"failures": 0, "episodes": 0, **dict.fromkeys(FAILURE_MODES, 0)})
        c["episodes"] += 1
        if bool(r["success"]):
            continue
        c["failures"] += 1
        if _num(r.get("translation_cm")) > KNOCKED_CM:
            c["knocked"] += 1
        elif _num(r.get("lift_height")) < success_height:
            c["never_rose"] += 1
        else:
            c["dropped"] += 1
    return dict(sorted(out.items()))


def by_category(records: list[dict], category_of) -> dict[tuple[str, str, str], dict]:
    """(method, split, category) -> ``{"successes", "episodes", "objects"}`` (objects: the set of object names),
    with ``category_of(object name)`` giving the category; every record counts (filter errored or noisy ones first)."""
    out: dict[tuple[str, str, str], dict] = {}
    for r in records:
        c = out.setdefault((r["method"], r["split"], category_of(r["object"])),
                           {"successes": 0, "episodes": 0, "objects": set()})
        c["successes"] += bool(r["success"])
        c["episodes"] += 1
        c["objects"].add(r["object"])
    return dict(sorted(out.items()))
