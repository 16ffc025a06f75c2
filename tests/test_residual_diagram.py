"""The residual policy in the task Diagram: a^p from the GraspGFPrimitive port, once per tick; at
initialisation the full policy reproduces the primitive's episode exactly; registry and checkpoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import dataset as dsio
from graspgf_drake.objects import ObjectLibrary
from graspgf_drake.residual.config import ResidualConfig
from graspgf_drake.scenario import Scenario
from graspgf_drake.task.sampler import EpisodeSampler
from graspgf_drake.task.scripted import power_grasp_posture
from systems.episode import GraspEpisode
from systems.graspgf_primitive import GraspGFPrimitivePolicy
from systems.residual_policy import DEFAULT_PRIMITIVE, ResidualPolicy

OBJ = "cylinder_002"  # the demo object
pytestmark = pytest.mark.skipif(not Path(DEFAULT_PRIMITIVE).exists(), reason="no primitive checkpoint")


@pytest.fixture(scope="module")
def spec(object_cache, one_grasp):
    lib = ObjectLibrary(cache_dir=object_cache)
    obj = lib.get(OBJ)
    _, _, s = EpisodeSampler(one_grasp(obj, power_grasp_posture()), {OBJ: obj}).sample(np.random.default_rng(0), OBJ)
    return obj, s


class Recording(ResidualPolicy):
    """Records (a^p from the port, the action) per tick."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.seen = []

    def __call__(self, obs):
        a = super().__call__(obs)
        self.seen.append((obs.primitive_action, a))
        return a


def _run(policy, obj, spec, ticks=12):
    ep = GraspEpisode(Scenario(), obj, policy=policy)
    ep.reset(spec)
    for _ in range(ticks):
        ep.step()
    return ep


def test_residual_at_init_reproduces_the_primitive_in_the_diagram(spec):
    obj, s = spec
    init = ResidualPolicy.at_initialisation(ResidualConfig())
    res = Recording(init.policy, init.config, init.primitive)
    seen = res.seen
    ep = _run(res, obj, s)
    assert ep.gd.policy.primitive_system is not None  # wired by add_policy through `primitive`
    assert ep.gd.policy.primitive_system.calls == 12 and ep.gd.policy_system.calls == 12
    for ap, a in seen:
        assert ap is not None
        np.testing.assert_allclose(a, np.clip(ap, -1, 1), atol=1e-6)
    prim = _run(GraspGFPrimitivePolicy(res.primitive.model), obj, s)
    np.testing.assert_allclose(ep.observation().joints, prim.observation().joints, atol=1e-9)
    assert not np.allclose(ep.observation().joints, hd.open_hand(), atol=1e-3)  # the hand did move


def test_registry_loads_a_residual_checkpoint_into_the_diagram(spec, tmp_path):
    from graspgf_drake.residual.sb3_policy import export_actor, make_policy as make_sb3
    from systems.policies import POLICIES, make_policy
    obj, s = spec
    cfg = ResidualConfig()
    export_actor(make_sb3(cfg), cfg, tmp_path / "policy.pt")
    assert {"residual", "ppo", "ppo_goal", "ilad", "no_scale", "no_residual"} <= set(POLICIES)
    pol = make_policy("residual", DEFAULT_PRIMITIVE, residual_checkpoint=tmp_path / "policy.pt")
    ep = _run(pol, obj, s, ticks=3)
    assert ep.gd.policy.primitive_system.calls == 3
    with pytest.raises(FileNotFoundError):
        make_policy("ppo", DEFAULT_PRIMITIVE, residual_checkpoint=tmp_path / "missing.pt")
    # a checkpoint holds its mode: an ablation's file under the full method's name is refused
    abl = ResidualConfig(mode="no_scale")
    export_actor(make_sb3(abl), abl, tmp_path / "no_scale.pt")
    with pytest.raises(ValueError, match="holds a 'no_scale' policy"):
        make_policy("residual", DEFAULT_PRIMITIVE, residual_checkpoint=tmp_path / "no_scale.pt")
    assert make_policy("no_scale", DEFAULT_PRIMITIVE, residual_checkpoint=tmp_path / "no_scale.pt").config.mode == "no_scale"


def test_every_learned_policy_has_its_committed_checkpoint():
    """Each learned name runs a committed file of its own mode, on the primitive beside it."""
    from graspgf_drake.model_paths import CHECKPOINTS_DIR, LEARNED_CHECKPOINTS
    from graspgf_drake.residual.sb3_policy import load_actor
    from systems.policies import LEARNED, learned_mode
    from systems.residual_policy import primitive_of
    assert set(LEARNED_CHECKPOINTS) == set(LEARNED)
    for name, path in LEARNED_CHECKPOINTS.items():
        assert path.is_file() and path.is_relative_to(CHECKPOINTS_DIR), path
        assert load_actor(path)[1].mode == learned_mode(name), path
        assert primitive_of(path) == path.with_name("primitive.pt"), f"{path}: no primitive.pt beside it"


@pytest.mark.parametrize("mode", ["full", "ppo", "ppo_goal"])
def test_vec_env_on_the_task_env(spec, one_grasp, mode):
    """The residual VecEnv over the real GraspEnv: the baselines' info (fingertip distance) and the
    goal input, r_sim from the real joints, a^p batched from the checkpoint."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from graspgf_drake.residual.config import NETWORKS
    from graspgf_drake.residual.env_wrappers import TaskInfoWrapper
    from graspgf_drake.residual.vec_env import ResidualVecEnv
    from systems.grasp_env import GraspEnv
    obj, s = spec
    ds = one_grasp(obj, s.goal_joints)
    cfg = ResidualConfig(mode=mode, network=NETWORKS["tiny"])
    prim = ResidualPolicy.at_initialisation(ResidualConfig()).primitive if cfg.uses_primitive else None
    venv = DummyVecEnv([lambda: TaskInfoWrapper(GraspEnv(ds, {OBJ: obj}), fingertip_distance=mode == "ppo")])
    env = ResidualVecEnv(venv, cfg, prim)
    obs = env.reset()
    assert obs.shape == (1, cfg.obs_dim) and np.all(np.abs(obs) <= 1)
    if mode == "ppo_goal":
        np.testing.assert_allclose(obs[0, 57:75], np.clip(hd.normalise_joints(s.goal_joints), -1, 1), atol=1e-6)
    act = np.concatenate([np.ones(18), np.zeros(18)])[None] if mode == "full" else np.zeros((1, 18))
    rs, qs = [], [env._q.copy()]
    for _ in range(5):
        obs, r, done, info = env.step(act)
        rs.append(float(r[0]))
        qs.append(env._q.copy())
    if mode == "ppo":
        assert 0.0 < info[0]["fingertip_distance"] < 0.5 and rs[-1] == pytest.approx(-info[0]["fingertip_distance"])
    elif mode == "ppo_goal":
        assert all(r < 0 for r in rs)
    else:
        # r_sim is paid on tick 5 only, from that tick's a^p and the real joint change (its sign is the
        # plant's: one tick's dJ can lag a^p, so the value, not its sign, is what is checked).
        from graspgf_drake.residual import rewards
        assert rs[:4] == [0.0] * 4 and rs[4] != 0.0
        assert rs[4] == pytest.approx(float(rewards.r_sim(info[0]["primitive_action"], qs[5] - qs[4], cfg.reward,
                                                          cfg.action_scale)[0]), rel=1e-5, abs=1e-7)
        assert np.abs(qs[5] - qs[0]).max() > 1e-3  # the joints did move along the composed action


def test_train_cli_runs_and_resumes(spec, one_grasp, object_cache, tmp_path):
    """The trainer end to end on one env (dummy VecEnv): one PPO iteration, a checkpoint, a resumed
    second iteration continuing the counters, and the exported actor (and the best evaluated one) loads
    into ResidualPolicy."""
    import csv
    import json

    from graspgf_drake.residual.train import main
    obj, s = spec
    ds = one_grasp(obj, s.goal_joints)
    data = dsio.save(ds, tmp_path / "g.npz")
    out = tmp_path / "run"
    common = ["--data", str(data), "--out", str(out), "--cache-dir", str(object_cache), "--n-envs", "1",
              "--vec", "dummy", "--network", "tiny", "--eval-every", "0", "--no-progress", "--holdout-objects", "0"]
    assert main(common + ["--total-steps", "50", "--eval-data", str(data), "--eval-every", "1", "--eval-episodes", "1"]) == 0
    assert (out / "last.zip").exists() and (out / "last.state.pt").exists() and (out / "success.png").exists()
    best = json.loads((out / "best.json").read_text())  # the evaluations at iterations 0 and 1: the better
    assert best["iteration"] in (0, 1) and best["episodes"] == 1
    assert ResidualPolicy.from_checkpoint(out / "best_policy.pt").config.network.points == 64
    # a killed segment: it logged iteration 2 after the checkpoint of iteration 1, then died
    with open(out / "progress.csv", newline="") as f:
        header, first = list(csv.reader(f))
    assert header[-1] == "diverged" and first[-1] == "0"  # no episode ended with a diverged plant
    # a run begun before that column existed: its resume keeps the file's header (no column appended)
    header, first = header[:-1], first[:-1]
    with open(out / "progress.csv", "w", newline="") as f:
        csv.writer(f).writerows([header, first])
    killed = [("2" if h == "iteration" else "-7") for h in header]
    with open(out / "progress.csv", "a", newline="") as f:
        csv.writer(f).writerow(killed)
    assert main(common + ["--total-steps", "100", "--resume"]) == 0
    rows = list(csv.DictReader(open(out / "progress.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2] and int(rows[-1]["timesteps"]) == 100
    assert all(len(r) == len(header) and None not in r for r in rows)
    assert json.loads((out / "run_resume_1.json").read_text())["eval_data"] == str(data)  # the run's own
    assert rows[0] == dict(zip(header, first))  # the kept row untouched, the killed one set aside:
    assert list(csv.reader(open(out / "progress.discarded_after_1.csv"))) == [header, killed]
    pol = ResidualPolicy.from_checkpoint(out / "policy.pt")
    assert pol.config.network.points == 64 and pol.primitive is not None
    # the primitive it learned on travels with it and is the one it loads by default
    from systems.residual_policy import primitive_of
    assert primitive_of(out / "policy.pt") == out / "primitive.pt"
    assert (out / "primitive.pt").read_bytes() == Path(DEFAULT_PRIMITIVE).read_bytes()
    assert primitive_of(tmp_path / "elsewhere" / "policy.pt") == DEFAULT_PRIMITIVE

    # continued from the exported actor alone (a fresh clone has policy.pt, not last.zip): the actor's
    # own weights and std carry over; with the critic warming up the whole run, they stay as they were

    import torch
    out2 = tmp_path / "continued"
    cont = [a if a != str(out) else str(out2) for a in common]
    with pytest.raises(SystemExit):
        main(cont + ["--init-actor", str(out / "policy.pt"), "--resume"])
    with pytest.raises(SystemExit):
        main(cont + ["--init-actor", str(out / "policy.pt"), "--baseline", "ppo"])  # it holds 'full'
    assert main(cont + ["--init-actor", str(out / "policy.pt"), "--total-steps", "50", "--critic-warmup", "50"]) == 0
    a, b = (torch.load(p, weights_only=False)["actor"] for p in (out / "policy.pt", out2 / "policy.pt"))
    own = [k for k in a if k.startswith(("mlp_extractor.actor", "action_net")) or k == "log_std"]
    assert own and all(torch.equal(a[k], b[k]) for k in own)
    run = json.loads((out2 / "run.json").read_text())
    assert run["init_actor"]["num_timesteps"] == 100 and run["primitive"] == str(out / "primitive.pt")


def test_primitive_in_workers_matches_the_batched_one(spec, one_grasp):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from graspgf_drake.residual.config import NETWORKS
    from graspgf_drake.residual.env_wrappers import PrimitiveObsWrapper
    from graspgf_drake.residual.vec_env import ResidualVecEnv
    from systems.grasp_env import GraspEnv
    obj, s = spec
    ds = one_grasp(obj, s.goal_joints)
    cfg = ResidualConfig(network=NETWORKS["tiny"])
    main_env = ResidualVecEnv(DummyVecEnv([lambda: GraspEnv(ds, {OBJ: obj})]), cfg,
                              ResidualPolicy.at_initialisation(ResidualConfig()).primitive)
    work_env = ResidualVecEnv(DummyVecEnv([lambda: PrimitiveObsWrapper(GraspEnv(ds, {OBJ: obj}), str(DEFAULT_PRIMITIVE))]),
                              cfg, None)
    main_env.venv.seed(3)
    work_env.venv.seed(3)  # the same episode in both
    a, b = main_env.reset(), work_env.reset()
    assert work_env.primitive_calls == 0
    np.testing.assert_allclose(a[0, 57:75], b[0, 57:75], atol=1e-4)


def test_a_gated_residual_holds_until_its_start_step_then_acts(spec, tmp_path):
    """start_step (a fixed "when"): the action is 0 before it and the actor's after; at initialisation the
    gated full method is the time-gated primitive, episode for episode. A gated checkpoint keeps its gate;
    ``residual_timed`` puts primitive_timed's gate on an ungated full-method checkpoint."""
    import dataclasses

    from graspgf_drake.residual.sb3_policy import export_actor
    from systems.policies import make_policy
    obj, s = spec
    init = ResidualPolicy.at_initialisation(ResidualConfig())
    res = Recording(init.policy, init.config, init.primitive, start_step=4)
    ep = _run(res, obj, s, ticks=8)
    assert ep.gd.policy_system.calls == 8
    for tick, (ap, a) in enumerate(res.seen):
        np.testing.assert_array_equal(a, 0.0) if tick < 4 else np.testing.assert_allclose(a, np.clip(ap, -1, 1),
                                                                                          atol=1e-6)
    timed = _run(GraspGFPrimitivePolicy(init.primitive.model, start_step=4), obj, s, ticks=8)
    np.testing.assert_allclose(ep.observation().joints, timed.observation().joints, atol=1e-9)
    with pytest.raises(ValueError, match="start_step 50"):
        ResidualPolicy(init.policy, init.config, init.primitive, start_step=50)

    ungated, gated = tmp_path / "ungated.pt", tmp_path / "gated.pt"
    export_actor(init.policy, init.config, ungated)
    export_actor(init.policy, dataclasses.replace(init.config, start_step=7), gated)
    assert make_policy("residual", DEFAULT_PRIMITIVE, residual_checkpoint=ungated).start_step == 0
    assert make_policy("residual_timed", DEFAULT_PRIMITIVE, residual_checkpoint=ungated).start_step == 25
    assert make_policy("residual_timed", DEFAULT_PRIMITIVE, close_steps=10, residual_checkpoint=ungated).start_step == 40
    assert make_policy("residual", DEFAULT_PRIMITIVE, residual_checkpoint=gated).start_step == 7  # its own


def test_hold_until_wrapper_and_the_gated_vec_env(spec, one_grasp):
    """The env plays the ticks before the gate itself: reset returns tick start_step with the fingers where a
    zero action leaves them, the agent decides the rest of the horizon, and a gated config on workers that
    do not hold is refused (it would pay r_sim on the wrong ticks)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from graspgf_drake.residual.config import NETWORKS
    from graspgf_drake.residual.env_wrappers import HoldUntilWrapper
    from graspgf_drake.residual.vec_env import ResidualVecEnv
    from systems.grasp_env import GraspEnv
    obj, s = spec
    ds = one_grasp(obj, s.goal_joints)
    horizon = Scenario().task.horizon
    plain, held = GraspEnv(ds, {OBJ: obj}), HoldUntilWrapper(GraspEnv(ds, {OBJ: obj}), 40)
    o0, _ = plain.reset(seed=5)
    for _ in range(40):
        o_plain, *_ = plain.step(np.zeros(18, np.float32))
    o_held, info = held.reset(seed=5)  # the same episode, its first 40 ticks played inside reset
    assert held.unwrapped.episode.ticks == 40 and info["object"] == OBJ
    np.testing.assert_allclose(o_held["progress"], 40 / horizon)
    for k in ("joints", "wrist_history", "cloud"):
        np.testing.assert_allclose(o_held[k], o_plain[k], atol=1e-9, err_msg=k)
    with pytest.raises(ValueError, match="start_step 50"):
        HoldUntilWrapper(plain, horizon)

    cfg = ResidualConfig(network=NETWORKS["tiny"], start_step=40)
    prim = ResidualPolicy.at_initialisation(ResidualConfig()).primitive
    env = ResidualVecEnv(DummyVecEnv([lambda: HoldUntilWrapper(GraspEnv(ds, {OBJ: obj}), 40)]), cfg, prim)
    env.reset()
    assert env.ticks[0] == 40
    hold = np.concatenate([np.zeros(18), np.zeros(18)])[None]
    decisions, done = 0, False
    while not done:
        _, r, d, info = env.step(hold)
        decisions, done = decisions + 1, bool(d[0])
    assert decisions == horizon - 40 and "is_success" in info[0]
    assert env.ticks[0] == 40  # the next episode begins at the gate too
    with pytest.raises(RuntimeError, match="HoldUntilWrapper"):
        ResidualVecEnv(DummyVecEnv([lambda: GraspEnv(ds, {OBJ: obj})]), cfg, prim).reset()


def test_train_cli_with_a_gate(spec, one_grasp, object_cache, tmp_path):
    """--start-step: the run learns on held workers, its checkpoint keeps the gate and loads gated; an actor
    continued under another gate takes this run's; a gate outside the horizon is a usage error."""
    import json

    from graspgf_drake.residual.train import main
    obj, s = spec
    data = dsio.save(one_grasp(obj, s.goal_joints), tmp_path / "g.npz")
    common = ["--data", str(data), "--cache-dir", str(object_cache), "--n-envs", "1", "--vec", "dummy",
              "--network", "tiny", "--eval-every", "0", "--no-progress", "--holdout-objects", "0", "--n-steps", "5", "--batch-size", "5"]
    assert main(common + ["--out", str(tmp_path / "a"), "--start-step", "45", "--total-steps", "10"]) == 0
    assert json.loads((tmp_path / "a" / "run.json").read_text())["config"]["start_step"] == 45
    assert ResidualPolicy.from_checkpoint(tmp_path / "a" / "policy.pt").start_step == 45
    assert main(common + ["--out", str(tmp_path / "b"), "--init-actor", str(tmp_path / "a" / "policy.pt"),
                          "--start-step", "40", "--total-steps", "10", "--n-steps", "10"]) == 0
    assert ResidualPolicy.from_checkpoint(tmp_path / "b" / "policy.pt").start_step == 40
    with pytest.raises(SystemExit, match="start_step 50"):
        main(common + ["--out", str(tmp_path / "c"), "--start-step", "50"])
