"""What an evaluation runs: methods, episode keys, and the episode of a key (the paper's protocol).

Appendix "Evaluations": several seeds; per seed every object is visited ``rounds`` times with a
different grasp as the target each time (round r uses the object's grasp r mod n); test trajectory
patterns without mixing noise; the same trajectories for every method at the same seed. Here each
episode's random stream comes from (seed, split, object, round) alone, so the episode (placement,
yaw, trajectory, target grasp) does not depend on the method, on the other episodes, on the order
they run in or on the worker that runs them.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass

import numpy as np

from graspgf_drake.task.sampler import EpisodeSampler

SPLITS = ("train", "seen_unseen", "unseen_category")
NOISE_LEVELS = (0.0, 2.0, 5.0)  # deg and cm of wrist observation noise (paper: 0, 2 deg/2 cm, 5 deg/5 cm)
_METHOD = re.compile(r"^(?P<policy>[A-Za-z0-9_\-]+)(?P<nocoll>:nocoll)?(?:@noise(?P<noise>[0-9.]+))?$")


@dataclass(frozen=True, order=True)
class Method:
    """A policy (a name registered in ``systems.policies``) and how it is run."""

    policy: str
    collision: bool = True   # False: hand-object collision off until the lift test ("a^p w/o coll")
    noise: float = 0.0       # wrist observation noise, deg and cm

    @property
    def label(self) -> str:
        return (self.policy + ("" if self.collision else ":nocoll")
                + (f"@noise{self.noise:g}" if self.noise else ""))

    @classmethod
    def parse(cls, text: str) -> "Method":
        """``NAME``, ``NAME:nocoll`` (collision off during the approach), ``NAME@noise2`` (2 deg / 2 cm)."""
        m = _METHOD.match(text.strip())
        if not m:
            raise ValueError(f"method {text!r}: expected NAME, NAME:nocoll or NAME@noiseX (e.g. primitive:nocoll)")
        return cls(m["policy"], collision=m["nocoll"] is None, noise=float(m["noise"] or 0.0))

    def with_noise(self, noise: float) -> "Method":
        return Method(self.policy, self.collision, float(noise))


@dataclass(frozen=True, order=True)
class EpisodeKey:
    method: str
    split: str
    seed: int
    object: str
    round: int

    @property
    def id(self) -> str:
        return f"{self.method}|{self.split}|{self.seed}|{self.object}|{self.round}"

    @classmethod
    def from_record(cls, r: dict) -> "EpisodeKey":
        return cls(r["method"], r["split"], int(r["seed"]), r["object"], int(r["round"]))


def _crc(text: str) -> int:
    return zlib.crc32(text.encode())


def episode_entropy(seed: int, split: str, name: str, round_: int, *extra: int) -> list[int]:
    """The SeedSequence entropy of one episode (stable across processes: no salted str hash)."""
    return [int(seed), _crc(split), _crc(name), int(round_), *extra]


def episode_rng(seed: int, split: str, name: str, round_: int) -> np.random.Generator:
    return np.random.default_rng(episode_entropy(seed, split, name, round_))


def noise_entropy(seed: int, split: str, name: str, round_: int) -> list[int]:
    """The observation noise's stream: the same for every method and noise level (scaled by it)."""
    return episode_entropy(seed, split, name, round_, 1)


def plan(methods: list[Method], splits: dict[str, list[str]], seeds: list[int], rounds: int) -> list[EpisodeKey]:
    """Every episode of the evaluation, in a fixed order (method, split, seed, object, round)."""
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    return [EpisodeKey(m.label, split, int(s), name, r)
            for m in methods for split, names in splits.items() for s in seeds for name in names
            for r in range(rounds)]


class RoundSampler(EpisodeSampler):
    """:class:`EpisodeSampler` whose target grasp is fixed by the round (grasp r mod n of the object)
    instead of the sampler's random no-repeat choice; placement and trajectory are sampled as usual."""

    def __post_init__(self):
        super().__post_init__()
        self._round = 0

    def pick_grasp(self, rng: np.random.Generator, name: str) -> int:
        idx = self.dataset.grasps_of(name)
        return int(idx[self._round % len(idx)])

    def episode(self, seed: int, split: str, name: str, round_: int):
        """(grasp index, EpisodeSpec) of one episode; a function of its arguments only."""
        self._round = int(round_)
        _, g, spec = self.sample(episode_rng(seed, split, name, round_), name)
        return g, spec
