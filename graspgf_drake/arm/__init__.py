"""The UR10e arm that carries the ShadowHand (descriptions and kinematics; no Drake systems).

* :mod:`.ur10e_description` - DH table, limits, masses, the SDF writer, ``add_ur10e`` (numpy only at import);
* :mod:`.kinematics` - arm-only IK plant and ``solve_wrist_ik`` for an episode's start configuration.

The Drake system that makes the arm follow a wrist pose is ``systems.wrist_tracking.WristDifferentialIK``.
"""
