"""Training signals against evaluated success over runs (graspgf_drake.evaluation.training_signal)."""

import json
import re

import numpy as np
import pytest
from scipy.stats import spearmanr

from graspgf_drake.atomic_file import sha256
from graspgf_drake.evaluation.stats import spearman
from graspgf_drake.evaluation.training_signal import main, training_signals


def _run(tmp_path, name, method, successes, train, heldout):
    """A checkpoint folder (policy.pt, logs) and its evaluation (episodes of ``successes``)."""
    folder = tmp_path / name
    (folder / "logs").mkdir(parents=True)
    (folder / "policy.pt").write_bytes(name.encode())
    rows = ["iteration,timesteps,episodes,success"]
    rows += [f"{i + 1},{1000 * (i + 1)},20,{s}" for i, s in enumerate(train)]
    (folder / "logs" / "progress.csv").write_text("\n".join(rows) + "\n")
    ev = ["iteration,timesteps,split,episodes,successes"]
    ev += [f"{10 * i},{10000 * i},heldout,20,{k}" for i, k in enumerate(heldout)]
    (folder / "logs" / "eval.csv").write_text("\n".join(ev) + "\n")
    results = tmp_path / f"{name}.jsonl"
    sha = sha256(folder / "policy.pt")
    results.write_text("".join(json.dumps({"method": method, "policy": method, "split": "s", "seed": 0, "object": f"o{i}",
                                           "round": 0, "grasp": 0, "success": ok, "checkpoint_sha256": sha}) + "\n"
                               for i, ok in enumerate(successes)))
    return f"{results}={folder}"


def test_signals_by_hand(tmp_path):
    # 40 iterations of 1 000 steps, 20 episodes each: the first 20 at 10 %, the last 20 at 25 % and 35 % alternating
    spec = _run(tmp_path, "a", "x", [True], [0.1] * 20 + [0.25, 0.35] * 10, [2, 4, 6, 9])
    s = training_signals(tmp_path / "a", 20_000)
    assert s["train_last"] == pytest.approx(0.30) and s["train_change"] == pytest.approx(0.20)
    assert s["heldout_last"] == pytest.approx(9 / 20) and s["heldout_last3"] == pytest.approx((4 + 6 + 9) / 60)
    assert "=" in spec


def test_spearman_matches_scipy_and_permutation_p():
    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 5, 12).astype(float), rng.normal(size=12)   # ties in x
    rho, p = spearman(x, y, permutations=4000)
    assert rho == pytest.approx(spearmanr(x, y).statistic)
    assert 0 < p <= 1
    rho, p = spearman([1, 2, 3, 4, 5], [2, 4, 6, 8, 11], permutations=20_000)
    assert rho == pytest.approx(1.0)
    assert p == pytest.approx(2 / 120, abs=0.006)            # only the two monotone orders of 5! reach |rho| = 1
    # one value per group: nothing can be permuted, every permutation reaches |rho|
    assert spearman([1, 2, 3, 4], [1, 2, 4, 3], groups=[0, 1, 2, 3], permutations=100)[1] == 1.0
    assert np.isnan(spearman([1, 1, 1], [1, 2, 3])[0])
    with pytest.raises(ValueError, match="equal-length"):
        spearman([1, 2, 3], [1, 2])


def test_main_table_correlations_and_figure(tmp_path, capsys):
    ok = lambda k: [True] * k + [False] * (10 - k)  # noqa: E731
    specs = [_run(tmp_path, "a0", "x", ok(2), [0.1] * 40, [1, 1, 1]),
             _run(tmp_path, "a1", "x", ok(4), [0.2] * 40, [2, 2, 2]),
             _run(tmp_path, "b0", "y", ok(6), [0.3] * 40, [3, 3, 3]),
             _run(tmp_path, "b1", "y", ok(8), [0.4] * 40, [4, 4, 4])]
    out = tmp_path / "ts"
    assert main([*specs, "--permutations", "2000", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| y | `" in text and "| 80.0 % (8 / 10) | 40.0 | +0.0 | 20.0 | 20.0 |" in text
    # every signal but train_change ranks the runs as their success does: rho 1 over all four runs (p ~ 2/24) and
    # within the two methods (centred: -, + in each; within-method permutations reach |rho| = 1 in 2 of 4 orders)
    line = next(ln for ln in text.splitlines() if ln.startswith("| train_last |"))
    (rho, p, n), (rho_w, p_w, n_w) = [(float(a), float(b), int(c)) for a, b, c in
                                      re.findall(r"([+-][0-9.]+) \(([0-9.]+)\), ([0-9]+)", line)]
    assert (rho, n, rho_w, n_w) == (1.0, 4, 1.0, 4)
    assert p == pytest.approx(2 / 24, abs=0.02) and p_w == pytest.approx(0.5, abs=0.04)
    assert "| train_change | - (a constant signal), 4 | - (a constant signal), 4 |" in text
    assert (out / "training_signal.png").stat().st_size > 10_000
    assert "Command: `python -m graspgf_drake.evaluation.training_signal" in (out / "training_signal.md").read_text()


def test_errors_name_the_problem(tmp_path, capsys):
    good = [_run(tmp_path, f"r{i}", "x", [True, False], [0.1] * 40, [1, 2, 3]) for i in range(3)]
    wrong = good[0].split("=")[0] + "=" + str(tmp_path / "r1")            # r0's episodes with r1's logs
    short = _run(tmp_path, "short", "x", [True, False], [0.1] * 30, [1, 2, 3])
    few = _run(tmp_path, "few", "x", [True, False], [0.1] * 40, [1, 2])
    (tmp_path / "bad" / "logs").mkdir(parents=True)
    (tmp_path / "bad" / "policy.pt").write_bytes(b"bad")
    (tmp_path / "bad" / "logs" / "progress.csv").write_text("timesteps,episodes\n1000,20\n")
    bad = f"{tmp_path / 'r2.jsonl'}={tmp_path / 'bad'}"
    cases = [([*good[:2], wrong], "but " + str(tmp_path / "r1" / "policy.pt")),
             ([*good[:2], short], "fewer than two windows"),
             ([*good[:2], few], "2 held-out checks, need 3"),
             ([*good[:2], bad], "made with checkpoint"),
             (good[:2], "2 run(s): a rank correlation needs 3"),
             ([*good[:2], str(tmp_path / "r2.jsonl")], "expected EVALUATION=CHECKPOINT_DIR"),
             ([*good[:2], f"{tmp_path / 'r2.jsonl'}={tmp_path / 'none'}"], "must hold the evaluated policy.pt")]
    for argv, message in cases:
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err, argv
    (tmp_path / "bad" / "policy.pt").write_bytes(b"r2")        # now r2's policy, but a progress.csv without success
    assert main([*good[:2], bad]) == 2
    assert "no column(s) success" in capsys.readouterr().err
    ev = tmp_path / "r2" / "logs" / "eval.csv"
    ev.write_text(ev.read_text().replace("heldout", "train"))
    assert main(good) == 2
    assert "no rows of split 'heldout'" in capsys.readouterr().err
