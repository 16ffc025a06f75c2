"""The task's settings in one typed place: horizon, action, lift test, success rule, sampling, reward.

It sits beside :class:`graspgf_drake.scenario.Scenario` (which says what to build and how to
simulate it) as its ``task`` field, so one YAML file gives both. The defaults are the paper's task
as its released code runs it; docs/paper_fidelity.md gives the source of each value and what our
earlier choices (kept as options, e.g. ``action_base: target``) measured. (No ``from __future__
import annotations``: drake's yaml loader needs real type objects.)
"""

from dataclasses import dataclass, field

ACTION_BASES = ("measured", "target")
RISE_PROFILES = ("linear", "min_jerk")
DISTANCE_RULES = ("signed", "abs")
GRASP_CHOICES = ("farthest", "unused")
ROTATION_OFFSETS = ("gamma_euler", "fraction_slerp")
INITIAL_JOINTS = ("zero", "open_hand")
REWARD_RULES = ("success_replaces", "sum")


class TaskConfigError(ValueError):
    """A task setting that cannot be used (the message names the field)."""


@dataclass
class LiftTest:
    """What happens after the last policy tick, and the success rule.

    Phases: the lift-closing joints' targets ramp up by ``close_delta`` over ``close_time`` while
    the wrist holds; the wrist holds ``settle_time`` more; the object and wrist positions are taken
    ("before"); the wrist target rises ``height`` over ``rise_time`` (``rise_profile``), then holds
    ``hold_time``; the positions are taken again ("after"). Success: the rise, clamped to
    [0, height], exceeds ``success_height`` and the object-wrist distance grew by less than
    ``max_distance_change`` (``distance_rule: signed``; ``abs`` bounds its absolute change).
    """

    close_delta: float = 0.1
    close_time: float = 0.5
    settle_time: float = 1.0 / 3.0
    height: float = 1.0
    rise_time: float = 1.0 / 3.0
    rise_profile: str = "linear"
    hold_time: float = 0.0
    success_height: float = 0.10
    max_distance_change: float = 0.05
    distance_rule: str = "signed"


@dataclass
class TaskConfig:
    horizon: int = 50                 # policy ticks before the lift test
    action_scale: float = 0.05        # rad per unit action
    # What the action is added to: the "measured" joints (the released code: targets stay within
    # one action of the fingers) or the previous "target" (an integrator).
    action_base: str = "measured"
    initial_joints: str = "zero"      # "zero" (all joints 0) or "open_hand" (thumb opposed 0.3 rad)
    xy_range: float = 0.5             # object placement offset U(-r, r) in x and y (m)
    random_yaw: bool = False          # turn the object by U(-pi, pi) about z (the paper keeps its pose)
    # Next grasp of an object: the "farthest" (25-D joints + wrist pose in O) from the last one,
    # or a random "unused" one.
    grasp_choice: str = "farthest"
    # Start orientation: "gamma_euler" (the released code: per-axis offsets from a gamma fit of the
    # human rotation changes, Euler angles in [0, 2 pi), interpolated linearly in time) or
    # "fraction_slerp" (our first reading: offsets scaled by |rpy|/2pi, slerped along the path).
    rotation_offset: str = "gamma_euler"
    # Reward at the last tick: "success_replaces" (1 on success, else reward_height * rise) or
    # "sum" (reward_success * success + reward_height * rise).
    reward_rule: str = "success_replaces"
    reward_success: float = 1.0       # lambda_s
    reward_height: float = 0.5        # lambda_h, per metre of object rise
    lift: LiftTest = field(default_factory=LiftTest)

    def validate(self) -> "TaskConfig":
        choices = (("action_base", self, ACTION_BASES), ("initial_joints", self, INITIAL_JOINTS),
                   ("grasp_choice", self, GRASP_CHOICES), ("rotation_offset", self, ROTATION_OFFSETS),
                   ("reward_rule", self, REWARD_RULES), ("lift.rise_profile", self.lift, RISE_PROFILES),
                   ("lift.distance_rule", self.lift, DISTANCE_RULES))
        for name, obj, allowed in choices:
            value = getattr(obj, name.split(".")[-1])
            if value not in allowed:
                raise TaskConfigError(f"task field '{name}' is {value!r}; expected one of {allowed}")
        if self.horizon < 1:
            raise TaskConfigError(f"task field 'horizon' is {self.horizon}; expected >= 1")
        for name in ("action_scale", "xy_range"):
            if not getattr(self, name) >= 0:
                raise TaskConfigError(f"task field '{name}' is {getattr(self, name)}; expected >= 0")
        for name in ("close_delta", "close_time", "settle_time", "height", "rise_time", "hold_time"):
            if not getattr(self.lift, name) >= 0:
                raise TaskConfigError(f"task field 'lift.{name}' is {getattr(self.lift, name)}; expected >= 0")
        return self
