# The RL configuration at the accurate plant step (issues 12 and 17): floating_wrist.yaml's 1/960 s
# plant, with the two levers that measured outcome-neutral on the same 160 episodes
# (docs/rollout_speed.md):
#   - the wrist path played from Drake's C++ trajectory source (no Python on the per-step path):
#     scripted 71.2 -> 73.8 % (1 / 5 discordant, p 0.22), a^p 18.8 -> 20.6 % (4 / 7, p 0.55), 1.13x;
#   - the short lift test (as floating_wrist_fast.yaml): against the full test at 1/240 s,
#     1 / 4 and 3 / 5 discordant episodes (scripted / a^p), ~1.1x.
# The coarser steps (1/480 s and up) change outcomes (a^p +11 to +22 points) and policies trained
# there did not transfer (docs/results/learned_accurate), hence this file. Evaluation keeps the full
# lift test of floating_wrist.yaml.
variant: floating_wrist
time_step: 0.0010416666666666667   # 1/960 s: 32 plant steps per policy tick
policy_dt: 0.03333333333333333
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
