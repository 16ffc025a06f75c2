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
from graspgf_drake.task.action import ACTION_SCALE, N_ACT, apply_action, check_action


class FingerTargetIntegrator(LeafSystem):
    """Discrete finger joint targets driven by relative actions at the policy rate."""

    def __init__(self, policy_dt: float, action_scale: float = ACTION_SCALE):
        super().__init__()
        self.policy_dt = policy_dt
        self.action_scale = action_scale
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
        t = self.targets(context) + delta * hd.LIFT_CLOSE_MASK
        context.SetDiscreteState(self._state, np.concatenate(
            [np.clip(t, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER), [1.0]]))

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        if x[N_ACT] > 0.5 or not self._action.HasValue(context):
            return
        action = check_action(self._action.Eval(context))
        discrete_state.set_value(self._state, np.concatenate([apply_action(x[:N_ACT], action, self.action_scale), [0.0]]))

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[:N_ACT])
