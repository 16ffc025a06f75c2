"""The simulated robot drivers of the hardware simulator: command receivers and status / tracker senders.

Like real drivers, the receivers hold the last valid command and log, count and ignore invalid ones:
malformed, outside the joint limits, or out of order (a utime not newer than the last accepted
command's). A driver that accepted no command for ``resync_timeout`` (0.1 s: the deploy side
restarted, or its clock jumped) re-syncs: the next well-formed command within the limits is accepted
whatever its utime, and order is checked against it from then on. Until then the robot holds.

The senders stamp the simulated clock plus ``CLOCK_OFFSET`` (1 s), so no utime is the reserved 0,
and apply the injected faults (:mod:`systems.fault_injection`).
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.task.observation import split_finger_state
from systems import lcm_messages as lm
from systems.fault_injection import apply_faults

log = logging.getLogger("graspgf.hardware_sim")

CLOCK_OFFSET = 1.0
RESYNC_TIMEOUT = 0.1  # s without an accepted command before a driver re-syncs to a new clock


def sim_utime(t: float) -> int:
    return int(round((t + CLOCK_OFFSET) * 1e6))


# --- robot-side command receivers ------------------------------------------------------------------
class _CommandReceiver(LeafSystem):
    """Holds the last valid command of one robot; invalid messages are logged, counted and ignored."""

    # discrete state: [command (n); last seen utime; last accepted utime; time of the last accepted]
    def __init__(self, channel: str, n: int, decode, lower, upper, period: float,
                 resync_timeout: float = RESYNC_TIMEOUT):
        super().__init__()
        self.channel, self._decode = channel, decode
        self._lower, self._upper = np.asarray(lower), np.asarray(upper)
        self.resync_timeout = resync_timeout
        self.rejections: list[str] = []  # diagnostics (not Context state), like WristDifferentialIK's
        self._msg = self.DeclareAbstractInputPort("command", AbstractValue.Make(lm.CHANNEL_TYPES[channel]()))
        self._initial = self.DeclareVectorInputPort("initial_position", n)
        self._n = n
        self._state = self.DeclareDiscreteState(n + 3)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialise)

    def _initialise(self, context, discrete_state) -> EventStatus:
        discrete_state.set_value(np.concatenate([self._initial.Eval(context), [0.0, 0.0, context.get_time()]]))
        return EventStatus.Succeeded()

    def _update(self, context, discrete_state) -> EventStatus:
        x = context.get_discrete_state_vector().CopyToVector()
        n, now = self._n, context.get_time()
        msg = self._msg.Eval(context)
        if lm.is_empty(msg) or lm.message_utime(msg) == x[n]:
            return EventStatus.DidNothing()
        x[n] = lm.message_utime(msg)
        try:
            utime, q = self._decode(msg)
            if np.any(q < self._lower - 1e-6) or np.any(q > self._upper + 1e-6):  # float32 hand targets
                raise lm.MessageError(self.channel, f"command outside the joint limits: {q}")
            if utime <= x[n + 1] and now - x[n + 2] <= self.resync_timeout:
                raise lm.MessageError(self.channel, f"out of order: utime {utime} is not newer than the last "
                                                    f"accepted {int(x[n + 1])}")
            if utime <= x[n + 1]:
                log.warning("%s: no command accepted for %.3f s; re-synced to utime %d", self.channel,
                            now - x[n + 2], utime)
            x[:n], x[n + 1], x[n + 2] = q, utime, now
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
        r = apply_faults(self._faults, lm.UR10E_STATUS, t, list(x[self._qi]), sim_utime(t))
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
        r = apply_faults(self._faults, lm.SHADOW_HAND_STATUS, t, list(fs[:22]), sim_utime(t))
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
        r = apply_faults(self._faults, lm.TRACKER_WRIST_POSE, t, list(self._pose.Eval(context)), sim_utime(t))
        if r is None:
            out.set_value(None)
            return
        pose, utime = r
        msg = lm.encode_wrist_pose(utime, pose + [0.0] * (7 - len(pose)))
        msg.num_joints, msg.joint_position = len(pose), list(pose)
        out.set_value(msg)



class JointSelector(LeafSystem):
    def __init__(self, index, n: int):
        super().__init__()
        self._i = np.asarray(index)
        self.DeclareVectorInputPort("x", n)
        self.DeclareVectorOutputPort("y", len(index), lambda c, o: o.SetFromVector(self.get_input_port().Eval(c)[self._i]))


class ActuatedPositions(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("finger_state", 44)
        self.DeclareVectorOutputPort("q", 18, lambda c, o: o.SetFromVector(
            split_finger_state(self.get_input_port().Eval(c))[0]))


