"""Settings of the residual policy and its baselines, in one picklable dataclass.

Modes (``mode``):
  ``full``         a = a^p * a^s + a^r (the paper's method; the net outputs 36 = a^s, a^r)
  ``no_scale``     a = a^p + a^r (ablation "w/o a^s"; 18 outputs)
  ``no_residual``  a = a^p * a^s (ablation "w/o a^r"; 18 outputs)
  ``ppo``          a = out (PPO from scratch; no a^p input; 18 outputs; fingertip-distance reward)
  ``ppo_goal``     a = out with the grasp's joints J* as a goal input (PPO(Goal); goal-distance reward)
  ``ilad``         a = out, observation and reward as ``ppo``; learned from demonstrations of the scripted
                   closer, then by PPO with a decaying behaviour-cloning term (the paper's ILAD baseline;
                   graspgf_drake.residual.demonstrations)

``start_step`` > 0 (ours, not the paper's): the policy acts from that tick on and the action is 0 before it,
the time-gated primitive's fixed "when" (``primitive_timed``). Trained so, the env plays the ticks before it
with a zero action (no agent decision, :class:`.env_wrappers.HoldUntilWrapper`), so PPO learns only the
"how" after the gate; the checkpoint keeps it, and every entry point runs such a policy gated.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

MODES = ("full", "no_scale", "no_residual", "ppo", "ppo_goal", "ilad")
N_ACT = 18
N_UNDER = 4
HISTORY = 5


@dataclass(frozen=True)
class NetworkConfig:
    """PointNet encoder (conv1d channels, max-pool) -> ``point_hidden``; state MLP; head MLP.

    ``actor_points`` False: the actor branch sees the state only (joints, wrist history, a^p) and the
    critic alone reads the point feature (an asymmetric actor-critic; the critic is not needed to act).
    The actor then knows the object only through a^p and cannot learn shape-specific corrections."""

    points: int = 256
    channels: tuple[int, ...] = (64, 128, 256)
    point_hidden: int = 512
    state_hidden: tuple[int, ...] = (512, 512, 512)
    head_hidden: tuple[int, ...] = (512, 512)
    log_std_init: float = math.log(0.8)
    actor_points: bool = True


#: Named network sizes. ``cpu`` is the default chosen by measurement (docs in train.py --help and
#: checkpoints/residual/MANIFEST.md); ``released`` is the released code's (for a GPU).
NETWORKS = {
    "cpu": NetworkConfig(points=256, channels=(64, 128, 256)),
    "released": NetworkConfig(points=1024, channels=(64, 128, 512, 1024)),
    # ~3x cheaper to learn than "cpu" (51 vs 158 ms per 64-minibatch on 1 thread, same run): for a fast env
    "small": NetworkConfig(points=256, channels=(32, 64, 128), point_hidden=256, state_hidden=(256, 256, 256),
                           head_hidden=(256, 256)),
    # "cpu" with an actor that does not see the object cloud (the critic does): does the residual's
    # shape-specific correction cost it on unseen categories? (docs/results/blind_actor/PLAN.md)
    "cpu_blind": NetworkConfig(points=256, channels=(64, 128, 256), actor_points=False),
    "tiny": NetworkConfig(points=64, channels=(16, 32), point_hidden=32, state_hidden=(32,), head_hidden=(32,)),
}


@dataclass(frozen=True)
class RewardConfig:
    """r_sim (every ``sim_every``-th tick): ``lambda_a * <a^p / (|a^p| + eps), dJ> / norm``.

    ``released`` (default): lambda_a 0.1, eps 1e-5, norm = action_scale * 18 (the released code);
    ``paper``: lambda_a 0.09, eps 0 (a^p / |a^p| = sign), norm 1. Terminal: success -> 1 replacing
    the tick's other terms, else ``height`` * object rise (m). Baselines: ``distance`` per tick times
    the mean fingertip-to-object distance (m, negative reward), ``goal`` per tick times the mean
    |J - J*| (rad, negative reward)."""

    sim: str = "released"
    sim_every: int = 5
    success: float = 1.0
    height: float = 0.5
    distance: float = 1.0
    goal: float = 0.1

    @property
    def lambda_a(self) -> float:
        return 0.1 if self.sim == "released" else 0.09

    @property
    def eps(self) -> float:
        return 1e-5 if self.sim == "released" else 0.0


@dataclass(frozen=True)
class ResidualConfig:
    mode: str = "full"
    network: NetworkConfig = field(default_factory=lambda: NETWORKS["cpu"])
    reward: RewardConfig = field(default_factory=RewardConfig)
    action_scale: float = 0.05
    horizon: int = 50
    init_at_primitive: bool = True   # a^s = 1, a^r = 0 at initialisation (zero last layer + offset)
    start_step: int = 0              # the first tick the policy acts (0 before: a fixed "when"); 0: every tick

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r}; expected one of {MODES}")
        if not 0 <= self.start_step < self.horizon:
            raise ValueError(f"start_step {self.start_step}: expected a tick in [0, horizon {self.horizon})")

    @property
    def uses_primitive(self) -> bool:
        return self.mode in ("full", "no_scale", "no_residual")

    @property
    def fingertip_reward(self) -> bool:
        """The PPO baseline's dense reward (fingertip-to-object distance): ``ppo`` and ``ilad``."""
        return self.mode in ("ppo", "ilad")

    @property
    def out_dim(self) -> int:
        return 2 * N_ACT if self.mode == "full" else N_ACT

    @property
    def extra_dim(self) -> int:
        """a^p (residual modes) or J* (ppo_goal) in the state; nothing for ppo and ilad."""
        return 0 if self.mode in ("ppo", "ilad") else N_ACT

    @property
    def state_dim(self) -> int:
        return N_ACT + N_UNDER + HISTORY * 7 + self.extra_dim

    @property
    def obs_dim(self) -> int:
        return self.state_dim + 3 * self.network.points

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ResidualConfig":
        net = dict(d.get("network", {}))
        for k in ("channels", "state_hidden", "head_hidden"):
            if k in net:
                net[k] = tuple(net[k])
        return cls(mode=d.get("mode", "full"), network=NetworkConfig(**net), reward=RewardConfig(**d.get("reward", {})),
                   action_scale=d.get("action_scale", 0.05), horizon=d.get("horizon", 50),
                   init_at_primitive=d.get("init_at_primitive", True), start_step=int(d.get("start_step", 0)))
