# The RL training configuration (issue 12): the paper's task (floating_wrist.yaml) with a 1/240 s
# plant step and the wrist path played by a C++ trajectory source. bench/bench_rollouts.py measured
# 4.35x the accurate configuration's agent steps/s in the same run; 30 grasps verified in the
# accurate configuration all passed here (27/30 vs 24/30 overall). Evaluation and grasp
# verification keep floating_wrist.yaml.
variant: floating_wrist
time_step: 0.004166666666666667    # 1/240 s: 8 plant steps per policy tick
policy_dt: 0.03333333333333333
wrist_command_period: 0.004166666666666667
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
