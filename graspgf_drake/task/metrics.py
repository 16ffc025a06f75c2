"""The paper's metrics on plain numbers: lift success, posture, stability, and their summaries."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graspgf_drake.poses import vector_to_pose
from graspgf_drake.task.config import LiftTest, TaskConfig


def lift_success(rise: float, distance_change: float, lift: LiftTest) -> bool:
    """The object rose more than ``success_height`` and its distance to the wrist (after minus
    before the rise) grew by less than ``max_distance_change`` (``distance_rule: abs``: changed by
    less than that in either direction)."""
    change = abs(distance_change) if lift.distance_rule == "abs" else distance_change
    return bool(rise > lift.success_height and change < lift.max_distance_change)


def task_reward(success: bool, rise: float, task: TaskConfig) -> float:
    """The task's reward at the last tick: ``success_replaces`` (the released code): 1 on success,
    else lambda_h * rise; ``sum``: lambda_s * success + lambda_h * rise (rise clamped at 0)."""
    height = task.reward_height * max(float(rise), 0.0)
    if task.reward_rule == "success_replaces":
        return task.reward_success if success else height
    return task.reward_success * float(success) + height


def posture_distance(final_joints: np.ndarray, goal_joints: np.ndarray | None) -> float:
    """L2 distance (rad) between the final actuated joints and the grasp's J*; NaN without a goal."""
    if goal_joints is None:
        return float("nan")
    return float(np.linalg.norm(np.asarray(final_joints) - np.asarray(goal_joints)))


def object_translation_cm(start_pose: np.ndarray, end_pose: np.ndarray) -> float:
    return float(100 * np.linalg.norm(np.asarray(end_pose)[:3] - np.asarray(start_pose)[:3]))


def object_rotation(start_pose: np.ndarray, end_pose: np.ndarray) -> float:
    """1 - cos(angle between the object's x axis at the start and at the end)."""
    R0 = vector_to_pose(start_pose).rotation().matrix()
    R1 = vector_to_pose(end_pose).rotation().matrix()
    return float(1.0 - np.clip(R0[:, 0] @ R1[:, 0], -1, 1))


@dataclass
class EvalSummary:
    episodes: int
    success: float
    posture: float
    translation_cm: float
    rotation: float
    posture_std: float
    translation_std: float
    rotation_std: float
    wall_s: float

    def line(self) -> str:
        return (f"success {self.success:.1%} over {self.episodes} episodes; posture {self.posture:.3f}"
                f"+-{self.posture_std:.3f} rad; stability {self.translation_cm:.2f}+-{self.translation_std:.2f} cm, "
                f"{self.rotation:.3f}+-{self.rotation_std:.3f}; {self.wall_s:.0f} s")


def summarise(results: list, wall: float) -> EvalSummary:
    s = np.array([r.success for r in results], float)
    p = np.array([r.posture for r in results])
    t = np.array([r.translation_cm for r in results])
    rot = np.array([r.rotation for r in results])
    return EvalSummary(len(results), float(s.mean()), float(np.nanmean(p)), float(t.mean()), float(rot.mean()),
                       float(np.nanstd(p)), float(t.std()), float(rot.std()), wall)
