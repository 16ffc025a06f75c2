"""Fingertip positions of the ShadowHand at a wrist pose and joints, from its SDF (a hand-only Drake plant).

Used to aim a sampled approach at the grasp's fingertip centre (task sampling, hardware simulator).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from graspgf_drake import hand_description as hd
from graspgf_drake.model_paths import SHADOW_HAND_SDF
from graspgf_drake.poses import vector_to_pose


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
