"""MJCF model files of the bipeds (installed as gait_envs.assets)."""
