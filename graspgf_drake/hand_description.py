"""Kinematic and dynamic facts of the right ShadowHand (E-series), in one place.

Everything that needs the hand's joints (the SDF writer, the plant builder, torch forward
kinematics, normalisation of observations) reads them from here, so the SDF in
``models/sdf/shadow_hand.sdf`` and the code can never disagree (a test checks it).

Frames: the hand's root body ``rh_wrist`` is the mounting frame (what the UR10e adapter or the
floating-wrist joints hold). ``rh_palm`` sits 0.034 m above it. In both, +z points along the
fingers, +x towards the thumb / first finger, and the palm faces -y (the fingers flex towards -y).
Kinematic numbers follow Shadow's published sr_common description (BSD-3); the file itself is
written by :mod:`graspgf_drake.model_writer`, not copied.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PREFIX = "rh_"

# Link lengths (m).
PROXIMAL_LENGTH = 0.045
MIDDLE_LENGTH = 0.025
DISTAL_LENGTH = 0.026
TH_PROXIMAL_LENGTH = 0.038
TH_MIDDLE_LENGTH = 0.032
TH_DISTAL_LENGTH = 0.0275
LF_METACARPAL_LENGTH = 0.06579
PALM_HEIGHT_ABOVE_WRIST = 0.034


@dataclass(frozen=True)
class Capsule:
    """A collision/visual capsule along the body's +z axis from z0 to z1 (tip spheres included)."""

    radius: float
    z0: float
    z1: float
    xyz_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def cylinder_length(self) -> float:
        return max(self.z1 - self.z0 - 2 * self.radius, 1e-4)

    @property
    def center(self) -> tuple[float, float, float]:
        x, y, _ = self.xyz_offset
        return (x, y, 0.5 * (self.z0 + self.z1))


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]
    center: tuple[float, float, float]


@dataclass(frozen=True)
class Link:
    name: str
    mass: float
    com: tuple[float, float, float]
    # Principal moments about the COM, body axes (kg m^2).
    inertia: tuple[float, float, float]
    geometry: tuple = ()
    color: tuple[float, float, float, float] = (0.25, 0.25, 0.28, 1.0)


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    actuated: bool = True
    effort: float = 2.0
    velocity: float = 2.0
    damping: float = 0.01


def _rod_inertia(mass: float, length: float, radius: float) -> tuple[float, float, float]:
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    izz = 0.5 * mass * radius**2
    return (ixx, ixx, izz)


def _capsule_link(name: str, mass: float, radius: float, length: float, tip: bool = False,
                  color=(0.25, 0.25, 0.28, 1.0)) -> Link:
    # Phalanx capsules run from the joint to the next joint; a distal one ends at the fingertip.
    # Spheres overlap the neighbouring links at the joints (filtered), the distal one ends at the tip.
    cap = Capsule(radius=radius, z0=-0.6 * radius, z1=length if tip else length + 0.6 * radius)
    return Link(name=name, mass=mass, com=(0.0, 0.0, 0.5 * length),
                inertia=_rod_inertia(mass, length, radius), geometry=(cap,), color=color)


def _small_link(name: str, mass: float = 0.008) -> Link:
    return Link(name=name, mass=mass, com=(0.0, 0.0, 0.0), inertia=(1e-6, 1e-6, 1e-6))


FINGERS = ("FF", "MF", "RF", "LF")
# Knuckle (J4) positions in the palm frame.
KNUCKLE_XYZ = {"FF": (0.033, 0.0, 0.095), "MF": (0.011, 0.0, 0.099), "RF": (-0.011, 0.0, 0.095)}
J4_AXIS = {"FF": (0.0, -1.0, 0.0), "MF": (0.0, -1.0, 0.0), "RF": (0.0, 1.0, 0.0), "LF": (0.0, 1.0, 0.0)}
LF_METACARPAL_XYZ = (-0.033, 0.0, 0.02071)
LF_J5_AXIS = (0.573576, 0.0, 0.819152)
TH_BASE_XYZ = (0.034, -0.00858, 0.029)
TH_BASE_RPY = (0.0, 0.785398, 0.0)

J4_LIMITS = (-0.349, 0.349)
J3_LIMITS = (-0.262, 1.571)
J2_LIMITS = (0.0, 1.571)
J1_LIMITS = (0.0, 1.571)
FINGER_COLOR = (0.15, 0.15, 0.17, 1.0)
TIP_COLOR = (0.55, 0.55, 0.6, 1.0)


def _build() -> tuple[tuple[Link, ...], tuple[Joint, ...]]:
    p = PREFIX
    links: list[Link] = [
        Link(p + "wrist", 0.40, (0.0, 0.0, -0.017), (4e-4, 4e-4, 2e-4),
             geometry=(Capsule(radius=0.03, z0=-0.06, z1=-0.004),), color=(0.5, 0.5, 0.55, 1.0)),
        Link(p + "palm", 0.35, (0.0, 0.0, 0.045), (3.0e-4, 4.5e-4, 2.5e-4),
             geometry=(Box(size=(0.088, 0.026, 0.092), center=(0.0, 0.0, 0.046)),),
             color=(0.2, 0.2, 0.22, 1.0)),
    ]
    joints: list[Joint] = [
        Joint(p + "palm_mount", p + "wrist", p + "palm", (0.0, 0.0, PALM_HEIGHT_ABOVE_WRIST),
              (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0, 0.0, actuated=False),
    ]

    def add_finger(f: str, parent: str, base_xyz):
        links.extend([
            _small_link(p + f.lower() + "knuckle"),
            _capsule_link(p + f.lower() + "proximal", 0.030, 0.0100, PROXIMAL_LENGTH, color=FINGER_COLOR),
            _capsule_link(p + f.lower() + "middle", 0.017, 0.0095, MIDDLE_LENGTH, color=FINGER_COLOR),
            _capsule_link(p + f.lower() + "distal", 0.012, 0.0090, DISTAL_LENGTH, tip=True, color=TIP_COLOR),
        ])
        n = lambda s: p + f.lower() + s  # noqa: E731
        joints.extend([
            Joint(p + f + "J4", parent, n("knuckle"), base_xyz, (0, 0, 0), J4_AXIS[f], *J4_LIMITS),
            Joint(p + f + "J3", n("knuckle"), n("proximal"), (0, 0, 0), (0, 0, 0), (1, 0, 0), *J3_LIMITS),
            Joint(p + f + "J2", n("proximal"), n("middle"), (0, 0, PROXIMAL_LENGTH), (0, 0, 0), (1, 0, 0),
                  *J2_LIMITS),
            # J1 is under-actuated: no actuator (effort 0), coupled to J2 by a SAP coupler constraint.
            Joint(p + f + "J1", n("middle"), n("distal"), (0, 0, MIDDLE_LENGTH), (0, 0, 0), (1, 0, 0),
                  *J1_LIMITS, actuated=False, effort=0.0),
        ])

    for f in ("FF", "MF", "RF"):
        add_finger(f, p + "palm", KNUCKLE_XYZ[f])
    links.append(Link(p + "lfmetacarpal", 0.030, (0.0, 0.0, 0.03), (1.6e-5, 1.6e-5, 4e-6)))
    joints.append(Joint(p + "LFJ5", p + "palm", p + "lfmetacarpal", LF_METACARPAL_XYZ, (0, 0, 0), LF_J5_AXIS,
                        0.0, 0.785))
    add_finger("LF", p + "lfmetacarpal", (0.0, 0.0, LF_METACARPAL_LENGTH))

    # Thumb.
    links.extend([
        _small_link(p + "thbase", 0.010),
        _capsule_link(p + "thproximal", 0.040, 0.0120, TH_PROXIMAL_LENGTH, color=FINGER_COLOR),
        _small_link(p + "thhub", 0.005),
        _capsule_link(p + "thmiddle", 0.020, 0.0110, TH_MIDDLE_LENGTH, color=FINGER_COLOR),
        _capsule_link(p + "thdistal", 0.016, 0.0100, TH_DISTAL_LENGTH, tip=True, color=TIP_COLOR),
    ])
    joints.extend([
        Joint(p + "THJ5", p + "palm", p + "thbase", TH_BASE_XYZ, TH_BASE_RPY, (0, 0, -1), -1.047, 1.047),
        Joint(p + "THJ4", p + "thbase", p + "thproximal", (0, 0, 0), (0, 0, 0), (1, 0, 0), 0.0, 1.222),
        Joint(p + "THJ3", p + "thproximal", p + "thhub", (0, 0, TH_PROXIMAL_LENGTH), (0, 0, 0), (1, 0, 0),
              -0.209, 0.209),
        Joint(p + "THJ2", p + "thhub", p + "thmiddle", (0, 0, 0), (0, 0, 0), (0, -1, 0), -0.698, 0.698),
        Joint(p + "THJ1", p + "thmiddle", p + "thdistal", (0, 0, TH_MIDDLE_LENGTH), (0, 0, 0), (0, -1, 0),
              -0.262, 1.571),
    ])
    return tuple(links), tuple(joints)


# Actuator torque limits (N m): the ``forcerange`` of the ShadowHand MJCF the paper's released code
# loads (open_ai_assets/hand/shared_simple_with_base.xml), in this project's joint names (their
# J3/J2/J1/J0 are our J4/J3/J2/J1, their THJ4..THJ0 our THJ5..THJ1). Abduction and MCP flexion 0.9,
# PIP 0.7245 (their distal 0.7245 acts here through the J1 = J2 coupler).
EFFORT_LIMITS = {
    **{PREFIX + f + j: 0.9 for f in FINGERS for j in ("J4", "J3")},
    **{PREFIX + f + "J2": 0.7245 for f in FINGERS},
    PREFIX + "LFJ5": 0.9, PREFIX + "THJ5": 2.3722, PREFIX + "THJ4": 1.45, PREFIX + "THJ3": 0.99,
    PREFIX + "THJ2": 0.99, PREFIX + "THJ1": 0.81,
}


def _with_effort_limits(joints):
    from dataclasses import replace
    return tuple(replace(j, effort=EFFORT_LIMITS[j.name]) if j.actuated and j.name in EFFORT_LIMITS else j
                 for j in joints)


LINKS, JOINTS = _build()
JOINTS = _with_effort_limits(JOINTS)
LINK_BY_NAME = {link.name: link for link in LINKS}
JOINT_BY_NAME = {j.name: j for j in JOINTS}

#: The 22 finger joints, in the order of the paper's J (18 actuated) followed by J^u (4 coupled).
FINGER_JOINTS = tuple(j.name for j in JOINTS if j.name != PREFIX + "palm_mount")
#: The 18 actuated joints: the agent's action and J in the paper, in this order everywhere.
ACTUATED_JOINTS = tuple(j.name for j in JOINTS if j.actuated)
# The station's ``finger_state`` port: FINGER_JOINTS positions, then their velocities.
FINGER_STATE_SIZE = 2 * len(FINGER_JOINTS)
#: The 4 under-actuated distal joints J1 (J^u), each coupled to its J2 with gear ratio 1.
UNDERACTUATED_JOINTS = tuple(PREFIX + f + "J1" for f in FINGERS)
COUPLED_PAIRS = tuple((PREFIX + f + "J1", PREFIX + f + "J2") for f in FINGERS)
FINGERTIP_BODIES = tuple(PREFIX + s for s in ("ffdistal", "mfdistal", "rfdistal", "lfdistal", "thdistal"))
FINGERTIP_LENGTHS = (DISTAL_LENGTH,) * 4 + (TH_DISTAL_LENGTH,)

ACTUATED_LOWER = np.array([JOINT_BY_NAME[n].lower for n in ACTUATED_JOINTS])
ACTUATED_UPPER = np.array([JOINT_BY_NAME[n].upper for n in ACTUATED_JOINTS])
UNDERACTUATED_LOWER = np.array([JOINT_BY_NAME[n].lower for n in UNDERACTUATED_JOINTS])
UNDERACTUATED_UPPER = np.array([JOINT_BY_NAME[n].upper for n in UNDERACTUATED_JOINTS])

# Coulomb friction of the hand's collision geometry (rubber-like finger pads).
HAND_FRICTION = 1.0

# Joints that close by LIFT_CLOSE_DELTA in the lift test (the paper: "part of the joints of each
# finger close by 0.1 rad"): the flexion joints J3 and J2 of each finger and THJ4, THJ2, THJ1.
LIFT_CLOSE_JOINTS = tuple(PREFIX + f + j for f in FINGERS for j in ("J3", "J2")) + tuple(
    PREFIX + "TH" + j for j in ("J4", "J2", "J1"))
LIFT_CLOSE_DELTA = 0.1
# 1.0 for each actuated joint (ACTUATED_JOINTS order) that closes in the lift test, else 0.0.
LIFT_CLOSE_MASK = np.array([n in LIFT_CLOSE_JOINTS for n in ACTUATED_JOINTS], dtype=float)

# Self-collision: links that touch by design are filtered. Within a finger all links are
# filtered; the palm is filtered against knuckles, proximals, the LF metacarpal and the thumb
# base (they are in the palm group). Different fingers and the palm vs. middles/distals collide.
COLLISION_FILTER_GROUPS: dict[str, tuple[str, ...]] = {
    "palm_base": tuple(PREFIX + s for s in (
        "wrist", "palm", "ffknuckle", "ffproximal", "mfknuckle", "mfproximal", "rfknuckle",
        "rfproximal", "lfmetacarpal", "lfknuckle", "lfproximal", "thbase", "thproximal", "thhub")),
    **{f.lower(): tuple(PREFIX + f.lower() + s for s in ("knuckle", "proximal", "middle", "distal"))
       for f in FINGERS},
    "th": tuple(PREFIX + s for s in ("thbase", "thproximal", "thhub", "thmiddle", "thdistal")),
}


def normalise_joints(q: np.ndarray) -> np.ndarray:
    """Map actuated joint angles (..., 18) in radians to (-1, 1) by their limits."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != len(ACTUATED_JOINTS):
        raise ValueError(f"expected {len(ACTUATED_JOINTS)} actuated joints in the last axis, got shape {q.shape}")
    return 2.0 * (q - ACTUATED_LOWER) / (ACTUATED_UPPER - ACTUATED_LOWER) - 1.0


def denormalise_joints(qn: np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalise_joints`."""
    qn = np.asarray(qn, dtype=float)
    if qn.shape[-1] != len(ACTUATED_JOINTS):
        raise ValueError(f"expected {len(ACTUATED_JOINTS)} actuated joints in the last axis, got shape {qn.shape}")
    return ACTUATED_LOWER + 0.5 * (qn + 1.0) * (ACTUATED_UPPER - ACTUATED_LOWER)


def normalise_underactuated(q: np.ndarray) -> np.ndarray:
    """Map the 4 under-actuated joints (..., 4) to (-1, 1)."""
    q = np.asarray(q, dtype=float)
    return 2.0 * (q - UNDERACTUATED_LOWER) / (UNDERACTUATED_UPPER - UNDERACTUATED_LOWER) - 1.0


def open_hand() -> np.ndarray:
    """An open, relaxed pre-grasp: fingers straight, thumb slightly opposed (radians, 18)."""
    q = np.zeros(len(ACTUATED_JOINTS))
    q[ACTUATED_JOINTS.index(PREFIX + "THJ4")] = 0.3
    return np.clip(q, ACTUATED_LOWER, ACTUATED_UPPER)


def coupled_full_q(q_act: np.ndarray) -> np.ndarray:
    """All 22 finger joints (FINGER_JOINTS order) from 18 actuated ones, applying J1 = J2."""
    q_act = np.asarray(q_act, dtype=float)
    out = np.zeros(q_act.shape[:-1] + (len(FINGER_JOINTS),))
    idx = {n: i for i, n in enumerate(ACTUATED_JOINTS)}
    for k, name in enumerate(FINGER_JOINTS):
        if name in idx:
            out[..., k] = q_act[..., idx[name]]
    for j1, j2 in COUPLED_PAIRS:
        out[..., FINGER_JOINTS.index(j1)] = q_act[..., idx[j2]]
    return out


@dataclass(frozen=True)
class HandSummary:
    """What a user asks first about the model (printed by ``python -m graspgf_drake.hand_description``)."""

    n_finger_joints: int = len(FINGER_JOINTS)
    n_actuated: int = len(ACTUATED_JOINTS)
    actuated: tuple[str, ...] = field(default=ACTUATED_JOINTS)
    underactuated: tuple[str, ...] = field(default=UNDERACTUATED_JOINTS)


if __name__ == "__main__":
    import argparse
    argparse.ArgumentParser(prog="python -m graspgf_drake.hand_description",
                            description="Print the ShadowHand's finger joints: limits, and which are actuated "
                                        "(the rest are coupled to their finger's J2).").parse_args()
    s = HandSummary()
    print(f"{s.n_finger_joints} finger joints, {s.n_actuated} actuated")
    for name in FINGER_JOINTS:
        j = JOINT_BY_NAME[name]
        print(f"  {name:8s} [{j.lower:+.3f}, {j.upper:+.3f}] {'actuated' if j.actuated else 'coupled to J2'}")
