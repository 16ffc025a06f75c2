"""WristDifferentialIK: turns a desired wrist (hand-mount) pose into UR10e joint commands.

Why a LeafSystem around Drake's DoDifferentialInverseKinematics rather than
DifferentialInverseKinematicsIntegrator: the plant's PD actuators want ``[q_d; v_d]``, and the
integrator only outputs positions. Here each period solves Drake's differential-IK QP (velocity
limits, joint limits, direction-preserving scaling) for the joint velocity ``v`` that moves the
commanded configuration toward the desired pose in one period, and keeps ``[q_d + v dt; v]`` as
state, so ``v_d`` is exactly the velocity that was integrated and never exceeds the limits.

As in Drake's integrator, the commanded configuration is integrated open loop (linearising at the
measured positions makes the arm oscillate, drake#9773); the measured positions seed it when the
simulator initialises (``Simulator.Initialize`` after every reset).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import (DifferentialInverseKinematicsParameters,
                                                   DifferentialInverseKinematicsStatus,
                                                   DoDifferentialInverseKinematics)
from pydrake.systems.framework import EventStatus, LeafSystem

from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.arm.kinematics import ArmKinematics
from graspgf_drake.poses import as_rigid_transform

DEFAULT_PERIOD = 0.005


class WristDifferentialIK(LeafSystem):
    """Input ``wrist_pose_desired`` (7, [x,y,z,qw,qx,qy,qz] of ``rh_wrist`` = hand mount in W) and
    ``arm_position_measured`` (6); output ``arm_desired_state`` (12 = [q_d; v_d]) for
    ``plant.get_desired_state_input_port(arm)``, updated every ``period`` seconds.

    ``X_WB`` is the arm base pose (default DEFAULT_BASE_POSE), ``velocity_limits`` (6, rad/s) are
    enforced on ``v_d`` (default the UR10e's), ``joint_centering_gain`` pulls toward
    ``nominal_positions`` in the nullspace (only matters near singularities).
    """

    def __init__(self, X_WB=None, period: float = DEFAULT_PERIOD, velocity_limits=None,
                 nominal_positions=None, joint_centering_gain: float = 0.0):
        super().__init__()
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        v_lim = np.array(ur.VELOCITY_LIMITS if velocity_limits is None else velocity_limits, dtype=float)
        if v_lim.shape != (ur.NUM_JOINTS,) or not np.all(v_lim > 0):
            raise ValueError(f"velocity_limits must be 6 positive rad/s, got {velocity_limits!r}")
        self._period = float(period)
        self._kin = ArmKinematics(X_WB)
        self._plant_context = self._kin.plant.CreateDefaultContext()
        n = ur.NUM_JOINTS
        params = DifferentialInverseKinematicsParameters(n, n)
        params.set_time_step(self._period)
        params.set_joint_position_limits((ur.POSITION_LOWER, ur.POSITION_UPPER))
        params.set_joint_velocity_limits((-v_lim, v_lim))
        if nominal_positions is not None:
            params.set_nominal_joint_position(np.asarray(nominal_positions, dtype=float))
        params.set_joint_centering_gain(joint_centering_gain * np.eye(n))
        self._params = params
        self._v_lim = v_lim
        # Diagnostics only (not Context state): the latest solve's status and a count of failures.
        self._last_status = DifferentialInverseKinematicsStatus.kSolutionFound
        self.num_failed_solves = 0

        self._pose_port = self.DeclareVectorInputPort("wrist_pose_desired", 7)
        self._q_port = self.DeclareVectorInputPort("arm_position_measured", n)
        state = self.DeclareDiscreteState(2 * n)
        self.DeclareStateOutputPort("arm_desired_state", state)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialise)

    @property
    def period(self) -> float:
        return self._period

    @property
    def last_status(self):
        """Status of the most recent differential-IK solve (kSolutionFound, kStuck, kNoSolutionFound)."""
        return self._last_status

    def set_initial_positions(self, context, q) -> None:
        """Set the commanded configuration directly (e.g. without a connected measured port)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (ur.NUM_JOINTS,):
            raise ValueError(f"initial positions must have 6 entries, got shape {q.shape}")
        context.SetDiscreteState(np.concatenate([q, np.zeros(ur.NUM_JOINTS)]))

    def _initialise(self, context, discrete_state) -> EventStatus:
        q = np.asarray(self._q_port.Eval(context), dtype=float)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"WristDifferentialIK: arm_position_measured is not finite at initialisation: {q}")
        discrete_state.set_value(np.concatenate([q, np.zeros(ur.NUM_JOINTS)]))
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state) -> EventStatus:
        n = ur.NUM_JOINTS
        x = context.get_discrete_state_vector().CopyToVector()
        q, v_prev = x[:n], x[n:]
        X_WE_desired = as_rigid_transform(self._pose_port.Eval(context))
        self._kin.plant.SetPositionsAndVelocities(self._plant_context, np.concatenate([q, v_prev]))
        result = DoDifferentialInverseKinematics(self._kin.plant, self._plant_context, X_WE_desired,
                                                 self._kin.wrist_frame, self._params)
        self._last_status = result.status
        if result.joint_velocities is None or result.status == DifferentialInverseKinematicsStatus.kNoSolutionFound:
            self.num_failed_solves += 1
            v = np.zeros(n)  # hold still rather than guess
        else:
            v = np.clip(np.asarray(result.joint_velocities).reshape(n), -self._v_lim, self._v_lim)
        q_next = np.clip(q + self._period * v, ur.POSITION_LOWER, ur.POSITION_UPPER)
        discrete_state.set_value(np.concatenate([q_next, v]))
        return EventStatus.Succeeded()
