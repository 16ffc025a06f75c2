"""Paired comparison of evaluation runs (graspgf_drake.evaluation.compare) on hand-built records."""

import json
import math

import pytest

from graspgf_drake.evaluation.compare import CompareError, exact_mcnemar_p, main, pair, read_records


def _rec(method, split, obj, rnd, success, grasp=0, seed=0):
    return {"method": method, "split": split, "seed": seed, "object": obj, "round": rnd,
            "grasp": grasp, "success": success}


def _write(path, records, torn=""):
    path.write_text("".join(json.dumps(r) + "\n" for r in records) + torn)
    return path


def test_exact_mcnemar_by_hand():
    assert exact_mcnemar_p(0, 0) == 1.0
    assert exact_mcnemar_p(5, 0) == pytest.approx(2 / 32)            # 2 x P(X = 0), X ~ Bin(5, 1/2)
    assert exact_mcnemar_p(0, 5) == exact_mcnemar_p(5, 0)
    assert exact_mcnemar_p(3, 3) == 1.0                               # capped at 1
    assert exact_mcnemar_p(19, 5) == pytest.approx(2 * sum(math.comb(24, i) for i in range(6)) / 2**24)


def test_pair_counts_per_split_and_all():
    a = [_rec("x", "s1", "o1", 0, True), _rec("x", "s1", "o2", 0, True), _rec("x", "s2", "o3", 0, False),
         _rec("y", "s1", "o1", 0, False)]
    b = [_rec("x", "s1", "o1", 0, False), _rec("x", "s1", "o2", 0, True), _rec("x", "s2", "o3", 0, True)]
    rows = {p.split: p for p in pair(a, "x", b, "x")}
    assert (rows["s1"].pairs, rows["s1"].a_success, rows["s1"].b_success) == (2, 2, 1)
    assert (rows["s1"].only_a, rows["s1"].only_b) == (1, 0)
    assert (rows["s2"].only_a, rows["s2"].only_b) == (0, 1)
    assert (rows["all"].pairs, rows["all"].only_a, rows["all"].only_b) == (3, 1, 1)
    # a method against another one of a different run
    rows = {p.split: p for p in pair(a, "y", b, "x")}
    assert (rows["all"].pairs, rows["all"].a_success, rows["all"].b_success, rows["all"].unpaired_b) == (1, 0, 0, 2)


def test_pair_refuses_different_targets_and_missing_methods():
    a = [_rec("x", "s", "o", 0, True, grasp=1)]
    b = [_rec("x", "s", "o", 0, True, grasp=2)]
    with pytest.raises(CompareError, match="different grasp files"):
        pair(a, "x", b, "x")
    with pytest.raises(CompareError, match="no episodes of method 'z'"):
        pair(a, "z", b, "x")


def test_read_records_skips_a_torn_line_and_never_writes(tmp_path):
    f = _write(tmp_path / "episodes.jsonl", [_rec("x", "s", "o", 0, True)], torn='{"method": "x", "spl')
    before = f.read_bytes()
    assert len(read_records(tmp_path)) == 1
    assert f.read_bytes() == before
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"method": "x"}\n')
    with pytest.raises(CompareError, match="line 1 is not an episode record"):
        read_records(bad)


def test_cli_table_unpaired_and_errors(tmp_path, capsys):
    a = _write(tmp_path / "a.jsonl", [_rec("x", "s", f"o{i}", 0, True) for i in range(6)])
    b = _write(tmp_path / "b.jsonl", [_rec("x", "s", f"o{i}", 0, i == 0) for i in range(6)])
    out = tmp_path / "cmp.md"
    assert main([f"{a}:x", f"{b}:x", "--markdown", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| s | 6 | 100.0 %" in text and "| 5 / 0 | 0.06 |" in text
    assert out.read_text() == text
    short = _write(tmp_path / "short.jsonl", [_rec("x", "s", "o0", 0, True)])
    assert main([str(a), str(short)]) == 2
    assert "5 episodes without a partner" in capsys.readouterr().err
    assert main([str(a), str(short), "--allow-unpaired"]) == 0
    assert main([str(tmp_path / "missing"), str(a)]) == 2
    assert "no results file" in capsys.readouterr().err


def test_method_names_with_a_colon(tmp_path, capsys):
    """``primitive:nocoll`` is one method: the path is the part before the first ':' that exists."""
    run = tmp_path / "run"
    run.mkdir()
    _write(run / "episodes.jsonl", [_rec("primitive:nocoll", "s", "o", 0, True), _rec("primitive", "s", "o", 0, False)])
    assert main([f"{run}:primitive:nocoll", f"{run}:primitive"]) == 0
    assert "| s | 1 | 100.0 %" in capsys.readouterr().out
    assert main([f"{run}:nocoll", f"{run}:primitive"]) == 2
    assert "no episodes of method 'nocoll'" in capsys.readouterr().err
