# The real system: the ShadowHand on a UR10e whose joints follow the wrist through differential IK.
# Differences from the paper's task that the arm forces (docs/paper_fidelity.md):
variant: ur10e
time_step: 0.001
# The deployment's 5 ms control period must divide the policy period, so the arm runs 25 ms ticks.
policy_dt: 0.025
contact_model: point
discrete_contact_approximation: sap
arm_base_pose: [0.0, -0.75, 0.0, 0.0, 0.0, 1.5707963267948966]
diff_ik_period: 0.005
# Deployment adds actions to the previous targets (a zero action holds the fingers on the robot;
# systems/deploy_diagram.py), so the targets run ahead of the fingers in contact: soft finger gains.
finger_kp: 4.0
finger_kd: 0.08
task:
  xy_range: 0.15            # inside the arm's reach from its base 0.75 m behind the table
  lift:                     # a 1 m rise at 3 m/s is beyond the arm: 0.2 m, minimum jerk
    height: 0.2
    rise_time: 0.75
    rise_profile: min_jerk
    hold_time: 0.25
