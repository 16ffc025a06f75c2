"""Grasp synthesis: torch FK vs Drake, energy terms on hand-made cases, and a short optimisation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps import energy as E
from graspgf_drake.grasps.hand_kinematics import HandKinematics, matrix_to_quat, matrix_to_rot6d
from graspgf_drake.torch_rotations import quat_to_matrix
from graspgf_drake.grasps.optimizer import (HISTORY_TERMS, SynthesisConfig, sample_initial_poses,
                                            synthesize_grasps)

torch.set_num_threads(1)
TABLE_Z = -0.04           # the 8 cm cylinder below rests on the table


@pytest.fixture(scope="module")
def hand64():
    return HandKinematics(dtype=torch.float64)


@pytest.fixture(scope="module")
def cylinder():
    return trimesh.creation.cylinder(radius=0.03, height=0.08, sections=32)


@pytest.fixture(scope="module")
def field(cylinder):
    return E.ObjectField.from_mesh(cylinder, n_cloud=512, dtype=torch.float64)


def _identity(b):
    return torch.zeros(b, 3, dtype=torch.float64), torch.tensor([[1.0, 0, 0, 0]] * b, dtype=torch.float64)


def test_fk_matches_drake(hand64):
    from pydrake.all import MultibodyPlant, Parser, Quaternion, RigidTransform

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels("models/sdf/shadow_hand.sdf")
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    b = 6
    q = rng.uniform(hd.ACTUATED_LOWER, hd.ACTUATED_UPPER, size=(b, 18))
    pos = rng.normal(size=(b, 3)) * 0.3
    quat = rng.normal(size=(b, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    state = hand64(torch.tensor(pos), torch.tensor(quat), torch.tensor(q))
    worst = 0.0
    for i in range(b):
        plant.SetFreeBodyPose(ctx, plant.GetBodyByName("rh_wrist"), RigidTransform(Quaternion(quat[i]), pos[i]))
        for name, v in zip(hd.FINGER_JOINTS, hd.coupled_full_q(q[i])):   # J1 = J2 set explicitly here
            plant.GetJointByName(name).set_angle(ctx, v)
        for k, link in enumerate(hand64.link_names):
            x = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(link)).GetAsMatrix4()
            worst = max(worst, np.abs(x - state.link_transforms[i, k].numpy()).max())
    assert worst < 1e-5


def test_rotation_inputs_agree(hand64):
    rng = np.random.default_rng(0)
    quat = torch.tensor(rng.normal(size=(4, 4)))
    rot = quat_to_matrix(quat)
    q = torch.tensor(rng.uniform(hd.ACTUATED_LOWER, hd.ACTUATED_UPPER, size=(4, 18)))
    pos = torch.zeros(4, 3, dtype=torch.float64)
    a = hand64(pos, quat, q).contact_points
    b = hand64(pos, matrix_to_rot6d(rot), q).contact_points
    assert torch.allclose(a, b, atol=1e-12)
    back = quat_to_matrix(torch.tensor(matrix_to_quat(rot.numpy())))
    assert torch.allclose(back, rot, atol=1e-9)
    with pytest.raises(ValueError, match="wrist rotation"):
        hand64(pos, torch.zeros(4, 5, dtype=torch.float64), q)
    with pytest.raises(ValueError, match="ACTUATED_JOINTS"):
        hand64(pos, quat, q[:, :17])


def test_contact_candidates_on_hand_surface(hand64):
    pos, quat = _identity(1)
    state = hand64(pos, quat, torch.tensor(hd.open_hand()[None]))
    d = E.hand_sdf(hand64, state, state.contact_points)
    assert d.abs().max() < 1e-8
    # Fingers straight: finger pads face -y (the palm side), as ARCHITECTURE.md says.
    fingers = hand64.contact_finger < 4
    assert (state.contact_normals[0, fingers, 1] < 0).all()


def test_object_field_matches_cylinder(field):
    rng = np.random.default_rng(1)
    p = rng.uniform(-0.06, 0.06, size=(2000, 3))
    r = np.linalg.norm(p[:, :2], axis=1)
    exact = np.where((r > 0.03) | (np.abs(p[:, 2]) > 0.04),
                     np.hypot(np.maximum(r - 0.03, 0), np.maximum(np.abs(p[:, 2]) - 0.04, 0)),
                     np.maximum(r - 0.03, np.abs(p[:, 2]) - 0.04))
    near = np.abs(exact) < 0.01
    got = field.sdf(torch.tensor(p)).numpy()
    # 32-gon cylinder (0.45 mm inside the circle) and trilinear interpolation on a ~2 mm grid.
    assert np.abs(got - exact)[near].max() < 2e-3
    assert np.all(np.sign(got[np.abs(exact) > 3e-3]) == np.sign(exact[np.abs(exact) > 3e-3]))


def test_segment_distance_matches_brute_force():
    g = torch.Generator().manual_seed(0)
    a0, a1, b0, b1 = (torch.randn(200, 3, generator=g, dtype=torch.float64) for _ in range(4))
    s = torch.linspace(0, 1, 401, dtype=torch.float64)
    pa = a0[:, None] + s[None, :, None] * (a1 - a0)[:, None]
    pb = b0[:, None] + s[None, :, None] * (b1 - b0)[:, None]
    brute = (pa[:, :, None] - pb[:, None]).norm(dim=-1).flatten(1).min(dim=1).values
    exact = E.segment_segment_distance(a0, a1, b0, b1)
    assert (exact <= brute + 1e-12).all() and (brute - exact).max() < 1e-2


def test_penetration_zero_far_positive_through(hand64, field):
    q = torch.tensor(hd.open_hand()[None])
    _, quat = _identity(1)
    far = hand64(torch.tensor([[0.5, 0.5, 0.5]], dtype=torch.float64), quat, q)
    assert E.penetration_energy(hand64, far, field).item() == 0.0
    # Palm box centre (0.08 above the wrist) at the object's centre.
    through = hand64(torch.tensor([[0.0, 0.0, -0.08]], dtype=torch.float64), quat, q)
    assert E.penetration_energy(hand64, through, field).item() > 0.1
    # The sparse penetration equals the dense definition.
    dense = (-E.hand_sdf(hand64, through, field.cloud)).clamp_min(0).sum(-1)
    assert torch.allclose(E.hand_penetration(hand64, through, field.cloud), dense)


def test_joint_limit_and_self_penetration_terms(hand64):
    inside = torch.tensor(np.stack([hd.ACTUATED_LOWER, hd.ACTUATED_UPPER, hd.open_hand()]))
    assert (E.joint_limit_energy(hand64, inside) == 0).all()
    over = inside.clone()
    over[0, 0] -= 0.1
    over[1, 5] += 0.2
    assert torch.allclose(E.joint_limit_energy(hand64, over)[:2], torch.tensor([0.1, 0.2], dtype=torch.float64))
    pos, quat = _identity(2)
    q = torch.tensor(np.stack([hd.open_hand()] * 2))
    # FFJ4 > 0 and MFJ4 < 0 swing the first and middle fingers into each other.
    q[1, hd.ACTUATED_JOINTS.index("rh_FFJ4")] = hd.J4_LIMITS[1]
    q[1, hd.ACTUATED_JOINTS.index("rh_MFJ4")] = hd.J4_LIMITS[0]
    spen = E.self_penetration_energy(hand64, hand64(pos, quat, q))
    assert spen[0] == 0 and spen[1] > 1e-3


def test_table_term(hand64):
    pos, quat = _identity(2)
    pos[1, 2] = -0.18       # the wrist capsule reaches 0.062 m below the wrist origin
    state = hand64(pos, quat, torch.tensor(np.stack([hd.open_hand()] * 2)))
    e = E.table_energy(hand64, state, table_z=-0.2)
    assert e[0] == 0 and e[1] > 0


def test_initial_poses_are_reachable(hand64, cylinder):
    cfg = SynthesisConfig()
    pos, rot, q = sample_initial_poses(hand64, cylinder, TABLE_Z, 32, cfg, np.random.default_rng(0))
    assert (pos[:, 2] >= TABLE_Z + cfg.min_wrist_height).all()
    assert (-rot[:, 2, 1] <= cfg.max_approach_up).all()                 # palm never faces up from below
    assert np.allclose(rot.transpose(0, 2, 1) @ rot, np.eye(3), atol=1e-9)
    assert ((q >= hd.ACTUATED_LOWER) & (q <= hd.ACTUATED_UPPER)).all()
    with pytest.raises(RuntimeError, match="reachable"):
        sample_initial_poses(hand64, cylinder, 0.2, 8, dataclasses.replace(cfg, max_init_rounds=2),
                             np.random.default_rng(0))
    plate = trimesh.creation.box((0.15, 0.02, 0.008))   # a fork-like plate lying on the table
    plate.apply_translation([0, 0, TABLE_Z + 0.004])
    with pytest.raises(RuntimeError, match=r"0\.8 cm above it .*too flat"):
        sample_initial_poses(hand64, plate, TABLE_Z, 8, dataclasses.replace(cfg, max_init_rounds=3),
                             np.random.default_rng(0))


@pytest.fixture(scope="module")
def synthesis(cylinder):
    cfg = SynthesisConfig()
    hand = HandKinematics(dtype=cfg.dtype)
    obj = E.ObjectField.from_mesh(cylinder, n_cloud=cfg.n_object_points, dtype=cfg.dtype)
    return synthesize_grasps(cylinder, TABLE_Z, n_candidates=16, n_iters=150, seed=7, config=cfg,
                             hand=hand, obj=obj), hand, obj


def test_optimisation_lowers_energy(synthesis):
    g, _, _ = synthesis
    assert g.history.shape == (150, len(HISTORY_TERMS))
    for k in HISTORY_TERMS:
        assert np.isfinite(g.energies[k]).all() and np.isfinite(g.history[:, HISTORY_TERMS.index(k)]).all()
    assert g.energies["total"].mean() < 0.4 * g.initial_energies["total"].mean()
    assert g.energies["dis"].mean() < 0.5 * g.initial_energies["dis"].mean()
    assert ((g.joints >= hd.ACTUATED_LOWER) & (g.joints <= hd.ACTUATED_UPPER)).all()
    assert np.allclose(np.linalg.norm(g.wrist_quat, axis=1), 1.0)
    assert g.wrist_pose.shape == (16, 7)


def test_deterministic_for_seed(synthesis, cylinder):
    _, hand, obj = synthesis
    runs = [synthesize_grasps(cylinder, TABLE_Z, 8, n_iters=20, seed=s, hand=hand, obj=obj) for s in (1, 1, 2)]
    assert np.array_equal(runs[0].joints, runs[1].joints)
    assert np.array_equal(runs[0].wrist_pos, runs[1].wrist_pos)
    assert np.array_equal(runs[0].history, runs[1].history)
    assert not np.array_equal(runs[0].wrist_pos, runs[2].wrist_pos)


def test_bad_inputs(cylinder):
    with pytest.raises(TypeError, match="trimesh"):
        synthesize_grasps("cylinder", TABLE_Z, 4)
    with pytest.raises(ValueError, match="below the table"):
        synthesize_grasps(cylinder, 0.0, 4)


def test_plots_written(synthesis, tmp_path):
    from graspgf_drake.grasps.plots import plot_contact_sheet, plot_energy_history

    g, _, obj = synthesis
    a = plot_energy_history(g, tmp_path / "energy.png")
    b = plot_contact_sheet(g, obj.cloud.numpy(), tmp_path / "sheet.png", n_show=2)
    assert a.stat().st_size > 10_000 and b.stat().st_size > 10_000
