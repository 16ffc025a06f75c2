"""The human-assisting grasping task: observations, episodes, metrics and the gymnasium environment."""
