"""Simulated UR10e + ShadowHand + object + human tracker that speak the real robots' LCM messages.

``python -m systems.hardware_sim --lcm-url URL --scenario ur10e.yaml --object cylinder_000`` runs the
station (``build_station``, ur10e variant, ``arm_command: joint_position``) and in place of the robot
drivers:

* consumes ``UR10E_COMMAND`` (lcmt_iiwa_command) and ``SHADOW_HAND_COMMAND`` (lcmt_robot_state),
  holding the last valid command and logging (and counting) invalid ones, as a driver would;
* publishes ``UR10E_STATUS`` (lcmt_iiwa_status, 200 Hz) and ``SHADOW_HAND_STATUS``
  (lcmt_allegro_status, 100 Hz);
* plays a human: ``TRACKER_WRIST_POSE`` (100 Hz) along a sampled approach to a side wrap grasp of the
  object (``sample_wrist_trajectory``), then the lift test's hold-rise-hold; ``OBJECT_CLOUD`` is
  captured once and re-sent every 0.5 s with the same utime for late subscribers;
* optionally injects faults into its own outgoing messages (``--fault CHANNEL:KIND:START:END``).

Like a real UR10e driver, the simulator takes joint commands: the last valid UR10E_COMMAND goes
straight into the station's ``arm_position_commanded`` input (the scenario's ``arm_command`` is
forced to ``joint_position``, whatever the YAML says), which the arm's PD tracks as
[q_cmd; finite-difference velocity] sampled every ``arm_command_period`` (5 ms). There is no
wrist pose and no IK on the robot side.

``--log PATH`` records all traffic to an LCM log; ``--replay PATH`` republishes a log instead of
simulating. utimes are the simulated clock plus ``CLOCK_OFFSET`` (1 s), so none is the reserved 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem
from pydrake.systems.primitives import ConstantValueSource

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.scenario import Scenario
from graspgf_drake.poses import pose_to_vector, vector_to_pose
from systems.station import Station, build_station
from graspgf_drake.task.config import LiftTest
from systems.episode import lift_poses
from graspgf_drake.task.observation import split_finger_state
from systems import lcm_messages as lm
from systems.lcm_interface import GatedLcmPublisher, add_subscribers
from systems.wrist_trajectory_source import WristTrajectorySource

log = logging.getLogger("graspgf.hardware_sim")

CLOCK_OFFSET = 1.0
FAULT_KINDS = ("silent", "nan", "wrong_length", "old_utime", "jump")


def sim_utime(t: float) -> int:
    return int(round((t + CLOCK_OFFSET) * 1e6))


@dataclass(frozen=True)
class Fault:
    """Corrupt the messages this simulator sends on ``channel`` while ``start <= t < end``.

    kinds: ``silent`` (send nothing), ``nan`` (first value NaN), ``wrong_length`` (one value short),
    ``old_utime`` (utime 0.5 s in the past), ``jump`` (wrist pose +0.5 m in x; tracker only).
    """

    channel: str
    kind: str
    start: float
    end: float = float("inf")

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind {self.kind!r} is not one of {FAULT_KINDS}")
        if self.channel not in (lm.TRACKER_WRIST_POSE, lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS):
            raise ValueError(f"faults can be injected on the tracker and status channels, not {self.channel!r}")

    @staticmethod
    def parse(text: str) -> "Fault":
        """``CHANNEL:KIND:START[:END]``, e.g. ``TRACKER_WRIST_POSE:silent:0.6:0.9``."""
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise ValueError(f"--fault {text!r}: expected CHANNEL:KIND:START[:END]")
        return Fault(parts[0], parts[1], float(parts[2]), float(parts[3]) if len(parts) == 4 else float("inf"))


def _faulted(faults, channel: str, t: float, values: list, utime: int):
    """(values, utime) after the active faults on ``channel``, or None to stay silent."""
    for f in faults:
        if f.channel != channel or not f.start <= t < f.end:
            continue
        if f.kind == "silent":
            return None
        values = list(values)
        if f.kind == "nan":
            values[0] = float("nan")
        elif f.kind == "wrong_length":
            values = values[:-1]
        elif f.kind == "old_utime":
            utime -= 500_000
        elif f.kind == "jump":
            values[0] += 0.5
    return values, utime


# --- robot-side command receivers ------------------------------------------------------------------
class _CommandReceiver(LeafSystem):
    """Holds the last valid command of one robot; invalid messages are logged, counted and ignored."""

    def __init__(self, channel: str, n: int, decode, lower, upper, period: float):
        super().__init__()
        self.channel, self._decode = channel, decode
        self._lower, self._upper = np.asarray(lower), np.asarray(upper)
        self.rejections: list[str] = []  # diagnostics (not Context state), like WristDifferentialIK's
        self._msg = self.DeclareAbstractInputPort("command", AbstractValue.Make(lm.CHANNEL_TYPES[channel]()))
        self._initial = self.DeclareVectorInputPort("initial_position", n)
        self._n = n
        self._state = self.DeclareDiscreteState(n + 1)  # [command; last utime]
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialise)

    def _initialise(self, context, discrete_state) -> EventStatus:
        discrete_state.set_value(np.concatenate([self._initial.Eval(context), [0.0]]))
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state) -> EventStatus:
        x = context.get_discrete_state_vector().CopyToVector()
        msg = self._msg.Eval(context)
        if lm.is_empty(msg) or lm.message_utime(msg) == x[-1]:
            return EventStatus.DidNothing()
        x[-1] = lm.message_utime(msg)
        try:
            utime, q = self._decode(msg)
            if np.any(q < self._lower - 1e-6) or np.any(q > self._upper + 1e-6):  # float32 hand targets
                raise lm.MessageError(self.channel, f"command outside the joint limits: {q}")
            x[:self._n] = q
        except lm.MessageError as e:
            self.rejections.append(e.reason)
            log.error("robot driver rejected %s: %s", self.channel, e.reason)
        discrete_state.set_value(x)
        return EventStatus.Succeeded()

    def command(self, context) -> np.ndarray:
        return context.get_discrete_state_vector().CopyToVector()[:self._n]


class ArmCommandReceiver(_CommandReceiver):
    """UR10E_COMMAND -> ``arm_position_commanded`` (6), the station's joint-command input."""

    def __init__(self, period: float):
        super().__init__(lm.UR10E_COMMAND, 6, lm.decode_arm_command, ur.POSITION_LOWER, ur.POSITION_UPPER, period)
        self.DeclareVectorOutputPort("arm_position_commanded", 6,
                                     lambda c, o: o.SetFromVector(self.command(c)), {self.xd_ticket()})


class HandCommandReceiver(_CommandReceiver):
    """SHADOW_HAND_COMMAND -> ``finger_targets`` (18)."""

    def __init__(self, period: float):
        super().__init__(lm.SHADOW_HAND_COMMAND, 18, lm.decode_hand_command, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER,
                         period)
        self.DeclareVectorOutputPort("finger_targets", 18, lambda c, o: o.SetFromVector(self.command(c)),
                                     {self.xd_ticket()})


# --- robot-side status and tracker senders --------------------------------------------------------
class ArmStatusSender(LeafSystem):
    def __init__(self, q_index, v_index, nx: int, faults=()):
        super().__init__()
        self._qi, self._vi, self._faults = np.asarray(q_index), np.asarray(v_index), tuple(faults)
        self._x = self.DeclareVectorInputPort("plant_state", nx)
        self._cmd = self.DeclareVectorInputPort("arm_position_commanded", 6)
        self.DeclareAbstractOutputPort("message", lambda: AbstractValue.Make(None), self._calc)

    def arm_position(self, context) -> np.ndarray:
        return self._x.Eval(context)[self._qi]

    def _calc(self, context, out):
        x, t = self._x.Eval(context), context.get_time()
        r = _faulted(self._faults, lm.UR10E_STATUS, t, list(x[self._qi]), sim_utime(t))
        if r is None:
            out.set_value(None)
            return
        q, utime = r
        msg = lm.encode_arm_status(utime, q, x[self._vi][:len(q)], self._cmd.Eval(context)[:len(q)])
        msg.num_joints = len(q)
        out.set_value(msg)


class HandStatusSender(LeafSystem):
    def __init__(self, faults=()):
        super().__init__()
        self._faults = tuple(faults)
        self._fs = self.DeclareVectorInputPort("finger_state", 44)
        self._targets = self.DeclareVectorInputPort("finger_targets", 18)
        self.DeclareAbstractOutputPort("message", lambda: AbstractValue.Make(None), self._calc)

    def _calc(self, context, out):
        fs, t = self._fs.Eval(context), context.get_time()
        r = _faulted(self._faults, lm.SHADOW_HAND_STATUS, t, list(fs[:22]), sim_utime(t))
        if r is None:
            out.set_value(None)
            return
        q, utime = r
        cmd = hd.coupled_full_q(self._targets.Eval(context))
        msg = lm.encode_hand_status(utime, q, fs[22:22 + len(q)], cmd[:len(q)])
        msg.num_joints = len(q)
        out.set_value(msg)


class TrackerSender(LeafSystem):
    """The human wrist tracker: the trajectory source's pose as a TRACKER_WRIST_POSE message."""

    def __init__(self, faults=()):
        super().__init__()
        self._faults = tuple(faults)
        self._pose = self.DeclareVectorInputPort("wrist_pose", 7)
        self.DeclareAbstractOutputPort("message", lambda: AbstractValue.Make(None), self._calc)

    def _calc(self, context, out):
        t = context.get_time()
        r = _faulted(self._faults, lm.TRACKER_WRIST_POSE, t, list(self._pose.Eval(context)), sim_utime(t))
        if r is None:
            out.set_value(None)
            return
        pose, utime = r
        msg = lm.encode_wrist_pose(utime, pose + [0.0] * (7 - len(pose)))
        msg.num_joints, msg.joint_position = len(pose), list(pose)
        out.set_value(msg)


# --- the human's task ----------------------------------------------------------------------------
def side_grasp_wrist_pose(obj, object_pose, standoff: float = 0.002, depth: float = 0.12) -> np.ndarray:
    """A side wrap grasp: palm facing the object's +y side, fingers along its +x, thumb up, the object
    ``depth`` along the fingers from the wrist and ``standoff`` off the palm (lifts cylinder_000)."""
    R_OH = RotationMatrix(np.column_stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]))
    offset = np.array([0.0, -(0.5 * obj.extents[1] + hd.LINK_BY_NAME[hd.PREFIX + "palm"].geometry[0].size[1] / 2
                              + standoff), depth])
    X_OH = RigidTransform(R_OH, -(R_OH.matrix() @ offset))
    return pose_to_vector(vector_to_pose(object_pose) @ X_OH)


@dataclass
class HumanTask:
    """What the simulated human does: the object's pose, the approach (ticks), then a lift."""

    object_pose: np.ndarray
    approach: np.ndarray               # (T+1, 7) wrist poses at the policy ticks, ending at the grasp
    cloud_W: np.ndarray                # (1024, 3)
    goal_joints: np.ndarray | None = None
    initial_joints: np.ndarray = field(default_factory=hd.open_hand)
    lift_height: float = 0.2

    def tracker_poses(self, dt: float) -> np.ndarray:
        """Approach, then the lift test's hold-rise-hold (systems.episode.lift_poses)."""
        return np.vstack([self.approach, lift_poses(self.approach[-1], dt, LiftTest(height=self.lift_height))[1:]])

    def episode_spec(self):
        """The same episode for the pure simulation (GraspEpisode)."""
        from graspgf_drake.task.spec import EpisodeSpec
        return EpisodeSpec(object_pose=self.object_pose, trajectory=self.approach, cloud=self.cloud_W,
                           initial_joints=self.initial_joints, goal_joints=self.goal_joints)


def sample_human_task(obj, rng: np.random.Generator, goal_joints=None, grasp_wrist_pose=None,
                      xy=(0.0, 0.0)) -> HumanTask:
    """Object at rest at ``xy``; approach sampled as in training towards ``grasp_wrist_pose``
    (default :func:`side_grasp_wrist_pose`), one unmixed pattern (the evaluation setting)."""
    from graspgf_drake.poses import cloud_in_world, object_rest_pose
    from graspgf_drake.task.sampler import HandFK
    from graspgf_drake.task.scripted import power_grasp_posture
    from graspgf_drake.trajectories import load_default_patterns, sample_wrist_trajectory

    goal = power_grasp_posture() if goal_joints is None else np.asarray(goal_joints, float)
    object_pose = object_rest_pose(obj, xy=xy)
    final = side_grasp_wrist_pose(obj, object_pose) if grasp_wrist_pose is None else np.asarray(grasp_wrist_pose)
    tips = HandFK().fingertips(final, goal)
    pats = load_default_patterns()
    approach = sample_wrist_trajectory(rng, final, tips.mean(axis=0), pats.split("train"), pats.rotation_change,
                                       mix=False)
    return HumanTask(object_pose, approach, cloud_in_world(object_pose, obj.cloud.astype(float)), goal)


# --- the Diagram -----------------------------------------------------------------------------------
@dataclass
class HardwareSim:
    diagram: Diagram
    station: Station
    tracker_source: WristTrajectorySource
    arm_receiver: ArmCommandReceiver
    hand_receiver: HandCommandReceiver
    task: HumanTask

    def initialise(self, root_context) -> None:
        """Put robot, hand and object at the task's start and install the tracker trajectory."""
        st, task = self.station, self.task
        dt = st.scenario.policy_dt
        self.tracker_source.set_trajectory(self.tracker_source.GetMyMutableContextFromRoot(root_context),
                                           task.tracker_poses(dt), 0.0)
        st.set_wrist(root_context, task.approach[0])
        st.set_fingers(root_context, task.initial_joints)
        if st.object_body_index is not None:
            st.set_object(root_context, task.object_pose)

    def rejected_commands(self) -> list[str]:
        return self.arm_receiver.rejections + self.hand_receiver.rejections


def build_hardware_sim(scenario: Scenario, obj, lcm, task: HumanTask, faults=(), lcm_interface: bool = True,
                       arm_status_period: float = 0.005, hand_status_period: float = 0.01,
                       tracker_period: float = 0.01, cloud_period: float = 0.5, meshcat=None) -> HardwareSim:
    if scenario.variant != "ur10e":
        raise ValueError(f"the hardware simulator needs the ur10e scenario variant, got {scenario.variant!r}")
    b = DiagramBuilder()
    if lcm_interface:
        b.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
    # The robot side takes joint commands, like the real UR10e driver.
    station = build_station(dataclasses.replace(scenario, arm_command="joint_position"), obj, meshcat=meshcat)
    sd = b.AddNamedSystem("station", station.diagram)
    plant, arm = station.plant, station.wrist_instance
    q_idx = [plant.GetJointByName(n, arm).position_start() for n in ur.JOINT_NAMES]
    v_idx = [plant.num_positions() + plant.GetJointByName(n, arm).velocity_start() for n in ur.JOINT_NAMES]
    subs = add_subscribers(b, lcm, (lm.UR10E_COMMAND, lm.SHADOW_HAND_COMMAND))
    arm_rx = b.AddNamedSystem("ur10e_driver", ArmCommandReceiver(scenario.time_step))
    hand_rx = b.AddNamedSystem("shadow_hand_driver", HandCommandReceiver(scenario.time_step))
    arm_tx = b.AddNamedSystem("ur10e_status", ArmStatusSender(q_idx, v_idx, plant.num_multibody_states(), faults))
    hand_tx = b.AddNamedSystem("shadow_hand_status", HandStatusSender(faults))
    source = b.AddNamedSystem("human_wrist", WristTrajectorySource(policy_dt=scenario.policy_dt))
    tracker = b.AddNamedSystem("tracker", TrackerSender(faults))

    b.Connect(subs[lm.UR10E_COMMAND].get_output_port(), arm_rx.GetInputPort("command"))
    b.Connect(subs[lm.SHADOW_HAND_COMMAND].get_output_port(), hand_rx.GetInputPort("command"))
    # Before any command the drivers hold where the robots are.
    arm_q = b.AddNamedSystem("arm_position_selector", _Select(q_idx, plant.num_multibody_states()))
    b.Connect(sd.GetOutputPort("plant_state"), arm_q.get_input_port())
    b.Connect(arm_q.get_output_port(), arm_rx.GetInputPort("initial_position"))
    hand_q = b.AddNamedSystem("hand_position_selector", _ActuatedPositions())
    b.Connect(sd.GetOutputPort("finger_state"), hand_q.get_input_port())
    b.Connect(hand_q.get_output_port(), hand_rx.GetInputPort("initial_position"))
    b.Connect(arm_rx.GetOutputPort("arm_position_commanded"), sd.GetInputPort("arm_position_commanded"))
    b.Connect(hand_rx.GetOutputPort("finger_targets"), sd.GetInputPort("finger_targets"))

    b.Connect(sd.GetOutputPort("plant_state"), arm_tx.GetInputPort("plant_state"))
    b.Connect(arm_rx.GetOutputPort("arm_position_commanded"), arm_tx.GetInputPort("arm_position_commanded"))
    b.Connect(sd.GetOutputPort("finger_state"), hand_tx.GetInputPort("finger_state"))
    b.Connect(hand_rx.GetOutputPort("finger_targets"), hand_tx.GetInputPort("finger_targets"))
    b.Connect(source.GetOutputPort("wrist_pose"), tracker.GetInputPort("wrist_pose"))
    for name, sender, channel, period in ((
            "pub_ur10e_status", arm_tx, lm.UR10E_STATUS, arm_status_period),
            ("pub_shadow_hand_status", hand_tx, lm.SHADOW_HAND_STATUS, hand_status_period),
            ("pub_tracker", tracker, lm.TRACKER_WRIST_POSE, tracker_period)):
        pub = b.AddNamedSystem(name, GatedLcmPublisher(channel, lcm, period))
        b.Connect(sender.get_output_port(), pub.get_input_port())
    cloud = b.AddNamedSystem("object_cloud", ConstantValueSource(AbstractValue.Make(
        lm.encode_cloud(sim_utime(0.0), task.cloud_W))))
    cloud_pub = b.AddNamedSystem("pub_object_cloud", LcmPublisherSystem.Make(
        lm.OBJECT_CLOUD, lm.CHANNEL_TYPES[lm.OBJECT_CLOUD], lcm, publish_period=cloud_period))
    b.Connect(cloud.get_output_port(), cloud_pub.get_input_port())
    b.ExportOutput(sd.GetOutputPort("object_pose"), "object_pose")
    b.ExportOutput(sd.GetOutputPort("wrist_pose_measured"), "wrist_pose_measured")
    b.ExportOutput(sd.GetOutputPort("finger_state"), "finger_state")
    b.ExportOutput(arm_q.get_output_port(), "arm_position_measured")
    diagram = b.Build()
    diagram.set_name("hardware_sim")
    return HardwareSim(diagram, station, source, arm_rx, hand_rx, task)


class _Select(LeafSystem):
    def __init__(self, index, n: int):
        super().__init__()
        self._i = np.asarray(index)
        self.DeclareVectorInputPort("x", n)
        self.DeclareVectorOutputPort("y", len(index), lambda c, o: o.SetFromVector(self.get_input_port().Eval(c)[self._i]))


class _ActuatedPositions(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("finger_state", 44)
        self.DeclareVectorOutputPort("q", 18, lambda c, o: o.SetFromVector(
            split_finger_state(self.get_input_port().Eval(c))[0]))


# --- command line ----------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m systems.hardware_sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--lcm-url", default="memq://", help="LCM URL (default memq://, in-process only; never udpm)")
    p.add_argument("--scenario", default="ur10e.yaml", help="scenario YAML (ur10e variant)")
    p.add_argument("--object", default="cylinder_000", help="object name in the library")
    p.add_argument("--cache-dir", default=".cache/objects", help="object library cache")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampled human approach")
    p.add_argument("--duration", type=float, default=4.0, help="simulated seconds")
    p.add_argument("--realtime", type=float, default=1.0, help="target realtime rate (0: as fast as possible)")
    p.add_argument("--fault", action="append", default=[], help="CHANNEL:KIND:START[:END], kinds " + ", ".join(FAULT_KINDS))
    p.add_argument("--log", help="record all LCM traffic to this LCM log file")
    p.add_argument("--replay", help="republish this LCM log (recorded spacing) instead of simulating")
    return p


def main(argv=None) -> int:
    from pydrake.systems.analysis import Simulator

    from graspgf_drake.objects import ObjectLibrary
    from graspgf_drake.scenario import load_scenario
    from systems.lcm_interface import LcmRecorder, open_lcm, replay_log

    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    lcm = open_lcm(args.lcm_url)
    if args.replay:
        n = replay_log(args.replay, lcm, speed=args.realtime)
        log.info("replayed %d messages from %s", n, args.replay)
        return 0
    recorder = LcmRecorder(lcm, args.log) if args.log else None
    scenario = load_scenario(args.scenario)
    obj = ObjectLibrary(cache_dir=args.cache_dir).get(args.object)
    task = sample_human_task(obj, np.random.default_rng(args.seed))
    faults = [Fault.parse(f) for f in args.fault]
    hw = build_hardware_sim(scenario, obj, lcm, task, faults)
    sim = Simulator(hw.diagram)
    hw.initialise(sim.get_mutable_context())
    sim.set_target_realtime_rate(args.realtime)
    sim.Initialize()
    sim.AdvanceTo(args.duration)
    z = hw.diagram.GetOutputPort("object_pose").Eval(sim.get_context())[2]
    log.info("done: object height %.3f m (rest %.3f m), %d rejected commands", z, obj.rest_height,
             len(hw.rejected_commands()))
    if recorder is not None:
        recorder.close()
        log.info("recorded %d messages to %s", recorder.count, args.log)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
