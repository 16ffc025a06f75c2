"""Tests of graspgf_drake.score: VP SDE, DSM loss (analytic Gaussian case), score network, primitive
action, sampling, checkpoints and exact resume. Small models on one CPU thread."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import dataset as gds
from graspgf_drake.score import checkpoint as ck
from graspgf_drake.score.pointnet2 import PointNet2Config, SAConfig, ball_query, farthest_point_sample
from graspgf_drake.score.primitive import PrimitivePolicy, primitive_action, score_to_action
from graspgf_drake.score.sampling import sample_joints, sample_normalised
from graspgf_drake.score.score_net import ScoreNet, ScoreNetConfig
from graspgf_drake.torch_rotations import quat_to_matrix
from graspgf_drake.score.sde import VPSDE, dsm_loss
from graspgf_drake.score.synthetic import make_dataset, random_quat
from graspgf_drake.score.train import TrainConfig, main, train

torch.set_num_threads(1)

TINY = ScoreNetConfig(
    pointnet=PointNet2Config(n_points=128, sa=(SAConfig(32, 0.04, 8, (16, 32)), SAConfig(8, 0.08, 8, (32, 64))),
                             global_mlp=(64, 128)),
    joint_hidden=64, joint_dim=128, time_dim=64, fusion=(128,))


def _tiny_train_cfg(out, **kw) -> TrainConfig:
    base = dict(out=out, epochs=10_000, batch_size=16, lr=1e-3, ema=0.99, seed=3, device="cpu", checkpoint_every=0,
                progress=False, model=TINY)
    base.update(kw)
    return TrainConfig(**base)


# -- VP SDE --------------------------------------------------------------------------------------
def test_vp_marginal_formulas():
    sde = VPSDE()
    t = torch.tensor([1e-5, 0.005, 0.1, 0.5, 1.0], dtype=torch.float64)
    bmin, bmax = 0.1, 10.0
    mean = torch.exp(-0.25 * t**2 * (bmax - bmin) - 0.5 * t * bmin)
    std = torch.sqrt(1 - torch.exp(-0.5 * t**2 * (bmax - bmin) - t * bmin))
    assert torch.allclose(sde.mean_coeff(t), mean, rtol=1e-12)
    assert torch.allclose(sde.std(t), std, rtol=1e-9)
    assert torch.allclose(sde.mean_coeff(t) ** 2 + sde.std(t) ** 2, torch.ones_like(t))  # variance preserving
    # d log m / dt = -beta(t) / 2 (the drift of the forward SDE).
    h = 1e-6
    dlog = (torch.log(sde.mean_coeff(t + h)) - torch.log(sde.mean_coeff(t - h))) / (2 * h)
    assert torch.allclose(dlog, -0.5 * sde.beta(t), atol=1e-6)
    ts = sde.sample_t(10_000, torch.Generator().manual_seed(0))
    assert ts.min() >= 1e-5 and ts.max() <= 1.0 and abs(float(ts.mean()) - 0.5) < 0.02


# -- DSM loss: data N(mu, s0^2 I) in 18-D ------------------------------------------------------------
D, S0 = 18, 0.2
MU = torch.linspace(-0.5, 0.5, D, dtype=torch.float64)


def _true_score(sde):
    def f(x, t):
        m, s = sde.mean_coeff(t)[:, None], sde.std(t)[:, None]
        return -(x - m * MU) / (m**2 * S0**2 + s**2)
    return f


def _min_loss(sde) -> float:
    """d * E_t[m^2 s0^2 / (m^2 s0^2 + std^2)]: the loss of the true perturbed score (derivation:
    std s* + z = (m^2 s0^2 z - std m s0 e) / v with v = m^2 s0^2 + std^2, whose E|.|^2 per dim is m^2 s0^2 / v)."""
    t = torch.linspace(sde.eps, 1.0, 200_001, dtype=torch.float64)
    m2 = sde.mean_coeff(t) ** 2
    r = m2 * S0**2 / (m2 * S0**2 + sde.std(t) ** 2)
    return D * float(torch.trapezoid(r, t)) / (1.0 - sde.eps)


def _gaussian_data(n, gen):
    return MU + S0 * torch.randn(n, D, generator=gen, dtype=torch.float64)


def test_dsm_loss_of_true_score_is_the_analytic_minimum():
    sde = VPSDE()
    gen = torch.Generator().manual_seed(0)
    x0 = _gaussian_data(400_000, gen)
    lmin = _min_loss(sde)
    l_true = float(dsm_loss(_true_score(sde), x0, sde, gen))
    assert abs(l_true - lmin) < 0.01 * lmin, (l_true, lmin)
    assert abs(float(dsm_loss(lambda x, t: torch.zeros_like(x), x0, sde, gen)) - D) < 0.05  # E|z|^2 = d
    l_off = float(dsm_loss(lambda x, t: 0.7 * _true_score(sde)(x, t), x0, sde, gen))
    assert l_off > lmin * 1.05


class _TinyScore(nn.Module):
    def __init__(self, sde):
        super().__init__()
        self.sde = sde
        self.w = nn.Parameter(torch.randn(16) * 4.0, requires_grad=False)
        self.net = nn.Sequential(nn.Linear(D + 32, 128), nn.SiLU(), nn.Linear(128, 128), nn.SiLU(), nn.Linear(128, D))

    def forward(self, x, t):
        a = t[:, None] * self.w[None] * 2 * math.pi
        return self.net(torch.cat([x, torch.sin(a), torch.cos(a)], -1)) / self.sde.std(t)[:, None]


def test_training_unconditional_model_approaches_minimum():
    torch.manual_seed(0)
    sde = VPSDE()
    model = _TinyScore(sde)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    gen = torch.Generator().manual_seed(1)
    for _ in range(600):
        loss = dsm_loss(lambda x, t: model(x, t), _gaussian_data(512, gen).float(), sde, gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        gen = torch.Generator().manual_seed(2)
        final = float(dsm_loss(lambda x, t: model(x, t), _gaussian_data(100_000, gen).float(), sde, gen))
    lmin = _min_loss(sde)
    assert final >= lmin - 0.02 * lmin
    assert final - lmin < 0.1 * (D - lmin), (final, lmin)  # closes > 90 % of the gap from the zero score


# -- PointNet++ and the score network ------------------------------------------------------------
def test_fps_and_ball_query():
    gen = torch.Generator().manual_seed(0)
    pts = torch.rand(2, 200, 3, generator=gen)
    idx = farthest_point_sample(pts, 16)
    assert idx.shape == (2, 16) and all(len(set(r.tolist())) == 16 for r in idx)
    # The FPS set is spread out: min pairwise distance beats that of 16 random points.
    c = torch.gather(pts, 1, idx[..., None].expand(-1, -1, 3))
    d = torch.cdist(c, c) + torch.eye(16) * 10
    r = pts[:, :16]
    dr = torch.cdist(r, r) + torch.eye(16) * 10
    assert (d.amin((1, 2)) > dr.amin((1, 2))).all()
    nb = ball_query(pts, c, 0.2, 8)
    nbp = torch.gather(pts, 1, nb.reshape(2, -1, 1).expand(-1, -1, 3)).reshape(2, 16, 8, 3)
    assert (torch.linalg.norm(nbp - c[:, :, None], dim=-1) <= 0.2 + 1e-6).all()


def _cond_inputs(b=3, seed=0):
    ds = make_dataset(2, 4, seed=seed)
    cloud = torch.as_tensor(ds.clouds[0])
    pos = torch.as_tensor(ds.wrist_pos[:b], dtype=torch.float32)
    quat = torch.as_tensor(ds.wrist_quat[:b], dtype=torch.float32)
    return ds, cloud, pos, quat


def test_score_net_shapes_and_rigid_invariance():
    torch.manual_seed(0)
    model = ScoreNet(TINY).eval()
    _, cloud, pos, quat = _cond_inputs()
    with torch.no_grad():
        cond = model.encode(cloud[None], pos, quat)
        assert cond.shape == (3, 128)
        s = model(torch.zeros(3, 18), torch.full((3,), 0.5), cond)
        assert s.shape == (3, 18) and torch.isfinite(s).all()
        # Moving cloud and wrist by the same rigid transform leaves the wrist-frame view unchanged.
        q = torch.as_tensor(random_quat(np.random.default_rng(1), 1), dtype=torch.float32)
        R, p = quat_to_matrix(q)[0], torch.tensor([0.3, -0.2, 0.5])
        qw = _quat_mul(q.expand(3, -1), quat)
        cond2 = model.encode((cloud @ R.T + p)[None], pos @ R.T + p, qw)
        assert torch.allclose(cond, cond2, atol=1e-4)
        # ... while another wrist pose changes it.
        assert not torch.allclose(cond, model.encode(cloud[None], pos.flip(0), quat.flip(0)), atol=1e-3)


def _quat_mul(a, b):
    w1, x1, y1, z1 = a.unbind(-1)
    w2, x2, y2, z2 = b.unbind(-1)
    return torch.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def test_primitive_action_range_and_jit_path():
    torch.manual_seed(0)
    model = ScoreNet(TINY).eval()
    ds, cloud, pos, quat = _cond_inputs()
    q = ds.joints[:3]
    a = primitive_action(model, q, ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    assert a.shape == (3, 18) and a.dtype == np.float64
    assert np.allclose(np.abs(a).max(1), 1.0) and np.all(np.abs(a) <= 1.0)
    with torch.no_grad():
        qn = torch.as_tensor(hd.normalise_joints(q), dtype=torch.float32)
        s = model.score(qn, torch.full((3,), 0.005), cloud[None], pos, quat)
    d = s.numpy() * 0.5 * (hd.ACTUATED_UPPER - hd.ACTUATED_LOWER)
    assert np.allclose(a, d / np.abs(d).max(1, keepdims=True), atol=1e-5)
    assert torch.allclose(score_to_action(s), torch.as_tensor(a, dtype=torch.float32), atol=1e-5)
    policy = PrimitivePolicy(model)
    assert np.allclose(policy(q, ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3]), a, atol=1e-5)
    a1 = policy(q[0], ds.clouds[0], ds.wrist_pos[0], ds.wrist_quat[0])
    assert a1.shape == (1, 18) and np.allclose(a1, a[:1], atol=1e-5)
    at = primitive_action(model, torch.as_tensor(q), ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    assert isinstance(at, torch.Tensor) and at.shape == (3, 18)


def test_bad_inputs_raise_clear_errors():
    model = ScoreNet(TINY).eval()
    ds, cloud, pos, quat = _cond_inputs()
    q = ds.joints[:3].copy()
    q[1, 4] = np.nan
    with pytest.raises(ValueError, match="joints_rad.*NaN"):
        primitive_action(model, q, ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    bad_cloud = ds.clouds[0].copy()
    bad_cloud[7, 1] = np.inf
    with pytest.raises(ValueError, match="cloud.*NaN"):
        primitive_action(model, ds.joints[:3], bad_cloud, ds.wrist_pos[:3], ds.wrist_quat[:3])
    with pytest.raises(ValueError, match="wrist_quat.*shape"):
        primitive_action(model, ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3, :3])
    with pytest.raises(ValueError, match="joints_n.*shape"):
        model(torch.zeros(3, 17), torch.ones(3), torch.zeros(3, 128))
    with pytest.raises(ValueError, match="t.*NaN"):
        model(torch.zeros(3, 18), torch.tensor([0.1, float("nan"), 0.2]), torch.zeros(3, 128))
    with pytest.raises(ValueError, match="on meta"):
        model(torch.zeros(3, 18, device="meta"), torch.ones(3), torch.zeros(3, 128))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    torch.manual_seed(0)
    model = ScoreNet(TINY).eval()
    ds, *_ = _cond_inputs()
    a = primitive_action(model, ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    a_cuda = primitive_action(model.cuda(), ds.joints[:3], ds.clouds[0], ds.wrist_pos[:3], ds.wrist_quat[:3])
    assert np.allclose(a, a_cuda, atol=1e-4)


# -- training on a tiny conditional data set -----------------------------------------------------
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    ds = make_dataset(4, 16, seed=0, noise=0.02)
    out = tmp_path_factory.mktemp("score_train")
    res = train(_tiny_train_cfg(out, max_steps=1000, batch_size=32, lr=2e-3, ema=0.95), ds)
    return ds, res


def test_conditional_score_points_towards_the_data(trained):
    ds, res = trained
    model = res.ema_model
    assert np.mean(res.train_losses[-40:]) < 0.5 * np.mean(res.train_losses[:10])
    sde = model.sde
    t = 0.05
    gen = torch.Generator().manual_seed(5)
    j_star = torch.as_tensor(ds.joints_normalised, dtype=torch.float32)
    m, s = float(sde.mean_coeff(torch.tensor(t))), float(sde.std(torch.tensor(t)))
    j = m * j_star + s * torch.randn(j_star.shape, generator=gen)
    with torch.no_grad():
        cond = model.encode(torch.as_tensor(ds.clouds)[ds.object_index], torch.as_tensor(ds.wrist_pos).float(),
                            torch.as_tensor(ds.wrist_quat).float())
        score = model(j, torch.full((len(j),), t), cond)
    cos = torch.nn.functional.cosine_similarity(score, j_star - j, dim=1)
    assert (cos > 0.5).float().mean() > 0.8, cos
    # The condition matters: the score towards another object's grasp is much worse.
    other = torch.roll(j_star, len(ds) // 4, 0)  # every example paired with another object's J*
    cos_other = torch.nn.functional.cosine_similarity(score, other - j, dim=1)
    assert cos.mean() > cos_other.mean() + 0.3


def test_sampling_recovers_the_objects_grasp(trained):
    ds, res = trained
    model = res.ema_model
    centres = np.array([ds.joints_normalised[ds.object_index == k].mean(0) for k in range(4)])
    own, others = [], []
    for k in range(4):
        i = int(np.flatnonzero(ds.object_index == k)[0])
        x = sample_normalised(model, ds.clouds[k], ds.wrist_pos[i], ds.wrist_quat[i], n=8, steps=60, seed=k)
        d = np.linalg.norm(x.numpy()[:, None] - centres[None], axis=-1).mean(0)  # (4,) mean distance per centre
        own.append(d[k])
        others.append(np.delete(d, k).mean())
    # Random joints in (-1, 1)^18 lie ~3.5 from a centre; samples land near their own object's grasp.
    assert np.sum(np.array(own) < 1.0) >= 3, own
    assert np.mean(own) < 0.5 * np.mean(others), (own, others)
    q = sample_joints(model, ds.clouds[0], ds.wrist_pos[0], ds.wrist_quat[0], n=4, steps=20, seed=0, method="sde")
    assert q.shape == (4, 18)
    assert np.all(q >= hd.ACTUATED_LOWER - 1e-9) and np.all(q <= hd.ACTUATED_UPPER + 1e-9)
    q2 = sample_joints(model, ds.clouds[0], ds.wrist_pos[0], ds.wrist_quat[0], n=4, steps=20, seed=0, method="sde")
    assert np.array_equal(q, q2)  # seeded


def test_checkpoint_roundtrip_and_errors(trained, tmp_path):
    ds, res = trained
    model, cfg = ck.load_score_model(res.checkpoint)
    assert cfg == TINY
    x, t, c = torch.zeros(2, 18), torch.full((2,), 0.3), torch.randn(2, 128)
    with torch.no_grad():
        assert torch.equal(model(x, t, c), res.ema_model(x, t, c))
    with pytest.raises(ck.CheckpointError, match="no such checkpoint"):
        ck.load_score_model(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a torch file" * 10)
    with pytest.raises(ck.CheckpointError, match="not a readable torch checkpoint"):
        ck.load_score_model(garbage)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(ck.CheckpointError, match="not a GraspGF score checkpoint"):
        ck.load_score_model(other)
    raw = torch.load(res.checkpoint, weights_only=True)
    raw["format_version"] = 99
    torch.save(raw, tmp_path / "v99.pt")
    with pytest.raises(ck.CheckpointError, match="format_version is 99"):
        ck.load_score_model(tmp_path / "v99.pt")
    raw["format_version"] = ck.FORMAT_VERSION
    raw["config"] = {**raw["config"], "joint_dim": 64}
    torch.save(raw, tmp_path / "shape.pt")
    with pytest.raises(ck.CheckpointError, match="shape mismatches.*joint_mlp"):
        ck.load_score_model(tmp_path / "shape.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(res.checkpoint.read_bytes()[:1000])
    with pytest.raises(ck.CheckpointError, match="not a readable"):
        ck.load_score_model(truncated)


def test_resume_gives_identical_parameters(tmp_path):
    ds = make_dataset(3, 16, seed=1)  # 48 grasps, batch 16: 3 steps per epoch, the "kill" is mid-epoch
    k = 8
    straight = train(_tiny_train_cfg(tmp_path / "a", max_steps=k), ds)
    first = train(_tiny_train_cfg(tmp_path / "b", max_steps=k // 2 + 1), ds)
    assert first.step == k // 2 + 1
    torch.manual_seed(999)  # a fresh process would not share torch's global RNG state either
    resumed = train(_tiny_train_cfg(tmp_path / "b", max_steps=k), ds)
    assert resumed.step == k
    for a, b in zip(straight.model.state_dict().values(), resumed.model.state_dict().values()):
        assert torch.equal(a, b)
    for a, b in zip(straight.ema_model.state_dict().values(), resumed.ema_model.state_dict().values()):
        assert torch.equal(a, b)
    assert straight.train_losses == resumed.train_losses
    # And it really is training: another seed gives other parameters.
    other = train(_tiny_train_cfg(tmp_path / "c", max_steps=k, seed=4), ds)
    assert not torch.equal(other.model.fusion[0].weight, straight.model.fusion[0].weight)


def test_cli_writes_checkpoint_and_plot(tmp_path):
    ds = make_dataset(2, 4, seed=2)
    data = gds.save(ds, tmp_path / "train.npz")
    res = main(["--data", str(data), "--val", str(data), "--out", str(tmp_path / "run"), "--epochs", "1",
                "--batch-size", "4", "--device", "cpu", "--seed", "1"])
    assert res.epoch == 1 and res.step == 2 and len(res.val_losses) == 1
    assert (tmp_path / "run" / "last.pt").is_file() and (tmp_path / "run" / "loss.png").stat().st_size > 1000
    model, cfg = ck.load_score_model(tmp_path / "run" / "last.pt")
    assert cfg == ScoreNetConfig()
    with pytest.raises(SystemExit) as e:  # one line and exit 1 (tests/test_cli_errors.py); --debug raises
        main(["--data", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "run2")])
    assert e.value.code == 1
    with pytest.raises(gds.DatasetError):
        main(["--data", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "run2"), "--debug"])


def test_training_needs_neither_drake_nor_trimesh(tmp_path):
    """A GPU machine with only numpy and torch trains the score network: the data set format and the
    trainer do not import the object library (trimesh) or Drake."""
    import subprocess
    import sys
    data = gds.save(make_dataset(2, 4, seed=2), tmp_path / "train.npz")
    code = ("import sys\n"
            "for m in ('trimesh', 'pydrake', 'manifold3d'): sys.modules[m] = None  # importing them fails\n"
            "from graspgf_drake.score.train import main\n"
            f"main(['--data', {str(data)!r}, '--out', {str(tmp_path / 'run')!r}, '--epochs', '1', "
            "'--batch-size', '4', '--device', 'cpu'])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (tmp_path / "run" / "last.pt").is_file()
