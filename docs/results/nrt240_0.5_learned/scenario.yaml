# The paper's task (floating_wrist.yaml, the full lift test) at a 1/240 s plant step, 4x coarser than the
# accurate 1/960 s, with SAP's near-rigid threshold at 0.5 instead of Drake's 1.0. At 1/240 s and 1.0 the
# contacts are softer and a^p knocks the objects less (a^p 29.4 % against 19.4 % accurate on the same 160
# episodes, 9 / 25 discordant, p 0.01); at 0.5 a^p 19.4 % (11 / 11) and scripted 73.8 % against 71.2 %
# (7 / 11, p 0.48), the full method 30.0 / 30.0 % (12 / 12); but the time-gated primitive 38.8 % against
# 31.2 % (2 / 14, p 0.004); 0.25 and 0.1 overshoot (a^p 11.9 % and 5.6 %). docs/rollout_speed.md has the
# tables. Evaluation keeps floating_wrist.yaml.
variant: floating_wrist
time_step: 0.004166666666666667    # 1/240 s: 8 plant steps per policy tick
policy_dt: 0.03333333333333333     # 1/30 s: the released code's 4 x 1/120 s per action
contact_model: point
discrete_contact_approximation: sap
sap_near_rigid_threshold: 0.5
friction: 3.0
object_mass: 0.1
