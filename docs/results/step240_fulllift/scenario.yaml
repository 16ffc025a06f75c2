# floating_wrist_fast.yaml (the RL configuration, its short lift test included) at a 1/240 s plant
# step (issue 12). Before the fix in Station.play_wrist_path (the lift's wrist path started 2 pi
# away in yaw and whipped the hand a full turn) random actions diverged this plant to NaN in the
# lift's closing ramp: the object, spun to 300-600 rad/s. Measured (bench/bench_rollouts.py,
# configurations step-2ms = 1/480 s and step-4ms = 1/240 s, paper's full lift test):
#   --random 60 --objects 12, before the fix: diverged 2/60 at 1/480 s, 1/60 at 1/240 s;
#                             after: 0/60 and 0/60 (scratch run: 4/90 -> 0/90 at 1/240 s);
#                             agent steps/s 1/240 s vs 1/480 s under random actions: 1.86x
#   --verify 30, grasps of train.npz: accurate (1/960 s) 25/30 (83%, 95% [66%, 93%]),
#                             1/480 s 24/30 (transfer 23/25), 1/240 s 26/30 (transfer 22/25);
#                             agent steps/s (scripted): accurate 1.00, 1/480 s 2.43x, 1/240 s 4.84x
# Not yet run under PPO: train on it once before making it the RL default.
variant: floating_wrist
time_step: 0.004166666666666667   # 1/240 s: 8 plant steps per policy tick
policy_dt: 0.03333333333333333
wrist_command_period: 0.004166666666666667
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
