"""Where the committed models live: the SDFormat models (``models/sdf/``, written by
:mod:`graspgf_drake.model_writer`) and the default GraspGF primitive checkpoint (``checkpoints/``)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = REPO_ROOT / "models" / "sdf"
SHADOW_HAND_SDF = MODELS_DIR / "shadow_hand.sdf"
TABLE_SDF = MODELS_DIR / "table.sdf"
UR10E_SDF = MODELS_DIR / "ur10e.sdf"
CHECKPOINTS_DIR = REPO_ROOT / "checkpoints"
#: the default GraspGF score network: the small network on all 1 592 train grasps (checkpoints/README.md
#: says how it was made and how it measured against the 508- and 803-grasp ones beside it)
PRIMITIVE_CHECKPOINT = CHECKPOINTS_DIR / "graspgf_primitive_1592.pt"

#: the committed policy each learned method runs by default (``--policy NAME`` of simulate, evaluate and
#: deploy), each the row docs/results.md reports. Every one learned for 100k agent steps in the 1/120 s RL
#: configuration whose a^p and scripted outcomes match the accurate step (scenarios/floating_wrist_rl_120_nrt.yaml),
#: the same data, seed and update size, each checkpoint's MANIFEST.md saying how: ``residual`` (GraspGF's full
#: method, from a warm start at the time-gated primitive whose teacher episodes were collected at 1/120 s, as the
#: ablations' were), ``ppo`` (PPO from scratch), ``ppo_goal`` (PPO(Goal)), ``no_scale`` (w/o a^s), ``no_residual``
#: (w/o a^r) and ``ilad`` (cloning decay 0.98). The full method from the 1/960 s-collected warm start stays in
#: checkpoints/residual_120_warm; the same two methods learned at the accurate 1/960 s step in
#: checkpoints/residual_960_warm and residual_960_ppo; the older 1/240 s set on the 508-grasp primitive in
#: checkpoints/residual/ (their MANIFEST.md).
LEARNED_CHECKPOINTS = {
    "residual": CHECKPOINTS_DIR / "residual_120_warm120" / "policy.pt",
    "residual_timed": CHECKPOINTS_DIR / "residual_120_warm120" / "policy.pt",  # the same actor, gated at tick 25
    "ppo": CHECKPOINTS_DIR / "residual_120_ppo" / "policy.pt",
    "ppo_goal": CHECKPOINTS_DIR / "residual_120_ppo_goal" / "policy.pt",
    "no_scale": CHECKPOINTS_DIR / "residual_120_no_scale" / "policy.pt",
    "no_residual": CHECKPOINTS_DIR / "residual_120_no_residual" / "policy.pt",
    "ilad": CHECKPOINTS_DIR / "residual_120_ilad_decay098" / "policy.pt",
}
