"""One grasping episode on the task Diagram: reset, the policy ticks, the paper's lift test, metrics.

The lift test (paper, after IBS; settings in :class:`graspgf_drake.task.config.LiftTest`): when the
episode ends the flexion joints close a little more and the wrist lifts; the rule and the metrics
are :mod:`graspgf_drake.task.metrics`. Stability: object translation (cm) and rotation between the
start and the end of the grasping phase. Posture: L2 distance (rad) between J* and the final joints.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import Simulator

from graspgf_drake import hand_description as hd
from graspgf_drake.scenario import Scenario
from graspgf_drake.task import metrics
from graspgf_drake.task.action import check_action
from graspgf_drake.task.config import LiftTest
from graspgf_drake.task.observation import Observation, make_observation
from graspgf_drake.task.spec import EpisodeResult, EpisodeSpec
from graspgf_drake.trajectories.sampling import lift_trajectory
from systems.grasp_diagram import build_grasp_diagram


def lift_ticks(dt: float, lift: LiftTest) -> tuple[int, int, int, int]:
    """Ticks of the lift test's phases (close ramp, settle, rise, hold) at policy period ``dt``."""
    n = [int(round(x / dt)) for x in (lift.close_time, lift.settle_time, lift.rise_time, lift.hold_time)]
    n[0] = max(n[0], 1)
    n[2] = max(n[2], 1)
    return tuple(n)


def lift_poses(final_pose: np.ndarray, dt: float, lift: LiftTest | None = None) -> np.ndarray:
    """Wrist poses at ticks for the lift: hold while the fingers close and settle, rise, hold."""
    lift = lift or LiftTest()
    n_close, n_settle, n_rise, n_hold = lift_ticks(dt, lift)
    final_pose = np.asarray(final_pose, dtype=float)
    rise = lift_trajectory(final_pose, lift_height=lift.height, duration=n_rise * dt, dt=dt, profile=lift.rise_profile)
    return np.vstack([np.repeat(final_pose[None], 1 + n_close + n_settle, axis=0), rise[1:],
                      np.repeat(rise[-1:], n_hold, axis=0)])


class GraspEpisode:
    """Owns one task Diagram (one object) and a Simulator; resets are cheap (no rebuild)."""

    def __init__(self, scenario: Scenario, obj, policy=None, meshcat=None):
        self.scenario = scenario
        self.task = scenario.task
        self.obj = obj
        self.policy = policy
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
        if st.plays_wrist_path:
            st.play_wrist_path(self.context, np.asarray(spec.trajectory, float), 0.0, self.scenario.policy_dt)
        st.set_fingers(self.context, spec.initial_joints)
        if st.object_body_index is not None:
            st.set_object(self.context, spec.object_pose)
        self.gd.integrator.set_targets(self._ctx(self.gd.integrator), spec.initial_joints)
        if self.gd.policy is not None:
            self.gd.policy.set_cloud(self.context, spec.cloud)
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
        self._advance_to(self._ticks * self.scenario.policy_dt)
        return self.observation()

    def _advance_to(self, t: float) -> None:
        """``Simulator.AdvanceTo`` and then the plant's state checked finite
        (:class:`systems.station.SimulationDiverged`)."""
        self.simulator.AdvanceTo(t)
        self.gd.station.check_finite(self.context, f"at t = {t:.4f} s, tick {self._ticks}, object "
                                                   f"{getattr(self.obj, 'name', '?')!r}")

    @property
    def ticks(self) -> int:
        return self._ticks

    def _object_pose(self) -> np.ndarray:
        st = self.gd.station
        return st.object_pose(self.context) if st.object_body_index is not None else np.array([0, 0, 0, 1, 0, 0, 0.])

    def run(self, horizon: int | None = None, collision_during_approach: bool = True) -> EpisodeResult:
        """Run the remaining grasping ticks with the Diagram's own policy, then the lift test.

        ``collision_during_approach=False`` switches hand-object contact off until the lift test
        (the paper's "a^p w/o collision" upper reference)."""
        horizon = self.task.horizon if horizon is None else horizon
        if not collision_during_approach:
            self.set_hand_object_collision(False)
        while self._ticks < horizon:
            self.step()
        if not collision_during_approach:
            self.set_hand_object_collision(True)
        return self.lift_test()

    def lift_test(self, lift: LiftTest | None = None) -> EpisodeResult:
        """The lift test from the current state (see :class:`graspgf_drake.task.config.LiftTest`):
        the scenario's ``task.lift`` (the paper's by default), or ``lift`` when given (e.g. to compare
        a short test with the full one from the same state, bench/bench_lift_test.py)."""
        st = self.gd.station
        dt = self.scenario.policy_dt
        lift = self.task.lift if lift is None else lift
        obj_grasp_end = self._object_pose()
        final_joints = self.observation().joints
        wrist_now = self.diagram.GetOutputPort("wrist_pose").Eval(self.context).copy()
        n_close, n_settle, _, _ = lift_ticks(dt, lift)
        self.gd.integrator.begin_lift(self._ctx(self.gd.integrator), lift.close_delta, ramp_ticks=n_close)
        poses = lift_poses(wrist_now, dt, lift)
        t0 = self.context.get_time()
        self.gd.wrist_source.set_trajectory(self._ctx(self.gd.wrist_source), poses, t0)
        if st.plays_wrist_path:
            st.play_wrist_path(self.context, poses, t0, dt)
        self._advance_to(t0 + (n_close + n_settle) * dt)  # closed and settled
        wrist_before, obj_before = st.wrist_pose(self.context), self._object_pose()
        self._advance_to(t0 + (len(poses) - 1) * dt)
        wrist_after, obj_after = st.wrist_pose(self.context), self._object_pose()
        rise = float(np.clip(obj_after[2] - obj_before[2], 0.0, max(lift.height, 0.0)))
        change = float(np.linalg.norm(obj_after[:3] - wrist_after[:3]) - np.linalg.norm(obj_before[:3] - wrist_before[:3]))
        return EpisodeResult(
            success=metrics.lift_success(rise, change, lift), lift_height=rise, distance_change=change,
            translation_cm=metrics.object_translation_cm(self._object_start, obj_grasp_end),
            rotation=metrics.object_rotation(self._object_start, obj_grasp_end),
            posture=metrics.posture_distance(final_joints, self.spec.goal_joints), final_joints=final_joints)
