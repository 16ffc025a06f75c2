"""The finger action interface of the paper, as a Drake system.

``FingerTargetIntegrator`` holds the 18 joint targets the hand's actuators track. Once per policy
tick it reads an ``action`` in (-1, 1)^18 and sets the targets to ``base + action * scale``,
clamped to the joint limits (:func:`graspgf_drake.task.action.apply_action`). The base is the
*measured* actuated joints (``base="measured"``, the paper's released code: targets never run
more than one step ahead of the fingers, so they cannot wind up in contact) or the previous targets
(``base="target"``, a pure integrator). Because the targets are its discrete state, whatever drives
``action`` (an RL agent, the GraspGF primitive, a scripted closer) is evaluated once per tick, not at
every plant step.

For the lift test the episode calls :meth:`begin_lift`: from then on the action is ignored and the
lift-closing joints' targets ramp up by ``delta`` over ``ramp_ticks`` ticks (1 = a step).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from graspgf_drake import hand_description as hd
from graspgf_drake.task.action import ACTION_SCALE, N_ACT, apply_action, check_action
from graspgf_drake.task.config import ACTION_BASES
from graspgf_drake.task.observation import split_finger_state

# Discrete state layout: targets (18) | lift start targets (18) | lift tick counter (-1 = not lifting)
# | lift delta | lift ramp ticks.
_T, _L0, _K, _D, _R = slice(0, N_ACT), slice(N_ACT, 2 * N_ACT), 2 * N_ACT, 2 * N_ACT + 1, 2 * N_ACT + 2


class FingerTargetIntegrator(LeafSystem):
    """Discrete finger joint targets driven by relative actions at the policy rate.

    Inputs ``action`` (18) and, with ``base="measured"``, ``finger_state`` (the station's 44-D
    measured finger positions and velocities); output ``finger_targets`` (18)."""

    def __init__(self, policy_dt: float, action_scale: float = ACTION_SCALE, base: str = "target"):
        super().__init__()
        if base not in ACTION_BASES:
            raise ValueError(f"FingerTargetIntegrator base is {base!r}; expected one of {ACTION_BASES}")
        self.policy_dt = policy_dt
        self.action_scale = action_scale
        self.base = base
        self._action = self.DeclareVectorInputPort("action", N_ACT)
        self._measured = (self.DeclareVectorInputPort("finger_state", hd.FINGER_STATE_SIZE)
                          if base == "measured" else None)
        self._state = self.DeclareDiscreteState(self._initial(hd.open_hand()))
        self.DeclarePeriodicDiscreteUpdateEvent(policy_dt, 0.0, self._update)
        self.DeclareVectorOutputPort("finger_targets", N_ACT, self._output,
                                     {self.discrete_state_ticket(self._state)})

    @staticmethod
    def _initial(targets: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(targets, dtype=float), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        return np.concatenate([t, t, [-1.0, 0.0, 1.0]])

    def set_targets(self, context, targets: np.ndarray) -> None:
        context.SetDiscreteState(self._state, self._initial(targets))

    def targets(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()[_T].copy()

    def lifting(self, context) -> bool:
        return bool(context.get_discrete_state(self._state).get_value()[_K] >= 0)

    def begin_lift(self, context, delta: float = hd.LIFT_CLOSE_DELTA, ramp_ticks: int = 1) -> None:
        """Ignore actions from now on; ramp the lift-closing joints by ``delta`` over ``ramp_ticks`` ticks
        (the first increment lands at once, the rest at the next ticks)."""
        x = context.get_discrete_state(self._state).get_value().copy()
        x[_L0] = x[_T]
        x[_K], x[_D], x[_R] = 1.0, float(delta), float(max(1, int(ramp_ticks)))
        x[_T] = self._lift_targets(x)
        context.SetDiscreteState(self._state, x)

    @staticmethod
    def _lift_targets(x: np.ndarray) -> np.ndarray:
        frac = min(x[_K] / x[_R], 1.0)
        return np.clip(x[_L0] + x[_D] * frac * hd.LIFT_CLOSE_MASK, hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value().copy()
        if x[_K] >= 0:
            if x[_K] < x[_R]:
                x[_K] += 1
                x[_T] = self._lift_targets(x)
                discrete_state.set_value(self._state, x)
            return
        if not self._action.HasValue(context):
            return
        action = check_action(self._action.Eval(context))
        if self._measured is not None:
            base, _ = split_finger_state(self._measured.Eval(context))
        else:
            base = x[_T]
        x[_T] = apply_action(base, action, self.action_scale)
        discrete_state.set_value(self._state, x)

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[_T])
