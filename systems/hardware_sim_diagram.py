"""The hardware simulator's Diagram: the station (ur10e, joint commands) with simulated drivers,
a tracker playing the human and the object cloud, all speaking the real robots' LCM messages.

``build_hardware_sim(scenario, obj, lcm, task, faults)``; the CLI is ``python -m systems.hardware_sim``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem
from pydrake.systems.primitives import ConstantValueSource

from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.scenario import Scenario
from systems.station import Station, build_station
from systems import lcm_messages as lm
from systems.hardware_drivers import (ActuatedPositions, ArmCommandReceiver, ArmStatusSender, HandCommandReceiver,
                                      HandStatusSender, JointSelector, TrackerSender, sim_utime)
from systems.human_task import HumanTask
from systems.lcm_interface import GatedLcmPublisher, add_subscribers
from systems.wrist_trajectory_source import WristTrajectorySource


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
    arm_q = b.AddNamedSystem("arm_position_selector", JointSelector(q_idx, plant.num_multibody_states()))
    b.Connect(sd.GetOutputPort("plant_state"), arm_q.get_input_port())
    b.Connect(arm_q.get_output_port(), arm_rx.GetInputPort("initial_position"))
    hand_q = b.AddNamedSystem("hand_position_selector", ActuatedPositions())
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
