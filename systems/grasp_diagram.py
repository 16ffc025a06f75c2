"""The one Diagram of the task: station + wrist trajectory source + finger target integrator (+ policy).

    WristTrajectorySource --wrist_pose--> station.wrist_pose_desired
    FingerTargetIntegrator --finger_targets--> station.finger_targets
    policy (PolicySystem) --action--> FingerTargetIntegrator.action     (or the exported `action` port)
    GraspGFPrimitive --primitive_action--> policy.primitive_action      (policies that use a^p)

With ``policy=None`` the integrator's ``action`` input is exported, which is how the gym
environment drives it; with a policy the loop closes inside the Diagram (demo, verification).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder

from graspgf_drake.scenario import Scenario
from systems.station import Station, build_station
from systems.finger_controller import FingerTargetIntegrator
from systems.policy_system import FingerPolicy, PolicyWiring, add_policy
from systems.wrist_trajectory_source import WristTrajectorySource


@dataclass
class GraspDiagram:
    diagram: Diagram
    station: Station
    wrist_source: WristTrajectorySource
    integrator: FingerTargetIntegrator
    policy: PolicyWiring | None

    @property
    def policy_system(self):
        return None if self.policy is None else self.policy.policy_system


def build_grasp_diagram(scenario: Scenario, obj=None, policy: FingerPolicy | None = None,
                        meshcat: Meshcat | None = None) -> GraspDiagram:
    b = DiagramBuilder()
    station = build_station(scenario, obj, meshcat=meshcat)
    b.AddNamedSystem("station", station.diagram)
    source = b.AddNamedSystem("wrist_trajectory_source", WristTrajectorySource(policy_dt=scenario.policy_dt))
    task = scenario.task
    integrator = b.AddNamedSystem("finger_target_integrator", FingerTargetIntegrator(
        scenario.policy_dt, task.action_scale, base=task.action_base))
    sd = station.diagram
    if task.action_base == "measured":
        b.Connect(sd.GetOutputPort("finger_state"), integrator.GetInputPort("finger_state"))
    if not station.plays_wrist_path:
        b.Connect(source.GetOutputPort("wrist_pose"), sd.GetInputPort("wrist_pose_desired"))
    b.Connect(integrator.GetOutputPort("finger_targets"), sd.GetInputPort("finger_targets"))
    wiring = None
    if policy is not None:
        wiring = add_policy(b, policy, scenario.policy_dt, {
            "finger_state": sd.GetOutputPort("finger_state"), "finger_targets": integrator.GetOutputPort("finger_targets"),
            "wrist_pose": source.GetOutputPort("wrist_pose"), "wrist_history": source.GetOutputPort("wrist_history")})
        b.Connect(wiring.policy_system.GetOutputPort("action"), integrator.GetInputPort("action"))
    else:
        b.ExportInput(integrator.GetInputPort("action"), "action")
    for name in ("finger_state", "wrist_pose_measured", "object_pose", "contact_results", "query_object",
                 "body_poses", "plant_state"):
        b.ExportOutput(sd.GetOutputPort(name), name)
    b.ExportOutput(source.GetOutputPort("wrist_pose"), "wrist_pose")
    b.ExportOutput(source.GetOutputPort("wrist_history"), "wrist_history")
    b.ExportOutput(integrator.GetOutputPort("finger_targets"), "finger_targets")
    diagram = b.Build()
    diagram.set_name("graspgf_task")
    return GraspDiagram(diagram, station, source, integrator, wiring)
