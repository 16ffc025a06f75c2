# The real system: the ShadowHand on a UR10e whose joints follow the wrist through differential IK.
variant: ur10e
time_step: 0.001
contact_model: point
discrete_contact_approximation: sap
policy_dt: 0.025
arm_base_pose: [0.0, -0.75, 0.0, 0.0, 0.0, 1.5707963267948966]
diff_ik_period: 0.005
