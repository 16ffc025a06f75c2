# The paper's task as its released code runs it (docs/paper_fidelity.md): the wrist driven along the
# human-like trajectory by 6 PD base joints; every task setting at its default (Scenario.task).
variant: floating_wrist
time_step: 0.008333333333333333   # 1/120 s
policy_dt: 0.03333333333333333     # 1/30 s: the released code's 4 x 1/120 s per action
contact_model: point
discrete_contact_approximation: sap
friction: 3.0
object_mass: 0.1
sap_near_rigid_threshold: 0.35
wrist_command_period: 0.008333333333333333
