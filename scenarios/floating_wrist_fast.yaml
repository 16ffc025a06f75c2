# The RL training configuration (issue 12): the paper's task (floating_wrist.yaml) with a 1/480 s
# plant step, the wrist path played by a C++ trajectory source, and a short lift test.
# bench/bench_rollouts.py measured 2.10x the accurate configuration's agent steps/s in the same run.
# (The 1/240 s divergence under PPO's random actions was the lift's wrist path starting 2 pi away
# in yaw, fixed in Station.play_wrist_path; floating_wrist_fast_240.yaml is the 1/240 s variant.)
# Evaluation and grasp verification keep floating_wrist.yaml and the paper's full lift test.
variant: floating_wrist
time_step: 0.0020833333333333333   # 1/480 s: 16 plant steps per policy tick
policy_dt: 0.03333333333333333
wrist_command_period: 0.004166666666666667
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
task:
  # The paper's lift test with a 0.1 s settle and half the rise (0.5 m at the same 3 m/s): 0.77 s
  # instead of 1.17 s after the 50 ticks; the closing ramp and the success rule are the paper's.
  # bench/bench_lift_test.py on this scenario: success decisions vs the full test run from the same
  # saved state, episodes of datasets/grasps/{train,seen_unseen,unseen_category}.npz mixed:
  #   scripted  (--seed 0: 60, --seed 1: 30): 88/90 agree (79 both succeed, 9 both fail, 1 false pass, 1 false fail)
  #   primitive (--seed 0: 60, --seed 1: 30): 88/90 agree (22 both succeed, 66 both fail, 2 false passes)
  # Shorter rises (0.2-0.3 m) passed more objects that slip out later: 82-97 %. Timed episode by
  # episode against the full test in the same run: 1.31x the agent steps/s (lift test 0.98 s of
  # wall time per episode instead of 1.68 s) on a loaded machine, 1.11x in a quieter second run
  # (73 instead of 85 policy periods simulated: 1.16x). The rise is at most 0.5 m here, and so is
  # reward_height's term of a failed episode.
  lift:
    settle_time: 0.1
    height: 0.5
    rise_time: 0.16666666666666666
