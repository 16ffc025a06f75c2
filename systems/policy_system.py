"""Finger policies as Drake LeafSystems, and the one wiring of them used by every Diagram.

Scripted closers, the GraspGF primitive and the residual policy are plain Python objects with
``reset(info)`` and ``__call__(obs) -> action (18,)``. :class:`PolicySystem` gives each the same
observation ports; a policy that consumes the primitive action (it has a ``primitive`` attribute,
a :class:`graspgf_drake.score.primitive.PrimitivePolicy`) also gets a ``primitive_action`` input,
fed by a :class:`GraspGFPrimitive` system (a^p as an output port, the seam of the residual policy).
A policy with an ``observation_filter`` attribute (a callable ``Observation -> Observation``, e.g.
:class:`graspgf_drake.evaluation.noise.WristNoise`) has it applied in both systems, so a^p and the
policy see the same perturbed observation.
:func:`add_policy` builds that pair and connects the observation ports, so the task Diagram and the
deployment Diagram wire policies the same way.

The ``action`` output is pulled only by :class:`~systems.finger_controller.FingerTargetIntegrator`'s
tick update, and a^p only by the policy's ``action``, so each runs once per policy tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem, OutputPort

from graspgf_drake import hand_description as hd
from graspgf_drake.objects.asset import CLOUD_POINTS
from graspgf_drake.task.action import N_ACT, check_action
from graspgf_drake.task.observation import HISTORY, Observation, make_observation

OBSERVATION_PORTS = ("finger_state", "finger_targets", "wrist_pose", "wrist_history")


class FingerPolicy(Protocol):
    def reset(self, info: dict) -> None: ...

    def __call__(self, obs: Observation) -> np.ndarray: ...


def uses_primitive(policy) -> bool:
    """A policy that reads ``obs.primitive_action`` says so by carrying the primitive it needs."""
    return getattr(policy, "primitive", None) is not None


class ObservationSystem(LeafSystem):
    """The observation inputs (finger state, targets, wrist pose and history) and the episode's
    object cloud (an abstract parameter, set at reset), turned into an :class:`Observation`."""

    def __init__(self, policy_dt: float):
        super().__init__()
        self.policy_dt = policy_dt
        self.DeclareVectorInputPort("finger_state", hd.FINGER_STATE_SIZE)
        self.DeclareVectorInputPort("finger_targets", N_ACT)
        self.DeclareVectorInputPort("wrist_pose", 7)
        self.DeclareVectorInputPort("wrist_history", 7 * HISTORY)
        self._cloud = self.DeclareAbstractParameter(Value(np.zeros((CLOUD_POINTS, 3))))
        self.observation_filter = None  # Observation -> Observation (e.g. wrist pose noise), or None

    def set_cloud(self, context, cloud_W: np.ndarray) -> None:
        context.get_mutable_abstract_parameter(self._cloud).set_value(np.asarray(cloud_W, dtype=float))

    def observation(self, context) -> Observation:
        ev = lambda name: self.GetInputPort(name).Eval(context)  # noqa: E731
        step = int(round(context.get_time() / self.policy_dt))
        obs = make_observation(ev("finger_state"), ev("finger_targets"), ev("wrist_pose"), ev("wrist_history"),
                               context.get_abstract_parameter(self._cloud).get_value(), step)
        return obs if self.observation_filter is None else self.observation_filter(obs)


class GraspGFPrimitive(ObservationSystem):
    """a^p = s(J | o, b, t) of the frozen score network, on the output port ``primitive_action``."""

    def __init__(self, primitive, policy_dt: float):
        super().__init__(policy_dt)
        self.primitive = primitive
        self.calls = 0
        self.DeclareVectorOutputPort("primitive_action", N_ACT, self._calc)

    def _calc(self, context, output: BasicVector):
        self.calls += 1
        obs = self.observation(context)
        a = self.primitive(obs.joints, obs.cloud, obs.wrist_pose[:3], obs.wrist_pose[3:])
        output.SetFromVector(np.asarray(a, dtype=float).reshape(-1))


class PolicySystem(ObservationSystem):
    def __init__(self, policy: FingerPolicy, policy_dt: float):
        super().__init__(policy_dt)
        self.policy = policy
        self.calls = 0
        self._primitive = self.DeclareVectorInputPort("primitive_action", N_ACT) if uses_primitive(policy) else None
        self.DeclareVectorOutputPort("action", N_ACT, self._calc)

    def observation(self, context) -> Observation:
        obs = super().observation(context)
        if self._primitive is not None:
            obs.primitive_action = np.asarray(self._primitive.Eval(context), dtype=float).copy()
        return obs

    def _calc(self, context, output: BasicVector):
        self.calls += 1
        output.SetFromVector(check_action(self.policy(self.observation(context))))


@dataclass
class PolicyWiring:
    policy_system: PolicySystem
    primitive_system: GraspGFPrimitive | None

    @property
    def observation_systems(self) -> list[ObservationSystem]:
        return [s for s in (self.policy_system, self.primitive_system) if s is not None]

    def set_cloud(self, root_context, cloud_W: np.ndarray) -> None:
        for s in self.observation_systems:
            s.set_cloud(s.GetMyMutableContextFromRoot(root_context), cloud_W)


def add_policy(builder: DiagramBuilder, policy: FingerPolicy, policy_dt: float,
               sources: dict[str, OutputPort]) -> PolicyWiring:
    """Add ``policy`` (and its GraspGF primitive system if it uses one) to ``builder`` and connect
    the observation inputs from ``sources`` (output ports named as :data:`OBSERVATION_PORTS`).
    The caller connects ``policy_system.GetOutputPort("action")`` to whatever applies it."""
    missing = [n for n in OBSERVATION_PORTS if n not in sources]
    if missing:
        raise ValueError(f"add_policy: no source for the observation inputs {missing}")
    ps = builder.AddNamedSystem("policy", PolicySystem(policy, policy_dt))
    prim = None
    if uses_primitive(policy):
        prim = builder.AddNamedSystem("graspgf_primitive", GraspGFPrimitive(policy.primitive, policy_dt))
        builder.Connect(prim.GetOutputPort("primitive_action"), ps.GetInputPort("primitive_action"))
    wiring = PolicyWiring(ps, prim)
    for system in wiring.observation_systems:
        system.observation_filter = getattr(policy, "observation_filter", None)
        for name in OBSERVATION_PORTS:
            builder.Connect(sources[name], system.GetInputPort(name))
    return wiring
