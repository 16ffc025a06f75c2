"""The deploy Diagram's one stateful decision maker: safety checks, grasp lifecycle, command filtering.

:class:`DeploySupervisor` sits where the station's plant would be in simulation. Every
``control_period`` (5 ms) it drains the :class:`~systems.lcm_interface.LcmInbox` (every message that
arrived since, as raw bytes, in arrival order), lets the :class:`~systems.safety.SafetyMonitor`
accept or reject each one, advances the
:class:`GraspLifecycle` at policy ticks, and computes the next UR10e command (from the
differential-IK's ``arm_desired_state``) and, one control period after each policy tick, the next
ShadowHand command (from the FingerTargetIntegrator's ``finger_targets``), both filtered by the
monitor. Commands are outputs holding a message or None; the gated publishers send nothing for None.

Grasp lifecycle (the paper's episode, then the real world's hand-over):
WAITING (for both statuses, the object cloud and a fresh wrist pose) -> APPROACH (the policy drives
the fingers for ``horizon`` ticks) -> GRASPED (after the last tick, or earlier when the tracked wrist
rises ``lift_detect_height`` above its lowest point: the flexion joints close ``squeeze`` rad more,
as in the paper's lift test, then the targets are frozen) -> RELEASING (on HAND_RELEASE: the fingers
open to the open-hand posture through the integrator) -> RELEASED. A cloud with a new utime re-arms.

The policy (any FingerPolicy) is wrapped in :class:`EpisodePolicy`, because PolicySystem derives the
tick from Diagram time while on hardware an episode starts whenever the inputs are ready.
"""

from __future__ import annotations

import copy
import enum
import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from graspgf_drake import hand_description as hd
from graspgf_drake.arm.kinematics import ArmKinematics
from graspgf_drake.poses import pose_from_rigid_transform
from graspgf_drake.task.action import ACTION_SCALE, N_ACT
from graspgf_drake.task.observation import HISTORY, Observation
from systems import lcm_messages as lm
from systems.safety import Mode, SafetyConfig, SafetyMonitor

log = logging.getLogger("graspgf.deploy")

#: The channels the deploy side consumes.
SUBSCRIBED = (lm.TRACKER_WRIST_POSE, lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS, lm.OBJECT_CLOUD, lm.ESTOP,
               lm.HAND_RELEASE)


def command_utime(t: float) -> int:
    """utime of a command computed at deploy time ``t`` (s): microseconds, +1 so none is the reserved 0."""
    return int(round(t * 1e6)) + 1


class Phase(enum.Enum):
    WAITING = "waiting"
    APPROACH = "approach"
    GRASPED = "grasped"
    RELEASING = "releasing"
    RELEASED = "released"


@dataclass
class LifecycleConfig:
    horizon: int = 50                        # policy ticks of the grasping phase
    lift_detect_height: float = 0.04         # m the wrist must rise above its lowest point
    squeeze: float = hd.LIFT_CLOSE_DELTA     # rad the flexion joints close when the grasp is held
    open_posture: np.ndarray = field(default_factory=hd.open_hand)


class GraspLifecycle:
    """Plain-Python phase machine; ``action`` says what the finger integrator gets this tick."""

    def __init__(self, config: LifecycleConfig | None = None):
        self.config = config or LifecycleConfig()
        self.phase = Phase.WAITING
        self.start_tick = 0          # the first policy tick of the episode
        self.cloud_count = 0         # SafetyMonitor.cloud_count of the cloud the episode started with
        self.min_z = np.inf
        self.squeeze_left = 0.0
        self.released_count = 0

    def start(self, tick: int, cloud_count: int, wrist_z: float) -> None:
        self.phase, self.start_tick, self.cloud_count = Phase.APPROACH, tick, cloud_count
        self.min_z, self.squeeze_left = wrist_z, 0.0
        log.info("episode started at tick %d", tick)

    def on_tick(self, tick: int, wrist_z: float, release_requests: int, applied: bool, targets: np.ndarray) -> None:
        """Advance the phase at policy tick ``tick``, before this tick's ``action`` is asked for.

        ``applied``: whether the integrator received the previous tick's ``action`` (it gets zeros
        outside ACTIVE mode); ``targets``: the integrator's targets now (after that action). The
        supervisor's unrestricted update runs before the integrator's discrete update at the same
        time, so the phase set here already decides this tick's action.
        """
        c = self.config
        if applied and self.phase is Phase.GRASPED and self.squeeze_left > 0.0:
            self.squeeze_left = max(0.0, self.squeeze_left - ACTION_SCALE)
        if self.phase is Phase.RELEASING and np.max(np.abs(c.open_posture - targets)) < 1e-9:
            self.phase = Phase.RELEASED
            log.info("hand open at tick %d: released", tick)
        if self.phase is Phase.APPROACH:
            self.min_z = min(self.min_z, wrist_z)
            risen = wrist_z - self.min_z > c.lift_detect_height
            if tick - self.start_tick >= c.horizon or risen:
                self.phase, self.squeeze_left = Phase.GRASPED, c.squeeze
                log.info("grasp held at tick %d (%s): targets frozen after a %.2f rad squeeze", tick,
                         "wrist rose" if risen else "episode ended", c.squeeze)
        if release_requests > self.released_count:
            self.released_count = release_requests
            if self.phase in (Phase.APPROACH, Phase.GRASPED):
                self.phase = Phase.RELEASING
                log.info("release requested at tick %d: opening the hand", tick)

    def action(self, targets: np.ndarray, policy_action) -> np.ndarray:
        """The integrator's action for this tick (pure); ``policy_action()`` is called only in APPROACH."""
        if self.phase is Phase.APPROACH:
            return np.asarray(policy_action(), dtype=float)
        if self.phase is Phase.GRASPED and self.squeeze_left > 0.0:
            return hd.LIFT_CLOSE_MASK * min(self.squeeze_left, ACTION_SCALE) / ACTION_SCALE
        if self.phase is Phase.RELEASING:
            return np.clip((self.config.open_posture - targets) / ACTION_SCALE, -1.0, 1.0)
        return np.zeros(N_ACT)


class EpisodePolicy:
    """Gives a FingerPolicy episode-relative ticks and the received cloud (PolicySystem uses Diagram time)."""

    def __init__(self, policy):
        self.policy = policy
        self.start_step = 0
        self.cloud = np.zeros((1024, 3))
        self.refused = 0  # actions refused as non-finite or wrong-size

    def begin(self, start_step: int, cloud: np.ndarray, info: dict) -> None:
        self.start_step, self.cloud = start_step, cloud
        self.policy.reset({**info, "cloud": cloud})

    def reset(self, info: dict) -> None:  # PolicySystem never calls this; here for the protocol
        self.policy.reset(info)

    def __call__(self, obs: Observation) -> np.ndarray:
        """The policy's action; a non-finite or wrong-size one is refused (zeros: the fingers hold)."""
        obs.step = obs.step - self.start_step
        obs.cloud = self.cloud
        a = np.asarray(self.policy(obs), dtype=float)
        if a.shape != (N_ACT,) or not np.all(np.isfinite(a)):
            self.refused += 1
            log.error("policy action refused (non-finite or wrong size %s): the fingers hold", a.shape)
            return np.zeros(N_ACT)
        return a


class _Runtime:
    """Everything the supervisor remembers (its abstract state; deep-copied with the Context)."""

    def __init__(self, safety: SafetyConfig, lifecycle: LifecycleConfig, wrist_position=None):
        self.monitor = SafetyMonitor(safety, wrist_position)
        self.lifecycle = GraspLifecycle(lifecycle)
        self.mode, self.reason = Mode.STARTUP, "not started"
        self.wrist_out: np.ndarray | None = None
        self.history = np.zeros((HISTORY, 7))
        self.arm_cmd: np.ndarray | None = None
        self.hand_cmd: np.ndarray | None = None
        self.hand_cmd_time = -np.inf
        self.arm_cmd_time = -np.inf
        self.tick_active = False  # whether the integrator applied the last tick's action


class DeploySupervisor(LeafSystem):
    """``inbox``: the LcmInbox of :data:`SUBSCRIBED` (the supervisor's only view of LCM)."""

    def __init__(self, policy: EpisodePolicy, inbox, policy_dt: float = 0.025, control_period: float = 0.005,
                 safety: SafetyConfig | None = None, lifecycle: LifecycleConfig | None = None, X_WB=None,
                 policy_info: dict | None = None):
        super().__init__()
        ratio = policy_dt / control_period
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"policy_dt ({policy_dt}) must be a multiple of control_period ({control_period})")
        self.policy = policy
        self.inbox = inbox
        self.policy_dt, self.control_period = policy_dt, control_period
        self._info = dict(policy_info or {})
        self._kin = kin = ArmKinematics(X_WB)
        safety = safety or SafetyConfig(command_period=control_period)
        fk = lambda q: kin.wrist_pose(q).translation()  # noqa: E731 - a function, shared by deep copies
        self._state = self.DeclareAbstractState(AbstractValue.Make(_Runtime(safety, lifecycle or LifecycleConfig(), fk)))
        self._arm_desired = self.DeclareVectorInputPort("arm_desired_state", 12)
        self._targets = self.DeclareVectorInputPort("finger_targets", N_ACT)
        self._policy_action = self.DeclareVectorInputPort("policy_action", N_ACT)
        state_dep = {self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort("wrist_pose", 7, self._calc_wrist, state_dep)
        self.DeclareVectorOutputPort("wrist_history", 7 * HISTORY, self._calc_history, state_dep)
        self.DeclareVectorOutputPort("finger_state", 44, self._calc_finger_state, state_dep)
        self.DeclareVectorOutputPort("arm_position_measured", 6, self._calc_arm_q, state_dep)
        self.DeclareVectorOutputPort("action", N_ACT, self._calc_action)
        self.DeclareAbstractOutputPort("arm_command", lambda: AbstractValue.Make(None), self._calc_arm_msg, state_dep)
        self.DeclareAbstractOutputPort("hand_command", lambda: AbstractValue.Make(None), self._calc_hand_msg,
                                       state_dep)
        self.DeclarePeriodicUnrestrictedUpdateEvent(control_period, 0.0, self._update)
        # At Simulator.Initialize: take in what arrived so far (the statuses seed the IK and targets).
        self.DeclareInitializationUnrestrictedUpdateEvent(self._take_in_only)

    # --- helpers for callers ---------------------------------------------------------------------
    def runtime(self, context) -> _Runtime:
        """The supervisor's state (monitor, lifecycle, last commands) in ``context`` (own or root)."""
        try:
            self.ValidateContext(context)
        except RuntimeError:
            context = self.GetMyContextFromRoot(context)
        return context.get_abstract_state(self._state).get_value()

    # --- the tick --------------------------------------------------------------------------------
    def _take_in(self, rt: _Runtime, now: float) -> None:
        messages, overflowed = self.inbox.drain()
        mon = rt.monitor
        for ch in overflowed:
            mon.inbox_overflow(ch, now)
        for ch, data in messages:
            mon.receive(ch, data, now)

    def _take_in_only(self, context, state) -> EventStatus:
        rt: _Runtime = copy.deepcopy(context.get_abstract_state(self._state).get_value())
        self._take_in(rt, context.get_time())
        state.get_mutable_abstract_state(self._state).set_value(rt)
        return EventStatus.Succeeded()

    def _update(self, context, state) -> EventStatus:
        now = context.get_time()
        rt: _Runtime = copy.deepcopy(context.get_abstract_state(self._state).get_value())
        mon = rt.monitor
        self._take_in(rt, now)
        mode, reason = mon.mode(now)
        if (mode, reason) != (rt.mode, rt.reason) and mode is not rt.mode:
            log.log(logging.INFO if mode is Mode.ACTIVE else logging.WARNING,
                    "t=%.3f s: mode %s -> %s (%s)", now, rt.mode.value, mode.value, reason)
        rt.mode, rt.reason = mode, reason
        if rt.wrist_out is not None or mon.arm_q is not None:
            rt.wrist_out = mon.wrist_target(now, None if rt.wrist_out is not None else self._measured_wrist(mon))

        k = now / self.policy_dt
        tick = int(round(k))
        if abs(k - tick) < 1e-6:
            self._on_tick(rt, tick, rt.tick_active, self._targets.Eval(context))
            rt.tick_active = mode is Mode.ACTIVE  # the integrator gets this tick's action only then
        k_cmd = (now - self.control_period) / self.policy_dt
        if abs(k_cmd - round(k_cmd)) < 1e-6:  # one control period after a tick: the new targets
            rt.hand_cmd = mon.hand_command(self._targets.Eval(context), now)
            rt.hand_cmd_time = now
        rt.arm_cmd = mon.arm_command(self._arm_desired.Eval(context)[:6], now)
        rt.arm_cmd_time = now
        state.get_mutable_abstract_state(self._state).set_value(rt)
        return EventStatus.Succeeded()

    def _on_tick(self, rt: _Runtime, tick: int, applied: bool, targets: np.ndarray) -> None:
        mon, lc = rt.monitor, rt.lifecycle
        if rt.wrist_out is None:
            return
        z = float(rt.wrist_out[2])
        if lc.phase is Phase.RELEASED and mon.cloud_count > lc.cloud_count:
            lc.phase = Phase.WAITING
        if lc.phase is Phase.WAITING:
            if rt.mode is Mode.ACTIVE and mon.cloud is not None and mon.cloud_count > lc.cloud_count:
                lc.start(tick, mon.cloud_count, z)  # the integrator's first policy call is this tick
                self.policy.begin(tick, mon.cloud, dict(self._info))
                rt.history[:] = rt.wrist_out
            return
        rt.history = np.vstack([rt.history[1:], rt.wrist_out])
        lc.on_tick(tick, z, mon.release_requests, applied, targets)

    def _measured_wrist(self, mon: SafetyMonitor) -> np.ndarray | None:
        return None if mon.arm_q is None else pose_from_rigid_transform(self._kin.wrist_pose(mon.arm_q))

    # --- outputs ---------------------------------------------------------------------------------
    def _rt(self, context) -> _Runtime:
        return context.get_abstract_state(self._state).get_value()

    def _calc_wrist(self, context, out: BasicVector):
        w = self._rt(context).wrist_out
        out.SetFromVector(np.array([0, 0, 0, 1.0, 0, 0, 0]) if w is None else w)

    def _calc_history(self, context, out: BasicVector):
        out.SetFromVector(self._rt(context).history.reshape(-1))

    def _calc_finger_state(self, context, out: BasicVector):
        mon = self._rt(context).monitor
        out.SetFromVector(np.zeros(44) if mon.hand_q is None else np.concatenate([mon.hand_q, mon.hand_v]))

    def _calc_arm_q(self, context, out: BasicVector):
        """The accepted UR10e position (NaN before the first valid status: the IK refuses to start)."""
        mon = self._rt(context).monitor
        out.SetFromVector(np.full(6, np.nan) if mon.arm_q is None else mon.arm_q)

    def _calc_action(self, context, out: BasicVector):
        rt = self._rt(context)
        if rt.mode is not Mode.ACTIVE:
            out.SetFromVector(np.zeros(N_ACT))
            return
        a = np.asarray(rt.lifecycle.action(self._targets.Eval(context), lambda: self._policy_action.Eval(context)),
                       dtype=float)
        if a.shape != (N_ACT,) or not np.all(np.isfinite(a)):
            log.error("t=%.3f s: the policy's action is non-finite or wrong-size (%s); the fingers hold",
                      context.get_time(), a)
            a = np.zeros(N_ACT)
        out.SetFromVector(a)

    def _calc_arm_msg(self, context, out):
        rt = self._rt(context)
        out.set_value(None if rt.arm_cmd is None else lm.encode_arm_command(command_utime(rt.arm_cmd_time), rt.arm_cmd))

    def _calc_hand_msg(self, context, out):
        rt = self._rt(context)
        out.set_value(None if rt.hand_cmd is None else
                      lm.encode_hand_command(command_utime(rt.hand_cmd_time), rt.hand_cmd))
