"""Builds the grasping station: the ShadowHand plant (floating wrist or UR10e), table and object.

Like manipulation's ``MakeHardwareStation``, one builder reads a :class:`~graspgf_drake.scenario.Scenario`
and returns a Diagram whose port names are the same for every variant, so the controllers and the
LCM hardware interface plug into either:

inputs
    ``finger_targets`` (18)      desired actuated finger joints, radians, ACTUATED_JOINTS order.
    ``wrist_pose_desired`` (7)   desired rh_wrist pose in the world [x, y, z, qw, qx, qy, qz]
                                 (``arm_command: wrist_pose``, the default, both variants).
    ``arm_position_commanded`` (6)  UR10e joint positions, rad, ``ur10e_description.JOINT_NAMES``
                                 order, in place of ``wrist_pose_desired`` (variant ``ur10e`` with
                                 ``arm_command: joint_position``, like ``iiwa.position`` in
                                 manipulation's HardwareStation; see :class:`ArmJointCommand`).
outputs
    ``finger_state`` (44)        22 finger joint positions (FINGER_JOINTS order), then 22 velocities.
    ``wrist_pose_measured`` (7)  rh_wrist pose in the world.
    ``object_pose`` (7)          the object's pose in the world (zeros and qw = 1 with no object).
    ``contact_results``, ``query_object``, ``body_poses``, ``plant_state``.

The floating wrist is 3 prismatic + 3 revolute joints (z-y-x Euler angles) with PD actuators. A
z-y-x chain is singular when its last frame's x axis is vertical, so the chain's last frame is
rotated such that this axis is the hand direction (palm normal + finger direction)/sqrt(2): it is
vertical only when the fingers point 45 degrees up with the palm down (or the mirror), which no
table-top approach uses.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import Meshcat, ProximityProperties, RoleAssign, SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (BodyIndex, ModelInstanceIndex, PdControllerGains, PrismaticJoint, RevoluteJoint,
                                    SpatialInertia, UnitInertia)
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import Demultiplexer, MatrixGain, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from graspgf_drake import hand_description as hd
from graspgf_drake.atomic_file import atomic_write_text
from graspgf_drake.model_paths import SHADOW_HAND_SDF, TABLE_SDF
from graspgf_drake.poses import pose_to_vector, vector_to_pose
from graspgf_drake.scenario import Scenario

# Last frame of the floating chain, in rh_wrist axes: x = (y + z)/sqrt(2), y = x_wrist.
_R_WRIST_F = RotationMatrix(np.array([[0.0, 1.0, 0.0],
                                      [1 / np.sqrt(2), 0.0, 1 / np.sqrt(2)],
                                      [1 / np.sqrt(2), 0.0, -1 / np.sqrt(2)]]))
FLOATING_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_yaw", "wrist_pitch", "wrist_roll")


def arm_base_transform(scenario: Scenario) -> RigidTransform:
    x, y, z, r, p, yw = scenario.arm_base_pose
    return RigidTransform(RollPitchYaw(r, p, yw), [x, y, z])


def add_shadow_hand(plant: MultibodyPlant, scenario: Scenario, visual_meshes: bool = False) -> ModelInstanceIndex:
    """Load the hand, couple each J1 to its J2 (SAP coupler) and set the finger PD gains.

    ``visual_meshes``: the ShadowHand meshes as visuals where the ``visual`` extra is installed
    (graspgf_drake.visuals); collision and dynamics are the same either way."""
    from graspgf_drake.visuals import hand_sdf
    hand = Parser(plant).AddModels(str(hand_sdf(meshes=visual_meshes)))[0]
    for j1, j2 in hd.COUPLED_PAIRS:
        plant.AddCouplerConstraint(joint0=plant.GetJointByName(j1, hand), joint1=plant.GetJointByName(j2, hand),
                                   gear_ratio=1.0, offset=0.0)
    for name in hd.ACTUATED_JOINTS:
        if not plant.HasJointActuatorNamed(name, hand):
            raise RuntimeError(f"joint {name} has no actuator in {SHADOW_HAND_SDF}")
        actuator = plant.GetJointActuatorByName(name, hand)
        actuator.set_controller_gains(PdControllerGains(p=scenario.finger_kp, d=scenario.finger_kd))
        if scenario.finger_effort_scale != 1.0:
            actuator.set_effort_limit(actuator.effort_limit() * scenario.finger_effort_scale)
    return hand


def object_sdf_with_mass(obj, mass: float) -> Path:
    """A copy of the object's SDF (beside it, so its mesh paths still resolve) with its mass set to
    ``mass`` kg and its inertia scaled by the same factor (same shape, uniform density)."""
    text = Path(obj.sdf_path).read_text()
    factor = mass / float(obj.mass)

    def scale(m):
        return f"<{m.group(1)}>{float(m.group(2)) * factor:.9g}</{m.group(1)}>"

    text = re.sub(r"<mass>([^<]+)</mass>", f"<mass>{mass:.9g}</mass>", text, count=1)
    text = re.sub(r"<(i[xyz][xyz])>([^<]+)</i[xyz][xyz]>", scale, text)
    path = Path(obj.sdf_path).with_name(f"model_mass_{mass:g}kg.sdf")
    if not path.exists() or path.read_text() != text:
        atomic_write_text(path, text)
    return path


def set_friction(plant: MultibodyPlant, scene_graph: SceneGraph, bodies, mu: float) -> None:
    """Replace the Coulomb friction (static = dynamic = ``mu``) of every collision geometry of ``bodies``."""
    inspector = scene_graph.model_inspector()
    for body in bodies:
        for gid in plant.GetCollisionGeometriesForBody(body):
            props = ProximityProperties(inspector.GetProximityProperties(gid))
            props.UpdateProperty("material", "coulomb_friction", CoulombFriction(mu, mu))
            scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)


def add_floating_wrist(plant: MultibodyPlant, hand: ModelInstanceIndex, scenario: Scenario) -> ModelInstanceIndex:
    """Six PD-driven single-dof joints from the world to rh_wrist (x, y, z, yaw, pitch, roll)."""
    inst = plant.AddModelInstance("floating_wrist")
    tiny = SpatialInertia(1e-3, np.zeros(3), UnitInertia(1e-4, 1e-4, 1e-4))
    parent = plant.world_body()
    axes = [np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], np.eye(3)[2], np.eye(3)[1], np.eye(3)[0]]
    for k, (name, axis) in enumerate(zip(FLOATING_JOINTS, axes)):
        body = plant.AddRigidBody(name + "_link", inst, tiny)
        cls = PrismaticJoint if k < 3 else RevoluteJoint
        joint = plant.AddJoint(cls(name, parent.body_frame(), body.body_frame(), axis))
        actuator = plant.AddJointActuator(name + "_actuator", joint)
        kp, kd = ((scenario.wrist_kp_translation, scenario.wrist_kd_translation) if k < 3
                  else (scenario.wrist_kp_rotation, scenario.wrist_kd_rotation))
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))
        parent = body
    plant.WeldFrames(parent.body_frame(), plant.GetFrameByName("rh_wrist", hand),
                     RigidTransform(_R_WRIST_F.inverse()))
    return inst


def wrist_pose_to_floating_q(pose: np.ndarray, q_near: np.ndarray | None = None) -> np.ndarray:
    """The 6 floating joint positions that put rh_wrist at ``pose``; yaw/roll unwrapped near q_near."""
    X = vector_to_pose(pose)
    rpy = RollPitchYaw(X.rotation() @ _R_WRIST_F)
    q = np.array([*X.translation(), rpy.yaw_angle(), rpy.pitch_angle(), rpy.roll_angle()])
    if q_near is not None:
        for i in (3, 5):
            q[i] += 2 * np.pi * np.round((q_near[i] - q[i]) / (2 * np.pi))
    return q


class WristPoseToFloatingJoints(LeafSystem):
    """Turns the desired wrist pose into the floating joints' desired state [q_d; v_d] (12).

    Updated every ``period`` (5 ms by default; the trajectory is piecewise linear between 25 ms
    ticks, so finer updates add Python calls, not accuracy); v_d is the finite difference of
    successive q_d, so the PD tracks a moving target without lag, and the Euler angles are
    unwrapped against the previous ones.
    """

    def __init__(self, period: float):
        super().__init__()
        self._period = period
        self.DeclareVectorInputPort("wrist_pose_desired", 7)
        # State: [q_d (6), v_d (6), initialised flag].
        self._state = self.DeclareDiscreteState(13)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("desired_state", 12, self._output, {self.discrete_state_ticket(self._state)})

    def initialise(self, context, pose: np.ndarray) -> None:
        q = wrist_pose_to_floating_q(pose)
        context.SetDiscreteState(self._state, np.concatenate([q, np.zeros(6), [1.0]]))

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        pose = self.get_input_port(0).Eval(context)
        if x[12] < 0.5:
            q = wrist_pose_to_floating_q(pose)
            v = np.zeros(6)
        else:
            q = wrist_pose_to_floating_q(pose, x[:6])
            v = (q - x[:6]) / self._period
        discrete_state.set_value(self._state, np.concatenate([q, v, [1.0]]))

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[:12])


class ArmJointCommand(LeafSystem):
    """Turns commanded UR10e joints into the arm PD's desired state [q_cmd; v_ff] (12).

    The ``ur10e`` station's ``arm_command: joint_position`` mode. Every ``period`` (the command
    period, 5 ms like UR10E_COMMAND) it samples ``arm_position_commanded`` (6); ``v_ff`` is the
    finite difference of successive samples, clipped to the UR10e velocity limits. Why not v_ff = 0:
    the PD's damping would then pull against every motion and the arm would lag a moving command
    by kd/kp * v (33 ms of motion on the shoulder); with the finite difference it tracks a
    rate-limited command stream as the differential IK's [q_d; v_d] did. A step command gives
    v_ff at the velocity limit for one period, then 0. The sampling also matches the timing of the
    wrist-pose mode (the IK sampled its input at the same period and phase).

    State [q_cmd (6), v_ff (6), initialised flag]. :meth:`initialise` (``Station.set_wrist``)
    sets it; otherwise ``Simulator.Initialize`` seeds q_cmd from ``arm_position_measured`` so the
    PD holds the arm where it is until the first sample.
    """

    def __init__(self, period: float):
        super().__init__()
        from graspgf_drake.arm import ur10e_description as ur
        self._period = float(period)
        self._v_lim = np.asarray(ur.VELOCITY_LIMITS, dtype=float)
        self._cmd = self.DeclareVectorInputPort("arm_position_commanded", 6)
        self._measured = self.DeclareVectorInputPort("arm_position_measured", 6)
        self._state = self.DeclareDiscreteState(13)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialise_event)
        self.DeclareVectorOutputPort("arm_desired_state", 12, self._output, {self.discrete_state_ticket(self._state)})

    @property
    def period(self) -> float:
        return self._period

    def initialise(self, context, q) -> None:
        """Hold ``q`` (zero velocity) until the first sample."""
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"initial arm positions must be 6 finite numbers, got {q!r}")
        context.SetDiscreteState(self._state, np.concatenate([q, np.zeros(6), [1.0]]))

    def _initialise_event(self, context, discrete_state) -> EventStatus:
        x = context.get_discrete_state(self._state).get_value()
        if x[12] > 0.5:
            return EventStatus.DidNothing()
        q = np.asarray(self._measured.Eval(context), dtype=float)
        discrete_state.set_value(self._state, np.concatenate([q, np.zeros(6), [1.0]]))
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state) -> EventStatus:
        x = context.get_discrete_state(self._state).get_value()
        q = np.asarray(self._cmd.Eval(context), dtype=float)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"ArmJointCommand: arm_position_commanded is not finite: {q}")
        if x[12] < 0.5:
            v = np.zeros(6)
        else:
            v = np.clip((q - x[:6]) / self._period, -self._v_lim, self._v_lim)
        discrete_state.set_value(self._state, np.concatenate([q, v, [1.0]]))
        return EventStatus.Succeeded()

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[:12])


class BodyPoseOutput(LeafSystem):
    """Picks one body's pose out of the plant's body_poses output as a 7-vector."""

    def __init__(self, body_index):
        super().__init__()
        self._index = body_index
        self.DeclareAbstractInputPort("body_poses", Value([RigidTransform()]))
        self.DeclareVectorOutputPort("pose", 7, self._calc)

    def _calc(self, context, output):
        X = self.get_input_port(0).Eval(context)[int(self._index)]
        output.SetFromVector(pose_to_vector(X))


class ConstantPose(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("pose", 7, lambda c, o: o.SetFromVector(np.array([0, 0, 0, 1, 0, 0, 0.0])))


class SimulationDiverged(RuntimeError):
    """The plant's state became NaN or infinite: the simulation cannot go on (an episode's outcome is a failure).

    Drake does not always throw when that happens (an object that fell off the table, far from any
    contact, integrates to NaN silently; its pose then breaks whatever reads it next), so whoever
    advances a station checks it after every advance (:meth:`Station.check_finite`)."""


@dataclass
class Station:
    """The built Diagram and the handles the episode code needs."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    scenario: Scenario
    hand: ModelInstanceIndex
    object_instance: ModelInstanceIndex | None
    wrist_instance: ModelInstanceIndex | None  # floating_wrist or the UR10e
    # WristPoseToFloatingJoints, the differential-IK tracker, or ArmJointCommand (joint_position).
    wrist_command: LeafSystem
    finger_position_indices: np.ndarray  # FINGER_JOINTS -> plant positions
    finger_velocity_indices: np.ndarray
    object_body_index: int | None

    def plant_context(self, root_context):
        return self.plant.GetMyContextFromRoot(root_context)

    def set_fingers(self, root_context, q_actuated: np.ndarray) -> None:
        """Set the 22 finger positions from 18 actuated ones (J1 = J2), zero velocity."""
        pc = self.plant_context(root_context)
        q = self.plant.GetPositions(pc).copy()
        q[self.finger_position_indices] = hd.coupled_full_q(q_actuated)
        self.plant.SetPositions(pc, q)
        v = self.plant.GetVelocities(pc).copy()
        v[self.finger_velocity_indices] = 0.0
        self.plant.SetVelocities(pc, v)

    @property
    def plays_wrist_path(self) -> bool:
        """The wrist follows a whole path given by :meth:`play_wrist_path` (no wrist_pose_desired input)."""
        return self.scenario.variant == "floating_wrist" and self.scenario.wrist_playback == "joint_trajectory"

    def play_wrist_path(self, root_context, poses: np.ndarray, start_time: float, dt: float) -> None:
        """Play wrist ``poses`` (K, 7) at ticks ``start_time + k dt`` (linear between ticks in the
        floating joints, held after the last) on the C++ trajectory source.

        Yaw and roll are unwrapped from the wrist joints' current positions on: a path that starts
        where the last one ended (the lift test's, after the approach had crossed yaw = +-pi) would
        otherwise start on the principal branch, 2 pi away, and the PD would whip the hand a full
        turn through the object (7 of 90 random-action episodes; at a 1/240 s plant step the object,
        spun to ~300 rad/s, then diverged to NaN)."""
        if not self.plays_wrist_path:
            raise RuntimeError("play_wrist_path needs variant floating_wrist with wrist_playback: joint_trajectory")
        q, qs = self.plant.GetPositions(self.plant_context(root_context), self.wrist_instance), []
        for pose in np.asarray(poses, dtype=float):
            q = wrist_pose_to_floating_q(pose, q_near=q)
            qs.append(q)
        qs = np.array(qs).T
        times = start_time + dt * np.arange(qs.shape[1] + 1)
        qs = np.concatenate([qs, qs[:, -1:]], axis=1)  # a last segment at rest: hold after the path
        self.wrist_command.UpdateTrajectory(PiecewisePolynomial.FirstOrderHold(times, qs))
        root_context.SetTime(root_context.get_time())  # the source's cached output is stale now

    def set_wrist(self, root_context, pose: np.ndarray) -> None:
        """Put the hand at ``pose`` (and its command there, so nothing jumps at t = 0).

        On the UR10e (either ``arm_command``) the arm's joints come from IK for ``pose`` near
        HOME_POSITIONS; in ``joint_position`` mode the command system then holds those joints.
        """
        pc = self.plant_context(root_context)
        if self.scenario.variant == "floating_wrist":
            q = wrist_pose_to_floating_q(pose)
            self.plant.SetPositions(pc, self.wrist_instance, q)
            self.plant.SetVelocities(pc, self.wrist_instance, np.zeros(6))
            if not self.plays_wrist_path:
                self.wrist_command.initialise(self.wrist_command.GetMyMutableContextFromRoot(root_context), pose)
        else:
            from graspgf_drake.arm import kinematics, ur10e_description as ur
            q_arm = kinematics.solve_wrist_ik(pose, arm_base_transform(self.scenario), q_seed=ur.HOME_POSITIONS)
            self.plant.SetPositions(pc, self.wrist_instance, q_arm)
            self.plant.SetVelocities(pc, self.wrist_instance, np.zeros(6))
            cmd_ctx = self.wrist_command.GetMyMutableContextFromRoot(root_context)
            if self.scenario.arm_command == "joint_position":
                self.wrist_command.initialise(cmd_ctx, q_arm)  # no IK in this mode: hold q_arm
            else:
                self.wrist_command.set_initial_positions(cmd_ctx, q_arm)

    def set_object(self, root_context, pose: np.ndarray) -> None:
        if self.object_body_index is None:
            raise RuntimeError("this station has no object")
        pc = self.plant_context(root_context)
        body = self.plant.get_body(BodyIndex(self.object_body_index))
        self.plant.SetFreeBodyPose(pc, body, vector_to_pose(pose))
        self.plant.SetFreeBodySpatialVelocity(pc, body, SpatialVelocity(np.zeros(6)))

    def check_finite(self, root_context, when: str) -> None:
        """Raise :class:`SimulationDiverged` if the plant's state holds NaN or infinities, naming the part
        (the object, or the hand or arm) and ``when`` (e.g. "at t = 0.0667 s, tick 2, object 'x'")."""
        pc = self.plant_context(root_context)
        x = self.plant.GetPositionsAndVelocities(pc)
        if np.all(np.isfinite(x)):
            return
        where = "the hand or arm"
        if self.object_body_index is not None:
            body = self.plant.get_body(BodyIndex(self.object_body_index))
            if not np.all(np.isfinite(self.plant.GetPositionsAndVelocities(pc, body.model_instance()))):
                where = "the object"
        raise SimulationDiverged(f"the plant diverged: {int(np.sum(~np.isfinite(x)))} of its {len(x)} state entries are "
                                 f"NaN or infinite ({where}) {when}")

    def object_pose(self, root_context) -> np.ndarray:
        pc = self.plant_context(root_context)
        return pose_to_vector(self.plant.EvalBodyPoseInWorld(pc, self.plant.get_body(BodyIndex(self.object_body_index))))

    def wrist_pose(self, root_context) -> np.ndarray:
        pc = self.plant_context(root_context)
        return pose_to_vector(self.plant.EvalBodyPoseInWorld(pc, self.plant.GetBodyByName("rh_wrist", self.hand)))

    def finger_positions(self, root_context) -> np.ndarray:
        """The 22 finger joint positions, FINGER_JOINTS order."""
        return self.plant.GetPositions(self.plant_context(root_context))[self.finger_position_indices]


def build_station(scenario: Scenario, obj=None, meshcat: Meshcat | None = None) -> Station:
    """Build the station Diagram for ``scenario`` with optional ``obj`` (an ObjectAsset); add
    ``Station.diagram`` to a larger Diagram as one subsystem (systems/grasp_diagram.py does)."""
    scenario.validate()
    b = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=scenario.time_step, contact_model=scenario.contact_model,
                             discrete_contact_approximation=scenario.discrete_contact_approximation,
                             sap_near_rigid_threshold=scenario.sap_near_rigid_threshold), b)
    plant.set_name("plant")
    parser = Parser(plant)
    parser.AddModels(str(TABLE_SDF))  # static: welded to the world at the origin, top at z = 0
    hand = add_shadow_hand(plant, scenario, visual_meshes=meshcat is not None)
    if scenario.variant == "floating_wrist":
        wrist_instance = add_floating_wrist(plant, hand, scenario)
    else:
        from graspgf_drake.arm import ur10e_description as ur
        wrist_instance = ur.add_ur10e(plant, parser, arm_base_transform(scenario))
        plant.WeldFrames(plant.GetFrameByName(ur.HAND_MOUNT_FRAME, wrist_instance),
                         plant.GetFrameByName("rh_wrist", hand))
    object_instance = object_body_index = None
    if obj is not None:
        sdf = obj.sdf_path if scenario.object_mass <= 0 else object_sdf_with_mass(obj, scenario.object_mass)
        object_instance = parser.AddModels(str(sdf))[0]
        object_body_index = plant.GetBodyByName("object", object_instance).index()
    plant.Finalize()
    if scenario.friction > 0:  # hand and object (the table keeps its SDF's)
        bodies = [plant.get_body(i) for i in plant.GetBodyIndices(hand)]
        if object_instance is not None:
            bodies += [plant.get_body(i) for i in plant.GetBodyIndices(object_instance)]
        set_friction(plant, scene_graph, bodies, scenario.friction)

    # Finger targets (18) -> hand desired state [q_d (18); v_d (18)] in actuator order.
    n_act = plant.num_actuated_dofs(hand)
    act_order = [plant.get_joint_actuator(i).joint().name() for i in plant.GetJointActuatorIndices(hand)]
    gain = np.zeros((2 * n_act, len(hd.ACTUATED_JOINTS)))
    for row, name in enumerate(act_order):
        gain[row, hd.ACTUATED_JOINTS.index(name)] = 1.0
    targets = b.AddNamedSystem("finger_targets_to_desired_state", MatrixGain(gain))
    b.Connect(targets.get_output_port(), plant.get_desired_state_input_port(hand))

    if scenario.variant == "floating_wrist":
        if scenario.wrist_playback == "joint_trajectory":
            # The episode's whole wrist path is known at reset: its floating-joint trajectory plays
            # from Drake's C++ TrajectorySource, so nothing in Python runs at each plant step.
            wrist_command = b.AddNamedSystem("floating_wrist_trajectory", TrajectorySource(
                PiecewisePolynomial(np.zeros((6, 1))), output_derivative_order=1))
        else:
            wrist_command = b.AddNamedSystem("wrist_pose_to_floating_joints",
                                             WristPoseToFloatingJoints(scenario.wrist_command_period))
        b.Connect(wrist_command.get_output_port(), plant.get_desired_state_input_port(wrist_instance))
    else:
        if scenario.arm_command == "joint_position":
            wrist_command = b.AddNamedSystem("arm_joint_command", ArmJointCommand(scenario.arm_command_period))
        else:
            from systems import wrist_tracking
            wrist_command = b.AddNamedSystem("wrist_differential_ik", wrist_tracking.WristDifferentialIK(
                arm_base_transform(scenario), period=scenario.diff_ik_period))
        b.Connect(wrist_command.GetOutputPort("arm_desired_state"), plant.get_desired_state_input_port(wrist_instance))
        demux = b.AddNamedSystem("arm_state_demux", Demultiplexer([6, 6]))
        b.Connect(plant.get_state_output_port(wrist_instance), demux.get_input_port())
        b.Connect(demux.get_output_port(0), wrist_command.GetInputPort("arm_position_measured"))

    # Measured outputs.
    finger_pos_idx = np.array([plant.GetJointByName(n, hand).position_start() for n in hd.FINGER_JOINTS])
    finger_vel_idx = np.array([plant.GetJointByName(n, hand).velocity_start() for n in hd.FINGER_JOINTS])
    nx = plant.num_multibody_states()
    sel = np.zeros((2 * len(hd.FINGER_JOINTS), nx))
    for i, (pi, vi) in enumerate(zip(finger_pos_idx, finger_vel_idx)):
        sel[i, pi] = 1.0
        sel[len(hd.FINGER_JOINTS) + i, plant.num_positions() + vi] = 1.0
    finger_state = b.AddNamedSystem("finger_state_selector", MatrixGain(sel))
    b.Connect(plant.get_state_output_port(), finger_state.get_input_port())
    wrist_pose = b.AddNamedSystem("wrist_pose_output", BodyPoseOutput(plant.GetBodyByName("rh_wrist", hand).index()))
    b.Connect(plant.get_body_poses_output_port(), wrist_pose.get_input_port())
    if object_body_index is not None:
        object_pose = b.AddNamedSystem("object_pose_output", BodyPoseOutput(object_body_index))
        b.Connect(plant.get_body_poses_output_port(), object_pose.get_input_port())
    else:
        object_pose = b.AddNamedSystem("object_pose_output", ConstantPose())

    if meshcat is not None:  # a Meshcat, or a systems.visualization.MeshcatView (contact arrows, ...)
        from systems.visualization import add_visualization
        add_visualization(b, plant, scene_graph, meshcat, hand=hand, obj=object_instance)

    b.ExportInput(targets.get_input_port(), "finger_targets")
    if scenario.arm_command == "joint_position":
        b.ExportInput(wrist_command.GetInputPort("arm_position_commanded"), "arm_position_commanded")
    elif scenario.wrist_playback == "joint_trajectory":
        pass  # the wrist path is given whole: Station.play_wrist_path
    else:
        b.ExportInput(wrist_command.GetInputPort("wrist_pose_desired"), "wrist_pose_desired")
    b.ExportOutput(finger_state.get_output_port(), "finger_state")
    b.ExportOutput(wrist_pose.get_output_port(), "wrist_pose_measured")
    b.ExportOutput(object_pose.get_output_port(), "object_pose")
    b.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    b.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    b.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    b.ExportOutput(plant.get_state_output_port(), "plant_state")
    diagram = b.Build()
    diagram.set_name("grasp_station")
    return Station(diagram, plant, scene_graph, scenario, hand, object_instance, wrist_instance, wrist_command,
                   finger_pos_idx, finger_vel_idx, None if object_body_index is None else int(object_body_index))
