"""Issue 15 item 9 (and 6, 11): a bad CLI argument or file gives one line naming it, exit code 2
(usage) or 1 (data), no traceback unless --debug, and nothing written."""

from __future__ import annotations

import os

import numpy as np
import pytest

from graspgf_drake.grasps import dataset as gds
from graspgf_drake.score.synthetic import make_dataset


def _run(main, argv, capsys):
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    return code, [line for line in err.splitlines() if line.strip() and "WARNING" not in line and "INFO" not in line]


def _one_line(lines, *words):
    assert len(lines) == 1, lines
    assert "Traceback" not in lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])


def _files(root):
    return sorted(os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) for f in fs)


# --- score.train ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def train_data(tmp_path_factory):
    d = tmp_path_factory.mktemp("train")
    return gds.save(make_dataset(2, 4, seed=2), d / "train.npz")


@pytest.mark.parametrize("extra, word", [
    (["--ema", "2"], "--ema"), (["--ema", "-0.1"], "--ema"), (["--ema", "1"], "--ema"),
    (["--batch-size", "0"], "--batch-size"), (["--batch-size", "-1"], "--batch-size"), (["--lr", "-1"], "--lr"),
    (["--epochs", "0"], "--epochs"),
])
def test_train_refuses_nonsense(train_data, tmp_path, capsys, extra, word):
    from graspgf_drake.score.train import main
    code, lines = _run(main, ["--data", str(train_data), "--out", str(tmp_path / "run"), "--device", "cpu", *extra],
                       capsys)
    assert code == 2
    _one_line(lines, word)
    assert not (tmp_path / "run").exists()


def test_train_bad_data_file_is_one_line_exit_1(tmp_path, capsys):
    from graspgf_drake.score.train import main
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    code, lines = _run(main, ["--data", str(bad), "--out", str(tmp_path / "run")], capsys)
    assert code == 1
    _one_line(lines, "bad.npz")
    assert not (tmp_path / "run").exists()


def test_train_resume_with_another_lr_is_refused(train_data, tmp_path, capsys):
    from graspgf_drake.score.train import main
    base = ["--data", str(train_data), "--out", str(tmp_path / "run"), "--device", "cpu", "--batch-size", "4"]
    main([*base, "--epochs", "1", "--lr", "1e-3"])
    capsys.readouterr()
    before = (tmp_path / "run" / "last.pt").read_bytes()
    code, lines = _run(main, [*base, "--epochs", "2", "--lr", "5e-4"], capsys)
    assert code == 2
    _one_line(lines, "--lr", "0.001")
    assert (tmp_path / "run" / "last.pt").read_bytes() == before
    # Without --lr the checkpoint's is used, and said.
    res = main([*base, "--epochs", "2"])
    assert "with its lr 0.001" in capsys.readouterr().err and res.epoch == 2


# --- objects ----------------------------------------------------------------------------------------
def test_objects_negative_build_count(tmp_path, capsys):
    from graspgf_drake.objects.__main__ import main
    code, lines = _run(main, ["--cache-dir", str(tmp_path), "--build", "-3"], capsys)
    assert code == 2
    _one_line(lines, "--build")
    assert _files(tmp_path) == []


# --- grasps.synthesize ------------------------------------------------------------------------------
@pytest.mark.parametrize("extra, word", [
    (["--objects", "-1"], "--objects"), (["--start", "-2"], "--start"), (["--candidates", "0"], "--candidates"),
    (["--names", "no_such_obj"], "no_such_obj"), (["--keep", "0"], "--keep"), (["--workers", "0"], "--workers"),
])
def test_synthesize_refuses_nonsense(tmp_path, capsys, extra, word):
    from graspgf_drake.grasps.synthesize import main
    code, lines = _run(main, ["--out", str(tmp_path / "out" / "g.npz"), *extra], capsys)
    assert code == 2
    _one_line(lines, word)
    assert not (tmp_path / "out").exists()


def test_synthesis_output_is_locked_and_stale_temporaries_are_removed(tmp_path, capsys):
    from graspgf_drake.atomic_file import LockedError, exclusive_lock
    from graspgf_drake.grasps.synthesize import SplitWriter, main
    out = tmp_path / "g.npz"
    stale = [tmp_path / "g.npz.k1ll3d.tmp.npz", tmp_path / "g.npz.progress.json.x9.tmp"]
    for p in stale:
        p.write_bytes(b"half written")
    keep = tmp_path / "g.npz.notes.txt"
    keep.write_text("mine")
    w = SplitWriter(out, lock=True)
    assert sorted(w.removed_temporaries) == sorted(stale) and not any(p.exists() for p in stale) and keep.exists()
    with pytest.raises(LockedError):
        SplitWriter(out, lock=True)
    code, lines = _run(main, ["--out", str(out), "--names", "cylinder_000"], capsys)
    assert code == 1
    _one_line(lines, "another run")
    w.close()
    with exclusive_lock(out):  # released: can be taken again
        pass


# --- task.evaluate ----------------------------------------------------------------------------------
def test_evaluate_refuses_zero_episodes(tmp_path, capsys, train_data):
    from graspgf_drake.task.evaluate import main
    code, lines = _run(main, ["--grasps", str(train_data), "--episodes", "0", "--json", str(tmp_path / "r.json")],
                       capsys)
    assert code == 2
    _one_line(lines, "--episodes")
    assert _files(tmp_path) == []


def test_evaluate_unknown_object_names(tmp_path, capsys):
    from graspgf_drake.task.evaluate import main
    ds = make_dataset(1, 2, seed=0)
    ds.object_names = np.array(["no_such_obj"])
    path = gds.save(ds, tmp_path / "g.npz")
    code, lines = _run(main, ["--grasps", str(path), "--episodes", "1", "--json", str(tmp_path / "r.json")], capsys)
    assert code == 1
    _one_line(lines, "no_such_obj")
    assert not (tmp_path / "r.json").exists()


# --- systems.deploy / systems.hardware_sim ------------------------------------------------------------
@pytest.mark.parametrize("argv, code, word", [
    (["--goal-joints", ",".join(["nan"] + ["0"] * 17)], 2, "--goal-joints"),
    (["--goal-joints", "1,2"], 2, "--goal-joints"),
    (["--with-hardware-sim", "--object", "no_such_obj"], 2, "no_such_obj"),
    (["--lcm-url", ""], 2, "--lcm-url"),
    (["--lcm-url", "tcpq://10.1.2.3:7700"], 2, "--allow-robot-network"),
    (["--lcm-url", "udpm://239.255.76.67:7667"], 2, "--lcm-url"),
    (["--with-hardware-sim", "--log", "/proc/no/such/dir/run.lcmlog", "--duration", "0"], 1, "--log"),
    (["--grasp", "/no/such/grasp.npz"], 1, "grasp.npz"),
])
def test_deploy_cli_errors(tmp_path, capsys, argv, code, word):
    from systems.deploy import main
    got, lines = _run(main, argv, capsys)
    assert got == code
    _one_line(lines, word)


@pytest.mark.parametrize("argv, code, word", [
    (["--object", "no_such_obj"], 2, "no_such_obj"),
    (["--fault", "TRACKER_WRIST_POSE:melt:1"], 2, "melt"),
    (["--log", "/proc/no/such/dir/run.lcmlog", "--duration", "0"], 1, "--log"),
    (["--replay", "/no/such/run.lcmlog"], 1, "--replay"),
])
def test_hardware_sim_cli_errors(capsys, argv, code, word):
    from systems.hardware_sim import main
    got, lines = _run(main, argv, capsys)
    assert got == code
    _one_line(lines, word)


def test_deploy_help_states_the_lcm_url_policy(capsys):
    from systems.deploy import main
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--allow-robot-network" in out and "ttl=0" in out and "memq://" in out


def test_debug_shows_the_traceback(capsys):
    from systems.deploy import main
    with pytest.raises(Exception):
        main(["--grasp", "/no/such/grasp.npz", "--debug"])


@pytest.mark.parametrize("content", ['{"joints": [0, 1]}', '[1, 2]', '{"joints": %s, "wrist_quat": [0, 0, 0, 0]}' % ([0.1] * 18),
                                     "not json"])
def test_deploy_bad_grasp_file_is_one_line_exit_1(tmp_path, capsys, content):
    from systems.deploy import main
    path = tmp_path / "g.json"
    path.write_text(content)
    code, lines = _run(main, ["--grasp", str(path), "--log", str(tmp_path / "run.lcmlog")], capsys)
    assert code == 1
    _one_line(lines, "g.json")
    assert _files(tmp_path) == ["g.json"]
