"""The deployment's promise under fault injection (docs/lcm_deployment.md, "What is guaranteed").

Deploy + hardware simulator on one memq:// LCM (never multicast). While the human approaches and
lifts, a hostile bus adds, at random rates: byte strings of any length on every input channel,
well-formed messages with any timestamp (0, past, far future), NaN, wrong sizes, wrist poses anywhere,
bursts, e-stops of any stamp or shape followed by fresh all-clears; the simulator's own senders fall
silent, send NaN or wrong lengths, jump, restart their clock; the deploy side is restarted once.
Every command on the wire must be finite, inside the joint limits and velocity limits, with the wrist
inside the workspace and under the wrist speed; an e-stop or lost tracker input must freeze the
commands within one control period plus the watchdog.
"""

from __future__ import annotations

import numpy as np
import pytest
from drake import lcmt_drake_signal
from pydrake.lcm import DrakeLcm

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.arm.kinematics import arm_kinematics
from graspgf_drake.scenario import load_scenario
from systems.station import arm_base_transform
from systems import lcm_messages as lm
from systems.deploy_diagram import CONTROL_PERIOD
from systems.fault_injection import FAULT_CHANNELS, Fault
from systems.hardware_drivers import sim_utime
from systems.safety import SafetyConfig

INPUTS = (lm.TRACKER_WRIST_POSE, lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS, lm.OBJECT_CLOUD, lm.ESTOP, lm.HAND_RELEASE)
DURATION = 1.6


def _random_message(rng, channel, t):
    """Something a broken or hostile sender might put on ``channel``: bytes or an lcmt_* message."""
    kind = rng.integers(6)
    if kind == 0:
        return bytes(rng.integers(0, 256, rng.integers(0, 300), dtype=np.uint8))
    stamp = int(rng.choice([0, 1, sim_utime(t) - 10**6, sim_utime(t) + 3600 * 10**6, sim_utime(t),
                            int(rng.integers(1, 2**62))]))
    if channel == lm.TRACKER_WRIST_POSE:
        pose = np.concatenate([rng.normal([0, -0.3, 0.3], 1.0), [1, 0, 0, 0]])
        msg = lm.encode_wrist_pose(stamp, pose)
    elif channel == lm.UR10E_STATUS:
        q = rng.uniform(-7, 7, 6)
        msg = lm.encode_arm_status(stamp, q, rng.normal(size=6), q)
    elif channel == lm.SHADOW_HAND_STATUS:
        msg = lm.encode_hand_status(stamp, rng.uniform(-1, 2, 22), rng.normal(size=22), np.zeros(22))
    elif channel == lm.OBJECT_CLOUD:
        msg = lm.encode_cloud(stamp, rng.normal(size=(int(rng.choice([1024, 10])), 3)))
    else:
        msg = lcmt_drake_signal()
        name = lm.ESTOP_SIGNAL if channel == lm.ESTOP else lm.RELEASE_SIGNAL
        msg.dim, msg.val, msg.coord, msg.timestamp = 1, [float(rng.choice([0, 1, 0.5, np.nan]))], [name], stamp
    if kind == 2 and hasattr(msg, "joint_position"):
        msg.joint_position = [float("nan")] + list(msg.joint_position)[1:]
    if kind == 3 and hasattr(msg, "joint_position"):
        msg.joint_position = list(msg.joint_position)[:-1]
        if hasattr(msg, "joint_name"):  # lcmt_robot_state: one entry short, consistently
            msg.joint_name, msg.num_joints = list(msg.joint_name)[:-1], msg.num_joints - 1
    try:
        return msg.encode()
    except Exception:  # noqa: BLE001 - a field combination the encoder refuses: send its garbage instead
        return b"\xff" * int(rng.integers(1, 64))


def _engages(data: bytes) -> bool:
    """Whether the safety rules say this e-stop channel message stops the robot (all but an all-clear)."""
    try:
        m = lcmt_drake_signal.decode(data)
        return not (m.dim == 1 and list(m.coord) == [lm.ESTOP_SIGNAL] and m.timestamp > 0 and m.val[0] == 0.0)
    except Exception:  # noqa: BLE001
        return True


@pytest.fixture(scope="module")
def setup():
    from graspgf_drake.objects import ObjectLibrary
    from systems.human_task import sample_human_task
    obj = ObjectLibrary(cache_dir=".cache/objects").get("cylinder_000")
    return load_scenario("ur10e.yaml"), obj, sample_human_task(obj, np.random.default_rng(0))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fault_injection_keeps_every_command_safe(setup, seed):
    from systems.deploy_policy import default_policy
    from systems.loopback import Loopback
    scenario, obj, task = setup
    rng = np.random.default_rng(seed)
    kinds = ("silent", "nan", "wrong_length", "old_utime", "jump", "restart", "future")
    faults = [Fault(str(rng.choice(FAULT_CHANNELS)), str(rng.choice(kinds)), s, s + float(rng.uniform(0.01, 0.25)))
              for s in rng.uniform(0.1, DURATION - 0.2, 5)]
    silent_tracker = (0.7 + 0.1 * seed, 0.95 + 0.1 * seed)  # lost input: nothing at all on the tracker
    faults.append(Fault(lm.TRACKER_WRIST_POSE, "silent", *silent_tracker))
    lb = Loopback(scenario, obj, task, default_policy(task.goal_joints), lcm=DrakeLcm("memq://"), faults=faults)
    restart_at = float(rng.uniform(0.3, DURATION - 0.3))
    estops: list[tuple[float, float]] = []  # (published, cleared) loopback times
    state = {"estop": None, "restarted": False, "clear_stamp": 10**15}

    def hostile(lb):
        t = lb.time
        for _ in range(int(rng.poisson(0.6))):
            ch = str(rng.choice(INPUTS))
            if ch == lm.TRACKER_WRIST_POSE and silent_tracker[0] - 0.02 <= t < silent_tracker[1]:
                continue
            data = _random_message(rng, ch, t)
            if ch == lm.ESTOP:
                if state["estop"] is None and _engages(data):
                    state["estop"] = t
                elif state["estop"] is None:
                    continue  # all-clears are sent below, after an e-stop
            if ch == lm.HAND_RELEASE:
                continue  # opening the hand is a legitimate request; not what is tested here
            for _ in range(int(rng.choice([1, 1, 1, 20]))):  # sometimes a burst
                lb.publish(ch, data)
        if state["estop"] is not None and t - state["estop"] > 0.1 and rng.random() < 0.2:
            state["clear_stamp"] += 10**15  # newer than any stamp the hostile bus can send
            lb.publish(lm.ESTOP, lm.encode_signal(state["clear_stamp"], lm.ESTOP_SIGNAL, 0))
            estops.append((state["estop"], t))
            state["estop"] = None
        if not state["restarted"] and t >= restart_at:
            state["restarted"] = True
            lb.restart_deploy()

    segments = []  # arm / hand commands per deploy instance, (loopback time, values)
    t0s = [0.0]
    counts = {"arm": 0, "hand": 0}
    frozen = {"arm": 0, "hand": 0}

    def collect(lb):
        hostile(lb)
        if lb._dep_t0 != t0s[-1]:
            t0s.append(lb._dep_t0)

    lb.run_until(DURATION, collect)
    if state["estop"] is not None:
        estops.append((state["estop"], np.inf))

    assert estops and lb.restarts, "the run must exercise an e-stop and a restart"
    kin = arm_kinematics(arm_base_transform(scenario))
    cfg = SafetyConfig()
    assert not lb.undecodable and lb.arm_commands and lb.hand_commands
    # Split the command streams at the restart (each deploy instance stamps its own clock).
    for cmds, name in ((lb.arm_commands, "arm"), (lb.hand_commands, "hand")):
        u = np.array([c[0] for c in cmds], dtype=np.int64)
        cut = np.flatnonzero(np.diff(u) <= 0) + 1
        parts = np.split(np.arange(len(u)), cut)
        assert len(parts) <= len(t0s), f"{name} commands out of order beyond the restart"
        counts[name] = len(parts)
        for k, idx in enumerate(parts):
            t0 = t0s[len(t0s) - len(parts) + k]
            times = (u[idx] - 1) * 1e-6 + t0
            q = np.array([cmds[i][1] for i in idx])
            segments.append((name, times, q))
    for name, times, q in segments:
        lo, hi, vmax = ((ur.POSITION_LOWER, ur.POSITION_UPPER, ur.VELOCITY_LIMITS) if name == "arm" else
                        (hd.ACTUATED_LOWER, hd.ACTUATED_UPPER, np.full(18, cfg.hand_velocity_limit)))
        assert np.all(np.isfinite(q)) and np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
        dt = np.diff(times)
        assert np.all(np.abs(np.diff(q, axis=0)) <= vmax * dt[:, None] + 1e-6)
        if name == "arm":
            p = np.array([kin.wrist_pose(x).translation() for x in q])
            assert all(cfg.in_workspace(x) for x in p)
            assert np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) <= cfg.max_wrist_speed * dt + 1e-6)
        # E-stop: from one control period after it arrived (published after a step, taken in at the
        # next update) until it was cleared, every command is the same.
        for t_on, t_off in estops:
            sel = (times >= t_on + 2 * CONTROL_PERIOD) & (times < t_off)
            if sel.sum() > 1:
                assert np.ptp(q[sel], axis=0).max() == 0.0, (name, t_on, t_off)
                frozen[name] += int(sel.sum())
        # Lost tracker input: frozen within the watchdog plus one control period (plus the tracker's
        # own period, since its last message may have come that much before the silence).
        sel = (times >= silent_tracker[0] + cfg.wrist_timeout + CONTROL_PERIOD + 0.01) & (times < silent_tracker[1])
        if sel.sum() > 1 and name == "arm":
            assert np.ptp(q[sel], axis=0).max() == 0.0
            frozen["lost"] = int(sel.sum())
    assert frozen["arm"] > 10 and frozen.get("lost", 0) > 10, frozen  # the checks were not vacuous
