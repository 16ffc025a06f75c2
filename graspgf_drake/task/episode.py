"""One grasping episode on the task Diagram: reset, 50 policy ticks, the paper's lift test, metrics.

The lift test (paper, after IBS): when the episode ends the flexion joints close 0.1 rad more and
the wrist lifts. Success: the object rose more than 0.1 m and the object-to-wrist distance changed
by less than 0.05 m. Stability: object translation (cm) and rotation (cosine distance of its x axis)
between the start and the end of the grasping phase. Posture: L2 distance (rad) between the
grasp's target joints J* and the final actuated joints.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator

from graspgf_drake import hand_description as hd
from graspgf_drake.scenario import Scenario
from graspgf_drake.station import vector_to_pose
from graspgf_drake.task.observation import Observation, make_observation
from graspgf_drake.trajectories.sampling import lift_trajectory
from systems.finger_controller import check_action
from systems.grasp_diagram import build_grasp_diagram

HORIZON = 50
LIFT_SUCCESS_HEIGHT = 0.10
LIFT_MAX_DISTANCE_CHANGE = 0.05


@dataclass
class EpisodeSpec:
    """Everything that defines one episode (all in the world frame W)."""

    object_pose: np.ndarray                 # (7,)
    trajectory: np.ndarray                  # (T+1, 7) wrist poses at the policy ticks
    cloud: np.ndarray                       # (1024, 3) object cloud in W
    initial_joints: np.ndarray = field(default_factory=hd.open_hand)
    goal_joints: np.ndarray | None = None   # J* of the grasp this trajectory ends at

    def validate(self) -> "EpisodeSpec":
        for name, arr, shape in (("object_pose", self.object_pose, (7,)), ("cloud", self.cloud, (1024, 3)),
                                 ("initial_joints", self.initial_joints, (18,))):
            a = np.asarray(arr)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"EpisodeSpec.{name} must be finite with shape {shape}, got {a.shape}")
        tr = np.asarray(self.trajectory)
        if tr.ndim != 2 or tr.shape[1] != 7 or len(tr) < 2 or not np.all(np.isfinite(tr)):
            raise ValueError(f"EpisodeSpec.trajectory must be finite (K>=2, 7), got {tr.shape}")
        return self


@dataclass
class EpisodeResult:
    success: bool
    lift_height: float           # object rise during the lift (m)
    distance_change: float       # |change of object-wrist distance| during the lift (m)
    translation_cm: float        # object translation during the grasping phase
    rotation: float              # 1 - cos(angle between initial and final object x axis)
    posture: float               # ||J_final - J*|| (rad), NaN without a goal
    final_joints: np.ndarray

    def summary(self) -> dict:
        d = asdict(self)
        d.pop("final_joints")
        return d


def lift_poses(final_pose: np.ndarray, dt: float, close_time: float = 0.25, lift_height: float = 0.2,
               lift_time: float = 0.75, hold_time: float = 0.25) -> np.ndarray:
    """Wrist poses at ticks for the lift: hold while the fingers close, rise (min-jerk), hold."""
    n_close, n_hold = (int(round(x / dt)) for x in (close_time, hold_time))
    final_pose = np.asarray(final_pose, dtype=float)
    rise = lift_trajectory(final_pose, lift_height=lift_height, duration=lift_time, dt=dt)
    return np.vstack([np.repeat(final_pose[None], 1 + n_close, axis=0), rise[1:],
                      np.repeat(rise[-1:], n_hold, axis=0)])


class GraspEpisode:
    """Owns one task Diagram (one object) and a Simulator; resets are cheap (no rebuild)."""

    def __init__(self, scenario: Scenario, obj, policy=None, meshcat=None, lift_height: float = 0.2):
        self.scenario = scenario
        self.obj = obj
        self.policy = policy
        self.lift_height = lift_height
        self.gd = build_grasp_diagram(scenario, obj, policy=policy, meshcat=meshcat)
        self.diagram = self.gd.diagram
        self.simulator = Simulator(self.diagram)
        self.context = self.simulator.get_mutable_context()
        self._default = self.diagram.CreateDefaultContext()
        self.spec: EpisodeSpec | None = None
        self._ticks = 0
        self._action_port = None if policy is not None else self.diagram.GetInputPort("action")
        self._filter_id = None

    # --- sub-contexts -------------------------------------------------------------------------
    def _ctx(self, system):
        return system.GetMyMutableContextFromRoot(self.context)

    def reset(self, spec: EpisodeSpec) -> Observation:
        spec.validate()
        self.spec = spec
        self.context.SetTimeStateAndParametersFrom(self._default)
        st = self.gd.station
        self.gd.wrist_source.set_trajectory(self._ctx(self.gd.wrist_source), np.asarray(spec.trajectory, float), 0.0)
        st.set_wrist(self.context, np.asarray(spec.trajectory[0], float))
        st.set_fingers(self.context, spec.initial_joints)
        if st.object_body_index is not None:
            st.set_object(self.context, spec.object_pose)
        self.gd.integrator.set_targets(self._ctx(self.gd.integrator), spec.initial_joints)
        if self.gd.policy_system is not None:
            self.gd.policy_system.set_cloud(self._ctx(self.gd.policy_system), spec.cloud)
            info = {"cloud": spec.cloud, "object_pose": spec.object_pose, "trajectory": spec.trajectory}
            if spec.goal_joints is not None:
                info["goal_joints"] = spec.goal_joints
            self.policy.reset(info)
        if self._action_port is not None:
            self._action_port.FixValue(self.context, np.zeros(len(hd.ACTUATED_JOINTS)))
        self.simulator.Initialize()
        self._ticks = 0
        self._filter_id = None  # the reset restored SceneGraph's filters to the model's
        self._object_start = self._object_pose()
        return self.observation()

    def set_hand_object_collision(self, enabled: bool) -> None:
        """Switch hand-object contact off (or back on) for this episode, e.g. during the approach."""
        st = self.gd.station
        if st.object_body_index is None:
            return
        sg = st.scene_graph
        manager = sg.collision_filter_manager(sg.GetMyMutableContextFromRoot(self.context))
        if not enabled and self._filter_id is None:
            plant = st.plant
            hand = plant.CollectRegisteredGeometries(
                [plant.get_body(i) for i in plant.GetBodyIndices(st.hand)])
            obj = plant.CollectRegisteredGeometries([plant.get_body(BodyIndex(st.object_body_index))])
            self._filter_id = manager.ApplyTransient(CollisionFilterDeclaration().ExcludeBetween(hand, obj))
        elif enabled and self._filter_id is not None:
            manager.RemoveDeclaration(self._filter_id)
            self._filter_id = None

    def observation(self) -> Observation:
        d, c = self.diagram, self.context
        return make_observation(d.GetOutputPort("finger_state").Eval(c), d.GetOutputPort("finger_targets").Eval(c),
                                d.GetOutputPort("wrist_pose").Eval(c), d.GetOutputPort("wrist_history").Eval(c),
                                self.spec.cloud, self._ticks)

    def step(self, action: np.ndarray | None = None) -> Observation:
        """Advance one policy tick; ``action`` is required when the Diagram has no policy."""
        if self.spec is None:
            raise RuntimeError("call reset() before step()")
        if self._action_port is not None:
            if action is None:
                raise ValueError("this episode has no policy system: step() needs an action")
            self._action_port.FixValue(self.context, check_action(action))
        elif action is not None:
            raise ValueError("this episode runs its own policy: step() takes no action")
        self._ticks += 1
        self.simulator.AdvanceTo(self._ticks * self.scenario.policy_dt)
        return self.observation()

    @property
    def ticks(self) -> int:
        return self._ticks

    def _object_pose(self) -> np.ndarray:
        st = self.gd.station
        return st.object_pose(self.context) if st.object_body_index is not None else np.array([0, 0, 0, 1, 0, 0, 0.])

    def run(self, horizon: int = HORIZON) -> EpisodeResult:
        """Run the remaining grasping ticks with the Diagram's own policy, then the lift test."""
        while self._ticks < horizon:
            self.step()
        return self.lift_test()

    def lift_test(self) -> EpisodeResult:
        st = self.gd.station
        dt = self.scenario.policy_dt
        obj_grasp_end = self._object_pose()
        final_joints = self.observation().joints
        wrist_now = self.diagram.GetOutputPort("wrist_pose").Eval(self.context).copy()
        self.gd.integrator.begin_lift(self._ctx(self.gd.integrator))
        lift = lift_poses(wrist_now, dt, lift_height=self.lift_height)
        self.gd.wrist_source.set_trajectory(self._ctx(self.gd.wrist_source), lift, self.context.get_time())
        wrist_before = st.wrist_pose(self.context)
        obj_before = self._object_pose()
        d_before = np.linalg.norm(obj_before[:3] - wrist_before[:3])
        self.simulator.AdvanceTo(self.context.get_time() + (len(lift) - 1) * dt)
        wrist_after = st.wrist_pose(self.context)
        obj_after = self._object_pose()
        d_after = np.linalg.norm(obj_after[:3] - wrist_after[:3])
        rise = float(obj_after[2] - obj_before[2])
        dchange = float(abs(d_after - d_before))
        R0 = vector_to_pose(self._object_start).rotation().matrix()
        R1 = vector_to_pose(obj_grasp_end).rotation().matrix()
        posture = float("nan") if self.spec.goal_joints is None else float(
            np.linalg.norm(final_joints - np.asarray(self.spec.goal_joints)))
        return EpisodeResult(
            success=bool(rise > LIFT_SUCCESS_HEIGHT and dchange < LIFT_MAX_DISTANCE_CHANGE),
            lift_height=rise, distance_change=dchange,
            translation_cm=float(100 * np.linalg.norm(obj_grasp_end[:3] - self._object_start[:3])),
            rotation=float(1.0 - np.clip(R0[:, 0] @ R1[:, 0], -1, 1)), posture=posture, final_joints=final_joints)
