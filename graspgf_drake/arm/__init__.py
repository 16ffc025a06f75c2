"""The UR10e arm that carries the ShadowHand.

* :mod:`.ur10e_description` - DH table, limits, masses, the SDF writer, ``add_ur10e`` (numpy only at import);
* :mod:`.kinematics` - arm-only IK plant and ``solve_wrist_ik`` for an episode's start configuration;
* :mod:`.wrist_tracking` - ``WristDifferentialIK``, the Drake system that makes the arm follow a wrist pose;
* :mod:`.pose` - 7-vector pose <-> RigidTransform.
"""
