"""The residual policy of GraspGF (paper, "Residual Policy"): PPO learns a^s and a^r on top of the
frozen primitive a^p, a = clip(a^p * a^s + a^r, -1, 1).

Modules: :mod:`.config` (modes, network sizes, reward weights), :mod:`.network` (the PointNet
actor-critic), :mod:`.composition` (the action rule), :mod:`.rewards` (r_sim, r_h, success and the
baselines' terms), :mod:`.observation` (the policy's input vector, batched), :mod:`.sb3_policy` (the
Stable-Baselines3 policy), :mod:`.vec_env` (the VecEnv wrapper that batches a^p over the workers),
:mod:`.callbacks` and :mod:`.train` (the CLI, ``python -m graspgf_drake.residual.train``).
"""
