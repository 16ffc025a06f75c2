# The issue-12 outcome check's "1/240 s, full lift test" configuration (docs/rollout_speed.md):
# scenarios/floating_wrist_fast_240.yaml without its task.lift block, i.e. the 1/240 s plant step and
# the C++ wrist path with the paper's full lift test. Used as
#   python -m graspgf_drake.evaluate --policies scripted primitive ... --scenario THIS_FILE
variant: floating_wrist
time_step: 0.004166666666666667   # 1/240 s: 8 plant steps per policy tick
policy_dt: 0.03333333333333333
wrist_command_period: 0.004166666666666667
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
