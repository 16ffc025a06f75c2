"""LCM deployment: message codecs, the safety layer as plain Python, and deploy + hardware simulator
end to end on one memq:// LCM (grasp and lift like the pure simulation; faults -> safe behaviour)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.scenario import load_scenario
from systems import lcm_messages as lm
from systems.safety import Mode, SafetyConfig, SafetyMonitor

Q_ARM = ur.HOME_POSITIONS
POSE = np.array([0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0])


# --- messages --------------------------------------------------------------------------------------
def test_messages_round_trip_through_lcm_bytes():
    t = lm.CHANNEL_TYPES
    u, p = lm.decode_wrist_pose(t[lm.TRACKER_WRIST_POSE].decode(lm.encode_wrist_pose(7, POSE).encode()))
    assert u == 7 and np.allclose(p, POSE)
    _, q, v = lm.decode_arm_status(t[lm.UR10E_STATUS].decode(lm.encode_arm_status(8, Q_ARM, Q_ARM * 0, Q_ARM).encode()))
    assert np.allclose(q, Q_ARM)
    targets = np.linspace(0.0, 0.3, 18)
    msg = lm.encode_hand_command(9, targets)
    msg.joint_name, msg.joint_position = msg.joint_name[::-1], msg.joint_position[::-1]  # any order
    assert np.allclose(lm.decode_hand_command(t[lm.SHADOW_HAND_COMMAND].decode(msg.encode()))[1], targets)
    cloud = np.random.default_rng(0).normal(size=(1024, 3))
    _, c = lm.decode_cloud(t[lm.OBJECT_CLOUD].decode(lm.encode_cloud(10, cloud).encode()))
    assert np.allclose(c, cloud, atol=1e-6)
    assert lm.decode_signal(lm.encode_signal(11, lm.ESTOP_SIGNAL, 1), lm.ESTOP_SIGNAL, lm.ESTOP) == (11, 1.0)


@pytest.mark.parametrize("corrupt, reason", [
    (lambda m: setattr(m, "joint_position", [np.nan] + m.joint_position[1:]), "NaN"),
    (lambda m: (setattr(m, "joint_position", m.joint_position[:6]), setattr(m, "num_joints", 6)), "expected 7"),
    (lambda m: setattr(m, "joint_name", ["a"] * 7), "entry names"),
    (lambda m: setattr(m, "joint_position", m.joint_position[:3] + [0.9, 0, 0, 0]), "quaternion norm"),
    (lambda m: setattr(m, "utime", 0), "utime must be > 0"),
])
def test_bad_wrist_messages_are_named(corrupt, reason):
    msg = lm.encode_wrist_pose(5, POSE)
    corrupt(msg)
    with pytest.raises(lm.MessageError, match=reason) as e:
        lm.decode_wrist_pose(msg)
    assert e.value.channel == lm.TRACKER_WRIST_POSE


def test_hand_command_with_unknown_joint_is_rejected():
    msg = lm.encode_hand_command(3, np.zeros(18))
    msg.joint_name[0] = "rh_XXJ9"
    with pytest.raises(lm.MessageError, match="unknown .'rh_XXJ9'"):
        lm.decode_hand_command(msg)


# --- the safety layer as plain Python --------------------------------------------------------------
def _statuses(mon, now, utime):
    mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(utime, Q_ARM, np.zeros(6), Q_ARM), now)
    mon.receive(lm.SHADOW_HAND_STATUS, lm.encode_hand_status(utime, np.zeros(22), np.zeros(22), np.zeros(22)), now)


def test_monitor_startup_watchdog_and_resume():
    mon = SafetyMonitor(SafetyConfig())
    assert mon.mode(0.0)[0] is Mode.STARTUP
    assert mon.arm_command(Q_ARM, 0.0) is None and mon.hand_command(np.zeros(18), 0.0) is None
    _statuses(mon, 0.0, 1)
    assert mon.mode(0.0)[0] is Mode.HOLD  # no wrist pose yet
    mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(1, POSE), 0.0)
    assert mon.mode(0.0)[0] is Mode.ACTIVE
    # Rate limit from the measured position, then clamping to the joint limits.
    cmd = mon.arm_command(Q_ARM + 1.0, 0.005)
    assert np.allclose(cmd - Q_ARM, ur.VELOCITY_LIMITS * 0.005)
    far = mon.arm_command(np.full(6, 100.0), 10.0)
    assert np.all(far <= ur.POSITION_UPPER)
    # Stale wrist: hold the last command; a status keeps coming.
    _statuses(mon, 10.2, 2)
    mode, why = mon.mode(10.2)
    assert mode is Mode.HOLD and lm.TRACKER_WRIST_POSE in why
    assert np.array_equal(mon.arm_command(Q_ARM, 10.205), far)
    mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(2, POSE), 10.21)
    assert mon.mode(10.21)[0] is Mode.ACTIVE


def test_monitor_rejects_out_of_order_and_jumps_and_latches_estop():
    mon = SafetyMonitor(SafetyConfig())
    _statuses(mon, 0.0, 10)
    assert mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(10, POSE), 0.0)
    assert not mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(9, POSE), 0.01)
    assert "out of order" in mon.rejections[-1].reason
    assert not mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(5, Q_ARM, Q_ARM, Q_ARM), 0.01)
    jumped = POSE + np.array([0.5, 0, 0, 0, 0, 0, 0])
    assert not mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(11, jumped), 0.02)
    assert "wrist jump" in mon.rejections[-1].reason and mon.mode(0.02)[0] is Mode.HOLD
    assert np.allclose(mon.wrist_pose, POSE)
    assert mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(12, POSE + [0.01, 0, 0, 0, 0, 0, 0]), 0.03)
    assert mon.mode(0.03)[0] is Mode.ACTIVE
    # E-stop: latched until an explicit clear, then fresh wrist input is needed.
    mon.arm_command(Q_ARM, 0.03)
    mon.receive(lm.ESTOP, lm.encode_signal(20, lm.ESTOP_SIGNAL, 1), 0.04)
    _statuses(mon, 0.05, 30)
    mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(13, POSE), 0.05)
    assert mon.mode(0.05)[0] is Mode.ESTOP
    latched = mon.arm_command(Q_ARM + 0.3, 0.05)
    assert np.allclose(latched, Q_ARM, atol=0.02) and np.array_equal(mon.arm_command(Q_ARM - 0.3, 0.055), latched)
    mon.receive(lm.ESTOP, lm.encode_signal(21, lm.ESTOP_SIGNAL, 0), 0.06)
    assert mon.mode(0.06)[0] is Mode.HOLD  # cleared, but no wrist pose since
    mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(14, POSE), 0.07)
    assert mon.mode(0.07)[0] is Mode.ACTIVE


# --- end to end: deploy + hardware simulator on one memq:// LCM -------------------------------------
@pytest.fixture(scope="module")
def setup():
    from graspgf_drake.objects import ObjectLibrary
    from systems.hardware_sim import sample_human_task
    obj = ObjectLibrary(cache_dir=".cache/objects").get("cylinder_000")
    # Deployment adds actions to the previous targets (systems.deploy_diagram.DEPLOY_ACTION_BASE):
    # the pure simulation it is compared with uses the same rule.
    scenario = load_scenario("ur10e.yaml")
    scenario = dataclasses.replace(scenario, task=dataclasses.replace(scenario.task, action_base="target"))
    task = sample_human_task(obj, np.random.default_rng(0))
    return scenario, obj, task


def _loopback(setup, faults=()):
    from systems.deploy import default_policy
    from systems.loopback import Loopback
    scenario, obj, task = setup
    return Loopback(scenario, obj, task, default_policy(task.goal_joints), lcm=DrakeLcm("memq://"), faults=faults)


def _check_commands_within_limits(lb):
    """Every command on the wire: finite, inside the joint limits, within the velocity limits."""
    assert lb.arm_commands and lb.hand_commands and not lb.undecodable
    for cmds, lo, hi, vmax in ((lb.arm_commands, ur.POSITION_LOWER, ur.POSITION_UPPER, ur.VELOCITY_LIMITS),
                               (lb.hand_commands, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER,
                                SafetyConfig().hand_velocity_limit)):
        u = np.array([c[0] for c in cmds], dtype=float)
        q = np.array([c[1] for c in cmds])
        assert np.all(np.isfinite(q)) and np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
        assert np.all(np.diff(u) > 0), "commands must go out in order"
        dq = np.abs(np.diff(q, axis=0))
        assert np.all(dq <= np.asarray(vmax) * np.diff(u)[:, None] * 1e-6 + 1e-6)  # lcmt_robot_state is float32
    assert lb.hw.rejected_commands() == []


def test_end_to_end_grasp_matches_pure_simulation_then_release(setup):
    from systems.episode import GraspEpisode
    from systems.deploy import default_policy
    from systems.deploy_supervisor import Phase
    from systems.hardware_sim import sim_utime
    scenario, obj, task = setup
    ep = GraspEpisode(scenario, obj, policy=default_policy(task.goal_joints))
    ep.reset(task.episode_spec())
    pure = ep.run()
    pure_z = ep.gd.station.object_pose(ep.context)[2]
    pure_targets = ep.gd.integrator.targets(ep.gd.integrator.GetMyContextFromRoot(ep.context))

    lb = _loopback(setup)
    lift_end = (len(task.tracker_poses(scenario.policy_dt)) - 1) * scenario.policy_dt
    lb.run_until(lift_end + 0.05)
    rt = lb.runtime()
    assert rt.mode is Mode.ACTIVE and rt.lifecycle.phase is Phase.GRASPED
    assert rt.monitor.rejections == []
    deploy_z = lb.object_pose()[2]
    deploy_success = deploy_z - obj.rest_height > 0.1
    assert pure.success and deploy_success == pure.success
    assert abs(deploy_z - pure_z) < 0.02, (deploy_z, pure_z)
    # The same policy actions and the lift test's squeeze: the held grasp's targets are the pure run's.
    assert np.allclose(lb.hand_commands[-1][1], pure_targets, atol=1e-6)
    # Release opens the hand.
    lb.publish(lm.HAND_RELEASE, lm.encode_signal(sim_utime(lb.time), lm.RELEASE_SIGNAL, 1))
    lb.run_until(lb.time + 0.9)
    assert lb.runtime().lifecycle.phase is Phase.RELEASED
    assert np.allclose(lb.hand_commands[-1][1], hd.open_hand(), atol=1e-9)
    _check_commands_within_limits(lb)


def _mode_at(lb, t):
    lb.run_until(t)
    return lb.runtime().mode, lb.runtime().reason


def _arm_commands_between(lb, t0, t1):
    from systems.deploy_supervisor import command_utime
    return np.array([q for u, q in lb.arm_commands if command_utime(t0) <= u <= command_utime(t1)])


def test_stale_tracker_holds_then_resumes(setup):
    from systems.hardware_sim import Fault
    lb = _loopback(setup, [Fault(lm.TRACKER_WRIST_POSE, "silent", 0.5, 0.8)])
    assert _mode_at(lb, 0.5)[0] is Mode.ACTIVE
    mode, why = _mode_at(lb, 0.75)
    assert mode is Mode.HOLD and "no TRACKER_WRIST_POSE" in why
    held = _arm_commands_between(lb, 0.62, 0.75)
    assert len(held) > 10 and np.ptp(held, axis=0).max() == 0.0  # the arm holds still
    assert _mode_at(lb, 0.85)[0] is Mode.ACTIVE
    _check_commands_within_limits(lb)


@pytest.mark.parametrize("channel, kind, reason", [
    (lm.TRACKER_WRIST_POSE, "nan", "NaN"),
    (lm.TRACKER_WRIST_POSE, "old_utime", ("out of order", "ahead of the channel's clock")),  # then re-synced
    (lm.UR10E_STATUS, "wrong_length", "expected 6 entries"),
    (lm.SHADOW_HAND_STATUS, "nan", "NaN"),
])
def test_bad_messages_are_rejected_and_never_reach_a_command(setup, channel, kind, reason):
    from systems.hardware_sim import Fault
    lb = _loopback(setup, [Fault(channel, kind, 0.5, 0.7)])
    seen = []
    lb.run_until(0.9, lambda l: seen.append(l.runtime().mode))
    rej = lb.runtime().monitor.rejections
    reasons = reason if isinstance(reason, tuple) else (reason,)
    assert rej and all(r.channel == channel and any(x in r.reason for x in reasons) for r in rej), rej
    assert Mode.HOLD in seen  # 0.2 s of bad input: the watchdog holds
    assert lb.runtime().mode is Mode.ACTIVE  # resumed on fresh input
    _check_commands_within_limits(lb)


def test_wrist_jump_is_refused_and_the_arm_holds(setup):
    from systems.hardware_sim import Fault
    lb = _loopback(setup, [Fault(lm.TRACKER_WRIST_POSE, "jump", 0.5)])
    lb.run_until(0.5)
    wrist_before = lb.wrist_pose()
    mode, why = _mode_at(lb, 0.8)
    assert mode is Mode.HOLD and "jump" in why
    assert any("wrist jump" in r.reason for r in lb.runtime().monitor.rejections)
    held = _arm_commands_between(lb, 0.52, 0.8)
    assert np.ptp(held, axis=0).max() == 0.0
    assert np.linalg.norm(lb.wrist_pose()[:3] - wrist_before[:3]) < 0.03  # never moved toward the jump
    _check_commands_within_limits(lb)


def test_estop_stops_at_once_latched_until_cleared(setup):
    from systems.deploy_supervisor import command_utime
    from systems.hardware_sim import sim_utime
    lb = _loopback(setup)
    lb.run_until(0.4)
    lb.publish(lm.ESTOP, lm.encode_signal(sim_utime(0.4), lm.ESTOP_SIGNAL, 1))
    q_stop = lb.arm_position()
    hand_before = lb.hand_commands[-1][1]
    assert _mode_at(lb, 0.45)[0] is Mode.ESTOP
    assert _mode_at(lb, 0.7)[0] is Mode.ESTOP  # latched despite fresh wrist poses
    stopped = _arm_commands_between(lb, 0.41, 0.7)
    # Frozen at once, within a few control periods of motion of where the arm was (tracking lag).
    assert np.ptp(stopped, axis=0).max() == 0.0 and np.abs(stopped[0] - q_stop).max() < 3 * 0.005 * ur.VELOCITY_LIMITS.max()
    assert np.abs(lb.arm_position() - stopped[0]).max() < 2e-3  # and the arm settled there
    hands = np.array([q for u, q in lb.hand_commands if u > command_utime(0.41)])
    assert np.allclose(hands, hand_before)
    lb.publish(lm.ESTOP, lm.encode_signal(sim_utime(0.7), lm.ESTOP_SIGNAL, 0))
    assert _mode_at(lb, 0.75)[0] is Mode.ACTIVE
    _check_commands_within_limits(lb)


def test_startup_sends_nothing_until_both_robots_report(setup):
    from systems.deploy_supervisor import command_utime
    from systems.hardware_sim import Fault
    lb = _loopback(setup, [Fault(lm.SHADOW_HAND_STATUS, "silent", 0.0, 0.3)])
    assert _mode_at(lb, 0.25)[0] is Mode.STARTUP
    assert lb.arm_commands == [] and lb.hand_commands == []
    assert _mode_at(lb, 0.4)[0] is Mode.ACTIVE
    assert min(u for u, _ in lb.arm_commands) >= command_utime(0.3)
    _check_commands_within_limits(lb)


def test_traffic_is_logged_and_replayed(setup, tmp_path):
    from systems.lcm_interface import LcmRecorder, replay_log
    lb = _loopback(setup)
    rec = LcmRecorder(lb.lcm, tmp_path / "run.lcmlog")
    lb.run_until(0.2)
    rec.close()
    events = lm.read_lcm_log(tmp_path / "run.lcmlog")
    assert len(events) == rec.count and {lm.UR10E_COMMAND, lm.SHADOW_HAND_COMMAND, lm.TRACKER_WRIST_POSE} <= {
        c for _, c, _ in events}
    target, got = DrakeLcm("memq://"), []
    target.Subscribe(lm.UR10E_COMMAND, got.append)
    assert replay_log(tmp_path / "run.lcmlog", target, speed=0) == len(events)
    target.HandleSubscriptions(0)
    sent = [d for _, c, d in events if c == lm.UR10E_COMMAND]
    assert got == sent


def test_deployment_modules_import_one_way():
    """No import circle among systems/ modules (issue 10: deploy <-> loopback was one), and no module
    imports a CLI (systems.deploy, systems.hardware_sim), at module level or inside a function."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "systems"
    graph = {}
    for f in root.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("systems"):
                mods = [node.module] if node.module != "systems" else [f"systems.{a.name}" for a in node.names]
                deps.update(m for m in mods if (root / f"{m.split('.')[1]}.py").exists())
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.startswith("systems."))
        graph[f"systems.{f.stem}"] = deps - {f"systems.{f.stem}"}
    for cli in ("systems.deploy", "systems.hardware_sim"):
        assert not [m for m, d in graph.items() if cli in d], f"{cli} is a CLI; nothing may import it"
    state = {}

    def visit(m, path):
        if state.get(m) == "done":
            return
        assert state.get(m) != "open", "import circle: " + " -> ".join(path + [m])
        state[m] = "open"
        for d in graph.get(m, ()):
            visit(d, path + [m])
        state[m] = "done"

    for m in graph:
        visit(m, [])


def test_deployment_runs_the_learned_residual_policy_on_memq(setup):
    """The committed residual policy (on a^p from the committed primitive) drives the deployed hand
    over LCM (memq://) against the hardware simulator: every command finite and inside the limits,
    no message refused, the lifecycle reaches the grasp phase."""
    from systems.deploy_supervisor import Phase
    from systems.loopback import Loopback
    from systems.residual_policy import DEFAULT_RESIDUAL, ResidualPolicy
    if not DEFAULT_RESIDUAL.exists():
        pytest.skip(f"no residual checkpoint at {DEFAULT_RESIDUAL}")
    scenario, obj, task = setup
    policy = ResidualPolicy.from_checkpoint()
    lb = Loopback(scenario, obj, task, policy, lcm=DrakeLcm("memq://"))
    lift_end = (len(task.tracker_poses(scenario.policy_dt)) - 1) * scenario.policy_dt
    lb.run_until(lift_end + 0.05)
    rt = lb.runtime()
    assert rt.mode is Mode.ACTIVE and rt.monitor.rejections == []
    assert rt.lifecycle.phase in (Phase.APPROACH, Phase.GRASPED)  # the policy ran the grasping phase
    q = np.array([c[1] for c in lb.hand_commands])
    assert len(q) > 50 and np.all(np.isfinite(q))
    assert np.all(q >= hd.ACTUATED_LOWER - 1e-6) and np.all(q <= hd.ACTUATED_UPPER + 1e-6)
    assert np.ptp(q, axis=0).max() > 0.05  # the learned policy moved the fingers


def test_control_period_comes_from_the_scenario():
    """The deploy Diagram's arm command period and the supervisor's step are the scenario's."""
    from graspgf_drake.scenario import ScenarioError
    from systems.deploy_diagram import build_deploy
    from systems.deploy_policy import default_policy

    sc = load_scenario("ur10e.yaml", deploy_control_period=0.0025)
    dep = build_deploy(sc, DrakeLcm("memq://"), default_policy(task=sc.task))
    assert dep.supervisor.control_period == pytest.approx(0.0025)
    assert build_deploy(load_scenario("ur10e.yaml"), DrakeLcm("memq://"),
                        default_policy(task=sc.task)).supervisor.control_period == pytest.approx(0.005)
    with pytest.raises(ScenarioError, match="deploy_control_period"):
        load_scenario("ur10e.yaml", deploy_control_period=0.004)  # does not divide the 25 ms policy period


class _ObjectGoesNaN:
    """A hardware simulator's Simulator whose advances past ``after`` leave the object's pose NaN (the raw
    discrete state, as a silent divergence would: MultibodyPlant refuses NaN through SetPositions)."""

    def __init__(self, sim, station, after: float):
        from pydrake.multibody.tree import BodyIndex
        self.sim, self.after = sim, after
        self.state = station.plant_context(sim.get_mutable_context()).get_mutable_discrete_state_vector()
        self.index = station.plant.get_body(BodyIndex(station.object_body_index)).floating_positions_start()

    def AdvanceTo(self, t):
        self.sim.AdvanceTo(t)
        if t > self.after:
            self.state.SetAtIndex(self.index + 4, np.nan)

    def __getattr__(self, name):
        return getattr(self.sim, name)


def test_a_diverged_robot_simulation_stops_the_loopback_and_the_hardware_sim(setup):
    """The episode's finite-state check (2026-12-21) also guards the simulated robot: the loopback stops at
    the step the object went NaN, and the hardware simulator's run within one check period."""
    from pydrake.systems.analysis import Simulator

    from systems.hardware_sim import CHECK_PERIOD, advance_checked
    from systems.hardware_sim_diagram import build_hardware_sim
    from systems.station import SimulationDiverged
    lb = _loopback(setup)
    lb.run_until(0.05)
    lb.hw_sim = _ObjectGoesNaN(lb.hw_sim, lb.hw.station, after=0.07)
    lb.run_until(0.07)  # still finite
    with pytest.raises(SimulationDiverged, match=r"1 of its \d+ state entries are NaN or infinite \(the object\) at "
                                                 r"t = 0\.07\d+ s of the loopback's robot"):
        lb.run_until(0.2)
    assert lb.time < 0.07 + 2 * lb.step_size
    scenario, obj, task = setup
    hw = build_hardware_sim(scenario, obj, DrakeLcm("memq://"), task)
    sim = Simulator(hw.diagram)
    hw.initialise(sim.get_mutable_context())
    sim.Initialize()
    nan_sim = _ObjectGoesNaN(sim, hw.station, after=0.03)
    with pytest.raises(SimulationDiverged, match=r"\(the object\) at t = 0\.040 s of the simulated robot"):
        advance_checked(nan_sim, hw, 1.0)
    assert sim.get_context().get_time() == pytest.approx(0.03 + CHECK_PERIOD)
