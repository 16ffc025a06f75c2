# The RL training configuration (issue 12): the paper's task (floating_wrist.yaml) with a 1/480 s
# plant step and the wrist path played by a C++ trajectory source. bench/bench_rollouts.py measured
# 2.10x the accurate configuration's agent steps/s in the same run (1/240 s: 4.35x, and 30 grasps
# verified in the accurate configuration all passed there, but under PPO's random exploration
# actions a 1/240 s plant diverged to NaN within the first iterations, so training uses 1/480 s).
# Evaluation and grasp verification keep floating_wrist.yaml.
variant: floating_wrist
time_step: 0.0020833333333333333   # 1/480 s: 16 plant steps per policy tick
policy_dt: 0.03333333333333333
wrist_command_period: 0.004166666666666667
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
