"""The paper's numbers (Wu et al., NeurIPS 2023; /work/shared/paper/graspgf.tex), by table label.

Different data (UniDexGrasp grasps, HandoverSim trajectories) and simulator (Isaac Gym): shown
beside ours for orientation only. The main Success / Posture comparison is a figure in the paper
(``fig: main results``) with no numbers in the text; only the numbers below are printed there.
"""

from __future__ import annotations

# Our policy names (systems.policies) -> the paper's method names.
PAPER_NAME = {
    "residual": "Ours", "primitive": "Ours w/o RL", "ppo": "PPO", "ppo_goal": "PPO (Goal)",
    "no_scale": "Ours w/o a^s", "no_residual": "Ours w/o a^r",
    "ibs": "IBS", "ilad": "ILAD",
}

# Table "table:stab": Tran (cm) and Rot, mean and std, on seen-category unseen instances and
# unseen-category instances.
STABILITY_TABLE = "table:stab"
STABILITY = {
    "seen_unseen": {
        "PPO (Goal)": ((2.621, 0.415), (0.589, 0.038)), "PPO": ((2.745, 0.168), (0.594, 0.045)),
        "IBS": ((2.653, 0.030), (0.572, 0.002)), "ILAD": ((2.443, 0.042), (0.548, 0.027)),
        "Ours": ((2.131, 0.138), (0.449, 0.020)),
    },
    "unseen_category": {
        "PPO (Goal)": ((2.537, 0.296), (0.543, 0.040)), "PPO": ((2.771, 0.254), (0.563, 0.039)),
        "IBS": ((2.596, 0.119), (0.520, 0.011)), "ILAD": ((2.534, 0.101), (0.515, 0.022)),
        "Ours": ((2.127, 0.165), (0.428, 0.029)),
    },
}

# Table "table: intent": percentages of (grasped) objects with 1/5 ... 5/5 successes, 5 seeds.
INTENT_TABLE = "table: intent"
INTENT = {
    "Ours": (13.67, 27.70, 31.41, 20.82, 6.40), "ILAD": (25.44, 32.53, 26.61, 12.53, 2.89),
    "IBS": (27.70, 34.73, 25.67, 10.29, 1.61), "PPO": (48.20, 35.49, 13.10, 3.01, 0.20),
    "PPO (Goal)": (77.04, 18.96, 3.62, 0.30, 0.08),
}

# Table "table:ablation_action": success (%) of combinations of action modules (split not stated).
ACTION_TABLE = "table:ablation_action"
ACTION_MODULES = (  # (row, our method label, paper's success %)
    ("a^p", "primitive", 19.49),
    ("a^p w/o coll", "primitive:nocoll", 55.60),
    ("a^p * a^s", "no_residual", 5.08),
    ("a^p * a^s + a^r", "residual", 56.50),
)

# Table "table: tolerance": success (%) of Ours under wrist observation noise, unseen category, seed 0.
NOISE_TABLE = "table: tolerance"
NOISE = {0.0: 56.69, 2.0: 55.24, 5.0: 44.35}

MAIN_FIGURE = "fig: main results"
