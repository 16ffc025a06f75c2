"""The typed scenario that configures a station, loadable from YAML.

Modelled on drake's ``examples/hardware_sim`` and manipulation's ``MakeHardwareStation``: one
dataclass says what to build (variant, plant settings, gains, where things are), YAML files in
``scenarios/`` pick values, and the builder in :mod:`systems.station` reads nothing else.
(No ``from __future__ import annotations`` here: drake's yaml loader needs real type objects.)
"""


import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from graspgf_drake.task.config import TaskConfig

VARIANTS = ("floating_wrist", "ur10e")
ARM_COMMANDS = ("wrist_pose", "joint_position")
CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"


class ScenarioError(ValueError):
    """A scenario value that the builder cannot use (the message names the field)."""


@dataclass
class Scenario:
    # "floating_wrist": the paper's training set-up, the wrist pose driven by 6 PD-driven base
    # joints. "ur10e": the hand on a UR10e whose joints follow the wrist through differential IK
    # (or follow joint commands, see ``arm_command``).
    variant: str = "floating_wrist"
    # Plant step: 32 per policy tick (the released code steps 1/120 s, 4 per action).
    time_step: float = 1.0 / 960.0
    contact_model: str = "point"
    discrete_contact_approximation: str = "sap"
    # SAP's near-rigid threshold (Drake's MultibodyPlantConfig.sap_near_rigid_threshold, in (0, 1]):
    # contacts stiffer than the time step resolves are regularised to a time scale of about
    # threshold x time_step, so a larger step makes them softer; a smaller threshold keeps them stiffer.
    sap_near_rigid_threshold: float = 1.0
    # The policy (and the wrist trajectory's ticks) run at this period: the released code takes
    # 3 physics steps of 1/120 s per action plus one when it refreshes the observation.
    policy_dt: float = 1.0 / 30.0
    # Finger PD gains (all 18 actuated joints); torque limits are the SDF's (the released MJCF's
    # forcerange, hand_description.EFFORT_LIMITS) times finger_effort_scale. kp 20 is the softest
    # gain at which one full action (0.05 rad) saturates the 0.9 N m limit, as the released code's
    # stiff servos (kp 1e4) do; it knocks objects less on the approach (docs/paper_fidelity.md).
    finger_kp: float = 20.0
    finger_kd: float = 0.1
    finger_effort_scale: float = 1.0
    # Coulomb friction of the hand's and the object's geometry (0 = the SDFs'), and the object's
    # mass in kg (0 = from its volume and the library's density). The released code: 3.0, 0.1 kg.
    friction: float = 3.0
    object_mass: float = 0.1
    # Floating-wrist PD gains: translation (N/m, N s/m) and rotation (N m/rad, N m s/rad).
    wrist_kp_translation: float = 2.0e4
    wrist_kd_translation: float = 4.0e2
    wrist_kp_rotation: float = 3.0e2
    wrist_kd_rotation: float = 8.0
    # Period of the floating-wrist command (pose -> joint targets); a multiple of time_step.
    wrist_command_period: float = 1.0 / 240.0
    # How the floating wrist follows the episode's path: "pose" (the wrist_pose_desired input,
    # converted to joint targets in Python every wrist_command_period) or "joint_trajectory" (the
    # whole path turned into a floating-joint trajectory at reset and played by a C++ source).
    wrist_playback: str = "pose"
    # UR10e base pose in the world [x, y, z, roll, pitch, yaw] and differential-IK period. The
    # default (0.75 m behind the table centre, yawed 90 deg) keeps table-top wrist poses far from
    # the shoulder and elbow singularities (graspgf_drake/arm/ur10e_description.DEFAULT_BASE_POSE).
    arm_base_pose: list[float] = field(default_factory=lambda: [0.0, -0.75, 0.0, 0.0, 0.0, 1.5707963267948966])
    diff_ik_period: float = 0.005
    # What the station's arm input is (ur10e only). "wrist_pose": the input ``wrist_pose_desired``,
    # tracked by differential IK inside the station. "joint_position": the input
    # ``arm_position_commanded`` (6 UR10e joints, like a real UR driver and manipulation's
    # ``iiwa.position``), sampled every ``arm_command_period`` (the UR10E_COMMAND period); the
    # PD's desired velocity is the finite difference of successive samples.
    arm_command: str = "wrist_pose"
    arm_command_period: float = 0.005
    # The LCM deployment's control period (systems/deploy_diagram.py): the supervisor's step and the
    # UR10E_COMMAND period (the hand's commands go out every policy_dt). policy_dt must be a
    # multiple of it (checked for the ur10e variant, the one deployed); the UR10e's RTDE interface
    # runs at 500 Hz, so 5 ms is two of its cycles.
    deploy_control_period: float = 0.005
    # The task on top of the station: horizon, lift test, sampling, reward.
    task: TaskConfig = field(default_factory=TaskConfig)

    def validate(self) -> "Scenario":
        if self.variant not in VARIANTS:
            raise ScenarioError(f"scenario field 'variant' is {self.variant!r}; expected one of {VARIANTS}")
        if self.contact_model not in CONTACT_MODELS:
            raise ScenarioError(f"scenario field 'contact_model' is {self.contact_model!r}; "
                                f"expected one of {CONTACT_MODELS}")
        if self.discrete_contact_approximation != "sap":
            raise ScenarioError("scenario field 'discrete_contact_approximation' must be 'sap': the coupler "
                                "constraints of the under-actuated joints need SAP")
        if not 0 < self.sap_near_rigid_threshold <= 1:
            raise ScenarioError(f"scenario field 'sap_near_rigid_threshold' is {self.sap_near_rigid_threshold}; "
                                "expected (0, 1]")
        if not 0 < self.time_step <= 0.01:
            raise ScenarioError(f"scenario field 'time_step' is {self.time_step}; expected (0, 0.01] s")
        ratio = self.policy_dt / self.time_step
        if abs(ratio - round(ratio)) > 1e-6:
            raise ScenarioError(f"scenario field 'policy_dt' ({self.policy_dt}) must be a multiple of "
                                f"time_step ({self.time_step})")
        if self.wrist_playback not in ("pose", "joint_trajectory"):
            raise ScenarioError(f"scenario field 'wrist_playback' is {self.wrist_playback!r}; "
                                "expected 'pose' or 'joint_trajectory'")
        if self.arm_command not in ARM_COMMANDS:
            raise ScenarioError(f"scenario field 'arm_command' is {self.arm_command!r}; expected one of {ARM_COMMANDS}")
        if self.arm_command == "joint_position" and self.variant != "ur10e":
            raise ScenarioError(f"scenario field 'arm_command' is 'joint_position', which needs variant 'ur10e' "
                                f"(the {self.variant!r} variant takes only 'wrist_pose')")
        if self.arm_command == "joint_position":
            ratio = self.arm_command_period / self.time_step
            if not self.arm_command_period > 0 or abs(ratio - round(ratio)) > 1e-6:
                raise ScenarioError(f"scenario field 'arm_command_period' ({self.arm_command_period}) must be a "
                                    f"positive multiple of time_step ({self.time_step})")
        ratio = self.policy_dt / self.deploy_control_period if self.deploy_control_period > 0 else 0.5
        if self.variant == "ur10e" and (not self.deploy_control_period > 0 or abs(ratio - round(ratio)) > 1e-6):
            raise ScenarioError(f"scenario field 'deploy_control_period' ({self.deploy_control_period}) must be a "
                                f"positive divisor of policy_dt ({self.policy_dt})")
        if len(self.arm_base_pose) != 6:
            raise ScenarioError("scenario field 'arm_base_pose' must have 6 numbers [x, y, z, roll, pitch, yaw]")
        for name in ("friction", "object_mass"):
            if not getattr(self, name) >= 0:
                raise ScenarioError(f"scenario field '{name}' is {getattr(self, name)}; expected >= 0 (0 = the model's)")
        if not self.finger_effort_scale > 0:
            raise ScenarioError(f"scenario field 'finger_effort_scale' is {self.finger_effort_scale}; expected > 0")
        self.task.validate()
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not v == v:  # NaN
                raise ScenarioError(f"scenario field '{f.name}' is NaN")
        return self


def load_scenario(path: "str | Path | None" = None, **overrides) -> Scenario:
    """Load a scenario YAML file (or the defaults when ``path`` is None) and apply overrides."""
    if path is None:
        scenario = Scenario()
    else:
        path = Path(path)
        if not path.is_file() and (SCENARIO_DIR / path).is_file():
            path = SCENARIO_DIR / path
        if not path.is_file():
            raise ScenarioError(f"{path}: no such scenario file")
        try:
            scenario = yaml_load_typed(schema=Scenario, filename=str(path))
        except Exception as e:  # noqa: BLE001 - yaml or schema errors
            raise ScenarioError(f"{path}: cannot load scenario ({e})") from e
    scenario = dataclasses.replace(scenario, **overrides)
    return scenario.validate()


def dump_scenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario)
