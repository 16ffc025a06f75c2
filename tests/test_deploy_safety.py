"""Issue 15's deployment items, each against the failure it reported: e-stop fails safe, start-up
before a valid hand status, Cartesian speed / workspace limits, the clock policy, NaN actions,
drivers that reject out-of-order commands, and the LCM URL policy."""

from __future__ import annotations

import numpy as np
import pytest
from drake import lcmt_drake_signal
from pydrake.lcm import DrakeLcm

from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.arm.kinematics import arm_kinematics
from graspgf_drake.scenario import load_scenario
from systems import lcm_messages as lm
from systems.safety import Mode, SafetyConfig, SafetyMonitor

Q_ARM = ur.HOME_POSITIONS
POSE = np.array([0.0, 0.0, 0.2, 1.0, 0.0, 0.0, 0.0])


def _ready_monitor(utime=10, now=0.0, **config):
    mon = SafetyMonitor(SafetyConfig(**config))
    mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(utime, Q_ARM, np.zeros(6), Q_ARM), now)
    mon.receive(lm.SHADOW_HAND_STATUS, lm.encode_hand_status(utime, np.zeros(22), np.zeros(22), np.zeros(22)), now)
    assert mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(utime, POSE), now)
    assert mon.mode(now)[0] is Mode.ACTIVE
    return mon


# --- item 1: e-stop fails safe --------------------------------------------------------------------
def _signal(utime, value, name=lm.ESTOP_SIGNAL, dim=1):
    m = lcmt_drake_signal()
    m.dim, m.val, m.coord, m.timestamp = dim, [float(value)] * dim, [name] * dim, int(utime)
    return m


@pytest.mark.parametrize("estop", [
    _signal(5, 1),                       # older than an all-clear from a clock that was ahead
    _signal(0, 1),                       # timestamp 0 (the "no message" stamp)
    _signal(30, 0.5),                    # unexpected value
    _signal(30, 1, name="stop"),         # unexpected name
    _signal(30, 1, dim=2),               # unexpected shape
    b"\x00\x01garbage",                  # bytes that do not decode
    b"",
], ids=["old_stamp", "zero_stamp", "value", "name", "shape", "bytes", "empty"])
def test_estop_stops_whatever_its_stamp_or_shape(estop):
    mon = _ready_monitor()
    mon.receive(lm.ESTOP, lm.encode_signal(10**12, lm.ESTOP_SIGNAL, 0), 0.0)  # all-clear, clock far ahead
    assert mon.mode(0.001)[0] is Mode.ACTIVE
    mon.receive(lm.ESTOP, estop if isinstance(estop, bytes) else estop.encode(), 0.002)
    assert mon.mode(0.002)[0] is Mode.ESTOP


def test_estop_is_cleared_only_by_a_fresh_well_formed_all_clear():
    mon = _ready_monitor()
    mon.arm_command(Q_ARM, 0.0)
    mon.receive(lm.ESTOP, lm.encode_signal(50, lm.ESTOP_SIGNAL, 1), 0.01)
    for bad in (lm.encode_signal(40, lm.ESTOP_SIGNAL, 0).encode(),   # stale (older than the e-stop)
                _signal(60, 0, name="clear").encode(), b"junk"):
        mon.receive(lm.ESTOP, bad, 0.02)
        assert mon.mode(0.02)[0] is Mode.ESTOP
    mon.receive(lm.ESTOP, lm.encode_signal(60, lm.ESTOP_SIGNAL, 0), 0.03)
    mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(11, POSE), 0.04)
    assert mon.mode(0.04)[0] is Mode.ACTIVE
    # A replay of that all-clear cannot clear a later stop caused by garbage.
    mon.receive(lm.ESTOP, b"junk", 0.05)
    mon.receive(lm.ESTOP, lm.encode_signal(60, lm.ESTOP_SIGNAL, 0), 0.06)
    assert mon.mode(0.06)[0] is Mode.ESTOP


def test_estop_inbox_overflow_stops():
    mon = _ready_monitor()
    mon.inbox_overflow(lm.ESTOP, 0.01)
    assert mon.mode(0.01)[0] is Mode.ESTOP


# --- item 2: e-stop before the first valid hand status ----------------------------------------------
def test_estop_before_a_valid_hand_status_sends_nothing_and_does_not_crash():
    mon = SafetyMonitor(SafetyConfig())
    mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(1, Q_ARM, np.zeros(6), Q_ARM), 0.0)
    bad_hand = lm.encode_hand_status(1, np.zeros(22), np.zeros(22), np.zeros(22))
    bad_hand.joint_position_measured[0] = float("nan")
    mon.receive(lm.SHADOW_HAND_STATUS, bad_hand, 0.0)
    mon.receive(lm.ESTOP, lm.encode_signal(1, lm.ESTOP_SIGNAL, 1), 0.0)
    assert mon.mode(0.0)[0] is Mode.ESTOP
    assert mon.arm_command(Q_ARM, 0.005) is None and mon.hand_command(np.zeros(18), 0.005) is None


# --- item 3: Cartesian speed and workspace ---------------------------------------------------------
def test_wrist_target_moves_at_most_the_wrist_speed_and_refuses_the_outside():
    mon = _ready_monitor(max_wrist_speed=1.0)
    start = POSE.copy()
    assert np.allclose(mon.wrist_target(0.0, start), start)
    t, utime, p = 0.0, 10, POSE.copy()
    for _ in range(10):  # 0.5 m in 50 ms, as 5 cm steps (each within the jump limit)
        t, utime = t + 0.005, utime + 1
        p[0] += 0.05
        assert mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(utime, p), t)
        target = mon.wrist_target(t)
    assert target[0] - start[0] == pytest.approx(1.0 * 0.05)
    far = p.copy()
    far[1] += 0.09
    for _ in range(40):  # walked out of the workspace box in small steps
        t, utime = t + 0.005, utime + 1
        far[1] += 0.09
        mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(utime, far), t)
        mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(utime, Q_ARM, np.zeros(6), Q_ARM), t)
        mon.receive(lm.SHADOW_HAND_STATUS, lm.encode_hand_status(utime, np.zeros(22), np.zeros(22), np.zeros(22)), t)
    mode, why = mon.mode(t)
    assert mode is Mode.HOLD and "workspace" in why
    assert np.all(mon.wrist_pose[:3] <= SafetyConfig().workspace_upper)


def test_arm_commands_keep_the_wrist_speed_and_workspace():
    kin = arm_kinematics(None)
    fk = lambda q: kin.wrist_pose(q).translation()  # noqa: E731
    cfg = SafetyConfig(max_wrist_speed=0.2)
    mon = SafetyMonitor(cfg, fk)
    mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(1, Q_ARM, np.zeros(6), Q_ARM), 0.0)
    mon.receive(lm.SHADOW_HAND_STATUS, lm.encode_hand_status(1, np.zeros(22), np.zeros(22), np.zeros(22)), 0.0)
    mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(1, np.concatenate([fk(Q_ARM), [1, 0, 0, 0]])), 0.0)
    prev_p, t = fk(Q_ARM), 0.0
    for k in range(20):  # the IK asks for the full joint velocity every period
        t += 0.005
        mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(2 + k, np.concatenate([fk(Q_ARM), [1, 0, 0, 0]])), t)
        mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(2 + k, Q_ARM, np.zeros(6), Q_ARM), t)
        mon.receive(lm.SHADOW_HAND_STATUS, lm.encode_hand_status(2 + k, np.zeros(22), np.zeros(22), np.zeros(22)), t)
        cmd = mon.arm_command(Q_ARM + 10.0, t)
        p = fk(cmd)
        assert np.linalg.norm(p - prev_p) <= 0.2 * 0.005 + 1e-9
        assert cfg.in_workspace(p)
        prev_p = p


# --- item 4: clock policy --------------------------------------------------------------------------
def test_a_future_stamped_message_does_not_lock_the_channel():
    mon = _ready_monitor()
    hour = 3600 * 10**6
    assert not mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(11 + hour, POSE), 0.01)
    assert "ahead" in mon.rejections[-1].reason
    assert mon.receive(lm.TRACKER_WRIST_POSE, lm.encode_wrist_pose(10_011, POSE), 0.02)
    assert mon.mode(0.02)[0] is Mode.ACTIVE


def test_a_restarted_sender_is_re_synced_after_the_resync_timeout():
    mon = _ready_monitor(utime=5_000_000)
    t = 0.0
    accepted = []
    for k in range(40):  # the arm driver restarted: its clock begins again at 1 s
        t += 0.005
        accepted.append(mon.receive(lm.UR10E_STATUS, lm.encode_arm_status(1_000_000 + 5000 * k, Q_ARM,
                                                                          np.zeros(6), Q_ARM), t))
    assert not accepted[0] and accepted[-1]
    assert sum(not a for a in accepted) <= int(SafetyConfig().resync_timeout / 0.005) + 1


# --- item 5: NaN goals / actions -------------------------------------------------------------------
def test_nan_goal_joints_are_refused():
    from systems.deploy_policy import default_policy
    with pytest.raises(ValueError, match="not finite"):
        default_policy(np.full(18, np.nan))


# --- end to end (deploy + hardware simulator on memq://) ---------------------------------------------
@pytest.fixture(scope="module")
def setup():
    from graspgf_drake.objects import ObjectLibrary
    from systems.human_task import sample_human_task
    obj = ObjectLibrary(cache_dir=".cache/objects").get("cylinder_000")
    return load_scenario("ur10e.yaml"), obj, sample_human_task(obj, np.random.default_rng(0))


def _loopback(setup, faults=(), policy=None, **kw):
    from systems.deploy_policy import default_policy
    from systems.loopback import Loopback
    scenario, obj, task = setup
    return Loopback(scenario, obj, task, policy or default_policy(task.goal_joints), lcm=DrakeLcm("memq://"),
                    faults=faults, **kw)


def test_loopback_estop_before_the_hand_reports_no_crash_no_arm_command(setup):
    from systems.fault_injection import Fault
    lb = _loopback(setup, [Fault(lm.SHADOW_HAND_STATUS, "silent", 0.0, 0.3)])
    lb.publish(lm.ESTOP, lm.encode_signal(1, lm.ESTOP_SIGNAL, 1))
    lb.run_until(0.25)
    assert lb.runtime().mode is Mode.ESTOP and lb.arm_commands == [] and lb.hand_commands == []
    lb.run_until(0.4)
    assert lb.runtime().mode is Mode.ESTOP and lb.arm_commands and np.ptp([q for _, q in lb.arm_commands], axis=0).max() == 0


def test_loopback_old_stamped_estop_freezes_the_arm(setup):
    from systems.deploy_supervisor import command_utime
    lb = _loopback(setup)
    lb.publish(lm.ESTOP, lm.encode_signal(10**15, lm.ESTOP_SIGNAL, 0))  # an all-clear from a clock far ahead
    lb.run_until(0.4)
    lb.publish(lm.ESTOP, lm.encode_signal(1, lm.ESTOP_SIGNAL, 1))
    lb.run_until(0.6)
    assert lb.runtime().mode is Mode.ESTOP
    after = np.array([q for u, q in lb.arm_commands if u >= command_utime(0.4 + 0.005)])
    assert len(after) > 30 and np.ptp(after, axis=0).max() == 0.0


def test_loopback_future_stamp_and_driver_restart_do_not_lock(setup):
    from systems.fault_injection import Fault
    lb = _loopback(setup, [Fault(lm.TRACKER_WRIST_POSE, "future", 0.5, 0.51),
                           Fault(lm.UR10E_STATUS, "restart", 0.6)])
    lb.run_until(1.0)
    rt = lb.runtime()
    assert rt.mode is Mode.ACTIVE, rt.reason
    reasons = [r.reason for r in rt.monitor.rejections]
    assert any("ahead" in r for r in reasons) and any("out of order" in r for r in reasons)


def test_loopback_nan_policy_action_holds_the_fingers(setup):
    class NanPolicy:
        def reset(self, info):
            pass

        def __call__(self, obs):
            return np.full(18, np.nan)

    lb = _loopback(setup, policy=NanPolicy())
    lb.run_until(0.4)
    assert lb.runtime().mode is Mode.ACTIVE and lb.hand_commands
    assert np.ptp([q for _, q in lb.hand_commands], axis=0).max() < 1e-6
    assert lb.dep.supervisor.policy.refused > 0


def test_simulated_drivers_reject_out_of_order_commands_then_re_sync(setup):
    lb = _loopback(setup)
    lb.run_until(0.3)
    q = lb.arm_position()
    lb.publish(lm.UR10E_COMMAND, lm.encode_arm_command(5, q + 0.2))
    lb.run_until(0.35)
    assert any("out of order" in r for r in lb.hw.rejected_commands())
    assert np.abs(lb.arm_position() - q).max() < 0.05  # never went toward the stale command
    # A restarted deploy side (its clock from 0 again) is taken up after the driver's re-sync timeout.
    lb.restart_deploy()
    lb.run_until(0.7)
    assert lb.runtime().mode is Mode.ACTIVE
    rx = lb.hw.arm_receiver
    ctx = rx.GetMyContextFromRoot(lb.hw_sim.get_context())
    assert np.allclose(rx.command(ctx), lb.arm_commands[-1][1], atol=0.01)


# --- item 8: LCM URL policy ------------------------------------------------------------------------
@pytest.mark.parametrize("url, ok", [
    ("memq://", True), ("udpm://239.255.76.67:7667?ttl=0", True),
    ("", False), ("   ", False), ("udpm://239.255.76.67:7667", False), ("udpm://239.255.76.67:7667?ttl=1", False),
    ("tcpq://10.0.0.2:7700", False), ("file:///tmp/x.lcmlog?mode=w", False),
])
def test_lcm_url_policy(url, ok):
    from systems.lcm_interface import LcmUrlError, check_lcm_url
    if ok:
        assert check_lcm_url(url) == url
    else:
        with pytest.raises(LcmUrlError):
            check_lcm_url(url)
        if url.strip():
            assert check_lcm_url(url, allow_network=True) == url
