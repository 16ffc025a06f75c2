"""The deployment's default finger policy: CloseToJoints toward a goal posture."""

from __future__ import annotations

import numpy as np

from graspgf_drake import hand_description as hd


def check_goal_joints(goal, what: str = "goal joints") -> np.ndarray:
    """``goal`` as 18 finite radians (ACTUATED_JOINTS order), else ValueError naming the bad entries."""
    g = np.asarray(goal, dtype=float).reshape(-1)
    if g.shape != (len(hd.ACTUATED_JOINTS),):
        raise ValueError(f"{what}: need {len(hd.ACTUATED_JOINTS)} values (ACTUATED_JOINTS order), got {g.size}")
    bad = np.flatnonzero(~np.isfinite(g))
    if bad.size:
        raise ValueError(f"{what}: not finite for {[hd.ACTUATED_JOINTS[i] for i in bad]}")
    return g


def default_policy(goal_joints=None, close_steps: int = 10, task=None):
    """CloseToJoints toward ``goal_joints`` (default: the generic power grasp posture) for ``task``
    (default: the paper's horizon and action scale), acting on the previous targets as the deploy
    Diagram's integrator does (systems.deploy_diagram.DEPLOY_ACTION_BASE)."""
    from graspgf_drake.task.config import TaskConfig
    from graspgf_drake.task.scripted import CloseToJoints, power_grasp_posture
    from systems.deploy_diagram import DEPLOY_ACTION_BASE
    task = task or TaskConfig()
    goal = power_grasp_posture() if goal_joints is None else check_goal_joints(goal_joints)
    return CloseToJoints(goal=goal, close_steps=close_steps, horizon=task.horizon, action_base=DEPLOY_ACTION_BASE,
                         action_scale=task.action_scale)
