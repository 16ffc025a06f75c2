"""Tests of the released GraspGF score network variant (ScoreNetConfig.released()): the sin/cos
state and its chain rule, the released sizes, checkpoint compatibility with the small network's
files, the primitive's folded trunk and encoder cache, and the object-level validation split."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from graspgf_drake.grasps import dataset as gds
from graspgf_drake.score import checkpoint as ck
from graspgf_drake.score.pointnet2 import PointNet2Config, SAConfig
from graspgf_drake.score.primitive import PrimitivePolicy, primitive_action
from graspgf_drake.score.sampling import sample_joints
from graspgf_drake.score.score_net import (ARCHS, ScoreNet, ScoreNetConfig, arch_config, sincos_chain_rule,
                                           sincos_embed, sincos_to_joints)
from graspgf_drake.score.synthetic import make_dataset
from graspgf_drake.score.train import TrainConfig, main, split_by_object, train

torch.set_num_threads(1)

# The released layout (sin/cos state, object head, re-concatenated condition, ReLU), tiny widths.
TINY_RELEASED = ScoreNetConfig(
    pointnet=PointNet2Config(n_points=128, sa=(SAConfig(32, 0.04, 8, (16, 32)), SAConfig(8, 0.08, 8, (32, 64))),
                             global_mlp=(64, 128), head=(128, 64)),
    joint_hidden=128, joint_dim=128, time_dim=64, fourier_scale=30.0, fusion=(128, 128), fusion2=(128,),
    joint_encoding="sincos36", activation="relu")


# -- the sin/cos state -----------------------------------------------------------------------------
def test_sincos_chain_rule_matches_autograd():
    gen = torch.Generator().manual_seed(0)
    q = (torch.rand(5, 18, generator=gen, dtype=torch.float64) * 2 - 1).requires_grad_(True)
    s = torch.randn(5, 36, generator=gen, dtype=torch.float64)
    x = sincos_embed(q)
    assert x.shape == (5, 36)
    assert torch.allclose(x[:, 0::2], torch.sin(q)) and torch.allclose(x[:, 1::2], torch.cos(q))  # interleaved
    (g,) = torch.autograd.grad((x * s).sum(), q)
    assert torch.allclose(sincos_chain_rule(s, q.detach()), g, atol=1e-12)
    assert torch.allclose(sincos_to_joints(x.detach()), q.detach(), atol=1e-12)


def test_joint_score_of_the_sincos_model_is_the_chain_rule():
    torch.manual_seed(0)
    model = ScoreNet(TINY_RELEASED).eval()
    ds = make_dataset(2, 4, seed=0)
    q = torch.as_tensor(ds.joints_normalised[:3], dtype=torch.float32)
    t = torch.full((3,), 0.005)
    with torch.no_grad():
        cond = model.encode(torch.as_tensor(ds.clouds[:1]), torch.as_tensor(ds.wrist_pos[:3]).float(),
                            torch.as_tensor(ds.wrist_quat[:3]).float())
        s36 = model(model.embed(q), t, cond)
    assert s36.shape == (3, 36)
    qq = q.clone().requires_grad_(True)
    (g,) = torch.autograd.grad((sincos_embed(qq) * s36).sum(), qq)  # d/dq [x(q) . s], s at x(q) held fixed
    with torch.no_grad():
        js = model.joint_score(q, t, cond)
    assert js.shape == (3, 18)
    assert torch.allclose(js, g, rtol=1e-5, atol=1e-4 * float(g.abs().max()))


# -- sizes -------------------------------------------------------------------------------------------
def _linears(seq):
    return [(m.in_features, m.out_features) for m in seq if isinstance(m, torch.nn.Linear)]


def test_released_config_sizes():
    cfg = ScoreNetConfig.released()
    assert arch_config("released") == cfg and arch_config("small") == ScoreNetConfig() == ScoreNetConfig.small()
    assert sorted(ARCHS) == ["fine", "released", "small", "wide"]
    with pytest.raises(ValueError, match="unknown architecture"):
        arch_config("huge")
    assert cfg.pointnet.n_points == 1024
    assert [(s.n_centres, s.radius, s.n_neighbours, s.mlp) for s in cfg.pointnet.sa] == [
        (512, 0.04, 32, (64, 64, 128)), (256, 0.1, 16, (128, 128, 256))]
    torch.manual_seed(0)
    model = ScoreNet(cfg).eval()
    enc = model.encoder
    assert [_linears(m) for m in enc.sa_mlps] == [[(3, 64), (64, 64), (64, 128)], [(131, 128), (128, 128), (128, 256)]]
    assert _linears(enc.global_mlp) == [(259, 256), (256, 512), (512, 1024)]
    assert _linears(enc.head) == [(1024, 1024), (1024, 512)]
    assert _linears(model.joint_mlp) == [(36, 1024), (1024, 1024)]
    assert _linears(model.time_embed.proj) == [(512, 512)] and model.time_embed.W.shape == (256,)
    assert 20 < float(model.time_embed.W.std()) < 40  # Gaussian Fourier scale 30
    assert _linears(model.fusion) == [(2048, 1024), (1024, 1024)]
    assert isinstance(model.fusion[-1], torch.nn.Linear)  # no activation before the condition is re-concatenated
    assert _linears(model.fusion2) == [(2048, 1024), (1024, 36)]
    acts = {type(m) for m in model.modules() if isinstance(m, (torch.nn.ReLU, torch.nn.SiLU))}
    assert acts == {torch.nn.ReLU}
    assert model.cond_dim == 512 and model.state_dim == 36
    assert sum(p.numel() for p in model.parameters()) == 9_010_020
    # Feature sizes on a 1024-point cloud.
    ds = make_dataset(1, 2, seed=0)
    with torch.no_grad():
        cond = model.encode(torch.as_tensor(ds.clouds), torch.as_tensor(ds.wrist_pos[:1]).float(),
                            torch.as_tensor(ds.wrist_quat[:1]).float())
        assert cond.shape == (1, 512)
        q = torch.as_tensor(ds.joints_normalised[:1], dtype=torch.float32)
        assert model.joint_mlp(model.embed(q)).shape == (1, 1024)
        assert model.time_embed(torch.full((1,), 0.005)).shape == (1, 512)
        assert model(model.embed(q), torch.full((1,), 0.005), cond).shape == (1, 36)
    assert ScoreNetConfig.from_dict(cfg.to_dict()) == cfg
    # The small network is unchanged: 1.3 M parameters, 18-D state, no second trunk MLP.
    small = ScoreNet(ScoreNetConfig.small())
    assert small.fusion2 is None and small.state_dim == 18 and small.encoder.head is None
    assert sum(p.numel() for p in small.parameters()) == 1_305_938


def test_wide_config_is_the_small_encoder_under_the_released_trunk():
    cfg = ScoreNetConfig.wide()
    assert arch_config("wide") == cfg and ScoreNetConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.pointnet == ScoreNetConfig.small().pointnet and cfg.joint_encoding == "raw"
    torch.manual_seed(0)
    model = ScoreNet(cfg).eval()
    small = ScoreNet(ScoreNetConfig.small())
    assert [_linears(m) for m in model.encoder.sa_mlps] == [_linears(m) for m in small.encoder.sa_mlps]
    assert _linears(model.joint_mlp) == [(18, 1024), (1024, 1024)]
    assert _linears(model.fusion) == [(2048, 1024), (1024, 1024)]
    assert _linears(model.fusion2) == [(2048, 1024), (1024, 18)]  # the condition (object 512 + time 512) again
    assert {type(m) for m in model.modules() if isinstance(m, (torch.nn.ReLU, torch.nn.SiLU))} == {
        torch.nn.ReLU, torch.nn.SiLU}  # ReLU in the encoder only, as in the small network
    assert model.state_dim == 18 and sum(p.numel() for p in model.parameters()) == 6_776_402
    # The primitive's fast path (folded trunk, TorchScript) gives the plain network's a^p.
    ds = make_dataset(2, 8, seed=1)
    a = primitive_action(model, ds.joints[:4], ds.clouds[0], ds.wrist_pos[:4], ds.wrist_quat[:4])
    for jit in (False, True):
        np.testing.assert_allclose(PrimitivePolicy(model, jit=jit)(ds.joints[:4], ds.clouds[0], ds.wrist_pos[:4],
                                                                    ds.wrist_quat[:4]), a, atol=1e-5)


def test_fine_config_doubles_the_encoders_centres_only():
    cfg, small = ScoreNetConfig.fine(), ScoreNetConfig.small()
    assert arch_config("fine") == cfg and ScoreNetConfig.from_dict(cfg.to_dict()) == cfg
    assert [(s.n_centres, s.n_neighbours, s.mlp) for s in cfg.pointnet.sa] == [
        (2 * s.n_centres, s.n_neighbours, s.mlp) for s in small.pointnet.sa]
    assert dataclasses.replace(cfg, pointnet=small.pointnet) == small  # nothing else differs
    torch.manual_seed(0)
    model = ScoreNet(cfg).eval()
    assert sum(p.numel() for p in model.parameters()) == 1_305_938  # centres add no weights
    ds = make_dataset(2, 8, seed=1)
    a = primitive_action(model, ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    np.testing.assert_allclose(PrimitivePolicy(model)(ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3],
                                                      ds.wrist_quat[:3]), a, atol=1e-5)


# -- checkpoints ---------------------------------------------------------------------------------------
# a^p of checkpoints/graspgf_primitive.pt (committed before the released variant existed) for
# make_dataset(2, 4, seed=7), rows 0 and 5, cloud 0; recorded with the code of commit 705e95f.
OLD_AP = np.array([
    [-0.22757, -0.529435, -0.422431, 0.087699, -0.948457, 0.124596, 0.020105, -0.856356, 0.300074,
     -0.086483, -0.030492, -1., -0.636785, 0.237434, 0.221851, 0.027725, 0.647215, 0.093615],
    [0.042204, -0.693732, 0.051543, -0.211209, -0.536783, -0.077763, 0.031363, -0.329784, 0.035772,
     0.015045, -0.06039, -0.595366, 0.035854, -1., 0.445357, -0.0513, -0.192389, -0.60874]])


def test_old_checkpoint_loads_and_gives_the_same_primitive():
    # the 2026-12-13 primitive, saved before the architecture variants existed (now kept beside the
    # residual policy trained on it; checkpoints/README.md)
    path = "checkpoints/residual_28k/primitive.pt"
    raw = torch.load(path, weights_only=True)
    assert "fusion2" not in raw["config"] and "head" not in raw["config"]["pointnet"]  # an old-format config
    model, cfg = ck.load_score_model(path)
    assert cfg == ScoreNetConfig.small()
    ds = make_dataset(2, 4, seed=7)
    a = primitive_action(model, ds.joints, ds.clouds[0], ds.wrist_pos, ds.wrist_quat)
    np.testing.assert_allclose(a[[0, 5]], OLD_AP, atol=2e-6)
    policy = PrimitivePolicy(model)
    for i in (0, 5):
        np.testing.assert_allclose(policy(ds.joints[i], ds.clouds[0], ds.wrist_pos[i], ds.wrist_quat[i])[0],
                                   OLD_AP[i // 5], atol=2e-6)


def test_released_layout_trains_saves_and_loads(tmp_path):
    ds = make_dataset(4, 16, seed=0, noise=0.02)
    cfg = TrainConfig(out=tmp_path / "run", epochs=10_000, batch_size=32, lr=2e-3, ema=0.95, seed=3, device="cpu",
                      checkpoint_every=0, progress=False, model=TINY_RELEASED, max_steps=300)
    res = train(cfg, ds)
    assert np.mean(res.train_losses[-30:]) < 0.5 * np.mean(res.train_losses[:10])  # DSM in the 36-D state falls
    model, loaded_cfg = ck.load_score_model(res.checkpoint)
    assert loaded_cfg == TINY_RELEASED
    x, t, c = torch.zeros(2, 36), torch.full((2,), 0.3), torch.randn(2, 64)
    with torch.no_grad():
        assert torch.equal(model(x, t, c), res.ema_model(x, t, c))
    q = sample_joints(model, ds.clouds[0], ds.wrist_pos[0], ds.wrist_quat[0], n=3, steps=20, seed=0)
    assert q.shape == (3, 18) and np.all(np.isfinite(q))
    # The full released network goes through the same file format (config in the checkpoint).
    torch.manual_seed(0)
    big = ScoreNet(ScoreNetConfig.released())
    p = ck.save_checkpoint({"config": big.cfg.to_dict(), "model": big.state_dict()}, tmp_path / "released.pt")
    big2, cfg2 = ck.load_score_model(p)
    assert cfg2 == ScoreNetConfig.released()
    assert all(torch.equal(a, b) for a, b in zip(big.state_dict().values(), big2.state_dict().values()))


# -- the primitive policy path ---------------------------------------------------------------------
def test_policy_folded_trunk_and_encoder_cache():
    torch.manual_seed(0)
    model = ScoreNet(TINY_RELEASED).eval()
    ds = make_dataset(2, 8, seed=1)
    a = primitive_action(model, ds.joints[:4], ds.clouds[0], ds.wrist_pos[:4], ds.wrist_quat[:4])
    assert np.allclose(np.abs(a).max(1), 1.0)
    for jit in (False, True):
        pol = PrimitivePolicy(model, jit=jit)
        np.testing.assert_allclose(pol(ds.joints[:4], ds.clouds[0], ds.wrist_pos[:4], ds.wrist_quat[:4]), a, atol=1e-5)
        np.testing.assert_allclose(pol(ds.joints[1], ds.clouds[0], ds.wrist_pos[1], ds.wrist_quat[1]), a[1:2],
                                   atol=1e-5)
    # Tolerance 0: every new pose is a miss, so results are exact.
    exact = PrimitivePolicy(model, encoder_cache=(0.0, 0.0))
    for i in range(4):
        np.testing.assert_allclose(exact(ds.joints[i], ds.clouds[0], ds.wrist_pos[i], ds.wrist_quat[i]), a[i:i + 1],
                                   atol=1e-5)
    assert exact.misses == 4 and exact.hits == 0
    # A pose within tolerance reuses the encoding of the cached pose (joints still change).
    cached = PrimitivePolicy(model, encoder_cache=(0.005, np.deg2rad(2.0)))
    cached(ds.joints[0], ds.clouds[0], ds.wrist_pos[0], ds.wrist_quat[0])
    moved = ds.wrist_pos[0] + np.array([0.003, 0.0, 0.0])
    got = cached(ds.joints[1], ds.clouds[0], moved, ds.wrist_quat[0])
    want = primitive_action(model, ds.joints[1], ds.clouds[0], ds.wrist_pos[0], ds.wrist_quat[0])
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert (cached.hits, cached.misses) == (1, 1)
    cached(ds.joints[1], ds.clouds[0], ds.wrist_pos[0] + np.array([0.01, 0.0, 0.0]), ds.wrist_quat[0])  # too far
    cached(ds.joints[1], ds.clouds[1], ds.wrist_pos[0], ds.wrist_quat[0])                                # other cloud
    assert (cached.hits, cached.misses) == (1, 3)
    cached.reset_cache()
    cached(ds.joints[1], ds.clouds[1], ds.wrist_pos[0], ds.wrist_quat[0])
    assert cached.misses == 4
    with pytest.raises(ValueError, match="encoder_cache"):
        PrimitivePolicy(model, encoder_cache=(-1.0, 0.1))


# -- validation split by object ----------------------------------------------------------------------------
def test_split_by_object_has_no_object_in_both_sets(tmp_path):
    ds = make_dataset(10, 5, seed=4)
    tr, va = split_by_object(ds, 0.3, seed=2)
    assert len(va.object_names) == 3 and len(tr.object_names) == 7
    assert not set(tr.object_names) & set(va.object_names)
    assert set(tr.object_names) | set(va.object_names) == set(ds.object_names)
    assert len(tr) + len(va) == len(ds)
    for part in (tr, va):  # every grasp keeps its own object's cloud and data
        for i in range(len(part)):
            name = part.object_names[part.object_index[i]]
            k = int(np.flatnonzero(ds.object_names == name)[0])
            j = np.flatnonzero((ds.object_index == k) & np.all(ds.joints == part.joints[i], axis=1))
            assert len(j) == 1 and np.array_equal(part.clouds[part.object_index[i]], ds.clouds[k])
    tr2, va2 = split_by_object(ds, 0.3, seed=2)
    assert list(va2.object_names) == list(va.object_names)  # seeded
    assert len(split_by_object(ds, 0.0)[1]) == 0
    assert len(split_by_object(make_dataset(2, 3), 0.01)[1].object_names) == 1  # at least one object...
    assert len(split_by_object(make_dataset(1, 3), 0.5)[1]) == 0                # ...never all of them
    # The CLI holds out by object when no --val is given, and says which.
    data = gds.save(ds, tmp_path / "train.npz")
    res = main(["--data", str(data), "--out", str(tmp_path / "run"), "--epochs", "1", "--batch-size", "8",
                "--device", "cpu", "--val-fraction", "0.2"])
    split = json.loads((tmp_path / "run" / "split.json").read_text())
    assert len(split["val_objects"]) == 2 and not set(split["val_objects"]) & set(split["train_objects"])
    assert split["train_grasps"] == 40 and len(res.val_losses) == 1


def test_policy_bf16_encoder_is_close():
    torch.manual_seed(0)
    model = ScoreNet(TINY_RELEASED).eval()
    ds = make_dataset(2, 8, seed=1)
    exact = PrimitivePolicy(model)(ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    pol = PrimitivePolicy(model, encoder_bf16=True)
    for a in (pol(ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3]),
              np.concatenate([pol(ds.joints[i], ds.clouds[0], ds.wrist_pos[i], ds.wrist_quat[i]) for i in range(3)])):
        cos = np.sum(a * exact, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(exact, axis=1)
        assert a.shape == (3, 18) and np.all(cos > 0.99), cos
    assert next(model.encoder.parameters()).dtype == torch.float32  # the model itself is untouched
