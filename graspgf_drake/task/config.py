"""The task's settings in one typed place: horizon, lift test, success rule, sampling, reward.

It sits beside :class:`graspgf_drake.scenario.Scenario` (which says what to build and how to
simulate it) as its ``task`` field, so one YAML file gives both. Defaults: see docs/paper_fidelity.md
for where each value comes from. (No ``from __future__ import annotations``: drake's yaml loader
needs real type objects.)
"""

from dataclasses import dataclass, field


class TaskConfigError(ValueError):
    """A task setting that cannot be used (the message names the field)."""


@dataclass
class LiftTest:
    """What happens after the last policy tick, and the success rule."""

    close_delta: float = 0.1          # rad added to the lift-closing joints' targets
    close_time: float = 0.25          # s the wrist holds while the fingers close
    height: float = 0.2               # m the wrist target rises
    rise_time: float = 0.75           # s of the (min-jerk) rise
    hold_time: float = 0.25           # s the wrist holds at the top
    success_height: float = 0.10      # the object must rise more than this (m)
    max_distance_change: float = 0.05  # and its distance to the wrist change less than this (m)


@dataclass
class TaskConfig:
    horizon: int = 50                 # policy ticks before the lift test
    action_scale: float = 0.05        # rad per unit action
    # What the action is added to: "measured" joints (the released code) or the previous "target".
    action_base: str = "measured"
    xy_range: float = 0.15            # object placement offset U(-r, r) in x and y (m)
    random_yaw: bool = True           # object turned by U(-pi, pi) about z
    reward_success: float = 1.0       # lambda_s
    reward_height: float = 0.5        # lambda_h, per metre of object rise
    lift: LiftTest = field(default_factory=LiftTest)

    def validate(self) -> "TaskConfig":
        if self.horizon < 1:
            raise TaskConfigError(f"task field 'horizon' is {self.horizon}; expected >= 1")
        if self.action_base not in ("measured", "target"):
            raise TaskConfigError(f"task field 'action_base' is {self.action_base!r}; expected 'measured' or 'target'")
        for name in ("action_scale", "xy_range"):
            if not getattr(self, name) >= 0:
                raise TaskConfigError(f"task field '{name}' is {getattr(self, name)}; expected >= 0")
        for name in ("close_time", "height", "rise_time", "hold_time"):
            if not getattr(self.lift, name) >= 0:
                raise TaskConfigError(f"task field 'lift.{name}' is {getattr(self.lift, name)}; expected >= 0")
        return self
