"""Runs on two sets of episodes (graspgf_drake.evaluation.replication): rates by hand, the rank
correlation against scipy, within methods, and the errors that name the problem."""

import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from graspgf_drake.evaluation.compare import CompareError
from graspgf_drake.evaluation.replication import check_pairs, correlations, load_pair, main
from graspgf_drake.evaluation.stats import centred_within


def _results(path, method, sha, outcomes, first_object=0):
    """A results file: ``outcomes`` = {split: [success, ...]} on objects first_object.. of each split."""
    path.write_text("".join(json.dumps({"method": method, "policy": method, "split": s, "seed": 0,
                                        "object": f"{s}{first_object + i}", "round": 0, "grasp": 0, "success": ok,
                                        **({"checkpoint_sha256": sha} if sha else {})}) + "\n"
                            for s, oks in outcomes.items() for i, ok in enumerate(oks)))
    return str(path)


def _pair(tmp_path, name, method, sha, first, second, label=None):
    a = _results(tmp_path / f"{name}_a.jsonl", method, sha, first)
    b = _results(tmp_path / f"{name}_b.jsonl", method, sha, second, first_object=100)
    return f"{label or method}={a},{b}"


def _k(n_true, n=10):
    return [True] * n_true + [False] * (n - n_true)


def test_rates_correlations_and_report(tmp_path, capsys):
    # four runs of two methods: seen / unseen successes out of 10 on each set
    firsts = [(2, 4), (6, 6), (3, 1), (8, 9)]
    seconds = [(3, 3), (5, 7), (1, 2), (9, 8)]
    specs = [_pair(tmp_path, f"r{i}", "m", f"{i:012x}", {"seen": _k(a), "unseen": _k(b)},
                   {"seen": _k(c), "unseen": _k(d)}, label="A" if i < 2 else "B")
             for i, ((a, b), (c, d)) in enumerate(zip(firsts, seconds))]
    pairs = [load_pair(s) for s in specs]
    assert check_pairs(pairs) == 0  # the objects of the two sets differ
    assert pairs[1].rate("first", "seen") == pytest.approx(0.6) and pairs[1].rate("second") == pytest.approx(0.6)
    rows = {r["split"]: r for r in correlations(pairs, permutations=2000)}
    x = [(a + b) / 20 for a, b in firsts]
    y = [(c + d) / 20 for c, d in seconds]
    assert rows[None]["rho"] == pytest.approx(spearmanr(x, y).statistic)
    assert rows["seen"]["rho"] == pytest.approx(spearmanr([a for a, _ in firsts], [c for c, _ in seconds]).statistic)
    groups = ["A", "A", "B", "B"]
    xw, yw = centred_within(x, groups), centred_within(y, groups)
    assert rows[None]["rho_within"] == pytest.approx(spearmanr(xw, yw).statistic)
    assert rows[None]["n_within"] == 4
    out = tmp_path / "rep"
    assert main(specs + ["--permutations", "500", "--out", str(out)]) == 0
    text = (out / "replication.md").read_text()
    assert "episodes in both: 0" in text and (out / "replication.png").stat().st_size > 0
    assert "| A | 000000000001 | 60.0 / 50.0 | 60.0 / 70.0 | 60.0 % [" in text
    assert "| B | 2 | " in text and "| A | 2 | " in text  # the per-method means
    assert "--permutations 500" in text.splitlines()[0]


def test_centred_within_by_hand():
    assert centred_within([1, 3, 10, 20, 30], ["a", "a", "b", "b", "b"]).tolist() == [-1, 1, -10, 0, 10]
    with pytest.raises(ValueError, match="one equal-length series"):
        centred_within([1, 2], ["a"])


def test_errors_name_the_problem(tmp_path, capsys):
    good = [_pair(tmp_path, f"g{i}", "m", f"{i:012x}", {"s": _k(i + 1)}, {"s": _k(i + 2)}) for i in range(3)]
    # another checkpoint on the second set: not the same policy
    a = _results(tmp_path / "x_a.jsonl", "m", "aaaaaaaaaaaa", {"s": _k(3)})
    b = _results(tmp_path / "x_b.jsonl", "m", "bbbbbbbbbbbb", {"s": _k(3)}, first_object=100)
    with pytest.raises(CompareError, match="not the same policy"):
        load_pair(f"m={a},{b}")
    assert main(good[:2]) == 2 and "a rank correlation needs 3 or more" in capsys.readouterr().err
    assert main(["m=only_one_part"]) == 2 and "expected LABEL=FIRST,SECOND" in capsys.readouterr().err
    # a second set of other episodes than the others': refused, as evaluation.runs refuses it
    c = _results(tmp_path / "y_a.jsonl", "m", "cccccccccccc", {"s": _k(3)})
    d = _results(tmp_path / "y_b.jsonl", "m", "cccccccccccc", {"s": _k(3, n=9)}, first_object=100)
    assert main(good + [f"m={c},{d}"]) == 2 and "do not cover the same episodes" in capsys.readouterr().err
    # the same episodes on both sides (two configurations of one set) are allowed and counted
    same = []
    for i in range(3):
        e = _results(tmp_path / f"z{i}_a.jsonl", "m", f"d{i}" * 6, {"s": _k(4)})
        f = _results(tmp_path / f"z{i}_b.jsonl", "m", f"d{i}" * 6, {"s": _k(i + 3)})
        same.append(f"m{i}={e},{f}")
    pairs = [load_pair(s) for s in same]
    assert check_pairs(pairs) == 10
    assert np.isnan(correlations(pairs, 100)[0]["rho"])  # every run 40 % on the first set: no rank order to compare
    assert main(same) == 0 and "episodes in both: 10" in capsys.readouterr().out
