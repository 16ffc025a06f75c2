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
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from graspgf_drake import hand_description as hd
from graspgf_drake.grasps.dataset import GraspDataset
from graspgf_drake.grasps.verify import cloud_in_world, grasp_world_pose, object_rest_pose
from graspgf_drake.model_writer import SHADOW_HAND_SDF
from graspgf_drake.station import vector_to_pose
from graspgf_drake.task.episode import EpisodeSpec
from graspgf_drake.trajectories.patterns import PatternSet, load_default_patterns
from graspgf_drake.trajectories.sampling import sample_wrist_trajectory


class HandFK:
    """Fingertip positions of the hand at a wrist pose and joints (a hand-only Drake plant)."""

    def __init__(self):
        self.plant = MultibodyPlant(0.0)
        self.hand = Parser(self.plant).AddModels(str(SHADOW_HAND_SDF))[0]
        self.plant.Finalize()
        self.context = self.plant.CreateDefaultContext()
        self._idx = np.array([self.plant.GetJointByName(n, self.hand).position_start() for n in hd.FINGER_JOINTS])
        self._wrist = self.plant.GetBodyByName("rh_wrist", self.hand)
        self._tips = [self.plant.GetBodyByName(b, self.hand) for b in hd.FINGERTIP_BODIES]

    def fingertips(self, wrist_pose: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """(5, 3) fingertip points (distal link ends) in W."""
        q = self.plant.GetPositions(self.context).copy()
        q[self._idx] = hd.coupled_full_q(joints)
        X = vector_to_pose(wrist_pose)
        self.plant.SetPositions(self.context, q)
        self.plant.SetFreeBodyPose(self.context, self._wrist, X)
        pts = [self.plant.CalcPointsPositions(self.context, b.body_frame(), np.array([[0.0], [0.0], [L]]),
                                              self.plant.world_frame())[:, 0]
               for b, L in zip(self._tips, hd.FINGERTIP_LENGTHS)]
        return np.array(pts)


@dataclass
class EpisodeSampler:
    dataset: GraspDataset
    objects: dict                          # name -> ObjectAsset (those this sampler may pick)
    patterns: PatternSet = field(default_factory=load_default_patterns)
    pattern_split: str = "train"
    xy_range: float = 0.15
    mix: bool = True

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
        xy = rng.uniform(-self.xy_range, self.xy_range, size=2)
        object_pose = object_rest_pose(obj, xy=xy, yaw=float(rng.uniform(-np.pi, np.pi)))
        final = grasp_world_pose(object_pose, ds.wrist_pos[g], ds.wrist_quat[g])
        tips = self._fk.fingertips(final, ds.joints[g])
        patterns = self.patterns.split(self.pattern_split)
        traj = sample_wrist_trajectory(rng, final, tips.mean(axis=0), patterns, self.patterns.rotation_change,
                                       mix=self.mix)
        spec = EpisodeSpec(object_pose=object_pose, trajectory=traj,
                           cloud=cloud_in_world(object_pose, obj.cloud.astype(float)),
                           initial_joints=hd.open_hand(), goal_joints=ds.joints[g].copy())
        return name, g, spec
