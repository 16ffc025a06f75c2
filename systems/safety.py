"""The deployment's safety layer, plain Python so it can be tested without Drake or LCM.

:class:`SafetyMonitor` sees every incoming message (``receive``) and filters every outgoing command
(``arm_command``, ``hand_command``). Its rules:

* A message with NaN/inf, the wrong length or names, or a ``utime`` older than the last accepted
  one on its channel is rejected with a logged reason (``rejections`` keeps them) and never used.
* Start-up: no command at all until a valid status of both robots has been seen.
* Watchdog: no accepted wrist pose for ``wrist_timeout`` or no robot status for ``status_timeout``
  -> HOLD: the arm holds its last command, the hand its last targets. Commands follow the input
  again only once fresh input arrives.
* A wrist pose further than ``max_wrist_jump`` (m) or ``max_wrist_rotation_jump`` (rad) from the
  last accepted one is refused (HOLD). It is compared with the last *accepted* pose, so after a
  tracker glitch or loss the human re-engages by bringing the wrist back near the robot's hand.
* E-stop (``ESTOP`` = 1): the arm command freezes at once where it is (the last command, within
  one control period of the measured position), the hand at its last targets, latched until an explicit ``ESTOP`` = 0 with a newer utime; then, again, fresh input.
* Every command is clamped to the joint limits and rate-limited to the velocity limits relative to
  the previous command (the first one relative to the measured position).

Times (``now``) are the receiver's clock in seconds (the deploy Diagram's time), not message utimes:
freshness is about when a message arrived, order about its utime.
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass, field

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description as ur
from graspgf_drake.task.observation import split_finger_state
from graspgf_drake.trajectories import quaternion as quat
from systems import lcm_messages as lm
from graspgf_drake.task.action import ACTION_SCALE

log = logging.getLogger("graspgf.deploy.safety")


class Mode(enum.Enum):
    STARTUP = "startup"  # no status from both robots yet: publish nothing
    ACTIVE = "active"    # commands follow the input
    HOLD = "hold"        # stale or refused input: hold the last commands
    ESTOP = "estop"      # latched stop


@dataclass
class SafetyConfig:
    wrist_timeout: float = 0.1       # s without an accepted wrist pose -> HOLD
    status_timeout: float = 0.1      # s without an accepted status of either robot -> HOLD
    max_wrist_jump: float = 0.1      # m between consecutive accepted wrist poses
    max_wrist_rotation_jump: float = 0.5  # rad
    command_period: float = 0.005    # s, the nominal time between commands (first-command rate limit)
    arm_lower: np.ndarray = field(default_factory=lambda: ur.POSITION_LOWER.copy())
    arm_upper: np.ndarray = field(default_factory=lambda: ur.POSITION_UPPER.copy())
    arm_velocity_limits: np.ndarray = field(default_factory=lambda: ur.VELOCITY_LIMITS.copy())
    hand_lower: np.ndarray = field(default_factory=lambda: hd.ACTUATED_LOWER.copy())
    hand_upper: np.ndarray = field(default_factory=lambda: hd.ACTUATED_UPPER.copy())
    # rad/s per finger joint: the policy's largest step (0.05 rad per 25 ms tick) plus margin for the
    # lift squeeze, which the integrator also spreads over ticks.
    hand_velocity_limit: float = 2.0 * ACTION_SCALE / 0.025


@dataclass
class Rejection:
    time: float
    channel: str
    reason: str


class _Channel:
    """Per-channel bookkeeping: last seen / accepted utime and arrival time."""

    def __init__(self):
        self.seen_utime = 0
        self.accepted_utime = 0
        self.arrival = -np.inf


class SafetyMonitor:
    def __init__(self, config: SafetyConfig | None = None):
        self.config = config or SafetyConfig()
        self._ch = {c: _Channel() for c in lm.CHANNEL_TYPES}
        self.rejections: list[Rejection] = []
        self.wrist_pose: np.ndarray | None = None   # last accepted tracker pose
        self.arm_q: np.ndarray | None = None        # last accepted UR10e status
        self.arm_v: np.ndarray | None = None
        self.hand_q: np.ndarray | None = None       # last accepted ShadowHand status (22)
        self.hand_v: np.ndarray | None = None
        self.cloud: np.ndarray | None = None
        self.cloud_utime = 0
        self.release_requests = 0
        self._jump_refused = False
        self._estop = False
        self._estop_arm_q: np.ndarray | None = None
        self._resume_after = -np.inf                # wrist input must arrive after this to resume
        self._last_arm_cmd: np.ndarray | None = None
        self._last_arm_time = -np.inf
        self._last_hand_cmd: np.ndarray | None = None
        self._last_hand_time = -np.inf

    # --- inputs ----------------------------------------------------------------------------------
    def _reject(self, now: float, channel: str, reason: str) -> bool:
        self.rejections.append(Rejection(now, channel, reason))
        log.warning("rejected %s message at t=%.3f s: %s", channel, now, reason)
        return False

    def is_new(self, channel: str, msg) -> bool:
        """Whether ``msg`` (the latest on ``channel``) has not been looked at yet."""
        return not lm.is_empty(msg) and lm.message_utime(msg) != self._ch[channel].seen_utime

    def receive(self, channel: str, msg, now: float) -> bool:
        """Validate one message; returns True when it was accepted (and takes effect)."""
        ch = self._ch[channel]
        ch.seen_utime = lm.message_utime(msg)
        try:
            decoded = self._decode(channel, msg)
        except lm.MessageError as e:
            return self._reject(now, channel, e.reason)
        utime = decoded[0]
        if utime <= ch.accepted_utime:
            return self._reject(now, channel, f"out of order: utime {utime} is not newer than the last "
                                              f"accepted {ch.accepted_utime}")
        if channel == lm.TRACKER_WRIST_POSE and not self._accept_wrist(decoded[1], now):
            ch.accepted_utime = utime  # refused, but later poses must still be newer than this one
            return False
        ch.accepted_utime = utime
        ch.arrival = now
        self._apply(channel, decoded, now)
        return True

    def _decode(self, channel: str, msg):
        if channel == lm.TRACKER_WRIST_POSE:
            return lm.decode_wrist_pose(msg)
        if channel == lm.UR10E_STATUS:
            return lm.decode_arm_status(msg)
        if channel == lm.SHADOW_HAND_STATUS:
            return lm.decode_hand_status(msg)
        if channel == lm.OBJECT_CLOUD:
            return lm.decode_cloud(msg)
        if channel == lm.ESTOP:
            return lm.decode_signal(msg, lm.ESTOP_SIGNAL, channel)
        if channel == lm.HAND_RELEASE:
            return lm.decode_signal(msg, lm.RELEASE_SIGNAL, channel)
        raise lm.MessageError(channel, "the deploy side does not consume this channel")

    def _accept_wrist(self, pose: np.ndarray, now: float) -> bool:
        if self.wrist_pose is not None:
            dist = float(np.linalg.norm(pose[:3] - self.wrist_pose[:3]))
            angle = float(quat.angle_between(pose[3:], self.wrist_pose[3:]))
            c = self.config
            if dist > c.max_wrist_jump or angle > c.max_wrist_rotation_jump:
                self._jump_refused = True
                return self._reject(now, lm.TRACKER_WRIST_POSE,
                                    f"wrist jump of {dist:.3f} m / {angle:.3f} rad from the last accepted pose "
                                    f"exceeds {c.max_wrist_jump} m / {c.max_wrist_rotation_jump} rad")
        self._jump_refused = False
        return True

    def _apply(self, channel: str, decoded, now: float) -> None:
        if channel == lm.TRACKER_WRIST_POSE:
            self.wrist_pose = decoded[1]
        elif channel == lm.UR10E_STATUS:
            self.arm_q, self.arm_v = decoded[1], decoded[2]
        elif channel == lm.SHADOW_HAND_STATUS:
            self.hand_q, self.hand_v = decoded[1], decoded[2]
        elif channel == lm.OBJECT_CLOUD:
            self.cloud, self.cloud_utime = decoded[1], decoded[0]
        elif channel == lm.ESTOP:
            if decoded[1] == 1.0 and not self._estop:
                self._estop = True
                # Freeze the command where it is (within one control period of the measured
                # position): motion stops at once and the command itself never jumps.
                latched = self._last_arm_cmd if self._last_arm_cmd is not None else self.arm_q
                self._estop_arm_q = None if latched is None else latched.copy()
                log.error("E-STOP engaged at t=%.3f s: all motion stopped", now)
            elif decoded[1] == 0.0 and self._estop:
                self._estop = False
                self._resume_after = now
                log.warning("E-stop cleared at t=%.3f s: commands resume on fresh input", now)
        elif channel == lm.HAND_RELEASE and decoded[1] == 1.0:
            self.release_requests += 1

    # --- state -----------------------------------------------------------------------------------
    def mode(self, now: float) -> tuple[Mode, str]:
        """The current mode and why."""
        if self._estop:
            return Mode.ESTOP, "e-stop latched"
        if self.arm_q is None or self.hand_q is None:
            return Mode.STARTUP, "waiting for " + " and ".join(
                n for n, v in ((lm.UR10E_STATUS, self.arm_q), (lm.SHADOW_HAND_STATUS, self.hand_q)) if v is None)
        c, ch = self.config, self._ch
        for name in (lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS):
            if now - ch[name].arrival > c.status_timeout:
                return Mode.HOLD, f"no {name} for {now - ch[name].arrival:.3f} s"
        wrist = ch[lm.TRACKER_WRIST_POSE]
        if self.wrist_pose is None:
            return Mode.HOLD, f"no {lm.TRACKER_WRIST_POSE} yet"
        if self._jump_refused:
            return Mode.HOLD, "wrist jump refused"
        if now - wrist.arrival > c.wrist_timeout:
            return Mode.HOLD, f"no {lm.TRACKER_WRIST_POSE} for {now - wrist.arrival:.3f} s"
        if wrist.arrival <= self._resume_after:
            return Mode.HOLD, "e-stop cleared; waiting for a fresh wrist pose"
        return Mode.ACTIVE, "tracking"

    # --- outputs ---------------------------------------------------------------------------------
    @staticmethod
    def _limit(target, previous, lower, upper, v_max, dt):
        step = np.asarray(v_max) * max(dt, 0.0)
        return np.clip(np.clip(target, previous - step, previous + step), lower, upper)

    def arm_command(self, q_desired, now: float) -> np.ndarray | None:
        """The UR10e joint command to send now, or None (send nothing)."""
        mode, _ = self.mode(now)
        c = self.config
        if mode is Mode.STARTUP:
            return None
        prev, dt = self._last_arm_cmd, now - self._last_arm_time
        if prev is None:
            prev, dt = self.arm_q, c.command_period
        if mode is Mode.ESTOP:
            target = self._estop_arm_q if self._estop_arm_q is not None else prev
        elif mode is Mode.HOLD:
            target = prev
        else:
            target = np.asarray(q_desired, dtype=float)
            if target.shape != (lm.N_ARM,) or not np.all(np.isfinite(target)):
                self._reject(now, lm.UR10E_COMMAND, f"differential IK gave a non-finite or wrong-size command {target}")
                target = prev
        cmd = self._limit(target, prev, c.arm_lower, c.arm_upper, c.arm_velocity_limits, dt)
        self._last_arm_cmd, self._last_arm_time = cmd, now
        return cmd

    def hand_command(self, targets, now: float) -> np.ndarray | None:
        """The ShadowHand targets (18) to send now, or None (send nothing)."""
        mode, _ = self.mode(now)
        c = self.config
        if mode is Mode.STARTUP:
            return None
        prev, dt = self._last_hand_cmd, now - self._last_hand_time
        if prev is None:
            prev, dt = split_finger_state(np.concatenate([self.hand_q, self.hand_v]))[0], c.command_period
        if mode is not Mode.ACTIVE:
            target = prev
        else:
            target = np.asarray(targets, dtype=float)
            if target.shape != (lm.N_ACT,) or not np.all(np.isfinite(target)):
                self._reject(now, lm.SHADOW_HAND_COMMAND, f"finger targets are non-finite or wrong-size: {target}")
                target = prev
        cmd = self._limit(target, prev, c.hand_lower, c.hand_upper, c.hand_velocity_limit, dt)
        self._last_hand_cmd, self._last_hand_time = cmd, now
        return cmd
