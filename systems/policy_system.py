"""Wraps any finger policy (a callable Observation -> action) as a Drake LeafSystem.

Scripted closers, the GraspGF primitive and the residual policy are plain Python objects with
``reset(info)`` and ``__call__(obs) -> action (18,)``; this adapter gives each the same ports, so
one Diagram serves RL rollouts, the demo and the LCM deployment. Its ``action`` output is pulled
only by :class:`~systems.finger_controller.FingerTargetIntegrator`'s tick update, so the policy runs
once per policy tick.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, LeafSystem

from graspgf_drake.task.observation import HISTORY, Observation, make_observation
from graspgf_drake import hand_description as hd
from graspgf_drake.objects.asset import CLOUD_POINTS
from graspgf_drake.task.action import N_ACT, check_action


class FingerPolicy(Protocol):
    def reset(self, info: dict) -> None: ...

    def __call__(self, obs: Observation) -> np.ndarray: ...


class PolicySystem(LeafSystem):
    def __init__(self, policy: FingerPolicy, policy_dt: float):
        super().__init__()
        self.policy = policy
        self.policy_dt = policy_dt
        self.calls = 0
        self.DeclareVectorInputPort("finger_state", hd.FINGER_STATE_SIZE)
        self.DeclareVectorInputPort("finger_targets", N_ACT)
        self.DeclareVectorInputPort("wrist_pose", 7)
        self.DeclareVectorInputPort("wrist_history", 7 * HISTORY)
        self._cloud = self.DeclareAbstractParameter(Value(np.zeros((CLOUD_POINTS, 3))))
        self.DeclareVectorOutputPort("action", N_ACT, self._calc)

    def set_cloud(self, context, cloud_W: np.ndarray) -> None:
        context.get_mutable_abstract_parameter(self._cloud).set_value(np.asarray(cloud_W, dtype=float))

    def observation(self, context) -> Observation:
        ev = lambda name: self.GetInputPort(name).Eval(context)  # noqa: E731
        step = int(round(context.get_time() / self.policy_dt))
        return make_observation(ev("finger_state"), ev("finger_targets"), ev("wrist_pose"), ev("wrist_history"),
                                context.get_abstract_parameter(self._cloud).get_value(), step)

    def _calc(self, context, output: BasicVector):
        self.calls += 1
        output.SetFromVector(check_action(self.policy(self.observation(context))))
