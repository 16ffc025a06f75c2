"""The UR10e arm: its DH table, limits and masses, the SDF built from them, and how to add it to a plant.

Everything else (the SDF in ``models/sdf/ur10e.sdf``, the IK plant, the station) reads the arm from
here, so the kinematics can only be stated once: the SDF chain is generated from the DH table and a
test checks that Drake's forward kinematics of the SDF equals :func:`dh_forward_kinematics`.

DH convention: standard (distal) DH as Universal Robots publishes it,
``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, with ``theta_i = q_i`` (no offsets), so the SDF's
zero configuration is DH zero. Link ``i``'s body frame is DH frame ``i-1`` turned by ``Rz(q_i)``:
then joint ``i`` is a revolute joint about the child's +z at the child's origin, and the parent-child
offset at ``q = 0`` is the fixed part ``Tz(d) Tx(a) Rx(alpha)`` of the previous DH row. ``ur10e_tool0``
is DH frame 6 (+z out of the flange); the hand adapter, a short cylinder, ends in ``ur10e_hand_mount``
(+z out of the flange), where the ShadowHand's ``rh_wrist`` is welded with the identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

PREFIX = "ur10e_"
MODEL_NAME = "ur10e"

# Standard DH table (m, rad), joint order shoulder pan ... wrist 3.
DH_A = np.array([0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0])
DH_D = np.array([0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])

JOINT_NAMES = tuple(PREFIX + n for n in (
    "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
    "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"))
LINK_NAMES = tuple(PREFIX + n for n in (
    "base_link", "shoulder_link", "upper_arm_link", "forearm_link",
    "wrist_1_link", "wrist_2_link", "wrist_3_link"))
BASE_LINK = LINK_NAMES[0]
TOOL0_FRAME = PREFIX + "tool0"
ADAPTER_LINK = PREFIX + "hand_adapter"
HAND_MOUNT_FRAME = PREFIX + "hand_mount"
NUM_JOINTS = 6

POSITION_LOWER = np.array([-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi])
POSITION_UPPER = -POSITION_LOWER
# The big joints (shoulder pan / lift, elbow) 120 deg/s, the wrists 180 deg/s.
VELOCITY_LIMITS = np.deg2rad([120.0, 120.0, 120.0, 180.0, 180.0, 180.0])
EFFORT_LIMITS = np.array([330.0, 330.0, 150.0, 56.0, 56.0, 56.0])
# Link masses base .. wrist 3 (kg), as Universal Robots publishes them.
LINK_MASSES = np.array([4.0, 7.778, 12.93, 3.87, 1.96, 1.96, 0.202])

ADAPTER_LENGTH = 0.05
ADAPTER_RADIUS = 0.04
ADAPTER_MASS = 0.2

# PD gains of the position-controlled actuators (N m / rad, N m s / rad). Stiff, like the UR's own
# joint servo; SAP integrates PD actuators implicitly so they are stable at 1 ms. Damping is about
# critical for the largest reflected link inertia each joint sees (~10, 5, 2, 0.1 kg m^2).
PD_KP = np.array([30000.0, 30000.0, 15000.0, 2000.0, 2000.0, 2000.0])
PD_KD = np.array([1000.0, 1000.0, 400.0, 30.0, 30.0, 30.0])

# Where the arm's base sits in the world (table top z = 0, table centred at the origin): 0.75 m
# behind the table centre on the table-top plane, yawed +90 deg so that the base x axis points at
# the table: the usual elbow-up UR configurations (shoulder lift ~ -100 deg) reach along +x_base,
# so the table centre is at a shoulder pan angle near 0. Wrist poses at 0.1-0.35 m height within 0.2 m of the table
# centre are then at 0.55-0.95 m from the shoulder (reach 1.3 m), with the elbow bent and the wrist
# centre far from the shoulder axis (see tests/test_ur10e.py::test_default_base_workspace). The
# wrist singularity (wrist 2 at 0 or pi) depends on orientation, not placement: it is met when the
# fingers point perpendicular to the arm's vertical plane (e.g. along world x over the table centre);
# differential IK slows down there rather than failing.
DEFAULT_BASE_POSE = np.array([0.0, -0.75, 0.0, np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
# A comfortable elbow-up configuration with the fingers pointing down over the table centre;
# the default seed of the start-of-episode IK.
HOME_POSITIONS = np.array([0.2341, -1.8381, -1.9737, -0.9006, 1.5712, 0.2332])


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """One standard DH row: Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 homogeneous matrix."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def dh_forward_kinematics(q) -> np.ndarray:
    """Pose (4x4) of ``ur10e_tool0`` (DH frame 6) in the base frame, straight from the DH table."""
    q = np.asarray(q, dtype=float)
    if q.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q)):
        raise ValueError(f"dh_forward_kinematics needs 6 finite joint angles, got {q!r}")
    T = np.eye(4)
    for i in range(NUM_JOINTS):
        T = T @ dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
    return T


@dataclass(frozen=True)
class _Shape:
    """A collision/visual primitive in a link's body frame: a capsule or cylinder along ``axis``."""

    kind: str  # "capsule" | "cylinder"
    radius: float
    length: float  # of the cylindrical part
    center: tuple[float, float, float]
    axis: str  # "x" | "z"


# Radii (m) of the link segments and joint housings, about the real arm's.
_SEGMENT_RADIUS = (0.0, 0.075, 0.06, 0.045, 0.045, 0.045, 0.04)
_HOUSING_RADIUS = (0.075, 0.075, 0.075, 0.06, 0.05, 0.05, 0.045)
_BASE_HEIGHT = 0.09


def _segment(i: int) -> np.ndarray:
    """Link ``i``'s rigid segment in its body frame: from its origin to the next joint's origin."""
    return np.array([DH_A[i - 1], 0.0, DH_D[i - 1]])


def _shapes(i: int) -> list[_Shape]:
    """Primitive geometry of link ``i`` (0 = base): a housing around joint ``i`` and the segment."""
    if i == 0:
        return [_Shape("cylinder", _HOUSING_RADIUS[0], _BASE_HEIGHT, (0.0, 0.0, _BASE_HEIGHT / 2), "z")]
    seg = _segment(i)
    r_h = _HOUSING_RADIUS[i]
    shapes = [_Shape("cylinder", r_h, 2 * r_h, (0.0, 0.0, 0.0), "z")]
    if i == 1:  # the shoulder column sits on top of the base housing.
        z0 = _BASE_HEIGHT
        shapes.append(_Shape("cylinder", _SEGMENT_RADIUS[1], seg[2] - z0, (0.0, 0.0, 0.5 * (z0 + seg[2])), "z"))
        return shapes
    length = float(np.linalg.norm(seg))
    r = _SEGMENT_RADIUS[i]
    axis = "x" if abs(seg[0]) > abs(seg[2]) else "z"
    shapes.append(_Shape("capsule", r, max(length - 2 * r, 1e-3), tuple(0.5 * seg), axis))
    return shapes


def _rod_inertia(mass: float, segment: np.ndarray, radius: float) -> np.ndarray:
    """Inertia (3x3, about the COM) of a solid cylinder of ``mass`` along ``segment``."""
    length = float(np.linalg.norm(segment))
    if length < 1e-9:
        u = np.array([0.0, 0.0, 1.0])
        length = 2 * radius
    else:
        u = segment / length
    i_axial = 0.5 * mass * radius**2
    i_perp = mass * (3 * radius**2 + length**2) / 12.0
    uu = np.outer(u, u)
    return i_perp * (np.eye(3) - uu) + i_axial * uu


def _link_inertial(i: int) -> tuple[np.ndarray, np.ndarray]:
    """(COM, inertia about the COM) of link ``i`` in its body frame."""
    if i == 0:
        return np.array([0.0, 0.0, _BASE_HEIGHT / 2]), _rod_inertia(
            LINK_MASSES[0], np.array([0.0, 0.0, _BASE_HEIGHT]), _HOUSING_RADIUS[0])
    seg = _segment(i)
    radius = max(_SEGMENT_RADIUS[i], _HOUSING_RADIUS[i])
    return 0.5 * seg, _rod_inertia(LINK_MASSES[i], seg, radius)


def _f(*v: float) -> str:
    return " ".join(f"{x:.9g}" for x in v)


def _shape_xml(link: str, k: int, s: _Shape, color: str) -> list[str]:
    rpy = (0.0, np.pi / 2, 0.0) if s.axis == "x" else (0.0, 0.0, 0.0)
    geom = f"<{s.kind}><radius>{s.radius:.6g}</radius><length>{s.length:.6g}</length></{s.kind}>"
    pose = f"<pose>{_f(*s.center, *rpy)}</pose>"
    return [f'      <collision name="{link}_collision_{k}">', f"        {pose}",
            f"        <geometry>{geom}</geometry>", "      </collision>",
            f'      <visual name="{link}_visual_{k}">', f"        {pose}",
            f"        <geometry>{geom}</geometry>",
            f"        <material><diffuse>{color}</diffuse></material>", "      </visual>"]


def _inertial_xml(mass: float, com: np.ndarray, inertia: np.ndarray) -> list[str]:
    I = inertia
    return ["      <inertial>", f"        <pose>{_f(*com, 0, 0, 0)}</pose>",
            f"        <mass>{mass:.6g}</mass>",
            f"        <inertia><ixx>{I[0, 0]:.9g}</ixx><iyy>{I[1, 1]:.9g}</iyy><izz>{I[2, 2]:.9g}</izz>"
            f"<ixy>{I[0, 1]:.9g}</ixy><ixz>{I[0, 2]:.9g}</ixz><iyz>{I[1, 2]:.9g}</iyz></inertia>",
            "      </inertial>"]


def _fixed_dh_rpy(i: int) -> tuple[float, ...]:
    """xyz + rpy of the fixed part Tz(d) Tx(a) Rx(alpha) of DH row ``i`` (0-based)."""
    return (DH_A[i], 0.0, DH_D[i], DH_ALPHA[i], 0.0, 0.0)


def ur10e_sdf() -> str:
    """The UR10e (plus hand adapter) as SDFormat text, generated from the DH table above."""
    colors = ("0.2 0.2 0.22 1", "0.6 0.65 0.7 1")
    parts = ['<?xml version="1.0"?>',
             "<!-- UR10e arm with a ShadowHand adapter, written by graspgf_drake/model_writer.py from",
             "     graspgf_drake/arm/ur10e_description.py (DH table). Do not edit by hand. -->",
             '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
             f'  <model name="{MODEL_NAME}">']
    for i, link in enumerate(LINK_NAMES):
        if i == 0:
            pose = "<pose>0 0 0 0 0 0</pose>"
        elif i == 1:
            pose = f'<pose relative_to="{LINK_NAMES[0]}">0 0 0 0 0 0</pose>'
        else:
            pose = f'<pose relative_to="{LINK_NAMES[i - 1]}">{_f(*_fixed_dh_rpy(i - 2))}</pose>'
        com, inertia = _link_inertial(i)
        parts += [f'    <link name="{link}">', f"      {pose}"]
        parts += _inertial_xml(LINK_MASSES[i], com, inertia)
        for k, s in enumerate(_shapes(i)):
            parts += _shape_xml(link, k, s, colors[i % 2])
        parts.append("    </link>")
    for j, name in enumerate(JOINT_NAMES):
        parts += [f'    <joint name="{name}" type="revolute">',
                  f"      <parent>{LINK_NAMES[j]}</parent>", f"      <child>{LINK_NAMES[j + 1]}</child>",
                  "      <axis>", "        <xyz>0 0 1</xyz>",
                  f"        <limit><lower>{POSITION_LOWER[j]:.9g}</lower><upper>{POSITION_UPPER[j]:.9g}</upper>"
                  f"<effort>{EFFORT_LIMITS[j]:.6g}</effort><velocity>{VELOCITY_LIMITS[j]:.9g}</velocity></limit>",
                  "        <dynamics><damping>0</damping></dynamics>",
                  "      </axis>", "    </joint>"]
    wrist3 = LINK_NAMES[-1]
    parts.append(f'    <frame name="{TOOL0_FRAME}" attached_to="{wrist3}">'
                 f'<pose relative_to="{wrist3}">{_f(*_fixed_dh_rpy(5))}</pose></frame>')
    adapter_shape = _Shape("cylinder", ADAPTER_RADIUS, ADAPTER_LENGTH, (0.0, 0.0, ADAPTER_LENGTH / 2), "z")
    parts += [f'    <link name="{ADAPTER_LINK}">', f'      <pose relative_to="{TOOL0_FRAME}">0 0 0 0 0 0</pose>']
    parts += _inertial_xml(ADAPTER_MASS, np.array([0.0, 0.0, ADAPTER_LENGTH / 2]),
                           _rod_inertia(ADAPTER_MASS, np.array([0.0, 0.0, ADAPTER_LENGTH]), ADAPTER_RADIUS))
    parts += _shape_xml(ADAPTER_LINK, 0, adapter_shape, "0.1 0.1 0.1 1")
    parts += ["    </link>",
              f'    <joint name="{PREFIX}hand_adapter_joint" type="fixed">',
              f"      <parent>{wrist3}</parent>", f"      <child>{ADAPTER_LINK}</child>", "    </joint>",
              f'    <frame name="{HAND_MOUNT_FRAME}" attached_to="{ADAPTER_LINK}">'
              f'<pose relative_to="{ADAPTER_LINK}">0 0 {ADAPTER_LENGTH:.6g} 0 0 0</pose></frame>']
    # The arm's links overlap at the joints; the UR controller, not contact, keeps them apart.
    parts.append(f'    <drake:collision_filter_group name="{PREFIX}arm">')
    parts += [f"      <drake:member>{m}</drake:member>" for m in (*LINK_NAMES, ADAPTER_LINK)]
    parts += [f"      <drake:ignored_collision_filter_group>{PREFIX}arm</drake:ignored_collision_filter_group>",
              "    </drake:collision_filter_group>", "  </model>", "</sdf>", ""]
    return "\n".join(parts)


def ur10e_sdf_path() -> Path:
    """The committed SDF file (written by ``python -m graspgf_drake.model_writer``)."""
    from graspgf_drake.model_paths import UR10E_SDF
    return UR10E_SDF


def add_ur10e(plant, parser, X_WB=None):
    """Load ``models/sdf/ur10e.sdf`` into ``plant``, weld its base at ``X_WB`` and make it position-controlled.

    Sets the PD gains on the 6 actuators (so ``plant.get_desired_state_input_port(model)`` takes
    ``[q_d; v_d]``) and disables gravity on the arm's bodies: the UR controller compensates its own
    links' weight, so the PD only has to carry the payload (the hand). Call before ``Finalize``.
    Returns the arm's ModelInstanceIndex.
    """
    from pydrake.multibody.tree import PdControllerGains

    from graspgf_drake.poses import as_rigid_transform

    if plant.is_finalized():
        raise RuntimeError("add_ur10e: the plant is already finalized; add the arm before Finalize()")
    X_WB = as_rigid_transform(DEFAULT_BASE_POSE if X_WB is None else X_WB)
    path = ur10e_sdf_path()
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `python -m graspgf_drake.model_writer`")
    (model,) = parser.AddModels(str(path))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASE_LINK, model), X_WB)
    for j, name in enumerate(JOINT_NAMES):
        actuator = plant.GetJointActuatorByName(name, model)
        actuator.set_controller_gains(PdControllerGains(p=float(PD_KP[j]), d=float(PD_KD[j])))
    plant.set_gravity_enabled(model, False)
    return model
