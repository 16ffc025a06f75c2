"""The residual policy (issue 17): action composition, reward terms, KL-adaptive lr, PPO update,
resume, initialisation at the primitive, and the trained-policy path in the task Diagram."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from graspgf_drake.residual import rewards
from graspgf_drake.residual.callbacks import ConstantLR, adapt_lr, save_checkpoint, set_rng_state
from graspgf_drake.residual.composition import compose_action
from graspgf_drake.residual.config import NETWORKS, ResidualConfig, RewardConfig
from graspgf_drake.residual.observation import build_obs, cloud_in_wrist

TINY = ResidualConfig(network=NETWORKS["tiny"])


# --- action composition -------------------------------------------------------------------------
def test_compose_action_by_hand():
    ap = np.array([0.5, -1.0, 0.2] + [0.0] * 15)
    s = np.array([2.0, 0.5, -1.0] + [1.0] * 15)
    r = np.array([0.1, 0.2, 0.0] + [0.3] * 15)
    a = compose_action(np.concatenate([s, r]), ap, "full")
    np.testing.assert_allclose(a[:4], [1.0, -0.3, -0.2, 0.3])  # 0.5*2+0.1=1.1 -> clipped to 1
    np.testing.assert_allclose(compose_action(r, ap, "no_scale")[:3], [0.6, -0.8, 0.2])
    np.testing.assert_allclose(compose_action(s, ap, "no_residual")[:3], [1.0, -0.5, -0.2])
    np.testing.assert_allclose(compose_action(np.full(18, 3.0), None, "ppo"), np.ones(18))
    batch = compose_action(np.stack([np.concatenate([s, r])] * 2), np.stack([ap] * 2), "full")
    assert batch.shape == (2, 18)


# --- rewards ------------------------------------------------------------------------------------
def test_r_sim_released_and_paper_by_hand():
    ap = np.zeros(18)
    ap[:3] = [1.0, -0.5, 0.0]
    dq = np.zeros(18)
    dq[:3] = [0.05, 0.02, 0.04]
    # released: 0.1 * (0.05 * 1/(1+1e-5) + 0.02 * (-0.5/(0.5+1e-5)) + 0) / (0.05 * 18)
    want = 0.1 * (0.05 / (1 + 1e-5) - 0.02 * 0.5 / (0.5 + 1e-5)) / 0.9
    assert rewards.r_sim(ap, dq) == pytest.approx(want, rel=1e-12)
    assert rewards.r_sim(ap, dq, RewardConfig(sim="paper")) == pytest.approx(0.09 * (0.05 - 0.02))
    assert list(rewards.r_sim_due(np.array([1, 5, 10, 49, 50]), 5)) == [False, True, True, False, True]


def test_terminal_and_combined_rewards_by_hand():
    cfg = RewardConfig()
    np.testing.assert_allclose(rewards.r_terminal([True, False, False], [0.2, 0.04, -0.01], cfg), [1.0, 0.02, 0.0])
    # tick rewards: dense 0.01 everywhere; env 1 ends with success (-> 1), env 2 ends failed with 4 cm rise
    r = rewards.combine([0.01, 0.01, 0.01], [False, True, True], [False, True, False], [0.0, 0.2, 0.04], cfg)
    np.testing.assert_allclose(r, [0.01, 1.0, 0.01 + 0.02])


def test_baseline_rewards_by_hand():
    tips = np.zeros((1, 5, 3))
    pts = np.array([[[0.0, 0.0, 0.1], [0.0, 0.3, 0.0]]])
    assert rewards.fingertip_distance(tips, pts)[0] == pytest.approx(0.1)
    assert rewards.r_distance(tips, pts, RewardConfig(distance=2.0))[0] == pytest.approx(-0.2)
    j, g = np.zeros(18), np.full(18, 0.5)
    assert rewards.r_goal(j, g, RewardConfig(goal=0.1)) == pytest.approx(-0.05)


def test_kl_adaptive_rule():
    assert adapt_lr(3e-4, 0.05) == pytest.approx(2e-4)
    assert adapt_lr(3e-4, 0.001) == pytest.approx(4.5e-4)
    assert adapt_lr(3e-4, 0.016) == pytest.approx(3e-4)
    assert adapt_lr(1e-5, 1.0) == pytest.approx(1e-5) and adapt_lr(1e-2, 0.0) == pytest.approx(1e-2)


def test_observation_layout_and_wrist_frame():
    # wrist at (1, 0, 0), turned 90 deg about z: the world point (1, 1, 0) is at +x in the wrist frame
    c = np.cos(np.pi / 4)
    pose = np.array([[1.0, 0, 0, c, 0, 0, c]])
    np.testing.assert_allclose(cloud_in_wrist(np.array([[[1.0, 1.0, 0.0]]]), pose), [[[1.0, 0, 0]]], atol=1e-12)
    cloud = np.random.default_rng(0).uniform(-0.1, 0.1, (1, 100, 3))
    hist = np.repeat(np.array([[0, 0, 0.0, 1, 0, 0, 0]]), 5, 0)[None]
    x = build_obs(np.full((1, 18), 2.0), np.zeros((1, 4)), hist, cloud, np.arange(10)[None], np.full((1, 18), 0.3))
    assert x.shape == (1, 18 + 4 + 35 + 18 + 30) and x.dtype == np.float32
    assert x[0, :18].max() == 1.0  # clipped
    np.testing.assert_allclose(x[0, 57:75], 0.3)
    np.testing.assert_allclose(x[0, 75:].reshape(10, 3), cloud[0, :10], rtol=1e-6)


# --- a tiny env (no Drake): the task env's dict observations, 5-tick episodes ----------------
class FakeTaskEnv(gym.Env):
    def __init__(self, horizon=5, n_cloud=64):
        from graspgf_drake.task.observation import observation_space
        spaces = dict(observation_space().spaces)
        spaces["cloud"] = gym.spaces.Box(-np.inf, np.inf, (n_cloud, 3), np.float32)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Box(-1, 1, (18,), np.float32)
        self.horizon, self.n_cloud = horizon, n_cloud
        self.q = np.zeros(18, np.float32)

    def _obs(self):
        rng = self.np_random
        hist = np.repeat(np.array([[0.1, 0.0, 0.2, 1, 0, 0, 0]], np.float32), 5, 0)
        return {"joints": self.q.copy(), "underactuated": np.zeros(4, np.float32), "wrist_history": hist,
                "cloud": rng.uniform(-0.05, 0.05, (self.n_cloud, 3)).astype(np.float32),
                "progress": np.array([self.t / self.horizon], np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.q = 0, np.zeros(18, np.float32)
        return self._obs(), {"goal_joints": np.full(18, 0.2)}

    def step(self, action):
        self.t += 1
        self.q = np.clip(self.q + 0.1 * np.asarray(action, np.float32), -1, 1)
        done = self.t >= self.horizon
        info = {"goal_joints": np.full(18, 0.2)}
        if done:
            info.update(is_success=bool(self.q[0] > 0.2), lift_height=float(max(self.q[0], 0) * 0.1))
        return self._obs(), 0.0, done, False, info


def fake_primitive(joints, clouds, pos, quat):
    a = np.zeros((np.asarray(joints).shape[0], 18))
    a[:, 0] = 1.0
    a[:, 1] = -0.5
    return a


def _tiny_ppo(config=TINY, n_envs=2, seed=0):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from graspgf_drake.residual.sb3_policy import ResidualActorCriticPolicy
    from graspgf_drake.residual.vec_env import ResidualVecEnv
    venv = DummyVecEnv([lambda: FakeTaskEnv() for _ in range(n_envs)])
    env = VecMonitor(ResidualVecEnv(venv, config, fake_primitive if config.uses_primitive else None, seed=seed))
    return PPO(ResidualActorCriticPolicy, env, learning_rate=ConstantLR(3e-4), n_steps=10, batch_size=8, n_epochs=2,
               vf_coef=2.0, ent_coef=0.0, max_grad_norm=1.0, seed=seed, device="cpu",
               policy_kwargs={"residual_config": config})


def test_vec_env_composes_and_pays_r_sim():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from graspgf_drake.residual.vec_env import ResidualVecEnv
    env = ResidualVecEnv(DummyVecEnv([lambda: FakeTaskEnv()]), TINY, fake_primitive)
    obs = env.reset()
    assert obs.shape == (1, TINY.obs_dim)
    np.testing.assert_allclose(obs[0, 57:75], fake_primitive(np.zeros((1, 18)), 0, 0, 0)[0])
    out = np.concatenate([np.ones(18), np.zeros(18)])[None]  # a^s = 1, a^r = 0: a = a^p
    rs = []
    for _ in range(5):
        obs, r, done, info = env.step(out)
        rs.append(r[0])
    assert done[0]
    # tick 5 is the last: q[0] = 0.5 > 0.2 -> success replaces r_sim
    assert rs[:4] == [0.0] * 4 and rs[4] == pytest.approx(1.0)
    np.testing.assert_allclose(info[0]["primitive_action"][:2], [1.0, -0.5])


def test_one_ppo_update_changes_the_weights():
    model = _tiny_ppo()
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(total_timesteps=20)
    after = model.policy.state_dict()
    changed = [k for k in before if not torch.equal(before[k], after[k])]
    assert any(k.startswith("action_net") for k in changed)
    assert any(k.startswith("features_extractor.encoder") for k in changed)
    assert any(k.startswith("mlp_extractor.critic") for k in changed)


def test_critic_warmup_freezes_the_actor_then_lets_it_learn():
    from graspgf_drake.residual.callbacks import CriticWarmup, KLAdaptiveLR, actor_parameters
    model = _tiny_ppo()  # 2 envs x 10 steps: 20 agent steps per update
    actor0 = [p.detach().clone() for p in actor_parameters(model.policy)]
    critic0 = model.policy.value_net.weight.detach().clone()
    kl = KLAdaptiveLR(hold_until=40)
    model.learn(total_timesteps=60, callback=[kl, CriticWarmup(40)])  # updates after 20, 40 frozen; 60 not
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)  # the frozen updates' KL (0) did not raise it
    assert not torch.equal(model.policy.value_net.weight, critic0)
    moved = [not torch.equal(a, p) for a, p in zip(actor0, actor_parameters(model.policy))]
    assert any(moved)  # the third update trained the actor
    frozen = _tiny_ppo()
    actor0 = [p.detach().clone() for p in actor_parameters(frozen.policy)]
    frozen.learn(total_timesteps=40, callback=[CriticWarmup(40)])
    for a, p in zip(actor0, actor_parameters(frozen.policy)):
        torch.testing.assert_close(p, a, rtol=0, atol=0)


def test_critic_warmup_freezes_the_encoder_of_a_trained_actor():
    """A trained actor's output depends on the shared encoder, so its warm-up freezes the encoder too:
    the actor's mean output is unchanged while the critic learns."""
    from graspgf_drake.residual.callbacks import CriticWarmup, actor_reads_encoder
    model = _tiny_ppo()
    assert not actor_reads_encoder(model.policy)  # at the primitive initialisation: zero action_net weights
    with torch.no_grad():
        model.policy.action_net.weight.normal_(0.0, 0.1)  # as after training or a warm start
    assert actor_reads_encoder(model.policy)
    obs = torch.as_tensor(np.stack([model.observation_space.sample() for _ in range(8)]))
    mean0 = model.policy.mean_action(obs).clone()
    enc0 = [p.detach().clone() for p in model.policy.features_extractor.parameters()]
    critic0 = model.policy.value_net.weight.detach().clone()
    model.learn(total_timesteps=40, callback=[CriticWarmup(40, freeze_encoder=True)])
    assert all(torch.equal(a, p) for a, p in zip(enc0, model.policy.features_extractor.parameters()))
    torch.testing.assert_close(model.policy.mean_action(obs), mean0, rtol=0, atol=0)
    assert not torch.equal(model.policy.value_net.weight, critic0)


def test_learner_threads_widen_only_the_update():
    from graspgf_drake.residual.callbacks import LearnerThreads
    with pytest.raises(ValueError, match="thread counts"):
        LearnerThreads(0)
    model = _tiny_ppo()  # 2 envs x 10 steps: 20 agent steps per update
    before = torch.get_num_threads()
    try:
        cb = LearnerThreads(learner=2, rollout=1)
        model.learn(total_timesteps=40, callback=[cb])
        # two rollouts, each followed by an update; the last switch puts the rollout count back
        assert cb.seen == [1, 2, 1, 2, 1]
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_a_run_keeps_its_primitive(tmp_path):
    from graspgf_drake.model_paths import PRIMITIVE_CHECKPOINT
    from graspgf_drake.residual.train import primitive_checkpoint
    out, given = tmp_path / "run", tmp_path / "mine.pt"
    assert primitive_checkpoint(None, out, False, None) == PRIMITIVE_CHECKPOINT
    assert primitive_checkpoint(None, out, True, None) == PRIMITIVE_CHECKPOINT  # nothing saved yet
    out.mkdir()
    (out / "primitive.pt").write_bytes(b"x")
    assert primitive_checkpoint(None, out, True, None) == out / "primitive.pt"  # resumed: the run's own
    assert primitive_checkpoint(given, out, True, None) == given  # unless one is asked for
    actor = tmp_path / "other" / "policy.pt"
    actor.parent.mkdir()
    assert primitive_checkpoint(None, out, False, actor) == PRIMITIVE_CHECKPOINT
    (actor.parent / "primitive.pt").write_bytes(b"y")
    assert primitive_checkpoint(None, out, False, actor) == actor.parent / "primitive.pt"


def test_initialisation_reproduces_the_primitive():
    from graspgf_drake.residual.sb3_policy import make_policy
    for mode in ("full", "no_scale", "no_residual"):
        cfg = ResidualConfig(mode=mode, network=NETWORKS["tiny"])
        x = torch.rand(3, cfg.obs_dim) * 2 - 1
        out = make_policy(cfg).mean_action(x).numpy()
        ap = np.random.default_rng(1).uniform(-1, 1, (3, 18))
        np.testing.assert_allclose(compose_action(out, ap, mode), ap, atol=1e-6)


def test_resume_restores_optimizer_and_rng(tmp_path):
    from stable_baselines3 import PPO
    model = _tiny_ppo()
    model.learn(total_timesteps=20)
    save_checkpoint(model, tmp_path / "last", {"vec_rng": model.env.venv.rng.bit_generator.state})
    want_t, want_np = torch.rand(3), np.random.rand(3)
    opt_before = model.policy.optimizer.state_dict()
    state = torch.load(tmp_path / "last.state.pt", weights_only=False)
    torch.manual_seed(123)
    np.random.seed(123)
    resumed = PPO.load(tmp_path / "last.zip", env=_tiny_ppo(seed=5).env, device="cpu")
    set_rng_state(state["rng"])
    np.testing.assert_array_equal(torch.rand(3).numpy(), want_t.numpy())
    np.testing.assert_array_equal(np.random.rand(3), want_np)
    opt_after = resumed.policy.optimizer.state_dict()
    assert opt_after["state"].keys() == opt_before["state"].keys() and len(opt_after["state"]) > 0
    for k, s in opt_before["state"].items():
        torch.testing.assert_close(opt_after["state"][k]["exp_avg"], s["exp_avg"])
        assert int(opt_after["state"][k]["step"]) == int(s["step"])
    assert resumed.num_timesteps == model.num_timesteps
    resumed.learn(total_timesteps=10, reset_num_timesteps=False)  # and it trains on


def test_actor_export_round_trip(tmp_path):
    from graspgf_drake.residual.sb3_policy import export_actor, load_actor
    model = _tiny_ppo()
    model.learn(total_timesteps=20)
    export_actor(model.policy, TINY, tmp_path / "p.pt")
    loaded, cfg, _ = load_actor(tmp_path / "p.pt")
    assert cfg == TINY
    x = torch.rand(2, TINY.obs_dim) * 2 - 1
    torch.testing.assert_close(loaded.mean_action(x), model.policy.mean_action(x), atol=2e-2, rtol=1e-2)  # fp16


def test_train_cli_help():
    from graspgf_drake.residual.train import build_parser
    text = build_parser().format_help()
    for flag in ("--resume", "--baseline", "--no-scale", "--no-residual", "--n-envs", "--network"):
        assert flag in text


def test_init_std_sets_the_policy_std_and_refuses_a_bad_value():
    from graspgf_drake.residual.sb3_policy import make_policy
    from graspgf_drake.residual.train import build_parser, residual_config
    cfg = residual_config(build_parser().parse_args(["--network", "tiny", "--init-std", "0.3"]))
    assert cfg.network.log_std_init == pytest.approx(np.log(0.3))
    assert residual_config(build_parser().parse_args([])).network.log_std_init == pytest.approx(np.log(0.8))
    std = torch.exp(make_policy(cfg).log_std.detach())
    torch.testing.assert_close(std, torch.full_like(std, 0.3))
    for bad in ("0", "-1", "nan"):
        with pytest.raises(SystemExit, match="--init-std"):
            residual_config(build_parser().parse_args(["--init-std", bad]))


def test_compare_runs_plots_each_run_and_names_a_bad_folder(tmp_path):
    from graspgf_drake.residual.plots import _rolling_success, compare_runs, main
    prog = [{"episodes": "2", "success": str(v)} for v in (1.0, 0.5, 0.0, 0.0)]
    np.testing.assert_allclose(_rolling_success(prog, episodes=4), [1.0, 0.75, 0.25, 0.0])  # by hand
    for name, succ in (("a", [2, 5]), ("b", [0, 1])):
        run = tmp_path / name
        run.mkdir()
        (run / "eval.csv").write_text("iteration,timesteps,split,episodes,successes\n"
                                      + "".join(f"{i},{100 * i},heldout,10,{k}\n" for i, k in enumerate(succ)))
        (run / "progress.csv").write_text("timesteps,success_recent\n100,0.1\n200,0.3\n")
    png = compare_runs([tmp_path / "a", tmp_path / "b"], ["A", "B"], tmp_path / "out" / "c.png")
    assert png.stat().st_size > 10_000
    with pytest.raises(ValueError, match="2 runs but 1 labels"):
        compare_runs([tmp_path / "a", tmp_path / "b"], ["A"], tmp_path / "c.png")
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "missing"), "--out", str(tmp_path / "m.png")])
    assert e.value.code == 1


def test_seeded_evaluation_repeats_its_episodes():
    """The trainer's held-out curve evaluates the same episodes each time (a fixed seed): two calls
    see the same observations; without the seed the stream moves on."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from graspgf_drake.residual.train import evaluate_policy
    from graspgf_drake.residual.vec_env import ResidualVecEnv
    env = ResidualVecEnv(DummyVecEnv([lambda: FakeTaskEnv() for _ in range(2)]), TINY, fake_primitive, seed=1)
    seen = []

    class Recorder:  # a deterministic "model" that records what it is shown
        def predict(self, obs, deterministic=True):
            seen.append(obs.copy())
            return np.concatenate([np.ones(18), np.zeros(18)])[None].repeat(len(obs), 0), None

    runs = []
    for seed in (7, 7, None):
        seen.clear()
        res = evaluate_policy(Recorder(), env, 4, seed=seed)
        assert len(res) == 4
        runs.append(np.stack(seen))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_kl_stop_and_n_steps_are_checked(tmp_path, capsys):
    from graspgf_drake.residual.train import main
    data = tmp_path / "d.npz"
    data.write_bytes(b"")  # exists; the flags are refused before it is read
    for argv, words in ((["--kl-stop", "-1"], "--kl-stop -1.0: expected a KL >= 0"),
                        (["--kl-stop", "nan"], "--kl-stop nan"),
                        (["--n-steps", "0"], "--n-steps 0"),
                        (["--n-steps", "1", "--n-envs", "1"], "at least 2 samples")):
        with pytest.raises(SystemExit):
            main(["--data", str(data), *argv])
        assert words in capsys.readouterr().err


def test_drop_rows_after_sets_the_killed_segments_rows_aside(tmp_path):
    from graspgf_drake.residual.callbacks import drop_rows_after
    path = tmp_path / "eval.csv"
    path.write_text("iteration,timesteps,success\n40,4000,0.2\n80,8000,0.3\n120,12000,0.1\n")
    assert drop_rows_after(path, 80) == 1
    assert path.read_text().splitlines() == ["iteration,timesteps,success", "40,4000,0.2", "80,8000,0.3"]
    side = tmp_path / "eval.discarded_after_80.csv"
    assert side.read_text().splitlines() == ["iteration,timesteps,success", "120,12000,0.1"]
    assert drop_rows_after(path, 80) == 0 and drop_rows_after(tmp_path / "none.csv", 3) == 0
    with open(path, "a") as f:
        f.write("120,1200")  # torn by a kill
    assert drop_rows_after(path, 80) == 1 and path.read_text().splitlines()[-1] == "80,8000,0.3"
    assert side.read_text().splitlines()[-1] == "120,1200"


def test_best_actor_keeps_the_best_evaluation_and_sets_a_killed_segments_aside(tmp_path):
    """Replaced only by a strictly better held-out success; on resume a best from after the checkpoint
    (the killed segment, run again) goes aside and the next evaluation sets a new one."""
    import json

    from graspgf_drake.residual.callbacks import BestActor
    exported = []

    def export(path):
        exported.append(len(exported))
        Path(path).write_text(str(exported[-1]))

    best = BestActor(tmp_path, export)
    assert best.update(0, 0, 2, 20) and best.update(10, 1000, 5, 20)
    assert not best.update(20, 2000, 5, 20) and not best.update(30, 3000, 1, 20)  # a tie keeps the earlier
    assert (tmp_path / "best_policy.pt").read_text() == "1" and not list(tmp_path.glob("*.tmp*"))
    assert json.loads((tmp_path / "best.json").read_text()) == {"iteration": 10, "timesteps": 1000, "successes": 5,
                                                                 "episodes": 20, "success": 0.25}
    kept = BestActor(tmp_path, export, resume_iteration=12)  # resumed after the best's iteration: it stands
    assert not kept.update(20, 2000, 4, 20) and kept.update(20, 2000, 6, 20)
    assert (tmp_path / "best_policy.pt").read_text() == "2"
    fresh = BestActor(tmp_path, export, resume_iteration=15)  # the best (iteration 20) came after it
    assert not (tmp_path / "best.json").exists()
    assert json.loads((tmp_path / "best.discarded_after_15.json").read_text())["iteration"] == 20
    assert (tmp_path / "best_policy.discarded_after_15.pt").read_text() == "2"
    assert fresh.update(20, 2000, 1, 20) and (tmp_path / "best_policy.pt").read_text() == "3"


# --- an actor that does not see the object cloud (network cpu_blind) ------------------------------
BLIND = ResidualConfig(network=dataclasses.replace(NETWORKS["tiny"], actor_points=False))


def test_blind_actor_ignores_the_points_and_its_critic_reads_them(tmp_path):
    from graspgf_drake.residual.sb3_policy import export_actor, load_actor, traced_actor
    assert NETWORKS["cpu_blind"].actor_points is False and NETWORKS["cpu"].actor_points is True
    model = _tiny_ppo(BLIND)
    model.learn(total_timesteps=20)  # an update: the actor's weights move off the primitive init
    policy = model.policy
    assert not any(k.startswith("mlp_extractor.actor.point") for k in policy.state_dict())
    assert any(k.startswith("mlp_extractor.critic.point") for k in policy.state_dict())
    x = torch.rand(4, BLIND.obs_dim) * 2 - 1
    y = x.clone()
    y[:, BLIND.state_dim:] = torch.rand(4, BLIND.obs_dim - BLIND.state_dim) * 2 - 1  # other clouds
    mean = policy.mean_action(x)
    assert mean.abs().sum() > 0
    torch.testing.assert_close(policy.mean_action(y), mean, rtol=0, atol=0)
    # the shortcut (no PointNet pass) is the distribution SB3 samples from
    torch.testing.assert_close(policy.get_distribution(x).distribution.mean, mean)
    with torch.no_grad():
        assert not torch.allclose(policy.predict_values(x), policy.predict_values(y))
        torch.testing.assert_close(traced_actor(policy, BLIND.obs_dim)(x[:1]), mean[:1], atol=1e-4, rtol=1e-4)
    export_actor(policy, BLIND, tmp_path / "p.pt")
    loaded, cfg, _ = load_actor(tmp_path / "p.pt")
    assert cfg == BLIND and cfg.network.actor_points is False
    torch.testing.assert_close(loaded.mean_action(x), mean, atol=2e-2, rtol=1e-2)  # fp16


def test_blind_actor_starts_at_the_primitive_and_old_configs_see_points():
    from graspgf_drake.residual.sb3_policy import make_policy
    x = torch.rand(3, BLIND.obs_dim) * 2 - 1
    ap = np.random.default_rng(2).uniform(-1, 1, (3, 18))
    np.testing.assert_allclose(compose_action(make_policy(BLIND).mean_action(x).numpy(), ap, "full"), ap, atol=1e-6)
    old = BLIND.to_dict()
    del old["network"]["actor_points"]  # an export written before the field existed
    assert ResidualConfig.from_dict(old).network.actor_points is True


def test_start_step_is_validated_and_old_configs_have_none():
    """ResidualConfig.start_step: a tick in [0, horizon); dicts written before the field load ungated."""
    cfg = ResidualConfig(start_step=25)
    assert ResidualConfig.from_dict(cfg.to_dict()).start_step == 25
    old = ResidualConfig().to_dict()
    del old["start_step"]
    assert ResidualConfig.from_dict(old).start_step == 0
    for bad in (-1, 50):
        with pytest.raises(ValueError, match=f"start_step {bad}"):
            ResidualConfig(start_step=bad)


class _Task:
    horizon = 6


class _FailingEnv(gym.Env):
    """Episodes that end (a diverged plant) at tick ``fail_at`` for the first ``failing`` resets."""

    observation_space = gym.spaces.Box(-1, 1, (1,))
    action_space = gym.spaces.Box(-1, 1, (18,))
    task = _Task()

    def __init__(self, failing: int, fail_at: int = 2):
        self.failing, self.fail_at, self.resets, self.tick = failing, fail_at, 0, 0

    def reset(self, *, seed=None, options=None):
        self.resets, self.tick = self.resets + 1, 0
        return np.zeros(1, np.float32), {"episode": self.resets}

    def step(self, action):
        assert np.all(action == 0)  # the held ticks get a zero action
        self.tick += 1
        failed = self.resets <= self.failing and self.tick == self.fail_at
        return np.full(1, self.tick, np.float32), 0.0, failed, False, ({"simulation_failed": "diverged"} if failed else {})


def test_hold_until_replaces_an_episode_that_ends_during_the_held_ticks(capsys):
    from graspgf_drake.residual.env_wrappers import HoldUntilWrapper
    env = HoldUntilWrapper(_FailingEnv(failing=2), 3)
    obs, info = env.reset(seed=1)
    assert obs[0] == 3 and info["episode"] == 3 and env.held_failures == 2
    assert "ended before tick 3 (diverged); replaced by a new one (2 so far)" in capsys.readouterr().err
    with pytest.raises(RuntimeError, match="3 episodes in a row ended before tick 3"):
        HoldUntilWrapper(_FailingEnv(failing=99), 3, max_retries=2).reset()
