"""Samples episodes as in the paper's appendix: object, grasp, placement, human-like wrist path.

Per episode: pick an object and one of its verified grasps (a different one from the last grasp
used for that object; when all were used, the history is cleared), place the object at a random
x/y offset on the table, take the grasp's wrist pose (moved with the object) as the final wrist
pose, and let :func:`graspgf_drake.trajectories.sampling.sample_wrist_trajectory` build the approach
from 0.15-0.2 m back along the fingertip-centre-to-wrist direction. The final pose is graspable by
construction: it is a verified grasp.

The paper offsets objects by up to +-0.5 m in Isaac Gym's open floor; our table and the UR10e's
workspace are smaller, so the default offset range is +-0.15 m (``xy_range``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.dataset import GraspDataset
from graspgf_drake.hand_fk import HandFK
from graspgf_drake.poses import cloud_in_world, grasp_world_pose, object_rest_pose
from graspgf_drake.task.config import TaskConfig
from graspgf_drake.task.spec import EpisodeSpec
from graspgf_drake.trajectories.patterns import PatternSet, load_default_patterns
from graspgf_drake.trajectories.sampling import sample_wrist_trajectory


@dataclass
class EpisodeSampler:
    dataset: GraspDataset
    objects: dict                          # name -> ObjectAsset (those this sampler may pick)
    patterns: PatternSet = field(default_factory=load_default_patterns)
    pattern_split: str = "train"
    mix: bool = True
    task: TaskConfig = field(default_factory=TaskConfig)

    def __post_init__(self):
        self._fk = HandFK()
        self._history: dict[str, set] = {}
        self._last: dict[str, int] = {}
        self._names = [n for n in self.objects if len(self.dataset.grasps_of(n))]
        if not self._names:
            raise ValueError("EpisodeSampler: none of the given objects has a grasp in the data set")

    @property
    def object_names(self) -> list[str]:
        return list(self._names)

    def reset_history(self) -> None:
        self._history.clear()
        self._last.clear()

    def pick_grasp(self, rng: np.random.Generator, name: str) -> int:
        idx = self.dataset.grasps_of(name)
        used = self._history.setdefault(name, set())
        free = [int(i) for i in idx if int(i) not in used]
        if not free:
            used.clear()
            free = [int(i) for i in idx]
        last = self._last.get(name)
        if last is not None and len(free) > 1 and last in free:
            free.remove(last)
        g = int(rng.choice(free))
        used.add(g)
        self._last[name] = g
        return g

    def sample(self, rng: np.random.Generator, name: str | None = None) -> tuple[str, int, EpisodeSpec]:
        name = name or str(rng.choice(self._names))
        obj = self.objects[name]
        g = self.pick_grasp(rng, name)
        ds = self.dataset
        r = self.task.xy_range
        xy = rng.uniform(-r, r, size=2)
        yaw = float(rng.uniform(-np.pi, np.pi)) if self.task.random_yaw else 0.0
        object_pose = object_rest_pose(obj, xy=xy, yaw=yaw)
        final = grasp_world_pose(object_pose, ds.wrist_pos[g], ds.wrist_quat[g])
        tips = self._fk.fingertips(final, ds.joints[g])
        patterns = self.patterns.split(self.pattern_split)
        traj = sample_wrist_trajectory(rng, final, tips.mean(axis=0), patterns, self.patterns.rotation_change,
                                       mix=self.mix)
        spec = EpisodeSpec(object_pose=object_pose, trajectory=traj,
                           cloud=cloud_in_world(object_pose, obj.cloud.astype(float)),
                           initial_joints=hd.open_hand(), goal_joints=ds.joints[g].copy())
        return name, g, spec
