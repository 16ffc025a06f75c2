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


def test_checkpoint_picks_one_generation_and_mixed_generations_are_refused(tmp_path, capsys):
    """A replaced file holding two checkpoints' episodes of one method: without --a-checkpoint it is
    refused (naming both), with a sha prefix or the checkpoint file it keeps that generation only."""
    ck = tmp_path / "old.pt"
    ck.write_bytes(b"old weights")
    import hashlib
    old_sha, new_sha = hashlib.sha256(b"old weights").hexdigest(), "ab" * 32
    replaced = _write(tmp_path / "episodes.replaced.jsonl",
                      [{**_rec("x", "s", f"o{i}", 0, True), "checkpoint_sha256": old_sha} for i in range(4)]
                      + [{**_rec("x", "s", f"o{i}", 0, False), "checkpoint_sha256": new_sha} for i in range(4)])
    assert len(read_records(replaced)) == 8  # one per episode and checkpoint, not first-wins
    other = _write(tmp_path / "b.jsonl", [_rec("x", "s", f"o{i}", 0, i == 0) for i in range(4)])
    assert main([f"{replaced}:x", f"{other}:x"]) == 2
    err = capsys.readouterr().err
    assert "more than one checkpoint" in err and old_sha[:12] in err and "--a-checkpoint" in err
    assert main([f"{replaced}:x", f"{other}:x", "--a-checkpoint", str(ck)]) == 0
    out = capsys.readouterr().out
    assert "| s | 4 | 100.0 %" in out and "| 3 / 0 |" in out and f"checkpoint {old_sha[:12]} (4)" in out
    assert main([f"{replaced}:x", f"{other}:x", "--a-checkpoint", "ABABAB"]) == 0  # a prefix, any case
    assert "| s | 4 | 0.0 %" in capsys.readouterr().out
    assert main([f"{replaced}:x", f"{other}:x", "--a-checkpoint", "cdcdcd"]) == 2
    assert "no episodes of 'x' made with checkpoint cdcdcd" in capsys.readouterr().err
    assert main([f"{replaced}:x", f"{other}:x", "--a-checkpoint", "abc"]) == 2
    assert "neither a file nor a sha256 prefix" in capsys.readouterr().err


def test_a_run_folders_episodes_take_their_checkpoint_from_run_json(tmp_path):
    """Records written before they named their checkpoint: in a run folder's episodes.jsonl every one
    was made with run.json's checkpoint of its policy; its episodes.replaced.jsonl gets no such guess."""
    run = tmp_path / "run"
    run.mkdir()
    _write(run / "episodes.jsonl", [{**_rec("x", "s", "o", 0, True), "policy": "x"},
                                    {**_rec("y", "s", "o", 0, True), "policy": "y", "checkpoint_sha256": "own"}])
    _write(run / "episodes.replaced.jsonl", [{**_rec("x", "s", "o", 0, False), "policy": "x"}])
    (run / "run.json").write_text(json.dumps({"checkpoints": {"x": ["x.pt", "cd" * 32], "y": ["y.pt", "ef" * 32]}}))
    by_method = {r["method"]: r for r in read_records(run)}
    assert by_method["x"]["checkpoint_sha256"] == "cd" * 32 and by_method["y"]["checkpoint_sha256"] == "own"
    assert "checkpoint_sha256" not in read_records(run / "episodes.replaced.jsonl")[0]
    (run / "run.json").write_text("[1, 2]")
    with pytest.raises(CompareError, match="not an evaluation's run.json"):
        read_records(run)
