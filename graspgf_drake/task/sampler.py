"""Samples episodes as in the paper's appendix and its released code: object, grasp, placement, wrist path.

Per episode (settings in :class:`graspgf_drake.task.config.TaskConfig`): pick an object and one of
its verified grasps (``grasp_choice: farthest``: the grasp farthest from the last one used for that
object in the 25-D space [normalised joints, wrist position and quaternion (x, y, z, w) in the
object frame], squared Euclidean; if that one was used already, a random one and the history is
cleared; the first is random), place the object at an x/y offset U(-xy_range, xy_range) in its
resting pose (no yaw by default), take the grasp's wrist pose (moved with the object) as the final
wrist pose, and let :func:`graspgf_drake.trajectories.sampling.sample_wrist_trajectory` build the
approach from 0.15-0.2 m back along the fingertip-centre-to-wrist direction. The final pose is
graspable by construction: it is a verified grasp.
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
from graspgf_drake.trajectories.sampling import fit_rotation_gamma, sample_wrist_trajectory


def grasp_features(dataset: GraspDataset, indices) -> np.ndarray:
    """The released code's 25-D grasp vector: normalised joints (18), wrist position (3) and
    quaternion in x, y, z, w order (4), both in the object frame."""
    idx = np.asarray(indices, dtype=int)
    q = dataset.wrist_quat[idx]
    return np.concatenate([hd.normalise_joints(dataset.joints[idx]), dataset.wrist_pos[idx],
                           q[:, [1, 2, 3, 0]]], axis=1)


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
        self._gamma = (fit_rotation_gamma(self.patterns.rotation_change)
                       if self.task.rotation_offset == "gamma_euler" else None)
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
        """The next grasp of ``name`` by the task's ``grasp_choice`` (see the module docstring)."""
        idx = [int(i) for i in self.dataset.grasps_of(name)]
        used = self._history.setdefault(name, set())
        last = self._last.get(name)
        if self.task.grasp_choice == "farthest":
            if last is None:
                g = int(rng.choice(idx))
            else:
                d = np.sum((grasp_features(self.dataset, idx) - grasp_features(self.dataset, [last])) ** 2, axis=1)
                g = idx[int(np.argmax(d))]
                if g in used:
                    g = int(rng.choice(idx))
                    used.clear()
        else:
            free = [i for i in idx if i not in used]
            if not free:
                used.clear()
                free = list(idx)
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
                                       mix=self.mix, rotation_gamma=self._gamma)
        initial = hd.open_hand() if self.task.initial_joints == "open_hand" else np.clip(
            np.zeros(len(hd.ACTUATED_JOINTS)), hd.ACTUATED_LOWER, hd.ACTUATED_UPPER)
        spec = EpisodeSpec(object_pose=object_pose, trajectory=traj,
                           cloud=cloud_in_world(object_pose, obj.cloud.astype(float)),
                           initial_joints=initial, goal_joints=ds.joints[g].copy())
        return name, g, spec
