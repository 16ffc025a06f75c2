"""The ILAD baseline (issue 17): the scripted demonstrator in the learner's observation, the
demonstrations file, the decaying behaviour-cloning term beside PPO, and the CLIs end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from graspgf_drake import hand_description as hd
from graspgf_drake.residual.config import NETWORKS, ResidualConfig
from graspgf_drake.residual.demonstrations import load_demos, save_demos, scripted_output
from systems.residual_policy import DEFAULT_PRIMITIVE

ILAD = ResidualConfig(mode="ilad", network=NETWORKS["tiny"])


def test_ilad_reads_and_acts_as_ppo():
    ppo = ResidualConfig(mode="ppo", network=NETWORKS["tiny"])
    assert (ILAD.obs_dim, ILAD.out_dim, ILAD.uses_primitive) == (ppo.obs_dim, ppo.out_dim, False)
    assert ILAD.fingertip_reward and ppo.fingertip_reward and not ResidualConfig(mode="ppo_goal").fingertip_reward
    from graspgf_drake.residual.composition import compose_action
    np.testing.assert_allclose(compose_action(np.full(18, 2.0), None, "ilad"), np.ones(18))


def test_scripted_output_is_the_scripted_closer_from_the_measured_joints():
    """Tick by tick, the vectorised demonstrator equals CloseToJoints (the task's measured action base)
    where the PD targets are at the measured joints: the learner's observation has no targets, so the
    demonstrator draws its line from the joints."""
    from graspgf_drake.task.observation import Observation
    from graspgf_drake.task.scripted import CloseToJoints
    rng = np.random.default_rng(0)
    closer = CloseToJoints(close_steps=25, horizon=50, action_base="measured")
    for tick in (0, 24, 25, 30, 49):
        q = rng.uniform(hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        goal = rng.uniform(hd.ACTUATED_LOWER - 0.1, hd.ACTUATED_UPPER + 0.1)  # outside the limits too: clipped
        closer.reset({"goal_joints": goal})
        obs = Observation(joints=q, targets=q, underactuated=np.zeros(4), wrist_pose=np.r_[0, 0, 0, 1, 0, 0, 0],
                          wrist_history=np.zeros((5, 7)), cloud=np.zeros((4, 3)), step=tick)
        want = closer(obs)
        got = scripted_output(np.array([tick]), q[None], goal[None], 50, 25, 0.05)[0]
        np.testing.assert_allclose(got, want, atol=1e-12, err_msg=f"tick {tick}")
        assert (tick < 25) == (not np.any(got))


def test_demos_file_round_trip_and_bad_files(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (20, ILAD.obs_dim)).astype(np.float32)
    y = rng.uniform(-1, 1, (20, 18)).astype(np.float32)
    path = save_demos(tmp_path / "d" / "demos.npz", x, y, np.arange(20) // 10, np.arange(20) % 10, [True, False], ILAD)
    gx, gy = load_demos(path, ILAD)
    np.testing.assert_array_equal(gx, x)
    np.testing.assert_array_equal(gy, y)
    assert not list(path.parent.glob("*.tmp*"))
    with pytest.raises(ValueError, match="no such file"):
        load_demos(tmp_path / "none.npz", ILAD)
    with pytest.raises(ValueError, match="'ilad'.*'ppo'"):
        load_demos(path, ResidualConfig(mode="ppo", network=NETWORKS["tiny"]))
    with pytest.raises(ValueError, match="entries"):
        load_demos(path, ResidualConfig(mode="ilad"))  # the cpu network reads more points
    bad = tmp_path / "bad.npz"
    bad.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="cannot be read"):
        load_demos(bad, ILAD)
    x[3, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        load_demos(save_demos(tmp_path / "nan.npz", x, y, np.zeros(20), np.zeros(20), [True], ILAD), ILAD)
    with pytest.raises(ValueError, match="outside"):
        load_demos(save_demos(tmp_path / "big.npz", np.zeros_like(x), 2 * y, np.zeros(20), np.zeros(20), [True], ILAD),
                   ILAD)


def test_behaviour_cloning_moves_the_policy_to_the_demonstrations_with_a_decaying_weight(tmp_path):
    """Within PPO's learn loop, DemoBC's steps bring the actor's mean towards the demonstrated actions
    (PPO alone on the same rollouts does not), log one row per update, and its weight halves per
    iteration at decay 0.5, counted from the end of the critic warm-up."""
    from graspgf_drake.residual.callbacks import DemoBC
    from test_residual import _tiny_ppo
    model = _tiny_ppo(ILAD)  # 2 envs x 10 steps: 20 agent steps per update
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, (256, ILAD.obs_dim)).astype(np.float32)
    y = np.full((256, 18), 0.6, np.float32)

    def mse(m):
        with torch.no_grad():
            return float(torch.nn.functional.mse_loss(m.policy.actor_output(torch.as_tensor(x)), torch.as_tensor(y)))
    start = mse(model)
    plain = _tiny_ppo(ILAD)
    plain.learn(total_timesteps=60)
    bc = DemoBC(x, y, weight=1.0, decay=0.5, batch_size=32, minibatches=20, samples_per_iteration=20,
                log_path=tmp_path / "bc.csv")
    model.learn(total_timesteps=60, callback=[bc])
    assert mse(model) < 0.75 * start and mse(model) < 0.75 * mse(plain), (start, mse(model), mse(plain))
    rows = (tmp_path / "bc.csv").read_text().splitlines()
    assert rows[0] == "iteration,timesteps,bc_weight,bc_mse" and [r.split(",")[1] for r in rows[1:]] == ["20", "40"]
    assert [float(r.split(",")[2]) for r in rows[1:]] == [1.0, 0.5]
    assert [bc.current_weight(s) for s in (0, 20, 40, 60)] == [0.0, 1.0, 0.5, 0.25]
    late = DemoBC(x, y, weight=1.0, decay=0.5, batch_size=8, minibatches=1, samples_per_iteration=20, start_after=40)
    assert [late.current_weight(s) for s in (20, 40, 60, 80)] == [0.0, 0.0, 1.0, 0.5]
    with pytest.raises(ValueError, match="decay"):
        DemoBC(x, y, weight=1.0, decay=0.0, batch_size=8, minibatches=1, samples_per_iteration=20)


def test_behaviour_cloning_waits_for_the_critic_warm_up():
    """With CriticWarmup (the actor frozen up to and including its step count), the cloning starts with
    the first update after it; the actor does not move during the warm-up."""
    from graspgf_drake.residual.callbacks import CriticWarmup, DemoBC
    from test_residual import _tiny_ppo
    model = _tiny_ppo(ILAD)
    x = np.random.default_rng(2).uniform(-1, 1, (64, ILAD.obs_dim)).astype(np.float32)
    y = np.full((64, 18), 0.6, np.float32)
    bc = DemoBC(x, y, weight=1.0, decay=0.9, batch_size=16, minibatches=4, samples_per_iteration=20, start_after=40)
    before = model.policy.action_net.weight.detach().clone()
    model.learn(total_timesteps=40, callback=[bc, CriticWarmup(40)])  # the warm-up only: frozen, no cloning
    assert torch.equal(model.policy.action_net.weight, before) and bc.history == []
    model.learn(total_timesteps=40, callback=[bc, CriticWarmup(40)], reset_num_timesteps=False)
    assert [h[1] for h in bc.history] == [60] and bc.history[0][2] == 1.0


def test_train_cli_refuses_ilad_without_demonstrations(tmp_path, capsys):
    from graspgf_drake.residual.train import main
    with pytest.raises(SystemExit):
        main(["--baseline", "ilad", "--out", str(tmp_path / "run")])
    assert "--demos" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--baseline", "ppo", "--demos", str(tmp_path / "d.npz"), "--out", str(tmp_path / "run")])
    assert "--demos is for --baseline ilad" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--baseline", "ilad", "--bc-decay", "1.5", "--out", str(tmp_path / "run")])
    assert "--bc-decay" in capsys.readouterr().err


@pytest.mark.skipif(not Path(DEFAULT_PRIMITIVE).exists(), reason="no primitive checkpoint")
def test_ilad_end_to_end_on_the_task_env(object_cache, demo_grasp_file, tmp_path):
    """One object, the real Drake task env: behaviour cloning of the scripted closer writes an ilad actor
    and its demonstrations; PPO with the cloning term runs two updates from that actor and logs them;
    the exported policy loads and acts in the task's observation."""
    from graspgf_drake.residual.train import main as train
    from graspgf_drake.residual.warm_start import main as warm_start
    from systems.residual_policy import ResidualPolicy
    data = demo_grasp_file
    bc_actor = tmp_path / "ilad_bc" / "policy.pt"
    common = ["--data", str(data), "--cache-dir", str(object_cache), "--n-envs", "1", "--vec", "dummy",
              "--network", "tiny", "--no-progress"]
    assert warm_start(common + ["--out", str(bc_actor), "--ilad", "--episodes", "3", "--epochs", "2"]) == 0
    summary = json.loads((bc_actor.parent / "warm_start.json").read_text())
    assert summary["teacher"].startswith("scripted closer") and "val_gate_agreement" not in summary
    x, y = load_demos(bc_actor.parent / "demos.npz", ILAD)
    assert x.shape == (150, ILAD.obs_dim) and y.shape == (150, 18)
    assert np.all(y[np.arange(150) % 50 < 25] == 0) and np.abs(y).max() > 0  # held open, then closing
    out = tmp_path / "ilad"
    assert train(["--data", str(data), "--eval-data", str(data), "--cache-dir", str(object_cache), "--n-envs", "1",
                  "--eval-envs", "1", "--vec", "dummy", "--baseline", "ilad", "--init-actor", str(bc_actor),
                  "--out", str(out), "--total-steps", "100", "--n-steps", "50", "--eval-every", "0",
                  "--no-progress"]) == 0
    rows = (out / "bc.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].split(",")[1] == "50"  # after the first update (the second ends the run)
    pol = ResidualPolicy.from_checkpoint(out / "policy.pt")
    assert pol.config.mode == "ilad"
