"""The foundation plant: hand model facts, couplers, self-collision, scenario loading."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from graspgf_drake import hand_description as hd
from graspgf_drake import model_writer
from graspgf_drake.scenario import Scenario, ScenarioError, load_scenario
from graspgf_drake.poses import vector_to_pose
from systems.station import build_station, wrist_pose_to_floating_q


@pytest.fixture(scope="module")
def station():
    return build_station(Scenario())


def test_committed_sdf_matches_writer():
    assert model_writer.SHADOW_HAND_SDF.read_text() == model_writer.shadow_hand_sdf()
    assert model_writer.TABLE_SDF.read_text() == model_writer.table_sdf()


def test_joint_names_count_and_limits(station):
    plant, hand = station.plant, station.hand
    names = {plant.get_joint(j).name() for j in plant.GetJointIndices(hand) if plant.get_joint(j).num_positions() == 1}
    expected = {f"rh_{f}J{k}" for f in ("FF", "MF", "RF") for k in (1, 2, 3, 4)}
    expected |= {f"rh_LFJ{k}" for k in range(1, 6)} | {f"rh_THJ{k}" for k in range(1, 6)}
    assert names == expected and len(names) == 22
    published = {"rh_FFJ4": (-0.349, 0.349), "rh_FFJ3": (-0.262, 1.571), "rh_MFJ2": (0.0, 1.571),
                 "rh_RFJ1": (0.0, 1.571), "rh_LFJ5": (0.0, 0.785), "rh_THJ5": (-1.047, 1.047),
                 "rh_THJ4": (0.0, 1.222), "rh_THJ3": (-0.209, 0.209), "rh_THJ2": (-0.698, 0.698),
                 "rh_THJ1": (-0.262, 1.571)}
    for name, (lo, hi) in published.items():
        j = plant.GetJointByName(name, hand)
        assert j.position_lower_limits()[0] == pytest.approx(lo)
        assert j.position_upper_limits()[0] == pytest.approx(hi)


def test_eighteen_actuators_and_none_on_j1(station):
    plant, hand = station.plant, station.hand
    acts = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(hand)]
    assert len(acts) == 18 and set(acts) == set(hd.ACTUATED_JOINTS)
    assert not set(hd.UNDERACTUATED_JOINTS) & set(acts)
    assert plant.num_constraints() == 4


def test_link_lengths(station):
    plant, hand = station.plant, station.hand
    ctx = plant.CreateDefaultContext()

    def dist(a, b):
        pa = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(a, hand)).translation()
        pb = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(b, hand)).translation()
        return np.linalg.norm(pa - pb)

    assert dist("rh_ffproximal", "rh_ffmiddle") == pytest.approx(0.045)
    assert dist("rh_ffmiddle", "rh_ffdistal") == pytest.approx(0.025)
    assert dist("rh_thproximal", "rh_thhub") == pytest.approx(0.038)
    assert dist("rh_thmiddle", "rh_thdistal") == pytest.approx(0.032)


def test_hand_at_rest_has_no_self_contact(station):
    d = station.diagram
    ctx = d.CreateDefaultContext()
    station.set_wrist(ctx, np.array([0, 0, 0.4, 1, 0, 0, 0.0]))
    station.set_fingers(ctx, hd.open_hand())
    qo = d.GetOutputPort("query_object").Eval(ctx)
    pairs = qo.ComputePointPairPenetration()
    assert pairs == [], [(p.id_A, p.id_B, p.depth) for p in pairs]


def _close_hand(station, targets, seconds=0.6):
    d = station.diagram
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    pose = np.array([0, 0, 0.4, 1, 0, 0, 0.0])
    station.set_wrist(ctx, pose)
    station.set_fingers(ctx, hd.open_hand())
    d.GetInputPort("wrist_pose_desired").FixValue(ctx, pose)
    d.GetInputPort("finger_targets").FixValue(ctx, targets)
    sim.Initialize()
    sim.AdvanceTo(seconds)
    return station.finger_positions(ctx), ctx


def test_couplers_hold_while_closing(station):
    targets = np.clip(hd.open_hand() + 0.9, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
    q, _ = _close_hand(station, targets)
    for j1, j2 in hd.COUPLED_PAIRS:
        a, b = q[hd.FINGER_JOINTS.index(j1)], q[hd.FINGER_JOINTS.index(j2)]
        assert b > 0.3, f"{j2} did not close ({b})"
        assert abs(a - b) < 1e-4, f"{j1}={a} vs {j2}={b}"


def test_floating_wrist_tracks_pose(station):
    pose = np.array([0.05, -0.02, 0.3, 0.0, 1.0, 0.0, 0.0])
    d = station.diagram
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    station.set_wrist(ctx, np.array([0, 0, 0.35, 1, 0, 0, 0.0]))
    d.GetInputPort("wrist_pose_desired").FixValue(ctx, pose)
    d.GetInputPort("finger_targets").FixValue(ctx, hd.open_hand())
    sim.Initialize()
    sim.AdvanceTo(1.0)
    got = d.GetOutputPort("wrist_pose_measured").Eval(ctx)
    assert np.linalg.norm(got[:3] - pose[:3]) < 2e-3
    R = vector_to_pose(got).rotation().inverse() @ vector_to_pose(pose).rotation()
    assert abs(R.ToAngleAxis().angle()) < 0.01


def test_floating_joints_unwrap_and_roundtrip():
    pose = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0])
    q = wrist_pose_to_floating_q(pose)
    q2 = wrist_pose_to_floating_q(pose, q_near=q + np.array([0, 0, 0, 2 * np.pi, 0, 0]))
    assert q2[3] == pytest.approx(q[3] + 2 * np.pi)


def test_scenario_yaml_and_errors(tmp_path):
    s = load_scenario("floating_wrist.yaml")
    assert s.variant == "floating_wrist" and s.time_step == pytest.approx(1 / 960) and s == load_scenario(None)
    arm = load_scenario("ur10e.yaml")
    assert arm.variant == "ur10e" and arm.task.xy_range == 0.15 and arm.task.lift.height == 0.2
    bad_task = tmp_path / "bad_task.yaml"
    bad_task.write_text("task:\n  lift:\n    rise_profile: teleport\n")
    with pytest.raises(ValueError, match="lift.rise_profile"):
        load_scenario(bad_task)
    bad = tmp_path / "bad.yaml"
    bad.write_text("variant: hovercraft\n")
    with pytest.raises(ScenarioError, match="variant"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="no such scenario"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ScenarioError, match="policy_dt"):
        load_scenario(None, policy_dt=0.0255)
    for bad_threshold in (0.0, 1.5, float("nan")):
        with pytest.raises(ScenarioError, match="sap_near_rigid_threshold"):
            load_scenario(None, sap_near_rigid_threshold=bad_threshold)
    assert build_station(load_scenario(None)).plant.get_sap_near_rigid_threshold() == 1.0  # Drake's default
    assert build_station(load_scenario(None, sap_near_rigid_threshold=0.1)).plant.get_sap_near_rigid_threshold() == 0.1


def test_ur10e_joint_command_station_tracks_commanded_joints():
    """arm_command: joint_position: no IK; arm_position_commanded drives the arm's PD directly."""
    from graspgf_drake.arm import ur10e_description as ur
    st = build_station(load_scenario("ur10e.yaml", arm_command="joint_position"))
    d = st.diagram
    inputs = {d.get_input_port(i).get_name() for i in range(d.num_input_ports())}
    assert inputs == {"finger_targets", "arm_position_commanded"}
    wrist_mode = build_station(load_scenario("ur10e.yaml")).diagram
    names = lambda dg: [dg.get_output_port(i).get_name() for i in range(dg.num_output_ports())]  # noqa: E731
    assert names(d) == names(wrist_mode)  # every output as in the wrist-pose station
    pose = np.array([0, 0, 0.3, 0, 1, 0, 0.0])  # fingers down, 0.3 m above the table
    for offset in (np.zeros(6), np.array([0.1, -0.08, 0.1, 0.1, -0.1, 0.15])):  # hold, then a step
        sim = Simulator(d)
        ctx = sim.get_mutable_context()
        st.set_wrist(ctx, pose)  # IK for the start configuration, the command system holds it
        st.set_fingers(ctx, hd.open_hand())
        pc = st.plant_context(ctx)
        q0 = st.plant.GetPositions(pc, st.wrist_instance)
        assert np.linalg.norm(d.GetOutputPort("wrist_pose_measured").Eval(ctx)[:3] - pose[:3]) < 1e-3
        target = q0 + offset
        d.GetInputPort("arm_position_commanded").FixValue(ctx, target)
        d.GetInputPort("finger_targets").FixValue(ctx, hd.open_hand())
        sim.Initialize()
        desired = st.wrist_command.GetOutputPort("arm_desired_state").Eval(st.wrist_command.GetMyContextFromRoot(ctx))
        np.testing.assert_allclose(desired, np.concatenate([q0, np.zeros(6)]))  # nothing jumps at t = 0
        sim.AdvanceTo(0.5)
        q = st.plant.GetPositions(pc, st.wrist_instance)
        assert np.abs(q - target).max() < 1e-3, (offset, q - target)
        assert np.all(np.abs(st.plant.GetVelocities(pc, st.wrist_instance)) < ur.VELOCITY_LIMITS)


def test_joint_position_arm_command_needs_ur10e(tmp_path):
    f = tmp_path / "joints.yaml"
    f.write_text("variant: ur10e\ntime_step: 0.001\npolicy_dt: 0.025\narm_command: joint_position\n")
    assert load_scenario(f).arm_command == "joint_position"
    f.write_text("variant: floating_wrist\narm_command: joint_position\n")
    with pytest.raises(ScenarioError, match="arm_command"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="arm_command"):
        load_scenario("floating_wrist.yaml", arm_command="joint_position")
    with pytest.raises(ScenarioError, match="arm_command"):
        load_scenario("ur10e.yaml", arm_command="joints")
    assert load_scenario("ur10e.yaml").arm_command == "wrist_pose"


def test_every_committed_scenario_file_loads():
    """Each scenarios/*.yaml is a valid Scenario (a typo in a new file fails here, not in a long run)."""
    from graspgf_drake.scenario import SCENARIO_DIR
    files = sorted(SCENARIO_DIR.glob("*.yaml"))
    assert len(files) >= 8
    near_rigid = {f.name: load_scenario(f).sap_near_rigid_threshold for f in files}
    assert near_rigid["floating_wrist.yaml"] == 1.0  # the accurate configuration keeps Drake's default
    assert near_rigid["floating_wrist_rl_120_nrt.yaml"] == 0.35 and near_rigid["floating_wrist_rl_240_nrt.yaml"] == 0.5
