"""Drake source of the human wrist's motion: plays a per-episode tick trajectory in continuous time.

The trajectory (wrist poses in W at the policy ticks, from
:func:`graspgf_drake.trajectories.sampling.sample_wrist_trajectory`) lives in an abstract parameter,
so one built Diagram serves every episode: ``set_trajectory(context, poses)`` swaps it and Drake's
cache invalidation (the outputs depend on time and parameters only) does the rest. Segment
velocities and rotation axes are computed once in ``set_trajectory``; an output evaluation is an
index lookup plus one small quaternion product.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import AbstractParameterIndex, BasicVector, LeafSystem

from graspgf_drake.trajectories import quaternion as quat

_TICK_SNAP = 1e-7  # times within this fraction of a tick count as that tick (float round-off)


class TickTrajectory:
    """Immutable, pre-processed poses at ticks ``start_time + k * dt`` (k = 0..K-1)."""

    __slots__ = ("poses", "start_time", "dt", "axes", "angles", "linear_velocity",
                 "angular_velocity")

    def __init__(self, poses, start_time: float, dt: float):
        poses = quat.check_poses("poses", poses).copy()
        if not math.isfinite(start_time):
            raise ValueError(f"start_time must be finite, got {start_time}")
        self.poses = poses
        self.start_time = float(start_time)
        self.dt = float(dt)
        self.axes, self.angles = quat.relative_axis_angle(poses[:-1, 3:], poses[1:, 3:])
        self.linear_velocity = np.diff(poses[:, :3], axis=0) / dt
        self.angular_velocity = self.axes * (self.angles / dt)[:, None]
        for arr in (self.poses, self.axes, self.angles, self.linear_velocity, self.angular_velocity):
            arr.setflags(write=False)

    def __deepcopy__(self, memo):  # immutable: contexts may share it
        return self

    def __copy__(self):
        return self

    @property
    def num_ticks(self) -> int:
        return self.poses.shape[0]

    @property
    def end_time(self) -> float:
        return self.start_time + (self.num_ticks - 1) * self.dt

    def locate(self, t: float) -> tuple[int, float]:
        """(segment index i, fraction s in [0, 1)) with i = K-1, s = 0 after the end."""
        x = (t - self.start_time) / self.dt
        last = self.num_ticks - 1
        if x <= 0.0:
            return 0, 0.0
        k = math.floor(x + _TICK_SNAP)
        if k >= last:
            return last, 0.0
        s = x - k
        return k, (0.0 if s < _TICK_SNAP else s)

    def pose(self, t: float) -> np.ndarray:
        i, s = self.locate(t)
        if s == 0.0:
            return self.poses[i].copy()
        out = np.empty(7)
        out[:3] = self.poses[i, :3] + s * (self.poses[i + 1, :3] - self.poses[i, :3])
        q = quat.multiply(quat.from_axis_angle(self.axes[i], s * self.angles[i]), self.poses[i, 3:])
        out[3:] = q / np.linalg.norm(q)
        return out

    def velocity(self, t: float) -> np.ndarray:
        """Spatial velocity [w_W; v_W] of the interpolation; zero before the start and after the end.

        At a tick the velocity of the segment that starts there (right derivative).
        """
        x = (t - self.start_time) / self.dt
        i, _ = self.locate(t)
        if x < -_TICK_SNAP or i >= self.num_ticks - 1:
            return np.zeros(6)
        return np.concatenate([self.angular_velocity[i], self.linear_velocity[i]])

    def history(self, t: float, length: int) -> np.ndarray:
        """Poses at the last ``length`` ticks at or before ``t``, oldest first, (length, 7)."""
        i, _ = self.locate(t)
        idx = np.clip(np.arange(i - length + 1, i + 1), 0, None)
        return self.poses[idx]


def _default_trajectory(dt: float) -> TickTrajectory:
    identity = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    return TickTrajectory(np.stack([identity, identity]), 0.0, dt)


class WristTrajectorySource(LeafSystem):
    """Outputs the episode's wrist pose, spatial velocity and tick history as functions of time.

    Output ports: ``wrist_pose`` (7, [x,y,z,qw,qx,qy,qz]; position lerped, orientation slerped between
    ticks, held after the end), ``wrist_velocity`` (6, [angular; linear] in W, consistent with that
    interpolation), ``wrist_history`` (``7 * history``: the poses at the last ``history`` ticks at or
    before now, oldest first, the first pose repeated at the beginning). Before any
    ``set_trajectory`` the wrist rests at the identity pose at the origin.
    """

    def __init__(self, policy_dt: float = 0.025, history: int = 5):
        super().__init__()
        if not (math.isfinite(policy_dt) and policy_dt > 0.0):
            raise ValueError(f"policy_dt must be finite and > 0, got {policy_dt}")
        if int(history) != history or history < 1:
            raise ValueError(f"history must be a positive integer, got {history}")
        self._dt = float(policy_dt)
        self._history = int(history)
        self._param = self.DeclareAbstractParameter(AbstractValue.Make(_default_trajectory(self._dt)))
        deps = {self.time_ticket(), self.abstract_parameter_ticket(AbstractParameterIndex(self._param))}
        self.DeclareVectorOutputPort("wrist_pose", 7, self._calc_pose, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("wrist_velocity", 6, self._calc_velocity,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("wrist_history", 7 * self._history, self._calc_history,
                                     prerequisites_of_calc=deps)

    @property
    def policy_dt(self) -> float:
        return self._dt

    @property
    def history_length(self) -> int:
        return self._history

    def _own_context(self, context):
        try:
            self.ValidateContext(context)
            return context
        except RuntimeError:
            return self.GetMyMutableContextFromRoot(context)

    def set_trajectory(self, context, poses, start_time: float = 0.0) -> None:
        """Install ``poses`` (K >= 2, 7) at ticks ``start_time + k * policy_dt``.

        ``context`` is this system's context or the root (Diagram) context containing it.
        """
        traj = TickTrajectory(poses, float(start_time), self._dt)
        self._own_context(context).get_mutable_abstract_parameter(self._param).set_value(traj)

    def get_trajectory(self, context) -> TickTrajectory:
        """The installed trajectory (read-only arrays)."""
        return self._own_context(context).get_abstract_parameter(self._param).get_value()

    def _traj(self, context) -> TickTrajectory:
        return context.get_abstract_parameter(self._param).get_value()

    def _calc_pose(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._traj(context).pose(context.get_time()))

    def _calc_velocity(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._traj(context).velocity(context.get_time()))

    def _calc_history(self, context, output: BasicVector) -> None:
        hist = self._traj(context).history(context.get_time(), self._history)
        output.SetFromVector(hist.reshape(-1))
