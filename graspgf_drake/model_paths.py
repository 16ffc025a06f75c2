"""Where the committed models live: the SDFormat models (``models/sdf/``, written by
:mod:`graspgf_drake.model_writer`) and the default GraspGF primitive checkpoint (``checkpoints/``)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = REPO_ROOT / "models" / "sdf"
SHADOW_HAND_SDF = MODELS_DIR / "shadow_hand.sdf"
TABLE_SDF = MODELS_DIR / "table.sdf"
UR10E_SDF = MODELS_DIR / "ur10e.sdf"
#: the committed GraspGF score network (checkpoints/README.md says how it was made)
PRIMITIVE_CHECKPOINT = REPO_ROOT / "checkpoints" / "graspgf_primitive.pt"
