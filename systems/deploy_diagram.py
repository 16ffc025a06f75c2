"""The deploy Diagram (the hardware station of the deployment): controllers on LCM instead of a plant.

Like manipulation's ``MakeHardwareStation(hardware=True)``: the same controllers as in simulation
(WristDifferentialIK, FingerTargetIntegrator, PolicySystem) with an LCM inbox and publishers in
place of the plant, and a :class:`~systems.deploy_supervisor.DeploySupervisor` (safety layer + grasp
lifecycle) between them::

    TRACKER_WRIST_POSE, UR10E_STATUS, SHADOW_HAND_STATUS, OBJECT_CLOUD, ESTOP, HAND_RELEASE
        -> LcmInbox -> supervisor --wrist_pose--> WristDifferentialIK --arm_desired_state--------+
                         |  ^ --finger_state, wrist_pose, wrist_history--> PolicySystem           |
                         |  +------------- policy_action ----------------------+                  |
                         +--action--> FingerTargetIntegrator --finger_targets--> supervisor <-----+
        supervisor --arm_command (5 ms)--> UR10E_COMMAND,  --hand_command (25 ms)--> SHADOW_HAND_COMMAND

Any FingerPolicy (``reset(info)``, ``__call__(obs)``) plugs in through :func:`build_deploy`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder

from graspgf_drake.scenario import Scenario
from graspgf_drake.task.observation import split_finger_state
from systems import lcm_messages as lm
from systems.deploy_supervisor import SUBSCRIBED, DeploySupervisor, EpisodePolicy, LifecycleConfig
from systems.finger_controller import FingerTargetIntegrator
from systems.lcm_interface import GatedLcmPublisher, LcmInbox, pump_until
from systems.policy_system import FingerPolicy, PolicySystem, add_policy
from systems.safety import SafetyConfig
from systems.station import arm_base_transform
from systems.wrist_tracking import WristDifferentialIK

log = logging.getLogger("graspgf.deploy")

CONTROL_PERIOD = Scenario.deploy_control_period  # the default; a deployment uses its scenario's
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
        which takes in the messages received so far). False without a valid hand status: the
        targets then start at zero, and nothing is sent before the hand reports anyway."""
        mon = self.runtime(root_context).monitor
        if mon.hand_q is None:
            log.warning("finger targets not seeded: no valid %s yet", lm.SHADOW_HAND_STATUS)
            return False
        self.integrator.set_targets(self.integrator.GetMyMutableContextFromRoot(root_context),
                                    split_finger_state(np.concatenate([mon.hand_q, mon.hand_v]))[0])
        return True

    def runtime(self, root_context):
        return self.supervisor.runtime(root_context)


def build_deploy(scenario: Scenario, lcm, policy: FingerPolicy, safety: SafetyConfig | None = None,
                 lifecycle: LifecycleConfig | None = None, lcm_interface: bool = True,
                 policy_info: dict | None = None) -> Deploy:
    """The deploy Diagram for ``scenario`` (its arm base pose, policy and IK periods) on ``lcm``.

    Its inbox subscribes at once: messages that arrive before ``Simulator.Initialize`` are taken in
    there (the first valid UR10E_STATUS seeds the IK; without one Initialize raises)."""
    if scenario.variant != "ur10e":
        raise ValueError(f"deployment drives the UR10e: scenario variant must be 'ur10e', got {scenario.variant!r}")
    from pydrake.systems.lcm import LcmInterfaceSystem

    b = DiagramBuilder()
    if lcm_interface:
        b.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
    X_WB = arm_base_transform(scenario)
    period = scenario.deploy_control_period
    sup = b.AddNamedSystem("supervisor", DeploySupervisor(
        EpisodePolicy(policy), LcmInbox(lcm, SUBSCRIBED), scenario.policy_dt, period,
        safety or SafetyConfig(command_period=period), lifecycle, X_WB, policy_info))
    ik = b.AddNamedSystem("wrist_differential_ik", WristDifferentialIK(X_WB, period=scenario.diff_ik_period))
    # On the robot a zero action must hold the fingers where they are commanded (a fault, an e-stop
    # or a bad policy output freezes the targets), and the supervisor's squeeze is expressed as
    # actions on the previous targets: the deployment adds actions to the previous targets
    # (DEPLOY_ACTION_BASE), not to the measured joints as the paper's task does.
    integ = b.AddNamedSystem("finger_target_integrator", FingerTargetIntegrator(
        scenario.policy_dt, scenario.task.action_scale, base=DEPLOY_ACTION_BASE))
    # The same policy wiring as the task Diagram (systems.policy_system.add_policy).
    pol = add_policy(b, sup.policy, scenario.policy_dt, {
        "finger_state": sup.GetOutputPort("finger_state"), "finger_targets": integ.GetOutputPort("finger_targets"),
        "wrist_pose": sup.GetOutputPort("wrist_pose"), "wrist_history": sup.GetOutputPort("wrist_history")}
    ).policy_system
    b.Connect(sup.GetOutputPort("wrist_pose"), ik.GetInputPort("wrist_pose_desired"))
    b.Connect(sup.GetOutputPort("arm_position_measured"), ik.GetInputPort("arm_position_measured"))
    b.Connect(ik.GetOutputPort("arm_desired_state"), sup.GetInputPort("arm_desired_state"))
    b.Connect(sup.GetOutputPort("action"), integ.GetInputPort("action"))
    b.Connect(integ.GetOutputPort("finger_targets"), sup.GetInputPort("finger_targets"))
    b.Connect(pol.GetOutputPort("action"), sup.GetInputPort("policy_action"))
    # Commands go out one millisecond after the supervisor computed them (publish events at a time
    # see the state before that time's updates).
    arm_pub = b.AddNamedSystem("pub_ur10e_command", GatedLcmPublisher(lm.UR10E_COMMAND, lcm, period, 0.001))
    hand_pub = b.AddNamedSystem("pub_shadow_hand_command", GatedLcmPublisher(
        lm.SHADOW_HAND_COMMAND, lcm, scenario.policy_dt, period + 0.001))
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


def wait_for_robots(deploy_lcm, timeout: float) -> bool:
    """Pump LCM until a *valid* status of both robots was received (the IK and targets are seeded
    from them); messages that do not decode or validate do not count."""
    valid = set()
    decoders = {lm.UR10E_STATUS: lm.decode_arm_status, lm.SHADOW_HAND_STATUS: lm.decode_hand_status}

    def seen(ch, data):
        try:
            decoders[ch](lm.CHANNEL_TYPES[ch].decode(data))
        except Exception:  # noqa: BLE001 - any byte string may arrive
            return
        valid.add(ch)

    for ch in decoders:
        deploy_lcm.Subscribe(ch, lambda data, ch=ch: seen(ch, data))
    return pump_until(deploy_lcm, lambda: len(valid) == 2, timeout)
