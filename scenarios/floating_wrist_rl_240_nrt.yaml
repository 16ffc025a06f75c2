# The RL configuration at a 1/240 s plant step (issues 12 and 17): floating_wrist_240_nrt.yaml (SAP's
# near-rigid threshold 0.5, which kept a^p's and scripted's outcomes of the accurate 1/960 s step on 160
# paired episodes, the full method's too, and the grasp verification pass rate inside its interval, not the
# time-gated primitive's, +7.5 points; docs/rollout_speed.md) with
# the wrist path played from Drake's C++ trajectory source (outcome-neutral at 1/960 s), the paper's
# full lift test kept. bench/bench_rollouts.py's step-4ms-nrt: ~5x the accurate configuration's agent steps/s.
variant: floating_wrist
time_step: 0.004166666666666667    # 1/240 s: 8 plant steps per policy tick
policy_dt: 0.03333333333333333
wrist_command_period: 0.004166666666666667
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
sap_near_rigid_threshold: 0.5
friction: 3.0
object_mass: 0.1
