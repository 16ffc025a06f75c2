"""Deploys a finger policy to the physical UR10e + ShadowHand over LCM (the hardware station).

``python -m systems.deploy --lcm-url URL --scenario ur10e.yaml [--goal-joints ... | --grasp FILE]``

Like manipulation's ``MakeHardwareStation(hardware=True)``: the same controllers as in simulation
(WristDifferentialIK, FingerTargetIntegrator, PolicySystem) with LCM subscribers and publishers in
place of the plant, and a :class:`~systems.deploy_supervisor.DeploySupervisor` (safety layer + grasp
lifecycle) between them::

    TRACKER_WRIST_POSE, UR10E_STATUS, SHADOW_HAND_STATUS, OBJECT_CLOUD, ESTOP, HAND_RELEASE
        -> LcmSubscriberSystems -> supervisor --wrist_pose--> WristDifferentialIK --arm_desired_state--+
                                      |  ^ --finger_state, wrist_pose, wrist_history--> PolicySystem    |
                                      |  +------------- policy_action ----------------------+           |
                                      +--action--> FingerTargetIntegrator --finger_targets--> supervisor <+
        supervisor --arm_command (5 ms)--> UR10E_COMMAND,  --hand_command (25 ms)--> SHADOW_HAND_COMMAND

The default policy is :class:`~graspgf_drake.task.scripted.CloseToJoints` toward ``--goal-joints``,
a grasp file's ``joints`` or :func:`~graspgf_drake.task.scripted.power_grasp_posture`; any
FingerPolicy (``reset(info)``, ``__call__(obs)``) plugs in through :func:`build_deploy`.
``--with-hardware-sim`` runs the hardware simulator in the same process on the same LCM (memq://).
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from systems.wrist_tracking import WristDifferentialIK
from graspgf_drake.scenario import Scenario
from systems.station import arm_base_transform
from graspgf_drake.task.observation import split_finger_state
from systems import lcm_messages as lm
from systems.deploy_supervisor import DeploySupervisor, EpisodePolicy, LifecycleConfig, _SUBSCRIBED
from systems.finger_controller import FingerTargetIntegrator
from systems.lcm_interface import GatedLcmPublisher, add_subscribers, open_lcm, pump_until
from systems.policy_system import FingerPolicy, PolicySystem
from systems.safety import SafetyConfig

log = logging.getLogger("graspgf.deploy")

CONTROL_PERIOD = 0.005

DEPLOY_ACTION_BASE = "target"


@dataclass
class Deploy:
    diagram: Diagram
    supervisor: DeploySupervisor
    integrator: FingerTargetIntegrator
    policy_system: PolicySystem
    wrist_ik: WristDifferentialIK

    def prepare(self, root_context) -> bool:
        """Seed the finger targets with the hand's measured joints (call after Simulator.Initialize,
        which copies the first received messages into the subscribers). False without a hand status:
        the targets then start at zero, and nothing is sent before the hand reports anyway."""
        sup_ctx = self.supervisor.GetMyContextFromRoot(root_context)
        msg = self.supervisor.GetInputPort(lm.SHADOW_HAND_STATUS).Eval(sup_ctx)
        try:
            _, q, v = lm.decode_hand_status(msg)
        except lm.MessageError as e:
            log.warning("finger targets not seeded from the hand: %s", e)
            return False
        self.integrator.set_targets(self.integrator.GetMyMutableContextFromRoot(root_context),
                                    split_finger_state(np.concatenate([q, v]))[0])
        return True

    def runtime(self, root_context):
        return self.supervisor.runtime(root_context)


def build_deploy(scenario: Scenario, lcm, policy: FingerPolicy, safety: SafetyConfig | None = None,
                 lifecycle: LifecycleConfig | None = None, lcm_interface: bool = True,
                 policy_info: dict | None = None) -> Deploy:
    """The deploy Diagram for ``scenario`` (its arm base pose, policy and IK periods) on ``lcm``."""
    if scenario.variant != "ur10e":
        raise ValueError(f"deployment drives the UR10e: scenario variant must be 'ur10e', got {scenario.variant!r}")
    from pydrake.systems.lcm import LcmInterfaceSystem

    b = DiagramBuilder()
    if lcm_interface:
        b.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
    subs = add_subscribers(b, lcm, _SUBSCRIBED)
    X_WB = arm_base_transform(scenario)
    sup = b.AddNamedSystem("supervisor", DeploySupervisor(
        EpisodePolicy(policy), scenario.policy_dt, CONTROL_PERIOD,
        safety or SafetyConfig(command_period=CONTROL_PERIOD), lifecycle, X_WB, policy_info))
    ik = b.AddNamedSystem("wrist_differential_ik", WristDifferentialIK(X_WB, period=scenario.diff_ik_period))
    # The supervisor expresses the lift squeeze as actions on the previous targets, so deployment
    # keeps the "target" action base (DEPLOY_ACTION_BASE) whatever the scenario's task says.
    integ = b.AddNamedSystem("finger_target_integrator", FingerTargetIntegrator(
        scenario.policy_dt, scenario.task.action_scale, base=DEPLOY_ACTION_BASE))
    pol = b.AddNamedSystem("policy", PolicySystem(sup.policy, scenario.policy_dt))
    for ch, sub in subs.items():
        b.Connect(sub.get_output_port(), sup.GetInputPort(ch))
    b.Connect(sup.GetOutputPort("wrist_pose"), ik.GetInputPort("wrist_pose_desired"))
    b.Connect(sup.GetOutputPort("arm_position_measured"), ik.GetInputPort("arm_position_measured"))
    b.Connect(ik.GetOutputPort("arm_desired_state"), sup.GetInputPort("arm_desired_state"))
    b.Connect(sup.GetOutputPort("action"), integ.GetInputPort("action"))
    b.Connect(integ.GetOutputPort("finger_targets"), sup.GetInputPort("finger_targets"))
    for port in ("finger_state", "wrist_pose", "wrist_history"):
        b.Connect(sup.GetOutputPort(port), pol.GetInputPort(port))
    b.Connect(integ.GetOutputPort("finger_targets"), pol.GetInputPort("finger_targets"))
    b.Connect(pol.GetOutputPort("action"), sup.GetInputPort("policy_action"))
    # Commands go out one millisecond after the supervisor computed them (publish events at a time
    # see the state before that time's updates).
    arm_pub = b.AddNamedSystem("pub_ur10e_command", GatedLcmPublisher(lm.UR10E_COMMAND, lcm, CONTROL_PERIOD, 0.001))
    hand_pub = b.AddNamedSystem("pub_shadow_hand_command", GatedLcmPublisher(
        lm.SHADOW_HAND_COMMAND, lcm, scenario.policy_dt, CONTROL_PERIOD + 0.001))
    b.Connect(sup.GetOutputPort("arm_command"), arm_pub.get_input_port())
    b.Connect(sup.GetOutputPort("hand_command"), hand_pub.get_input_port())
    # The station's port names where they mean the same.
    b.ExportOutput(sup.GetOutputPort("finger_state"), "finger_state")
    b.ExportOutput(sup.GetOutputPort("wrist_pose"), "wrist_pose")
    b.ExportOutput(integ.GetOutputPort("finger_targets"), "finger_targets")
    b.ExportOutput(sup.GetOutputPort("arm_position_measured"), "arm_position_measured")
    diagram = b.Build()
    diagram.set_name("deploy")
    return Deploy(diagram, sup, integ, pol, ik)


def default_policy(goal_joints=None, close_steps: int = 10, task=None):
    """CloseToJoints toward ``goal_joints`` (default: the generic power grasp posture) for ``task``."""
    from graspgf_drake.task.config import TaskConfig
    from graspgf_drake.task.scripted import CloseToJoints, power_grasp_posture
    task = task or TaskConfig()
    goal = power_grasp_posture() if goal_joints is None else np.asarray(goal_joints, dtype=float)
    return CloseToJoints(goal=goal, close_steps=close_steps, horizon=task.horizon, action_base=DEPLOY_ACTION_BASE,
                         action_scale=task.action_scale)


def load_grasp_file(path) -> dict:
    """A grasp file: .npz or .json with ``joints`` (18, rad, ACTUATED_JOINTS order) and optionally
    ``wrist_pos`` (3) and ``wrist_quat`` (4, wxyz) of rh_wrist in the object frame."""
    path = Path(path)
    if path.suffix == ".json":
        data = json.loads(path.read_text())
    else:
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
    if "joints" not in data:
        raise ValueError(f"{path}: a grasp file needs 'joints' (18 values)")
    joints = np.asarray(data["joints"], dtype=float)
    if joints.shape != (18,) or not np.all(np.isfinite(joints)):
        raise ValueError(f"{path}: 'joints' must be 18 finite radians, got shape {joints.shape}")
    out = {"joints": joints}
    for k, n in (("wrist_pos", 3), ("wrist_quat", 4)):
        if k in data:
            v = np.asarray(data[k], dtype=float)
            if v.shape != (n,):
                raise ValueError(f"{path}: '{k}' must have {n} values, got shape {v.shape}")
            out[k] = v
    return out


def wait_for_robots(deploy_lcm, timeout: float) -> bool:
    """Pump LCM until both robots' statuses were received (the IK and targets are seeded from them)."""
    seen = set()
    for ch in (lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS):
        deploy_lcm.Subscribe(ch, lambda data, ch=ch: seen.add(ch))
    return pump_until(deploy_lcm, lambda: len(seen) == 2, timeout)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m systems.deploy", description=__doc__.split("\n\n")[0])
    p.add_argument("--lcm-url", default="memq://", help="LCM URL (default memq://: in-process only, so use it with "
                   "--with-hardware-sim; never a multicast udpm:// address)")
    p.add_argument("--scenario", default="ur10e.yaml", help="scenario YAML (ur10e variant)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--goal-joints", help="18 comma-separated radians (ACTUATED_JOINTS order) for CloseToJoints")
    g.add_argument("--grasp", help="grasp file (.npz/.json with 'joints', optional 'wrist_pos', 'wrist_quat')")
    p.add_argument("--close-steps", type=int, default=10, help="CloseToJoints closes over the last k of 50 ticks")
    p.add_argument("--duration", type=float, default=4.0, help="seconds to run")
    p.add_argument("--wait", type=float, default=10.0, help="seconds to wait for both robots' status")
    p.add_argument("--with-hardware-sim", action="store_true", help="run the hardware simulator in this process")
    p.add_argument("--object", default="cylinder_000", help="(with --with-hardware-sim) the object")
    p.add_argument("--seed", type=int, default=0, help="(with --with-hardware-sim) seed of the human approach")
    p.add_argument("--log", help="record all LCM traffic to this LCM log file")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    from graspgf_drake.scenario import load_scenario
    from systems.lcm_interface import LcmRecorder

    scenario = load_scenario(args.scenario)
    grasp = load_grasp_file(args.grasp) if args.grasp else None
    goal = (np.array([float(x) for x in args.goal_joints.split(",")]) if args.goal_joints
            else grasp["joints"] if grasp else None)
    if goal is not None and goal.shape != (18,):
        raise SystemExit(f"--goal-joints needs 18 values, got {goal.size}")
    policy = default_policy(goal, args.close_steps, scenario.task)
    lcm = open_lcm(args.lcm_url)
    recorder = LcmRecorder(lcm, args.log) if args.log else None
    if args.with_hardware_sim:
        from systems.loopback import Loopback
        from graspgf_drake.objects import ObjectLibrary
        from systems.hardware_sim import sample_human_task
        obj = ObjectLibrary(cache_dir=".cache/objects").get(args.object)
        wrist = None
        if grasp is not None and "wrist_pos" in grasp and "wrist_quat" in grasp:
            from graspgf_drake.poses import grasp_world_pose, object_rest_pose
            wrist = grasp_world_pose(object_rest_pose(obj), grasp["wrist_pos"], grasp["wrist_quat"])
        task = sample_human_task(obj, np.random.default_rng(args.seed), goal_joints=policy.goal, grasp_wrist_pose=wrist)
        loop = Loopback(scenario, obj, task, policy, lcm=lcm)
        loop.run_until(args.duration)
        z = loop.object_pose()[2]
        log.info("done: object rose %.3f m; mode %s, phase %s; %d rejected messages", z - obj.rest_height,
                 loop.runtime().mode.value, loop.runtime().lifecycle.phase.value, len(loop.runtime().monitor.rejections))
    else:
        dep = build_deploy(scenario, lcm, policy)
        if not wait_for_robots(lcm, args.wait):
            raise SystemExit(f"no {lm.UR10E_STATUS} and {lm.SHADOW_HAND_STATUS} within {args.wait} s on {args.lcm_url}; "
                             "is the robot driver (or python -m systems.hardware_sim) running on this URL?")
        sim = Simulator(dep.diagram)
        sim.set_target_realtime_rate(1.0)
        sim.Initialize()
        dep.prepare(sim.get_mutable_context())
        sim.AdvanceTo(args.duration)
        rt = dep.runtime(sim.get_context())
        log.info("done: mode %s, phase %s, %d rejected messages", rt.mode.value, rt.lifecycle.phase.value,
                 len(rt.monitor.rejections))
    if recorder is not None:
        recorder.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
