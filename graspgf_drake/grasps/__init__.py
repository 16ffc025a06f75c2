"""Grasp synthesis for the ShadowHand: torch kinematics, grasp energy, annealed optimisation."""
