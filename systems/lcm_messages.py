"""The deployment's LCM channels and how each message type maps to numpy (encode, decode, validate).

Every message type is one of Drake's ``lcmt_*`` types (pure Python, in the ``drake`` module), so no
project-specific LCM type has to be generated; ``docs/lcm_deployment.md`` documents each channel.
Decoders raise :class:`MessageError` naming the channel and the reason (wrong length, wrong joint
names, NaN/inf, a non-unit quaternion), so the safety layer can log and drop a bad message before
any number in it reaches a command.

``utime`` is microseconds on the sender's clock. 0 is reserved: it is what an LcmSubscriberSystem
outputs before the first message arrives (see :func:`is_empty`).
"""

from __future__ import annotations

import struct

import numpy as np
from drake import (lcmt_allegro_status, lcmt_drake_signal, lcmt_iiwa_command, lcmt_iiwa_status,
                   lcmt_point_cloud, lcmt_point_cloud_field, lcmt_robot_state)

from graspgf_drake import hand_description as hd
from graspgf_drake.arm import ur10e_description as ur

TRACKER_WRIST_POSE = "TRACKER_WRIST_POSE"
UR10E_STATUS = "UR10E_STATUS"
UR10E_COMMAND = "UR10E_COMMAND"
SHADOW_HAND_STATUS = "SHADOW_HAND_STATUS"
SHADOW_HAND_COMMAND = "SHADOW_HAND_COMMAND"
OBJECT_CLOUD = "OBJECT_CLOUD"
ESTOP = "ESTOP"
HAND_RELEASE = "HAND_RELEASE"

#: channel -> its lcmt type.
CHANNEL_TYPES = {
    TRACKER_WRIST_POSE: lcmt_robot_state,
    UR10E_STATUS: lcmt_iiwa_status,
    UR10E_COMMAND: lcmt_iiwa_command,
    SHADOW_HAND_STATUS: lcmt_allegro_status,
    SHADOW_HAND_COMMAND: lcmt_robot_state,
    OBJECT_CLOUD: lcmt_point_cloud,
    ESTOP: lcmt_drake_signal,
    HAND_RELEASE: lcmt_drake_signal,
}

WRIST_POSE_NAMES = ("x", "y", "z", "qw", "qx", "qy", "qz")
ESTOP_SIGNAL = "estop"      # value 1 engages (latched), 0 clears
RELEASE_SIGNAL = "release"  # value 1 opens the hand
N_ARM = ur.NUM_JOINTS
N_FINGER = len(hd.FINGER_JOINTS)
N_ACT = len(hd.ACTUATED_JOINTS)
QUATERNION_TOLERANCE = 1e-3  # |norm - 1| a pose message may have (trackers send unit quaternions)
_FLOAT32 = 7  # lcmt_point_cloud_field datatype code of float32 (sensor_msgs/PointField convention)


class MessageError(ValueError):
    """A message that must not be used: ``channel`` and ``reason`` say which and why."""

    def __init__(self, channel: str, reason: str):
        super().__init__(f"{channel}: {reason}")
        self.channel = channel
        self.reason = reason


def is_empty(msg) -> bool:
    """True for the default-constructed message an LcmSubscriberSystem holds before any arrives."""
    return getattr(msg, "utime", getattr(msg, "timestamp", 0)) == 0


def message_utime(msg) -> int:
    return int(msg.timestamp) if isinstance(msg, lcmt_drake_signal) else int(msg.utime)


def _vector(channel: str, what: str, values, n: int, count_field: int | None = None) -> np.ndarray:
    if count_field is not None and count_field != n:
        raise MessageError(channel, f"{what}: expected {n} entries, message says {count_field}")
    a = np.asarray(values, dtype=float)
    if a.shape != (n,):
        raise MessageError(channel, f"{what}: expected {n} entries, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise MessageError(channel, f"{what}: NaN or infinite at indices {np.flatnonzero(~np.isfinite(a)).tolist()}")
    return a


def _utime(channel: str, utime) -> int:
    u = int(utime)
    if u <= 0:
        raise MessageError(channel, f"utime must be > 0 (0 means 'no message'), got {u}")
    return u


# --- wrist pose from the tracker: lcmt_robot_state with 7 named entries -----------------------------
def encode_wrist_pose(utime: int, pose) -> lcmt_robot_state:
    msg = lcmt_robot_state()
    msg.utime = int(utime)
    msg.num_joints = 7
    msg.joint_name = list(WRIST_POSE_NAMES)
    msg.joint_position = [float(x) for x in pose]
    return msg


def decode_wrist_pose(msg: lcmt_robot_state, channel: str = TRACKER_WRIST_POSE) -> tuple[int, np.ndarray]:
    u = _utime(channel, msg.utime)
    if tuple(msg.joint_name) != WRIST_POSE_NAMES:
        raise MessageError(channel, f"entry names must be {list(WRIST_POSE_NAMES)}, got {list(msg.joint_name)}")
    pose = _vector(channel, "pose", msg.joint_position, 7, msg.num_joints)
    n = np.linalg.norm(pose[3:])
    if abs(n - 1.0) > QUATERNION_TOLERANCE:
        raise MessageError(channel, f"quaternion norm is {n:.6f}, expected 1")
    pose[3:] /= n
    return u, pose


# --- UR10e: lcmt_iiwa_status / lcmt_iiwa_command (just arrays with utime; 6 joints, JOINT_NAMES order)
def encode_arm_status(utime: int, q, v, q_commanded) -> lcmt_iiwa_status:
    msg = lcmt_iiwa_status()
    msg.utime = int(utime)
    msg.num_joints = N_ARM
    msg.joint_position_measured = [float(x) for x in q]
    msg.joint_velocity_estimated = [float(x) for x in v]
    msg.joint_position_commanded = [float(x) for x in q_commanded]
    msg.joint_position_ipo = [float(x) for x in q_commanded]
    zeros = [0.0] * N_ARM
    msg.joint_torque_measured, msg.joint_torque_commanded, msg.joint_torque_external = zeros, zeros, zeros
    return msg


def decode_arm_status(msg: lcmt_iiwa_status, channel: str = UR10E_STATUS) -> tuple[int, np.ndarray, np.ndarray]:
    u = _utime(channel, msg.utime)
    q = _vector(channel, "joint_position_measured", msg.joint_position_measured, N_ARM, msg.num_joints)
    v = _vector(channel, "joint_velocity_estimated", msg.joint_velocity_estimated, N_ARM, msg.num_joints)
    return u, q, v


def encode_arm_command(utime: int, q) -> lcmt_iiwa_command:
    msg = lcmt_iiwa_command()
    msg.utime = int(utime)
    msg.num_joints = N_ARM
    msg.joint_position = [float(x) for x in q]
    msg.num_torques = 0
    msg.joint_torque = []
    return msg


def decode_arm_command(msg: lcmt_iiwa_command, channel: str = UR10E_COMMAND) -> tuple[int, np.ndarray]:
    u = _utime(channel, msg.utime)
    return u, _vector(channel, "joint_position", msg.joint_position, N_ARM, msg.num_joints)


# --- ShadowHand: status lcmt_allegro_status (22 joints, FINGER_JOINTS order); command lcmt_robot_state
def encode_hand_status(utime: int, q, v, q_commanded) -> lcmt_allegro_status:
    msg = lcmt_allegro_status()
    msg.utime = int(utime)
    msg.num_joints = N_FINGER
    msg.joint_position_measured = [float(x) for x in q]
    msg.joint_velocity_estimated = [float(x) for x in v]
    msg.joint_position_commanded = [float(x) for x in q_commanded]
    msg.joint_torque_commanded = [0.0] * N_FINGER
    return msg


def decode_hand_status(msg: lcmt_allegro_status, channel: str = SHADOW_HAND_STATUS) -> tuple[int, np.ndarray, np.ndarray]:
    u = _utime(channel, msg.utime)
    q = _vector(channel, "joint_position_measured", msg.joint_position_measured, N_FINGER, msg.num_joints)
    v = _vector(channel, "joint_velocity_estimated", msg.joint_velocity_estimated, N_FINGER, msg.num_joints)
    return u, q, v


def encode_hand_command(utime: int, targets) -> lcmt_robot_state:
    msg = lcmt_robot_state()
    msg.utime = int(utime)
    msg.num_joints = N_ACT
    msg.joint_name = list(hd.ACTUATED_JOINTS)
    msg.joint_position = [float(x) for x in targets]
    return msg


def decode_hand_command(msg: lcmt_robot_state, channel: str = SHADOW_HAND_COMMAND) -> tuple[int, np.ndarray]:
    """Targets in ACTUATED_JOINTS order; the message may list the 18 joints in any order."""
    u = _utime(channel, msg.utime)
    names = list(msg.joint_name)
    if sorted(names) != sorted(hd.ACTUATED_JOINTS):
        missing = sorted(set(hd.ACTUATED_JOINTS) - set(names))
        extra = sorted(set(names) - set(hd.ACTUATED_JOINTS))
        raise MessageError(channel, f"joint names must be the 18 actuated joints (missing {missing}, unknown {extra})")
    values = _vector(channel, "joint_position", msg.joint_position, N_ACT, msg.num_joints)
    by_name = dict(zip(names, values))
    return u, np.array([by_name[n] for n in hd.ACTUATED_JOINTS])


# --- object cloud: lcmt_point_cloud, x y z float32, world frame ------------------------------------
def encode_cloud(utime: int, cloud_W, frame_name: str = "world") -> lcmt_point_cloud:
    pts = np.ascontiguousarray(np.asarray(cloud_W, dtype="<f4").reshape(-1, 3))
    msg = lcmt_point_cloud()
    msg.utime = int(utime)
    msg.frame_name = frame_name
    msg.width, msg.height = pts.shape[0], 1
    fields = []
    for k, name in enumerate("xyz"):
        f = lcmt_point_cloud_field()
        f.name, f.byte_offset, f.datatype, f.count = name, 4 * k, _FLOAT32, 1
        fields.append(f)
    msg.num_fields, msg.fields = 3, fields
    msg.flags = 0
    msg.point_step = 12
    msg.row_step = 12 * pts.shape[0]
    msg.filler_size, msg.filler = 0, b""
    msg.data = pts.tobytes()
    msg.data_size = len(msg.data)
    return msg


def decode_cloud(msg: lcmt_point_cloud, n_points: int = 1024, channel: str = OBJECT_CLOUD) -> tuple[int, np.ndarray]:
    u = _utime(channel, msg.utime)
    if msg.frame_name != "world":
        raise MessageError(channel, f"cloud must be in frame 'world', got {msg.frame_name!r}")
    layout = [(f.name, f.byte_offset, f.datatype, f.count) for f in msg.fields]
    if layout[:3] != [("x", 0, _FLOAT32, 1), ("y", 4, _FLOAT32, 1), ("z", 8, _FLOAT32, 1)]:
        raise MessageError(channel, f"fields must start with float32 x, y, z at offsets 0, 4, 8, got {layout}")
    n = msg.width * msg.height
    if n != n_points:
        raise MessageError(channel, f"expected {n_points} points, got {n}")
    if msg.point_step < 12 or len(msg.data) != n * msg.point_step:
        raise MessageError(channel, f"data has {len(msg.data)} bytes, expected {n} x point_step {msg.point_step}")
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(n, msg.point_step)[:, :12]
    pts = np.ascontiguousarray(raw).view("<f4").reshape(n, 3).astype(float)
    if not np.all(np.isfinite(pts)):
        raise MessageError(channel, "cloud has NaN or infinite points")
    return u, pts


# --- e-stop and release: lcmt_drake_signal with one named value, timestamp in microseconds ----------
def encode_signal(utime: int, name: str, value: float) -> lcmt_drake_signal:
    msg = lcmt_drake_signal()
    msg.dim = 1
    msg.val = [float(value)]
    msg.coord = [name]
    msg.timestamp = int(utime)
    return msg


def decode_signal(msg: lcmt_drake_signal, name: str, channel: str) -> tuple[int, float]:
    u = _utime(channel, msg.timestamp)
    if msg.dim != 1 or list(msg.coord) != [name]:
        raise MessageError(channel, f"expected one value named {name!r}, got {list(msg.coord)}")
    value = float(msg.val[0])
    if value not in (0.0, 1.0):
        raise MessageError(channel, f"{name} must be 0 or 1, got {value}")
    return u, value


# --- LCM log files (the standard lcm-logger format that DrakeLcm("file://...?mode=w") writes) -------
_SYNC = 0xEDA1DA01


def read_lcm_log(path) -> list[tuple[int, str, bytes]]:
    """All events of a log file as (timestamp_us, channel, data), in file order."""
    events = []
    with open(path, "rb") as f:
        while True:
            head = f.read(28)
            if len(head) < 28:
                break
            sync, _, ts, clen, dlen = struct.unpack(">IqqII", head)
            if sync != _SYNC:
                raise ValueError(f"{path}: bad sync word {sync:#x} at byte {f.tell() - 28}")
            channel = f.read(clen).decode()
            events.append((ts, channel, f.read(dlen)))
    return events
