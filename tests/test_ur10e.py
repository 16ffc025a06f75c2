"""UR10e: the SDF equals its DH description, IK, and differential-IK wrist tracking in a SAP plant."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, LogVectorOutput

from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.arm.kinematics import WristIKError, arm_kinematics, solve_wrist_ik
from graspgf_drake.poses import as_rigid_transform, pose_from_rigid_transform, rotation_angle
from systems.wrist_tracking import WristDifferentialIK

DOWN = RotationMatrix.MakeXRotation(np.pi)  # fingers (+z of rh_wrist) pointing at the table


def _arm_plant(X_WB=None, payload_kg: float | None = None):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, discrete_contact_approximation="sap"), builder)
    arm = ur.add_ur10e(plant, Parser(plant), ur.DEFAULT_BASE_POSE if X_WB is None else X_WB)
    if payload_kg is not None:  # a stand-in for the hand: a box 10 cm out along the tool axis
        inst = plant.AddModelInstance("payload")
        body = plant.AddRigidBody("payload", inst, SpatialInertia.SolidBoxWithMass(payload_kg, 0.1, 0.04, 0.2))
        plant.WeldFrames(plant.GetFrameByName(ur.HAND_MOUNT_FRAME, arm), body.body_frame(),
                         RigidTransform([0.0, 0.0, 0.1]))
    plant.Finalize()
    return builder, plant, arm


def test_committed_sdf_matches_description():
    assert ur.ur10e_sdf_path().read_text() == ur.ur10e_sdf(), \
        "models/sdf/ur10e.sdf is stale: run `python -m graspgf_drake.model_writer`"


def test_parsed_joints_limits_masses_and_gains():
    _, plant, arm = _arm_plant(X_WB=RigidTransform())
    joints = [plant.get_joint(i) for i in plant.GetJointIndices(arm) if plant.get_joint(i).num_positions() == 1]
    assert tuple(j.name() for j in joints) == ur.JOINT_NAMES
    np.testing.assert_allclose([j.position_lower_limits()[0] for j in joints], ur.POSITION_LOWER, atol=1e-8)
    np.testing.assert_allclose([j.position_upper_limits()[0] for j in joints], ur.POSITION_UPPER, atol=1e-8)
    np.testing.assert_allclose([j.velocity_upper_limits()[0] for j in joints], np.deg2rad([120] * 3 + [180] * 3),
                               atol=1e-8)
    np.testing.assert_allclose(ur.POSITION_UPPER[2], np.pi)
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices(arm)]
    assert [a.joint().name() for a in actuators] == list(ur.JOINT_NAMES)
    np.testing.assert_allclose([a.effort_limit() for a in actuators], [330, 330, 150, 56, 56, 56])
    assert all(a.has_controller() for a in actuators)
    np.testing.assert_allclose([a.get_controller_gains().p for a in actuators], ur.PD_KP)
    masses = [plant.GetBodyByName(n, arm).default_mass() for n in ur.LINK_NAMES]
    np.testing.assert_allclose(masses, [4.0, 7.778, 12.93, 3.87, 1.96, 1.96, 0.202])
    np.testing.assert_allclose(plant.GetBodyByName(ur.ADAPTER_LINK, arm).default_mass(), 0.2)
    for n in ur.LINK_NAMES[1:]:
        assert plant.GetBodyByName(n, arm).default_spatial_inertia().IsPhysicallyValid(), n
    assert not plant.is_gravity_enabled(arm)
    assert plant.get_desired_state_input_port(arm).size() == 12


def test_drake_fk_matches_dh_table():
    _, plant, arm = _arm_plant(X_WB=RigidTransform())
    ctx = plant.CreateDefaultContext()
    base, tool0 = plant.GetFrameByName(ur.BASE_LINK, arm), plant.GetFrameByName(ur.TOOL0_FRAME, arm)
    rng = np.random.default_rng(0)
    configs = [np.zeros(6), ur.HOME_POSITIONS] + [rng.uniform(-np.pi, np.pi, 6) for _ in range(6)]
    for q in configs:
        plant.SetPositions(ctx, arm, q)
        X = plant.CalcRelativeTransform(ctx, base, tool0)
        T = ur.dh_forward_kinematics(q)
        assert np.linalg.norm(X.translation() - T[:3, 3]) < 1e-6, q
        assert rotation_angle(X.rotation(), RotationMatrix(T[:3, :3])) < 1e-6, q
    # Zero configuration: the arm stretched along -x of the base at the shoulder height (UR's DH zero).
    np.testing.assert_allclose(ur.dh_forward_kinematics(np.zeros(6))[:3, 3],
                               [-0.6127 - 0.57155, -0.17415 - 0.11655, 0.1807 - 0.11985], atol=1e-9)
    # The hand mount is 5 cm out of the flange along tool0's +z, with tool0's orientation.
    plant.SetPositions(ctx, arm, configs[-1])
    X_tm = plant.CalcRelativeTransform(ctx, tool0, plant.GetFrameByName(ur.HAND_MOUNT_FRAME, arm))
    np.testing.assert_allclose(X_tm.GetAsMatrix4(), RigidTransform([0, 0, ur.ADAPTER_LENGTH]).GetAsMatrix4(),
                               atol=1e-12)


def test_dh_forward_kinematics_rejects_bad_input():
    with pytest.raises(ValueError, match="6 finite"):
        ur.dh_forward_kinematics(np.zeros(5))
    with pytest.raises(ValueError, match="7 finite"):
        as_rigid_transform([0, 0, 0, 1])


def test_ik_round_trip_and_unreachable_pose():
    kin = arm_kinematics()
    rng = np.random.default_rng(1)
    for _ in range(3):
        q_true = ur.HOME_POSITIONS + rng.uniform(-0.3, 0.3, 6)
        X = kin.wrist_pose(q_true)
        q = solve_wrist_ik(pose_from_rigid_transform(X), ur.DEFAULT_BASE_POSE, q_seed=q_true + 0.05)
        X_sol = kin.wrist_pose(q)
        assert np.linalg.norm(X_sol.translation() - X.translation()) < 2e-4
        assert rotation_angle(X_sol.rotation(), X.rotation()) < 2e-3
        assert np.all(q >= ur.POSITION_LOWER) and np.all(q <= ur.POSITION_UPPER)
    with pytest.raises(WristIKError, match="reach"):  # 3.3 m from the shoulder
        solve_wrist_ik(RigidTransform(DOWN, [0.0, 2.5, 0.3]))
    # Inside the reach sphere but with the fingers pointing back at the shoulder: the wrist would
    # have to be 1.4 m out, so the solver itself must fail on every seed.
    with pytest.raises(WristIKError, match="no UR10e configuration"):
        solve_wrist_ik(RigidTransform(RotationMatrix.MakeXRotation(np.pi / 2), kin.shoulder_W + [0.0, 1.25, 0.0]))
    with pytest.raises(ValueError, match="q_seed"):
        solve_wrist_ik(RigidTransform(DOWN, [0.0, 0.0, 0.3]), q_seed=np.zeros(3))


def _positioning_sigma(q) -> float:
    """Smallest singular value of d(wrist-1 joint origin)/d(q1..q3): ~0 at shoulder/elbow singularities."""
    def p3(q):
        T = np.eye(4)
        for i in range(3):
            T = T @ ur.dh_transform(q[i], ur.DH_D[i], ur.DH_A[i], ur.DH_ALPHA[i])
        return T[:3, 3]
    e = 1e-6 * np.eye(6)
    J = np.column_stack([(p3(q + e[i]) - p3(q - e[i])) / 2e-6 for i in range(3)])
    return float(np.linalg.svd(J, compute_uv=False).min())


def _approach_rotations():
    out = [RotationMatrix.MakeZRotation(np.deg2rad(yaw)) @ DOWN for yaw in (-90, 0, 90)]
    for d in ([0, 1, 0], [1, 0, 0], [-1, 0, 0]):  # from the side, palm (-y) facing down
        z, y = np.array(d, float), np.array([0.0, 0.0, 1.0])
        out.append(RotationMatrix(np.column_stack([np.cross(y, z), y, z])))
    return out


def test_default_base_workspace():
    """Wrist poses over the table reach IK on the elbow-up branch, far from shoulder/elbow singularities."""
    X_WB = as_rigid_transform(ur.DEFAULT_BASE_POSE)
    for R, x, y, z in itertools.product(_approach_rotations(), (-0.2, 0.2), (-0.2, 0.2), (0.1, 0.35)):
        q = solve_wrist_ik(RigidTransform(R, [x, y, z]))
        assert _positioning_sigma(q) > 0.2, (x, y, z, q)
        assert abs(np.sin(q[2])) > 0.4, ("elbow nearly straight", x, y, z, q)
        # every joint origin stays above the table top
        T = X_WB.GetAsMatrix4()
        for i in range(6):
            T = T @ ur.dh_transform(q[i], ur.DH_D[i], ur.DH_A[i], ur.DH_ALPHA[i])
            assert T[2, 3] > 0.05, (i, x, y, z, q)


class _PathSource(LeafSystem):
    """A 20 cm straight line plus a 30 deg rotation over ``duration`` (minimum-jerk timing)."""

    def __init__(self, X0: RigidTransform, dp, axis, angle, duration):
        super().__init__()
        self.X0, self.dp, self.axis, self.angle, self.duration = X0, np.asarray(dp), axis, angle, duration
        self.DeclareVectorOutputPort("wrist_pose", 7,
                                     lambda c, out: out.SetFromVector(pose_from_rigid_transform(self.at(c.get_time()))))

    def at(self, t: float) -> RigidTransform:
        s = np.clip(t / self.duration, 0.0, 1.0)
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        R = self.X0.rotation() @ RotationMatrix(AngleAxis(self.angle * s, self.axis))
        return RigidTransform(R, self.X0.translation() + s * self.dp)


def _tracking_run(X0, dp, axis, duration=1.25, t_end=1.5):
    builder, plant, arm = _arm_plant(payload_kg=1.0)
    tracker = builder.AddSystem(WristDifferentialIK(ur.DEFAULT_BASE_POSE))
    src = builder.AddSystem(_PathSource(X0, dp, np.asarray(axis) / np.linalg.norm(axis), np.deg2rad(30), duration))
    demux = builder.AddSystem(Demultiplexer([6, 6]))
    builder.Connect(src.get_output_port(), tracker.GetInputPort("wrist_pose_desired"))
    builder.Connect(plant.get_state_output_port(arm), demux.get_input_port())
    builder.Connect(demux.get_output_port(0), tracker.GetInputPort("arm_position_measured"))
    builder.Connect(tracker.GetOutputPort("arm_desired_state"), plant.get_desired_state_input_port(arm))
    log = LogVectorOutput(tracker.GetOutputPort("arm_desired_state"), builder)
    sim = Simulator(builder.Build())
    plant_ctx = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetPositions(plant_ctx, arm, solve_wrist_ik(src.at(0.0), ur.DEFAULT_BASE_POSE))
    sim.Initialize()
    mount = plant.GetFrameByName(ur.HAND_MOUNT_FRAME, arm)
    pos_err, ang_err = [], []
    wall = time.perf_counter()
    for k in range(1, int(round(t_end / 0.025)) + 1):
        sim.AdvanceTo(0.025 * k)
        X, X_d = mount.CalcPoseInWorld(plant_ctx), src.at(0.025 * k)
        pos_err.append(np.linalg.norm(X.translation() - X_d.translation()))
        ang_err.append(rotation_angle(X.rotation(), X_d.rotation()))
    wall = (time.perf_counter() - wall) / t_end
    v_cmd = log.FindLog(sim.get_context()).data()[6:]
    return np.array(pos_err), np.array(ang_err), v_cmd, wall, tracker


@pytest.mark.parametrize("start, dp, axis", [
    ([-0.1, -0.05, 0.3], [0.12, 0.1, -0.12], [1.0, 1.0, 0.0]),  # from above, diagonal descent
    ([0.0, -0.3, 0.15], [0.0, 0.2, 0.0], [0.0, 0.0, 1.0]),     # side approach towards the object
])
def test_wrist_tracking_follows_path_within_velocity_limits(start, dp, axis):
    dp = 0.2 * np.asarray(dp) / np.linalg.norm(dp)
    R0 = DOWN if start[2] > 0.2 else _approach_rotations()[3]
    pos_err, ang_err, v_cmd, wall, tracker = _tracking_run(RigidTransform(R0, start), dp, axis)
    print(f"tracking: max {pos_err.max() * 1e3:.2f} mm, rms {np.sqrt(np.mean(pos_err**2)) * 1e3:.2f} mm, "
          f"max angle {np.rad2deg(ang_err.max()):.3f} deg, wall {wall:.3f} s per simulated s")
    assert pos_err.max() < 0.01
    assert ang_err.max() < np.deg2rad(2.0)
    assert np.all(np.abs(v_cmd) <= ur.VELOCITY_LIMITS[:, None] + 1e-9)
    assert tracker.num_failed_solves == 0


def test_velocity_limits_bind_on_a_step_target():
    """A 30 cm jump of the target: the commanded velocity saturates at, and never exceeds, the limits."""
    kin = arm_kinematics()
    q0 = ur.HOME_POSITIONS
    X_home = kin.wrist_pose(q0)
    X_goal = RigidTransform(X_home.rotation(), X_home.translation() + [0.3, 0.0, 0.0])
    builder = DiagramBuilder()
    tracker = builder.AddSystem(WristDifferentialIK(ur.DEFAULT_BASE_POSE, period=0.01))
    for port, value in (("wrist_pose_desired", pose_from_rigid_transform(X_goal)), ("arm_position_measured", q0)):
        builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), tracker.GetInputPort(port))
    log = LogVectorOutput(tracker.GetOutputPort("arm_desired_state"), builder)
    sim = Simulator(builder.Build())
    sim.AdvanceTo(1.0)
    data = log.FindLog(sim.get_context()).data()
    np.testing.assert_allclose(data[:6, 0], q0)  # seeded from the measured positions
    ratio = np.abs(data[6:]) / ur.VELOCITY_LIMITS[:, None]
    assert ratio.max() <= 1.0 + 1e-9
    assert ratio.max() > 0.99, "0.3 m in 10 ms is beyond the arm: some joint must run at its limit"
    X_end = kin.wrist_pose(data[:6, -1])
    assert np.linalg.norm(X_end.translation() - X_goal.translation()) < 1e-3
    assert rotation_angle(X_end.rotation(), X_goal.rotation()) < 1e-3
