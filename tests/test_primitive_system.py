"""The GraspGF primitive as a policy and a Drake system: tick-rate evaluation, batching, checkpoints."""

import numpy as np
import pytest
import torch

from graspgf_drake import hand_description as hd
from graspgf_drake.scenario import Scenario
from graspgf_drake.score.checkpoint import CheckpointError, export_inference_checkpoint, save_checkpoint
from graspgf_drake.score.score_net import ScoreNet, ScoreNetConfig
from graspgf_drake.task.spec import EpisodeSpec
from systems.episode import GraspEpisode
from systems.graspgf_primitive import GraspGFPrimitivePolicy


@pytest.fixture(scope="module")
def policy():
    torch.manual_seed(0)
    return GraspGFPrimitivePolicy(ScoreNet(ScoreNetConfig()).eval())


def _cloud(seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(1024, 3))
    return 0.03 * v / np.linalg.norm(v, axis=1, keepdims=True) + np.array([0, 0, 0.05])


def test_primitive_runs_once_per_tick_not_per_plant_step(policy):
    pose = np.array([0, -0.12, 0.06, 0.7071068, 0.7071068, 0, 0])
    ep = GraspEpisode(Scenario(), None, policy=policy)
    ep.reset(EpisodeSpec(object_pose=np.array([0, 0, 0.05, 1, 0, 0, 0.0]), trajectory=np.stack([pose, pose]),
                         cloud=_cloud()))
    for _ in range(6):
        ep.step()
    # 6 ticks of 25 ms = 150 plant steps of 1 ms; the policy ran at the ticks only.
    assert ep.gd.policy_system.calls == 6
    # a^p comes from its own system's port (the residual policy's seam), also once per tick.
    assert ep.gd.policy.primitive_system is not None and ep.gd.policy.primitive_system.calls == 6
    assert ep.diagram.GetSubsystemByName("policy").HasInputPort("primitive_action")
    a = policy(ep.observation())
    assert a.shape == (18,) and np.max(np.abs(a)) == pytest.approx(1.0)


def test_batched_primitive_matches_single_calls(policy):
    rng = np.random.default_rng(1)
    joints = rng.uniform(hd.ACTUATED_LOWER, hd.ACTUATED_UPPER, size=(3, 18))
    clouds = np.stack([_cloud(k) for k in range(3)])
    poses = np.tile([0, -0.12, 0.06, 1, 0, 0, 0.0], (3, 1))
    poses[:, 0] = [0.0, 0.01, 0.02]
    batch = policy.batch(joints, clouds, poses)
    single = np.stack([np.asarray(policy.primitive(joints[i], clouds[i], poses[i, :3], poses[i, 3:])).reshape(-1)
                       for i in range(3)])
    np.testing.assert_allclose(batch, single, atol=1e-4)


def test_timed_primitive_waits(policy):
    timed = GraspGFPrimitivePolicy(policy.model, start_step=25)
    from graspgf_drake.task.observation import Observation
    obs = Observation(joints=hd.open_hand(), underactuated=np.zeros(4), targets=hd.open_hand(),
                      wrist_pose=np.array([0, -0.1, 0.06, 1, 0, 0, 0.0]), wrist_history=np.zeros((5, 7)),
                      cloud=_cloud(), step=3)
    assert np.all(timed(obs) == 0)
    obs.step = 30
    assert np.max(np.abs(timed(obs))) == pytest.approx(1.0)


def test_near_primitive_waits_until_the_wrist_is_near_the_cloud(policy):
    """primitive_near: 0 while the wrist is farther than near_distance from the nearest cloud point, a^p once
    it is nearer (whatever the tick); a bad distance is refused; make_policy gives the default distance."""
    from graspgf_drake.task.observation import Observation
    from systems.policies import NEAR_DISTANCE, make_policy
    near = GraspGFPrimitivePolicy(policy.model, near_distance=0.10)
    cloud = _cloud()  # a 3 cm sphere around (0, 0, 0.05): its nearest point to (0, -y, 0.05) is 0.03 m closer
    obs = Observation(joints=hd.open_hand(), underactuated=np.zeros(4), targets=hd.open_hand(),
                      wrist_pose=np.array([0, -0.14, 0.05, 1, 0, 0, 0.0]), wrist_history=np.zeros((5, 7)),
                      cloud=cloud, step=40)
    assert near.holds(obs) and np.all(near(obs) == 0)          # ~0.11 m from the surface, at tick 40
    obs.wrist_pose = np.array([0, -0.12, 0.05, 1, 0, 0, 0.0])   # ~0.09 m
    obs.step = 2
    assert not near.holds(obs) and np.max(np.abs(near(obs))) == pytest.approx(1.0)
    np.testing.assert_allclose(near(obs), policy(obs))           # then exactly a^p
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="near_distance"):
            GraspGFPrimitivePolicy(policy.model, near_distance=bad)
    assert make_policy("primitive_near", None).near_distance == NEAR_DISTANCE
    assert make_policy("primitive_near", None, near_distance=0.2).near_distance == 0.2


def test_thumb_later_holds_only_the_thumb_until_its_tick(policy):
    """primitive_timed with thumb_close_steps: before the gate nothing moves; between the gate and the thumb's
    tick a^p for the 13 finger joints and 0 for the thumb's five; after it, all of a^p."""
    from graspgf_drake.task.observation import Observation
    from systems.graspgf_primitive import THUMB
    from systems.policies import make_policy
    assert THUMB.sum() == 5 and all(j.startswith("rh_TH") for j, t in zip(hd.ACTUATED_JOINTS, THUMB) if t)
    late = GraspGFPrimitivePolicy(policy.model, start_step=25, thumb_start_step=35)
    obs = Observation(joints=hd.open_hand(), underactuated=np.zeros(4), targets=hd.open_hand(),
                      wrist_pose=np.array([0, -0.1, 0.06, 1, 0, 0, 0.0]), wrist_history=np.zeros((5, 7)),
                      cloud=_cloud(), step=10)
    assert np.all(late(obs) == 0)
    obs.step = 30
    full = policy(obs)
    np.testing.assert_allclose(late(obs)[~THUMB], full[~THUMB])
    assert np.all(late(obs)[THUMB] == 0) and np.any(full[THUMB] != 0)
    obs.step = 40
    np.testing.assert_allclose(late(obs), full)
    with pytest.raises(ValueError, match="before start_step"):
        GraspGFPrimitivePolicy(policy.model, start_step=25, thumb_start_step=20)
    assert make_policy("primitive_timed", None, thumb_close_steps=10).thumb_start_step == 40
    assert make_policy("primitive_timed", None).thumb_start_step is None


def test_exported_checkpoint_is_small_and_loads(policy, tmp_path):
    model = policy.model
    src = save_checkpoint({"config": model.cfg.to_dict() if hasattr(model, "cfg") else ScoreNetConfig().to_dict(),
                           "model": model.state_dict(), "ema": model.state_dict()}, tmp_path / "last.pt")
    dst = export_inference_checkpoint(src, tmp_path / "small.pt")
    assert dst.stat().st_size < 0.6 * src.stat().st_size
    loaded = GraspGFPrimitivePolicy.from_checkpoint(dst)
    q = hd.open_hand()
    a0 = np.asarray(policy.primitive(q, _cloud(), np.array([0, -0.1, 0.06]), np.array([1, 0, 0, 0.0])))
    a1 = np.asarray(loaded.primitive(q, _cloud(), np.array([0, -0.1, 0.06]), np.array([1, 0, 0, 0.0])))
    np.testing.assert_allclose(a0, a1, atol=2e-2)  # fp16 storage
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="bad.pt"):
        GraspGFPrimitivePolicy.from_checkpoint(bad)
