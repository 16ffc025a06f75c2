# The paper's training set-up: the wrist pose is driven along the trajectory by 6 PD base joints.
variant: floating_wrist
time_step: 0.001
contact_model: point
discrete_contact_approximation: sap
policy_dt: 0.025
