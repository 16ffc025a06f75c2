"""The evaluation command: metrics on hand-built cases, the episode plan, observation noise, the
results file, the report writer on a tiny run, clear errors, and resuming a killed evaluation."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graspgf_drake.evaluation import paper
from graspgf_drake.evaluation.noise import WristNoise
from graspgf_drake.evaluation.plan import EpisodeKey, Method, plan
from graspgf_drake.evaluation.stats import cells, failure_modes, intent_shares, wilson_interval
from graspgf_drake.evaluation.store import ResultStore, load_records
from graspgf_drake.task import metrics
from graspgf_drake.task.config import LiftTest
from graspgf_drake.task.observation import HISTORY, Observation

REPO = Path(__file__).resolve().parents[1]


def _pose(xyz, axis=(0, 0, 1), angle=0.0):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.r_[xyz, np.cos(angle / 2), np.sin(angle / 2) * axis]


# --- metrics on hand-built cases -------------------------------------------------------------------
def test_translation_and_rotation_of_known_motions():
    start = _pose([0.1, 0.2, 0.05])
    assert metrics.object_translation_cm(start, _pose([0.13, 0.24, 0.05])) == pytest.approx(5.0)
    assert metrics.object_rotation(start, _pose([0.1, 0.2, 0.05], (0, 0, 1), np.pi / 2)) == pytest.approx(1.0)
    assert metrics.object_rotation(start, _pose([0, 0, 0], (0, 0, 1), np.pi / 3)) == pytest.approx(0.5)
    # a turn about the object's own x axis leaves its x axis where it was: 0 (the paper's measure)
    assert metrics.object_rotation(start, _pose([0, 0, 0], (1, 0, 0), 1.0)) == pytest.approx(0.0, abs=1e-12)
    assert metrics.object_rotation(start, _pose([0, 0, 0], (0, 1, 0), np.pi)) == pytest.approx(2.0)


def test_posture_distance_and_lift_rule():
    goal = np.zeros(18)
    final = np.zeros(18)
    final[[0, 5]] = [0.3, 0.4]
    assert metrics.posture_distance(final, goal) == pytest.approx(0.5)
    assert np.isnan(metrics.posture_distance(final, None))
    lift = LiftTest()
    assert metrics.lift_success(0.15, 0.01, lift)
    assert not metrics.lift_success(0.05, 0.01, lift)      # did not rise enough
    assert not metrics.lift_success(0.15, 0.08, lift)      # slipped in the hand


# --- plan, statistics, noise, results file ----------------------------------------------------------
def test_method_labels_round_trip():
    for text in ("primitive", "primitive:nocoll", "residual@noise2", "ppo_goal:nocoll@noise5"):
        assert Method.parse(text).label == text
    assert not Method.parse("primitive:nocoll").collision
    with pytest.raises(ValueError, match="expected NAME"):
        Method.parse("prim itive")


def test_plan_is_every_object_every_round_every_method():
    keys = plan([Method("a"), Method("b")], {"s1": ["x", "y"], "s2": ["z"]}, seeds=[0, 3], rounds=5)
    assert len(keys) == 2 * 3 * 2 * 5 == len({k.id for k in keys})


def test_round_sampler_uses_grasp_r_mod_n_and_depends_on_the_key_only(object_cache):
    from graspgf_drake.evaluation.plan import RoundSampler
    from graspgf_drake.grasps.dataset import GraspDataset
    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.poses import object_rest_pose

    obj = ObjectLibrary(cache_dir=object_cache).get("cylinder_002")
    n = 3
    ds = GraspDataset(np.zeros((n, 18)) + np.arange(n)[:, None] * 0.1, np.tile([0.0, -0.12, 0.05], (n, 1)),
                      np.tile([1.0, 0, 0, 0], (n, 1)), np.zeros(n, int), np.array([obj.name]),
                      object_rest_pose(obj)[None], obj.cloud[None])
    s = RoundSampler(ds, {obj.name: obj}, pattern_split="test", mix=False)
    grasps = [s.episode(0, "train", obj.name, r)[0] for r in range(7)]
    assert grasps == [r % n for r in range(7)]
    _, a = s.episode(4, "train", obj.name, 2)
    RoundSampler(ds, {obj.name: obj}, pattern_split="test", mix=False).episode(1, "train", obj.name, 0)
    _, b = RoundSampler(ds, {obj.name: obj}, pattern_split="test", mix=False).episode(4, "train", obj.name, 2)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    np.testing.assert_array_equal(a.object_pose, b.object_pose)
    _, c = s.episode(5, "train", obj.name, 2)
    assert not np.allclose(a.object_pose, c.object_pose)


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert all(np.isnan(wilson_interval(0, 0)))


def _obs(step=10):
    hist = np.array([_pose([0.01 * k, 0, 0.2]) for k in range(HISTORY)])
    return Observation(np.zeros(18), np.zeros(4), np.zeros(18), hist[-1].copy(), hist, np.zeros((1024, 3)), step)


def test_wrist_noise_is_bounded_repeatable_and_per_tick():
    noise = WristNoise(2.0, 2.0)
    noise.reseed([1, 2, 3])
    a = noise(_obs())
    noise.reseed([1, 2, 3])
    b = noise(_obs())
    np.testing.assert_array_equal(a.wrist_pose, b.wrist_pose)
    clean = _obs()
    dp = np.abs(a.wrist_pose[:3] - clean.wrist_pose[:3])
    assert np.all(dp <= 0.02 + 1e-12) and np.any(dp > 0)
    assert np.linalg.norm(a.wrist_pose[3:]) == pytest.approx(1.0)
    angle = 2 * np.arccos(min(1.0, abs(float(a.wrist_pose[3:] @ clean.wrist_pose[3:]))))
    assert 0 < angle <= np.sqrt(3) * np.deg2rad(2.0) + 1e-9
    # the current pose and the newest history entry are the same tick: the same noise
    np.testing.assert_allclose(a.wrist_history[-1], a.wrist_pose)
    # a history entry keeps the noise of the tick it was observed at
    later = noise(_obs(step=11))
    np.testing.assert_allclose(later.wrist_history[-2] - clean.wrist_history[-2] + clean.wrist_history[-1],
                               a.wrist_pose, atol=1e-12)
    np.testing.assert_array_equal(a.joints, clean.joints)  # only the wrist is perturbed
    zero = WristNoise(0, 0)
    np.testing.assert_array_equal(zero(clean).wrist_pose, clean.wrist_pose)


def _rec(method="scripted", split="train", seed=0, obj="a", rnd=0, success=True, **kw):
    return {"method": method, "split": split, "seed": seed, "object": obj, "round": rnd, "success": success,
            "posture": kw.get("posture", 0.5), "translation_cm": kw.get("t", 2.0), "rotation": kw.get("rot", 0.1),
            **{k: v for k, v in kw.items() if k not in ("posture", "t", "rot")}}


def test_results_file_cuts_a_torn_line_and_never_repeats(tmp_path):
    path = tmp_path / "episodes.jsonl"
    with ResultStore(path) as s:
        s.append(_rec(rnd=0))
        s.append(_rec(rnd=0, success=False))  # the same key again: ignored
        s.append(_rec(rnd=1, posture=float("nan")))
    with open(path, "ab") as f:
        f.write(b'{"method": "scripted", "split": "tr')  # a kill in the middle of a write
    assert len(load_records(path)) == 2
    with ResultStore(path) as s:
        assert s.torn_bytes > 0 and len(s) == 2
        assert EpisodeKey("scripted", "train", 0, "a", 0) in s
        s.append(_rec(rnd=2))
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and all(json.loads(x) for x in lines)
    assert json.loads(lines[1])["posture"] is None  # NaN written as null


def test_cells_and_intent_on_known_records():
    recs = []
    # seed 0: object a 5/5, object b 1/5; seed 1: a 3/5, b 0/5
    for seed, wins in ((0, {"a": 5, "b": 1}), (1, {"a": 3, "b": 0})):
        for o, k in wins.items():
            recs += [_rec(seed=seed, obj=o, rnd=r, success=r < k, posture=0.2 * (seed + 1)) for r in range(5)]
    c = cells(recs)[("scripted", "train")]
    assert c.episodes == 20 and c.successes == 9 and c.seeds == 2
    assert c.success == pytest.approx((0.45, 0.15))   # seeds: 6/10 and 3/10
    assert c.posture == pytest.approx((0.3, 0.1))
    assert c.wilson == pytest.approx(wilson_interval(9, 20))
    one = cells([r for r in recs if r["seed"] == 0])[("scripted", "train")]  # one seed: no spread to give
    assert one.success[0] == pytest.approx(0.6) and np.isnan(one.success[1])
    from graspgf_drake.evaluation.report import _pm
    assert _pm(one.success, 100, 1) == "60.0" and _pm(c.success, 100, 1) == "45.0 ± 15.0"
    i = intent_shares(recs)[("scripted", "train")]
    assert i["rounds"] == 5
    assert i["all"] == pytest.approx([0.25, 0.25, 0, 0.25, 0, 0.25])
    assert i["grasped"] == pytest.approx([0.25, 0, 0.5, 0, 0.25])  # seed 0: 1/5, 5/5; seed 1: 3/5 only


def test_failure_modes_on_known_records():
    recs = [_rec(success=True, t=5.0, lift_height=1.0),                 # a success is no failure
            _rec(success=False, t=3.0, lift_height=0.5),                # pushed 3 cm first: knocked
            _rec(success=False, t=0.5, lift_height=0.02),               # never held
            _rec(success=False, t=0.5, lift_height=0.09),               # just under 10 cm: never held
            _rec(success=False, t=1.9, lift_height=0.6),                # rose, then left the hand
            _rec(success=False, t=0.0, lift_height=0.0, error="boom"),  # errored: neither
            _rec(success=False, t=0.5),                                 # no lift height recorded: neither
            _rec("primitive", success=False, t=2.5, lift_height=0.0)]
    f = failure_modes(recs)
    assert f[("scripted", "train")] == {"failures": 4, "episodes": 5, "knocked": 1, "never_rose": 2, "dropped": 1}
    assert f[("primitive", "train")] == {"failures": 1, "episodes": 1, "knocked": 1, "never_rose": 0, "dropped": 0}
    assert failure_modes(recs, success_height=0.05)[("scripted", "train")]["never_rose"] == 1


# --- the report writer on a tiny run ---------------------------------------------------------------
def test_report_writer_tables_csv_and_figures(tmp_path):
    from graspgf_drake.evaluation.report import write_report

    rng = np.random.default_rng(0)
    recs = []
    for m in ("residual", "primitive", "primitive:nocoll", "residual@noise2", "residual@noise5"):
        for split in ("seen_unseen", "unseen_category"):
            for seed in (0, 1):
                for o in ("cone_000", "cone_001", "ycb_065_a_cups"):
                    recs += [_rec(m, split, seed, o, r, bool(rng.random() < 0.5)) for r in range(5)]
    log = tmp_path / "progress.csv"
    log.write_text("time/total_timesteps,rollout/success_rate,rollout/ep_rew_mean\n0,0.1,0.2\n1000,0.3,0.5\n2000,,0.6\n")
    md = write_report(recs, tmp_path / "out", tmp_path / "docs" / "results.md", header=["header line"],
                      training_logs={"residual": log})
    text = md.read_text()
    for section in ("## Success and Posture", "## Stability", "## Intent", "## Failures", "## Action modules",
                    "## Success per object category",
                    "## Observation noise", "## Training curves", "header line"):
        assert section in text
    # the paper's numbers beside ours, from the paper's tables
    assert "2.127 ± 0.165" in text and "0.449 ± 0.020" in text        # table:stab, Ours
    assert "13.67 / 27.70 / 31.41 / 20.82 / 6.40" in text              # table: intent, Ours
    assert "55.60 %" in text and "19.49 %" in text                     # table:ablation_action
    assert "56.69 / 55.24 / 44.35" in text                             # table: tolerance
    assert f"`{paper.STABILITY_TABLE}`" in text
    for f in ("success.png", "posture.png", "intent.png", "noise.png", "training_curves.png",
              "summary.csv", "episodes.csv", "intent.csv"):
        assert (tmp_path / "out" / f).stat().st_size > 0, f
    assert "](../out/success.png)" in text  # links relative to the Markdown file
    # per category: the two cones pooled (2 objects x 2 seeds x 5 rounds), the cup alone; noise variants left out
    cat = text[text.index("## Success per object category"):text.index("## Action modules")]
    assert "| category | objects | residual | primitive | primitive:nocoll |" in cat and "noise" not in cat
    unseen = cat[cat.index("**Unseen category instances**"):]
    wins = [sum(r["success"] for r in recs if r["method"] == m and r["split"] == "unseen_category"
                and r["object"].startswith("cone")) for m in ("residual", "primitive", "primitive:nocoll")]
    assert "| cone | 2 | " + " | ".join(f"{w} / 20" for w in wins) + " |" in unseen and "| ycb_cup | 1 | " in unseen
    rows = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    assert rows[0].startswith("method,split,seeds,episodes") and len(rows) == 1 + 5 * 2


# --- clear one-line errors --------------------------------------------------------------------------
def _cli(args, capsys):
    from graspgf_drake.evaluate import main

    rc = main(args)
    err = capsys.readouterr().err.strip()
    return rc, err


def test_missing_checkpoint_is_one_line(tmp_path, capsys):
    rc, err = _cli(["--policies", "primitive", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path)],
                   capsys)
    assert rc == 1 and len(err.splitlines()) == 1
    assert "policy primitive: checkpoint" in err and "does not exist" in err


def test_near_distance_is_checked_and_kept_with_the_folder(tmp_path, capsys):
    """--near-distance must be a positive number of metres, and a folder made with another distance (or none)
    is not resumed with this one; --thumb-close-steps must lie in 1..--close-steps."""
    import json
    for bad in ("0", "-0.1", "nan"):
        rc, err = _cli(["--policies", "primitive_near", "--near-distance", bad, "--out", str(tmp_path)], capsys)
        assert rc == 1 and len(err.splitlines()) == 1 and "--near-distance" in err and "positive" in err
    (tmp_path / "run.json").write_text(json.dumps({"settings": {"rounds": 5, "close_steps": 25, "scenario": None,
                                                                "near_distance": 0.1}}))
    rc, err = _cli(["--policies", "primitive_near", "--near-distance", "0.2", "--splits", "seen_unseen",
                    "--objects", "1", "--out", str(tmp_path)], capsys)
    assert rc == 1 and "near_distance = 0.1" in err and "0.2" in err
    for bad in ("0", "26"):
        rc, err = _cli(["--policies", "primitive_timed", "--thumb-close-steps", bad, "--out", str(tmp_path)], capsys)
        assert rc == 1 and "--thumb-close-steps" in err and "between 1 and --close-steps (25)" in err


def test_missing_split_and_unknown_policy_are_one_line(tmp_path, capsys):
    rc, err = _cli(["--policies", "scripted", "--splits", "nosuch", "--out", str(tmp_path)], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and "split nosuch: no grasp file" in err
    rc, err = _cli(["--policies", "nosuch_policy", "--out", str(tmp_path)], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and "unknown policy 'nosuch_policy'" in err and "scripted" in err
    rc, err = _cli(["--report-only", "--out", str(tmp_path / "empty")], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and "no evaluation" in err


# --- resume of a killed evaluation ------------------------------------------------------------------
def test_killed_evaluation_resumes_without_losing_or_repeating(quick_grasps, object_cache, tmp_path):
    out = tmp_path / "eval"
    cmd = [sys.executable, "-m", "graspgf_drake.evaluate", "--policies", "scripted", "scripted:nocoll",
           "--splits", "quick", "--grasps", f"quick={quick_grasps}", "--objects", "1", "--seeds", "0", "1", "--rounds", "2",
           "--workers", "2", "--cache-dir", str(object_cache), "--out", str(out), "--no-progress"]
    results = out / "episodes.jsonl"
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and p.poll() is None:
            if results.exists() and len(results.read_bytes().splitlines()) >= 2:
                break
            time.sleep(0.2)
        assert p.poll() is None, "the evaluation finished before it could be killed:\n" + p.stdout.read().decode()
        os.killpg(p.pid, signal.SIGKILL)  # the evaluation and its workers, mid-run
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    before = [json.loads(x) for x in results.read_bytes().splitlines() if x.strip().endswith(b"}")]
    assert 2 <= len(before) < 8
    done = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f": {len(before)} done, {8 - len(before)} to run" in done.stderr
    lines = results.read_text().splitlines()
    keys = [EpisodeKey.from_record(json.loads(x)).id for x in lines]
    assert len(keys) == 8 == len(set(keys))  # every episode once
    assert [json.loads(x) for x in lines[: len(before)]] == before  # nothing done before was redone
    assert (out / "results.md").is_file() and (out / "success.png").is_file()
    from graspgf_drake.evaluate import main

    (out / "results.md").unlink()
    assert main(["--report-only", "--out", str(out)]) == 0  # the report again, from the results file alone
    text = (out / "results.md").read_text()
    assert "Generated by `python -m graspgf_drake.evaluate --policies scripted scripted:nocoll" in text
    meta = json.loads((out / "run.json").read_text())  # as if a second command had added a method
    meta["invocations"].append(dict(meta["invocations"][-1], command="python -m graspgf_drake.evaluate --policies other"))
    (out / "run.json").write_text(json.dumps(meta))
    assert main(["--report-only", "--out", str(out)]) == 0
    text = (out / "results.md").read_text()
    assert "Generated by these runs into one folder, in order:" in text and "--policies other" in text
    assert "--policies scripted scripted:nocoll" in text
    assert "episodes in the results file: 8" in text


def test_objects_from_evaluates_only_the_later_objects(quick_grasps, object_cache, tmp_path, capsys):
    """--objects-from K: objects K.. of the file (the ones an evaluation of the first K never saw), named in the
    report; a folder made from another start is refused, and a start past the last object is one line."""
    from graspgf_drake.grasps import dataset as dsio
    ds = dsio.load(quick_grasps)
    names = [str(n) for n in ds.object_names if len(ds.grasps_of(str(n)))]
    assert len(names) >= 2, "the quick set needs two objects with grasps for this test"
    out = tmp_path / "eval"
    common = ["--policies", "scripted", "--splits", "quick", "--grasps", f"quick={quick_grasps}", "--seeds", "0",
              "--rounds", "1", "--workers", "1", "--cache-dir", str(object_cache), "--no-progress"]
    rc, err = _cli(common + ["--objects-from", "1", "--objects", "1", "--out", str(out)], capsys)
    assert rc == 0, err
    records = load_records(out / "episodes.jsonl")
    assert [r["object"] for r in records] == [names[1]]
    assert "objects per split 1 from object 1 (0-based) of each file" in (out / "results.md").read_text()
    rc, err = _cli(common + ["--objects", "1", "--out", str(out)], capsys)  # the same folder from object 0
    assert rc == 1 and len(err.splitlines()) == 1 and "made from object 1 of each split, not --objects-from 0" in err
    assert len(load_records(out / "episodes.jsonl")) == 1  # nothing added
    rc, err = _cli(common + ["--objects-from", str(len(names)), "--out", str(tmp_path / "past")], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and f"--objects-from {len(names)} skips all of its" in err
    rc, err = _cli(common + ["--objects-from", "-1", "--out", str(tmp_path / "neg")], capsys)
    assert rc == 1 and "--objects-from -1: must be >= 0" in err


def test_move_policy_records_keeps_everything_else(tmp_path):
    from graspgf_drake.evaluation.store import move_policy_records
    path, aside = tmp_path / "episodes.jsonl", tmp_path / "aside.jsonl"
    lines = [json.dumps({"policy": p, "n": i}) + "\n" for i, p in enumerate(["a", "b", "a", "c"])]
    path.write_text("".join(lines) + '{"policy": "a", "torn')
    assert move_policy_records(path, "a", aside) == 2
    assert path.read_text() == lines[1] + lines[3] + '{"policy": "a", "torn'  # the torn tail is the store's
    assert aside.read_text() == lines[0] + lines[2]
    assert move_policy_records(path, "nobody", aside) == 0 and aside.read_text() == lines[0] + lines[2]
    # with the checkpoint they were made with: a moved record that names none gets it, one that does keeps its own
    path.write_text(json.dumps({"policy": "b", "n": 5, "checkpoint_sha256": "own"}) + "\n" + lines[1])
    assert move_policy_records(path, "b", aside, checkpoint_sha256="was") == 2
    moved = [json.loads(line) for line in aside.read_text().splitlines()[2:]]
    assert [(r["n"], r["checkpoint_sha256"]) for r in moved] == [(5, "own"), (1, "was")]


def test_replace_runs_a_retrained_checkpoint_again(quick_grasps, object_cache, tmp_path, capsys):
    from graspgf_drake.evaluate import sha256
    out = tmp_path / "eval"
    old, new = REPO / "checkpoints" / "graspgf_primitive_508.pt", REPO / "checkpoints" / "graspgf_primitive_1592.pt"
    common = ["--policies", "primitive", "--splits", "quick", "--grasps", f"quick={quick_grasps}", "--objects", "1",
              "--seeds", "0", "--rounds", "1", "--workers", "1", "--cache-dir", str(object_cache), "--out", str(out),
              "--no-progress"]
    assert _cli(common + ["--checkpoint", str(old)], capsys)[0] == 0
    first = (out / "episodes.jsonl").read_text()
    rc, err = _cli(common + ["--checkpoint", str(new)], capsys)
    assert rc == 1 and "another checkpoint" in err  # without --replace: refused, nothing mixed
    rc, err = _cli(common + ["--checkpoint", str(new), "--replace", "scripted"], capsys)
    assert rc == 1 and "--replace scripted: not a policy with a checkpoint" in err
    other = [a if not a.startswith("quick=") else f"quick={REPO / 'datasets' / 'grasps' / 'seen_unseen.npz'}"
             for a in common]
    rc, err = _cli(other + ["--checkpoint", str(new), "--replace", "primitive"], capsys)
    assert rc == 1 and "another grasp file" in err  # a failed check moves nothing
    assert (out / "episodes.jsonl").read_text() == first and not (out / "episodes.replaced.jsonl").exists()
    rc, err = _cli(common + ["--checkpoint", str(new), "--replace", "primitive"], capsys)
    assert rc == 0 and "--replace primitive: its 1 episode(s)" in err and "0 done, 1 to run" in err
    # the moved episode is the same one, naming the checkpoint it was made with; the new one names the new
    assert [json.loads(x) for x in (out / "episodes.replaced.jsonl").read_text().splitlines()] == \
        [json.loads(x) for x in first.splitlines()]
    assert json.loads(first)["checkpoint_sha256"] == sha256(old)
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1
    assert json.loads((out / "episodes.jsonl").read_text())["checkpoint_sha256"] == sha256(new)
    assert json.loads((out / "run.json").read_text())["checkpoints"]["primitive"][1] == sha256(new)
    rc, err = _cli(common + ["--checkpoint", str(new), "--replace", "primitive"], capsys)  # again: nothing to do
    assert rc == 0 and "1 done, 0 to run" in err and "--replace primitive: its" not in err


def test_a_checkpoint_that_does_not_load_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    rc, err = _cli(["--policies", "primitive_timed", "--checkpoint", f"primitive_timed={bad}", "--splits", "x",
                    "--out", str(tmp_path / "o")], capsys)
    assert rc == 1 and len(err.splitlines()) == 1 and "policy primitive_timed: cannot be made from" in err


def test_ray_backend_gives_the_same_episodes(quick_grasps, object_cache, tmp_path):
    """The same evaluation on Ray actors (local, 2 CPUs) and in one process: the same records."""
    pytest.importorskip("ray")
    common = ["--policies", "scripted", "--splits", "quick", "--grasps", f"quick={quick_grasps}", "--objects", "2",
              "--seeds", "0", "--rounds", "1", "--cache-dir", str(object_cache), "--no-progress"]
    runs = {}
    for backend, workers in (("process", "1"), ("ray", "2")):
        out = tmp_path / backend
        r = subprocess.run([sys.executable, "-m", "graspgf_drake.evaluate", *common, "--backend", backend,
                            "--workers", workers, "--out", str(out)], cwd=REPO, capture_output=True, text=True,
                           timeout=900)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[backend] = {EpisodeKey.from_record(json.loads(x)).id: json.loads(x)
                         for x in (out / "episodes.jsonl").read_text().splitlines()}
    assert runs["ray"].keys() == runs["process"].keys() and len(runs["ray"]) == 2
    for k, rec in runs["process"].items():
        other = runs["ray"][k]
        assert str(other["worker"]).startswith("ray:")
        assert other["success"] == rec["success"]
        assert other["lift_height"] == pytest.approx(rec["lift_height"], abs=1e-9)


def test_ray_address_without_the_ray_backend_is_one_line(tmp_path, capsys):
    from graspgf_drake.evaluate import main
    assert main(["--policies", "scripted", "--ray-address", "auto", "--out", str(tmp_path)]) != 0
    assert "only with --backend ray" in capsys.readouterr().err


def test_the_paper_columns_name_registered_policies():
    """A row matched to the paper by a name no policy has would silently lose its paper column."""
    from graspgf_drake.evaluation import paper
    from systems.policies import POLICIES
    assert set(paper.PAPER_NAME) <= set(POLICIES) | {"ibs"}  # IBS is not built
    assert {m.split(":")[0] for _, m, _ in paper.ACTION_MODULES} <= set(POLICIES)


def test_training_curves_plot_success_rates_not_counts(tmp_path):
    """The trainer's eval.csv has both a count (successes) and a rate (success): only the rate is a curve."""
    from graspgf_drake.evaluation.report import _curve_columns, read_training_log
    log = tmp_path / "eval.csv"
    log.write_text("iteration,timesteps,split,episodes,successes,success\n0,0,heldout,20,8,0.4\n40,4000,heldout,20,3,0.15\n")
    x, cols = read_training_log(log)
    assert x == "timesteps" and _curve_columns(cols) == ["success"]
    # progress.csv: the per-iteration rate and its rolling mean: only the rolling one is drawn
    log = tmp_path / "progress.csv"
    log.write_text("iteration,timesteps,episodes,success,success_recent\n1,1000,20,0.1,0.1\n2,2000,20,0.5,0.3\n")
    x, cols = read_training_log(log)
    assert x == "timesteps" and _curve_columns(cols) == ["success_recent"]
    # the axis says what the column holds; an unknown column keeps its name
    from graspgf_drake.evaluation.report import _curve_axis_label
    assert _curve_axis_label(["success_recent"]) == "training-rollout success, last 50 episodes"
    assert _curve_axis_label(["success_recent", "my_metric"]) == "my_metric / training-rollout success, last 50 episodes"
