# The RL configuration at a 1/120 s plant step (issue 12): SAP's near-rigid threshold 0.35 (Drake's default
# 1.0), the wrist path on Drake's C++ trajectory source, the paper's full lift test. Measured at 1/120 s and
# 0.35 with the wrist converted in Python (docs/results/nrt120_0.35*), paired with the accurate 1/960 s step
# on the 160 episodes of docs/results.md: a^p 20.0 % against 19.4 % (14 / 15), scripted 72.5 % against
# 71.2 % (10 / 12), the full method 34.4 % against 30.0 % (11 / 18, p 0.26), the time-gated primitive 38.1 %
# against 31.2 % (10 / 21, p 0.07). bench/bench_rollouts.py's step-8ms-nrt: 187 agent steps/s, 7.85x the
# accurate configuration in the same run. Grasp verification of the 201 grasps of docs/rollout_speed.md:
# 174 / 201 (87 %) against accurate 179 / 201 ([84, 93] %), transfer 163 / 179. Evaluation keeps
# floating_wrist.yaml (the time-gated primitive is easier here).
variant: floating_wrist
time_step: 0.008333333333333333    # 1/120 s: 4 plant steps per policy tick (the released code's)
policy_dt: 0.03333333333333333
wrist_command_period: 0.008333333333333333
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
sap_near_rigid_threshold: 0.35
friction: 3.0
object_mass: 0.1
