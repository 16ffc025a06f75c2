"""The deployment's safety layer, plain Python so it can be tested without Drake or LCM.

:class:`SafetyMonitor` sees every incoming message (``receive``, raw bytes or decoded) and filters
every outgoing command (``wrist_target``, ``arm_command``, ``hand_command``). Its rules (the table in
``docs/lcm_deployment.md`` is the reference):

* A message that does not decode, has NaN/inf, the wrong length or names is rejected with a logged
  reason (``rejections`` keeps them) and never used.
* Clock policy, per channel: a message must be newer than the last accepted one on its channel
  (same utime: a duplicate, ignored) and stamped at most ``max_future_skew`` ahead of where the
  channel's clock should be now (its last accepted utime plus the receiver time since). A channel
  with no accepted message for ``resync_timeout`` re-syncs: its next well-formed message is accepted
  whatever its utime (a restarted sender, or one whose clock jumped).
* E-stop fails safe: anything on ``ESTOP`` that is not a well-formed, fresh all-clear stops the robot
  (``ESTOP`` = 1 with any utime, undecodable bytes, a wrong name or value, an inbox overflow). The stop
  is latched until an all-clear (0) newer than every e-stop stamp and the last clearing all-clear;
  then, again, fresh input.
* Start-up: no command at all until a valid status of both robots has been accepted.
* Watchdog: no accepted wrist pose for ``wrist_timeout`` or no robot status for ``status_timeout``
  -> HOLD: the arm holds its last command, the hand its last targets. Commands follow the input
  again only once fresh input arrives.
* A wrist pose further than ``max_wrist_jump`` / ``max_wrist_rotation_jump`` from the last accepted
  one, or outside the workspace box, is refused (HOLD).
* The wrist target the differential IK tracks moves toward the accepted pose at most
  ``max_wrist_speed`` (m/s) and ``max_wrist_angular_speed`` (rad/s).
* Every arm command is clamped to the joint limits, rate-limited to the velocity limits relative to
  the previous command (the first one relative to the measured position) and, given the arm's
  forward kinematics, scaled down so the wrist moves at most ``max_wrist_speed``, or held if the
  wrist would leave the workspace. Hand commands: joint limits and velocity limit.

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
    # Cartesian limits of rh_wrist in the world frame. The box is the reachable region in front of
    # the default arm base (0, -0.75, 0) above the table; configure it for the cell.
    workspace_lower: np.ndarray = field(default_factory=lambda: np.array([-0.9, -1.0, 0.02]))
    workspace_upper: np.ndarray = field(default_factory=lambda: np.array([0.9, 0.6, 1.2]))
    max_wrist_speed: float = 1.0          # m/s (the human's lift is 0.5 m/s at its fastest)
    max_wrist_angular_speed: float = 3.0  # rad/s
    # Clock policy (see the module docstring): bound on a stamp ahead of the channel's clock, and
    # the quiet time after which a channel re-syncs to a new sender clock.
    max_future_skew: float = 0.25         # s
    resync_timeout: float = 0.1           # s
    estop_overflow_stops: bool = True     # more e-stop messages than the inbox holds: stop

    def __post_init__(self):
        for name in ("wrist_timeout", "status_timeout", "command_period", "max_wrist_speed",
                     "max_wrist_angular_speed", "max_future_skew", "resync_timeout"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"SafetyConfig.{name} must be a positive number, got {v!r}")
        self.workspace_lower = np.asarray(self.workspace_lower, dtype=float)
        self.workspace_upper = np.asarray(self.workspace_upper, dtype=float)
        if self.workspace_lower.shape != (3,) or not np.all(self.workspace_lower < self.workspace_upper):
            raise ValueError(f"SafetyConfig workspace: lower {self.workspace_lower} must be below upper "
                             f"{self.workspace_upper} (3 values each, m)")

    def in_workspace(self, p, margin: float = 0.0) -> bool:
        p = np.asarray(p, dtype=float)
        return bool(np.all(p >= self.workspace_lower - margin) and np.all(p <= self.workspace_upper + margin))


@dataclass
class Rejection:
    time: float
    channel: str
    reason: str


class _Channel:
    """Per-channel bookkeeping: last accepted utime and its arrival time (the channel's clock)."""

    def __init__(self):
        self.accepted_utime = 0
        self.arrival = -np.inf      # receiver time of the last accepted (fresh) message
        self.synced_at = -np.inf    # receiver time the accepted utime was last moved forward


class SafetyMonitor:
    def __init__(self, config: SafetyConfig | None = None, wrist_position=None):
        """``wrist_position(q) -> (3,)``: the arm's forward kinematics of rh_wrist in the world; with
        it arm commands are also held to the workspace and the wrist speed (a plain function, shared
        by the deep copies of the monitor)."""
        self.config = config or SafetyConfig()
        self._fk = wrist_position
        self._ch = {c: _Channel() for c in lm.CHANNEL_TYPES}
        self.rejections: list[Rejection] = []
        self.wrist_pose: np.ndarray | None = None   # last accepted tracker pose
        self.arm_q: np.ndarray | None = None        # last accepted UR10e status
        self.arm_v: np.ndarray | None = None
        self.hand_q: np.ndarray | None = None       # last accepted ShadowHand status (22)
        self.hand_v: np.ndarray | None = None
        self.cloud: np.ndarray | None = None
        self.cloud_utime = 0
        self.cloud_count = 0                        # clouds accepted with a utime not seen before
        self.release_requests = 0
        self._wrist_refused: str | None = None      # why the latest wrist pose was refused
        self._estop = False
        self._estop_reason = ""
        self._estop_bar = 0                         # an all-clear must be newer than this
        self._estop_arm_q: np.ndarray | None = None
        self._resume_after = -np.inf                # wrist input must arrive after this to resume
        self._wrist_target: np.ndarray | None = None
        self._wrist_target_time = -np.inf
        self._last_arm_cmd: np.ndarray | None = None
        self._last_arm_time = -np.inf
        self._last_arm_p: np.ndarray | None = None      # FK of _last_arm_q_for_p (cached)
        self._last_arm_q_for_p: np.ndarray | None = None
        self._last_hand_cmd: np.ndarray | None = None
        self._last_hand_time = -np.inf

    # --- inputs ----------------------------------------------------------------------------------
    def _reject(self, now: float, channel: str, reason: str) -> bool:
        self.rejections.append(Rejection(now, channel, reason))
        log.warning("rejected %s message at t=%.3f s: %s", channel, now, reason)
        return False

    def receive(self, channel: str, msg, now: float) -> bool:
        """Validate one message (raw ``bytes`` or a decoded lcmt_*); True when it was accepted."""
        if channel == lm.ESTOP:
            return self._receive_estop(msg, now)
        ch = self._ch.get(channel)
        if ch is None:
            return self._reject(now, channel, "the deploy side does not consume this channel")
        try:
            decoded = self._decode(channel, msg)
        except lm.MessageError as e:
            return self._reject(now, channel, e.reason)
        utime, c = decoded[0], self.config
        resync = ch.accepted_utime == 0 or now - ch.synced_at > c.resync_timeout
        if utime == ch.accepted_utime:
            return False  # a duplicate (the cloud is re-sent with its utime): not fresh, not an error
        if not resync:
            if utime < ch.accepted_utime:
                return self._reject(now, channel, f"out of order: utime {utime} is not newer than the last "
                                                  f"accepted {ch.accepted_utime}")
            ahead = (utime - ch.accepted_utime) * 1e-6 - (now - ch.synced_at)
            if ahead > c.max_future_skew:
                return self._reject(now, channel, f"stamped {ahead:.3f} s ahead of the channel's clock "
                                                  f"(more than {c.max_future_skew} s)")
        elif ch.accepted_utime != 0:
            log.warning("%s: re-synced to utime %d (no accepted message for %.3f s, last utime %d)", channel,
                        utime, now - ch.synced_at, ch.accepted_utime)
        ch.accepted_utime, ch.synced_at = utime, now
        if channel == lm.TRACKER_WRIST_POSE and not self._accept_wrist(decoded[1], now):
            return False  # refused, but later poses must still be newer than this one
        ch.arrival = now
        self._apply(channel, decoded, now)
        return True

    @staticmethod
    def _parse(channel: str, msg):
        if isinstance(msg, (bytes, bytearray, memoryview)):
            try:
                return lm.CHANNEL_TYPES[channel].decode(bytes(msg))
            except Exception as e:  # noqa: BLE001 - any byte string may arrive; none may raise here
                raise lm.MessageError(channel, f"undecodable {len(msg)}-byte message ({type(e).__name__}: {e})")
        return msg

    def _decode(self, channel: str, msg):
        msg = self._parse(channel, msg)
        try:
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
        except lm.MessageError:
            raise
        except Exception as e:  # noqa: BLE001 - a message of the right type with nonsense fields
            raise lm.MessageError(channel, f"malformed message ({type(e).__name__}: {e})")
        raise lm.MessageError(channel, "the deploy side does not consume this channel")

    def _receive_estop(self, msg, now: float) -> bool:
        """Anything but a well-formed all-clear newer than every e-stop stamp engages the stop."""
        try:
            utime, value = self._decode(lm.ESTOP, msg)
        except lm.MessageError as e:
            stamp = getattr(msg, "timestamp", 0)
            if isinstance(stamp, int) and 0 < stamp < 2**63:
                self._estop_bar = max(self._estop_bar, stamp)
            self._engage(now, f"malformed e-stop message ({e.reason})")
            return True
        if value == 1.0:
            self._estop_bar = max(self._estop_bar, utime)
            self._engage(now, "e-stop pressed")
            return True
        if not self._estop:
            return True  # an all-clear while running: nothing to do
        if utime <= self._estop_bar:
            return self._reject(now, lm.ESTOP, f"stale all-clear: utime {utime} is not newer than the e-stop "
                                               f"it would clear ({self._estop_bar}); the stop stays")
        self._estop_bar = utime
        self._estop = False
        self._resume_after = now
        log.warning("E-stop cleared at t=%.3f s: commands resume on fresh input", now)
        return True

    def inbox_overflow(self, channel: str, now: float) -> None:
        """More messages arrived on ``channel`` between two looks than the inbox keeps."""
        self._reject(now, channel, "inbox overflow: messages were dropped")
        if channel == lm.ESTOP and self.config.estop_overflow_stops:
            self._engage(now, "e-stop channel flooded")

    def _engage(self, now: float, reason: str) -> None:
        if self._estop:
            return
        self._estop, self._estop_reason = True, reason
        # Freeze the command where it is (within one control period of the measured position):
        # motion stops at once and the command itself never jumps.
        latched = self._last_arm_cmd if self._last_arm_cmd is not None else self.arm_q
        self._estop_arm_q = None if latched is None else latched.copy()
        log.error("E-STOP engaged at t=%.3f s (%s): all motion stopped", now, reason)

    def _accept_wrist(self, pose: np.ndarray, now: float) -> bool:
        c = self.config
        if not c.in_workspace(pose[:3]):
            self._wrist_refused = "wrist outside the workspace"
            return self._reject(now, lm.TRACKER_WRIST_POSE,
                                f"wrist position {np.round(pose[:3], 3).tolist()} is outside the workspace box "
                                f"{c.workspace_lower.tolist()} .. {c.workspace_upper.tolist()} m")
        if self.wrist_pose is not None:
            dist = float(np.linalg.norm(pose[:3] - self.wrist_pose[:3]))
            angle = float(quat.angle_between(pose[3:], self.wrist_pose[3:]))
            if dist > c.max_wrist_jump or angle > c.max_wrist_rotation_jump:
                self._wrist_refused = "wrist jump refused"
                return self._reject(now, lm.TRACKER_WRIST_POSE,
                                    f"wrist jump of {dist:.3f} m / {angle:.3f} rad from the last accepted pose "
                                    f"exceeds {c.max_wrist_jump} m / {c.max_wrist_rotation_jump} rad")
        self._wrist_refused = None
        return True

    def _apply(self, channel: str, decoded, now: float) -> None:
        if channel == lm.TRACKER_WRIST_POSE:
            self.wrist_pose = decoded[1]
        elif channel == lm.UR10E_STATUS:
            self.arm_q, self.arm_v = decoded[1], decoded[2]
        elif channel == lm.SHADOW_HAND_STATUS:
            self.hand_q, self.hand_v = decoded[1], decoded[2]
        elif channel == lm.OBJECT_CLOUD:
            if decoded[0] != self.cloud_utime:
                self.cloud_count += 1
            self.cloud, self.cloud_utime = decoded[1], decoded[0]
        elif channel == lm.HAND_RELEASE and decoded[1] == 1.0:
            self.release_requests += 1

    # --- state -----------------------------------------------------------------------------------
    def ready(self) -> bool:
        """A valid status of both robots was accepted (commands can be computed)."""
        return self.arm_q is not None and self.hand_q is not None

    def mode(self, now: float) -> tuple[Mode, str]:
        """The current mode and why."""
        if self._estop:
            return Mode.ESTOP, f"e-stop latched ({self._estop_reason})"
        if not self.ready():
            return Mode.STARTUP, "waiting for " + " and ".join(
                n for n, v in ((lm.UR10E_STATUS, self.arm_q), (lm.SHADOW_HAND_STATUS, self.hand_q)) if v is None)
        c, ch = self.config, self._ch
        for name in (lm.UR10E_STATUS, lm.SHADOW_HAND_STATUS):
            if now - ch[name].arrival > c.status_timeout:
                return Mode.HOLD, f"no {name} for {now - ch[name].arrival:.3f} s"
        wrist = ch[lm.TRACKER_WRIST_POSE]
        if self.wrist_pose is None:
            return Mode.HOLD, f"no {lm.TRACKER_WRIST_POSE} yet"
        if self._wrist_refused:
            return Mode.HOLD, self._wrist_refused
        if now - wrist.arrival > c.wrist_timeout:
            return Mode.HOLD, f"no {lm.TRACKER_WRIST_POSE} for {now - wrist.arrival:.3f} s"
        if wrist.arrival <= self._resume_after:
            return Mode.HOLD, "e-stop cleared; waiting for a fresh wrist pose"
        return Mode.ACTIVE, "tracking"

    # --- outputs ---------------------------------------------------------------------------------
    def wrist_target(self, now: float, start=None) -> np.ndarray | None:
        """The wrist pose for the differential IK: toward the accepted pose at the wrist speed limits
        while ACTIVE, held otherwise; ``start`` (e.g. the measured wrist) is where it begins."""
        c = self.config
        if self._wrist_target is None:
            first = start if start is not None else self.wrist_pose
            if first is None:
                return None
            self._wrist_target, self._wrist_target_time = np.asarray(first, dtype=float).copy(), now
        dt = max(now - self._wrist_target_time, 0.0)
        self._wrist_target_time = now
        if self.mode(now)[0] is Mode.ACTIVE and self.wrist_pose is not None:
            cur, goal = self._wrist_target, self.wrist_pose
            dp = goal[:3] - cur[:3]
            dist = float(np.linalg.norm(dp))
            step = c.max_wrist_speed * dt
            p = goal[:3] if dist <= step else cur[:3] + dp * (step / dist)
            angle = float(quat.angle_between(cur[3:], goal[3:]))
            rstep = c.max_wrist_angular_speed * dt
            q = goal[3:] if angle <= rstep else quat.slerp(cur[3:], goal[3:], rstep / angle)
            self._wrist_target = np.concatenate([p, q])
        return self._wrist_target.copy()

    @staticmethod
    def _limit(target, previous, lower, upper, v_max, dt):
        step = np.asarray(v_max) * max(dt, 0.0)
        return np.clip(np.clip(target, previous - step, previous + step), lower, upper)

    def _cartesian(self, cmd, prev, dt, now):
        """``cmd`` scaled toward ``prev`` so the wrist moves at most max_wrist_speed; ``prev`` when the
        wrist would leave the workspace."""
        c = self.config
        if self._last_arm_p is None or not np.array_equal(self._last_arm_q_for_p, prev):
            self._last_arm_p, self._last_arm_q_for_p = np.asarray(self._fk(prev), float), prev.copy()
        p_prev = self._last_arm_p
        step = c.max_wrist_speed * max(dt, 0.0)
        for _ in range(3):
            p = np.asarray(self._fk(cmd), float)
            dist = float(np.linalg.norm(p - p_prev))
            if dist <= step * (1 - 1e-6) + 1e-12 and c.in_workspace(p):
                self._last_arm_p, self._last_arm_q_for_p = p, cmd.copy()
                return cmd
            if not c.in_workspace(p):
                self._reject(now, lm.UR10E_COMMAND, f"the command would take the wrist to {np.round(p, 3).tolist()}, "
                                                    "outside the workspace: holding")
                return prev
            cmd = prev + (cmd - prev) * (0.95 * step / dist)
        return prev

    def arm_command(self, q_desired, now: float) -> np.ndarray | None:
        """The UR10e joint command to send now, or None (send nothing)."""
        mode, _ = self.mode(now)
        c = self.config
        if not self.ready():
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
        if self._fk is not None and not np.array_equal(cmd, prev):
            cmd = self._cartesian(cmd, prev, dt, now)
        self._last_arm_cmd, self._last_arm_time = cmd, now
        return cmd

    def hand_command(self, targets, now: float) -> np.ndarray | None:
        """The ShadowHand targets (18) to send now, or None (send nothing)."""
        mode, _ = self.mode(now)
        c = self.config
        if not self.ready():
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
