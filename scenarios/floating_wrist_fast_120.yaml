# floating_wrist_fast_240.yaml at a 1/120 s plant step (issue 12): 4 plant steps per policy tick.
# A candidate for the RL configuration, not yet checked on 200 grasps. Measured (2026-12-17, a
# loaded 2-core machine, /tmp A/B script: 3 rounds x 4 episodes of scripted closing, 4 train objects,
# interleaved): 68.1 vs 39.7 agent steps/s at 1/240 s (1.71x), 12/12 and 12/12 successes.
# Earlier (bench_rollouts.py --verify 30, full lift test): 25/30 verified at 1/120 s, of the 24
# verified in the accurate configuration 22 pass. Run the outcome check before training on it:
#   python bench/bench_rollouts.py --configs accurate,rl-240,rl-120 --verify 200 --episodes 0
#       --verify-from datasets/grasps/{train,seen_unseen,unseen_category}.npz
variant: floating_wrist
time_step: 0.008333333333333333   # 1/120 s
policy_dt: 0.03333333333333333
wrist_command_period: 0.008333333333333333
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
task:
  lift:                          # as floating_wrist_fast.yaml
    settle_time: 0.1
    height: 0.5
    rise_time: 0.16666666666666666
