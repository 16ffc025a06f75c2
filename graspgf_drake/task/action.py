"""The paper's finger action, as a rule on arrays (the Drake system that applies it is
:class:`systems.finger_controller.FingerTargetIntegrator`).

An action is 18 numbers in (-1, 1), one per actuated joint (``ACTUATED_JOINTS`` order); it moves
the joint targets by ``action * action_scale`` rad (0.05 in the paper), clamped to the joint limits.
"""

from __future__ import annotations

import numpy as np

from graspgf_drake import hand_description as hd

ACTION_SCALE = 0.05
N_ACT = len(hd.ACTUATED_JOINTS)


class ActionError(ValueError):
    """An action of the wrong shape or with non-finite values."""


def check_action(action) -> np.ndarray:
    """The action as a float array; ActionError naming the joints if it is the wrong shape or not finite."""
    a = np.asarray(action, dtype=float)
    if a.shape != (N_ACT,):
        raise ActionError(f"action must have shape ({N_ACT},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = [hd.ACTUATED_JOINTS[i] for i in np.flatnonzero(~np.isfinite(a))]
        raise ActionError(f"action has NaN or infinite values for joints {bad}")
    return a


def apply_action(base: np.ndarray, action: np.ndarray, scale: float = ACTION_SCALE) -> np.ndarray:
    """New joint targets: ``base + clip(action, -1, 1) * scale``, clamped to the joint limits."""
    return np.clip(base + scale * np.clip(action, -1.0, 1.0), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
