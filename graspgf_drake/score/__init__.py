"""GraspGF primitive policy: PointNet++ encoder, VP SDE, conditional score network, DSM training.

Modules: ``pointnet2`` (encoder + rigid-invariant grouping), ``sde`` (VP SDE, DSM loss),
``score_net`` (ScoreNet; variants ``small`` and ``released``), ``primitive`` (a^p for the residual policy), ``sampling`` (grasp samplers),
``checkpoint`` (checkpoint files), ``train`` (CLI), ``synthetic`` (toy data sets for tests).
"""

from graspgf_drake.score.checkpoint import CheckpointError, load_score_model
from graspgf_drake.score.primitive import PRIMITIVE_T, PrimitivePolicy, primitive_action, score_to_action
from graspgf_drake.score.sampling import sample_joints
from graspgf_drake.score.score_net import ARCHS, ScoreNet, ScoreNetConfig, arch_config
from graspgf_drake.score.sde import VPSDE, dsm_loss

__all__ = ["CheckpointError", "load_score_model", "PRIMITIVE_T", "PrimitivePolicy", "primitive_action",
           "score_to_action", "sample_joints", "ARCHS", "arch_config", "ScoreNet", "ScoreNetConfig", "VPSDE", "dsm_loss"]
