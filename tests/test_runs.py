"""Several training runs per method (graspgf_drake.evaluation.runs) on hand-built records."""

import json

from graspgf_drake.evaluation.runs import main


def _write(path, method, successes, sha=None):
    recs = [{"method": method, "policy": method, "split": "s" if i % 2 else "t", "seed": 0, "object": f"o{i}",
             "round": 0, "grasp": 0, "success": ok, **({"checkpoint_sha256": sha} if sha else {})}
            for i, ok in enumerate(successes)]
    with open(path, "a") as f:
        f.write("".join(json.dumps(r) + "\n" for r in recs))
    return path


def test_runs_table_means_ranges_and_figure(tmp_path, capsys):
    a0 = _write(tmp_path / "a0.jsonl", "x", [True, True, False, False])            # t: 1/2, s: 1/2
    replaced = _write(tmp_path / "rep.jsonl", "x", [True, True, True, True], sha="aa" * 32)
    _write(replaced, "x", [False, False, False, False], sha="bb" * 32)           # a second generation
    b = _write(tmp_path / "b.jsonl", "y", [False, True, False, False])
    out = tmp_path / "runs"
    assert main([f"A={a0}", f"A={replaced}:x#aaaaaa", f"B={b}", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| A | `" in text and "| aaaaaaaaaaaa | 100.0 % [" in text
    # A's mean of its two runs: pooled (50 + 100) / 2 = 75 %, range 50-100; B has one run: no mean row
    assert "| **A** | mean of 2 runs (range) | | **75.0 %** (50.0-100.0) | **75.0 %** (50.0-100.0) | **75.0 %** (50.0-100.0) |" in text
    assert "**B**" not in text and "| 25.0 % [" in text
    assert (out / "runs.png").stat().st_size > 10_000 and "![every run](runs.png)" in (out / "runs.md").read_text()


def test_runs_errors_name_the_problem(tmp_path, capsys):
    a = _write(tmp_path / "a.jsonl", "x", [True, False, True, False])
    short = _write(tmp_path / "short.jsonl", "x", [True, False])
    both = _write(tmp_path / "both.jsonl", "x", [True, False])
    _write(both, "y", [True, False])
    rep = _write(tmp_path / "rep.jsonl", "x", [True, False, True, False], sha="aa" * 32)
    _write(rep, "x", [True, False, True, False], sha="bb" * 32)
    cases = [([f"A={a}", f"A={short}"], "do not cover the same episodes (2 only in the first, 0 only in the second)"),
             ([f"A={a}", f"B={a}:x"], "is given twice"),
             ([f"A={both}"], "holds methods x, y; name one"),
             ([f"A={a}:z"], "no episodes of method 'z'"),
             ([f"A={rep}:x"], "more than one checkpoint"),
             ([f"A={rep}:x#cccccc"], "made with checkpoint cccccc"),
             ([str(a)], "expected LABEL=PATH")]
    for argv, message in cases:
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv


def test_between_methods_rank_test_over_runs(tmp_path, capsys):
    runs = {"A": [[True] * 4, [True, True, True, False]], "B": [[False] * 4, [True, False, False, False]]}
    argv = [f"{lab}={_write(tmp_path / f'{lab}{i}.jsonl', lab.lower(), ok)}"
            for lab, draws in runs.items() for i, ok in enumerate(draws)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    # A's runs 100 and 75 %, B's 0 and 25 %: A's ranks {3, 4} are the most extreme of the 6 splits, on either side
    # per split: s holds episodes 1, 3 (A's runs 100, 50 %; B's 0, 0 %), t holds 0, 2 (A: 100, 100 %; B: 0, 50 %)
    assert "| A | B | 2 / 2 | 0.333 | +75.0 (0.333) | +75.0 (0.333) | 87.5 / 12.5 %, +75.0 (0.333) |" in text
    assert "| floor | s: A - B (p) | t: A - B (p) | pooled: A / B, A - B (p) |" in text
    # with one run, B has no spread over runs: no test is printed
    assert main(argv[:3]) == 0 and "Between methods" not in capsys.readouterr().out


def test_rank_sum_exact_p_against_hand_counts_scipy_and_ties():
    import numpy as np
    import pytest
    from scipy.stats import mannwhitneyu

    from graspgf_drake.evaluation.stats import rank_sum_exact_p

    assert rank_sum_exact_p([1, 2], [3, 4]) == pytest.approx(1 / 3)
    # five against three, the thirteenth session's full method vs PPO: 4 of the 56 splits rank as low -> 8 / 56
    assert rank_sum_exact_p([25.6, 31.9, 21.2, 34.4, 35.0], [26.2, 20.6, 19.4]) == pytest.approx(8 / 56)
    assert rank_sum_exact_p([1, 1], [1, 1]) == 1.0 and rank_sum_exact_p([2, 1], [1, 2]) == 1.0
    # ties at the edge: a = {5, 5}, b = {1, 5}: mid-ranks 3, 3 / 1, 3; rank sums of the 6 splits 6, 6, 6, 4, 4, 4
    assert rank_sum_exact_p([5, 5], [1, 5]) == 1.0
    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = rng.normal(size=rng.integers(1, 6)), rng.normal(size=rng.integers(1, 6)) + 1.0
        assert rank_sum_exact_p(list(a), list(b)) == pytest.approx(mannwhitneyu(a, b, method="exact").pvalue)
    for a, b, word in [([], [1.0], "both groups"), ([float("nan")], [1.0], "NaN"), ([0.0] * 20, [1.0] * 20, "exceed")]:
        with pytest.raises(ValueError, match=word):
            rank_sum_exact_p(a, b)


def test_failure_modes_summed_over_runs_and_runs_paired_against_one(tmp_path, capsys):
    """The failures table sums each method's runs (knocked: moved > 2 cm before the lift; never rose; dropped);
    --against pairs every other run with the reference's one run, episode by episode."""
    def write(path, outcomes):  # (success, lift height m, translation cm) per episode, splits t, s, t, s
        recs = [{"method": "m", "policy": "m", "split": "s" if i % 2 else "t", "seed": 0, "object": f"o{i}",
                 "round": 0, "grasp": 0, "success": ok, "lift_height": h, "translation_cm": cm}
                for i, (ok, h, cm) in enumerate(outcomes)]
        path.write_text("".join(json.dumps(r) + "\n" for r in recs))
        return path
    win, knock, low, drop = (True, 0.2, 0.5), (False, 0.0, 5.0), (False, 0.0, 0.1), (False, 0.2, 0.1)
    a0 = write(tmp_path / "a0.jsonl", [win, knock, low, drop])
    a1 = write(tmp_path / "a1.jsonl", [knock, knock, win, win])
    ref = write(tmp_path / "ref.jsonl", [low, win, low, low])
    assert main([f"A={a0}", f"A={a1}", f"R={ref}", "--against", "R"]) == 0
    text = capsys.readouterr().out
    assert "| A | 2 | s | 4 | 3 | 2 | 0 | 1 |" in text and "| A | 2 | t | 4 | 2 | 1 | 1 | 0 |" in text
    assert "| R | 1 | s | 2 | 1 | 0 | 1 | 0 |" in text
    # a0 against R: t {o0: a0 won, R lost; o2: both lost} -> 1 / 0; s {o1: R won; o3: both lost} -> 0 / 1
    assert f"| A | `{a0}:m` | 0 / 1 (1.000) | 1 / 0 (1.000) | 1 / 1 (1.000) |" in text
    assert f"| A | `{a1}:m` | 1 / 1 (1.000) | 1 / 0 (1.000) | 2 / 1 (1.000) |" in text
    assert main([f"A={a0}", f"B={a1}", "--against", "A"]) == 0
    assert main([f"A={a0}", f"A={a1}", "--against", "A"]) == 2
    assert "expected one run with that label, found 2" in capsys.readouterr().err


def test_success_per_category_summed_over_runs(tmp_path, capsys):
    """--categories: each method's successes / episodes per (split, category), summed over its runs; the
    category comes from the object library's names (cone_003 -> cone, a YCB cup -> ycb_cup), an unknown
    name is its own category."""
    from graspgf_drake.objects.library import default_category_of
    assert default_category_of("cone_003") == "cone" and default_category_of("ycb_065_a_cups") == "ycb_cup"
    assert default_category_of("not_an_object_77") == "not_an_object_77"

    def write(path, outcomes):  # (split, object, success)
        recs = [{"method": "m", "policy": "m", "split": sp, "seed": 0, "object": o, "round": 0, "grasp": 0,
                 "success": ok} for sp, o, ok in outcomes]
        path.write_text("".join(json.dumps(r) + "\n" for r in recs))
        return path
    eps = [("u", "cone_000"), ("u", "cone_001"), ("u", "bowl_000"), ("s", "ycb_065_a_cups"), ("s", "mine")]
    a0 = write(tmp_path / "a0.jsonl", [(*e, ok) for e, ok in zip(eps, [True, False, True, True, False])])
    a1 = write(tmp_path / "a1.jsonl", [(*e, ok) for e, ok in zip(eps, [True, True, False, False, False])])
    assert main([f"A={a0}", f"A={a1}", "--categories"]) == 0
    text = capsys.readouterr().out
    assert "| method | runs | s: mine | s: ycb_cup | u: bowl | u: cone |" in text
    assert "| A | 2 | 0 / 2 (0 %) | 1 / 2 (50 %) | 1 / 2 (50 %) | 3 / 4 (75 %) |" in text
    assert main([f"A={a0}"]) == 0 and "per object category" not in capsys.readouterr().out
