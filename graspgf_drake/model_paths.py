"""Where the committed models live: the SDFormat models (``models/sdf/``, written by
:mod:`graspgf_drake.model_writer`) and the default GraspGF primitive checkpoint (``checkpoints/``)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = REPO_ROOT / "models" / "sdf"
SHADOW_HAND_SDF = MODELS_DIR / "shadow_hand.sdf"
TABLE_SDF = MODELS_DIR / "table.sdf"
UR10E_SDF = MODELS_DIR / "ur10e.sdf"
#: the default GraspGF score network: the small network on all 1 592 train grasps (checkpoints/README.md
#: says how it was made and how it measured against the 508- and 803-grasp ones beside it)
PRIMITIVE_CHECKPOINT = REPO_ROOT / "checkpoints" / "graspgf_primitive_1592.pt"
