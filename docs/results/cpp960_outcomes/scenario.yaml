variant: floating_wrist
time_step: 0.0010416666666666667
policy_dt: 0.03333333333333333
wrist_playback: joint_trajectory
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
