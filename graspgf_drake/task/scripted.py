"""Scripted finger policies: the baseline learned policies must beat, and the verifier's closer.

``CloseToJoints`` moves the joint targets along the straight line from where they are to a goal
posture (a verified grasp's J*) over the last ``close_steps`` ticks of the episode, the issue's
scripted baseline ("close along the straight line to the grasp's joints over the last k steps").
It uses the grasp's J*, which a learned policy does not get: it is a privileged reference.
"""

from __future__ import annotations

import numpy as np

from graspgf_drake import hand_description as hd
from graspgf_drake.task.observation import Observation
from graspgf_drake.task.action import ACTION_SCALE


class CloseToJoints:
    """Targets along the straight line to ``goal`` over the last ``close_steps`` ticks.

    ``action_base`` says what the action is added to (the task's ``action_base``): with
    "measured" the action is the step from the measured joints to the next point of the line,
    clipped to one action, so in contact the target stays within ``action_scale`` of the fingers."""

    def __init__(self, goal: np.ndarray | None = None, close_steps: int = 10, horizon: int = 50,
                 action_base: str = "target", action_scale: float = ACTION_SCALE):
        if close_steps < 1 or close_steps > horizon:
            raise ValueError(f"close_steps must be in [1, {horizon}], got {close_steps}")
        if action_base not in ("measured", "target"):
            raise ValueError(f"action_base must be 'measured' or 'target', got {action_base!r}")
        self.goal = None if goal is None else np.clip(np.asarray(goal, float), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        self.close_steps = close_steps
        self.horizon = horizon
        self.action_base = action_base
        self.action_scale = action_scale

    def reset(self, info: dict) -> None:
        if "goal_joints" in info:
            self.goal = np.clip(np.asarray(info["goal_joints"], float), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)

    def __call__(self, obs: Observation) -> np.ndarray:
        if self.goal is None:
            raise RuntimeError("CloseToJoints has no goal: pass goal= or reset({'goal_joints': ...})")
        remaining = self.horizon - obs.step
        if remaining > self.close_steps or remaining <= 0:
            return np.zeros(len(hd.ACTUATED_JOINTS))  # hold (with "measured": targets at the fingers)
        nxt = obs.targets + (self.goal - obs.targets) / remaining
        base = obs.joints if self.action_base == "measured" else obs.targets
        return np.clip((nxt - base) / self.action_scale, -1.0, 1.0)


def power_grasp_posture(strength: float = 1.0) -> np.ndarray:
    """A generic wrap posture (fingers flexed, thumb opposed), for grasps without a data set."""
    q = hd.open_hand()
    named = {"J3": 0.9, "J2": 1.0}
    for f in hd.FINGERS:
        for j, v in named.items():
            q[hd.ACTUATED_JOINTS.index(hd.PREFIX + f + j)] = v * strength
    for j, v in {"THJ5": 0.6, "THJ4": 1.1, "THJ2": 0.3, "THJ1": 0.5}.items():
        q[hd.ACTUATED_JOINTS.index(hd.PREFIX + j)] = v * strength
    return np.clip(q, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
