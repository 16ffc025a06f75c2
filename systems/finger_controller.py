"""The finger action interface of the paper, as a Drake system.

``FingerTargetIntegrator`` holds the 18 joint targets the hand's PD actuators track. Once per
policy tick it reads an ``action`` in (-1, 1)^18 and moves the targets by ``action * 0.05 rad``,
clamped to the joint limits (the paper's action space: relative changes of the finger joints).
Because the targets are its discrete state, whatever drives ``action`` (an RL agent, the GraspGF
primitive, a scripted closer) is evaluated once per tick, not at every plant step.

For the lift test the episode calls :meth:`begin_lift`: the flexion joints close 0.1 rad more and
the action is ignored from then on.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from graspgf_drake import hand_description as hd

ACTION_SCALE = 0.05
N_ACT = len(hd.ACTUATED_JOINTS)
#: 1 for the flexion joints the lift test closes (hand_description.LIFT_CLOSE_JOINTS), 0 elsewhere.
LIFT_MASK = np.array([n in hd.LIFT_CLOSE_JOINTS for n in hd.ACTUATED_JOINTS], dtype=float)


class ActionError(ValueError):
    """An action of the wrong shape or with non-finite values."""


def check_action(action) -> np.ndarray:
    a = np.asarray(action, dtype=float)
    if a.shape != (N_ACT,):
        raise ActionError(f"action must have shape ({N_ACT},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = [hd.ACTUATED_JOINTS[i] for i in np.flatnonzero(~np.isfinite(a))]
        raise ActionError(f"action has NaN or infinite values for joints {bad}")
    return a


def apply_action(targets: np.ndarray, action: np.ndarray) -> np.ndarray:
    """The paper's update: targets + clip(action, -1, 1) * 0.05, clamped to the joint limits."""
    return np.clip(targets + ACTION_SCALE * np.clip(action, -1.0, 1.0), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)


class FingerTargetIntegrator(LeafSystem):
    """Discrete finger joint targets driven by relative actions at the policy rate."""

    def __init__(self, policy_dt: float):
        super().__init__()
        self.policy_dt = policy_dt
        self._action = self.DeclareVectorInputPort("action", N_ACT)
        # State: targets (18), lifting flag.
        self._state = self.DeclareDiscreteState(N_ACT + 1)
        self.DeclarePeriodicDiscreteUpdateEvent(policy_dt, 0.0, self._update)
        self.DeclareVectorOutputPort("finger_targets", N_ACT, self._output,
                                     {self.discrete_state_ticket(self._state)})

    def set_targets(self, context, targets: np.ndarray) -> None:
        t = np.clip(np.asarray(targets, dtype=float), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        context.SetDiscreteState(self._state, np.concatenate([t, [0.0]]))

    def targets(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()[:N_ACT].copy()

    def begin_lift(self, context, delta: float = hd.LIFT_CLOSE_DELTA) -> None:
        """Close the flexion joints by ``delta`` and ignore actions from now on."""
        t = self.targets(context) + delta * LIFT_MASK
        context.SetDiscreteState(self._state, np.concatenate(
            [np.clip(t, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER), [1.0]]))

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        if x[N_ACT] > 0.5 or not self._action.HasValue(context):
            return
        action = check_action(self._action.Eval(context))
        discrete_state.set_value(self._state, np.concatenate([apply_action(x[:N_ACT], action), [0.0]]))

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[:N_ACT])
