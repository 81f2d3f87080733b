"""gait_envs: planar bipeds of Celik's dissertation as Gymnasium environments.

Importing the package registers the environments with Gymnasium.
"""
from gymnasium.envs.registration import register

__version__ = "0.1.0"

register(id="Sprint20m-v0", entry_point="gait_envs.envs.sprint:SprintEnv")
register(id="MaxSpeed-v0", entry_point="gait_envs.envs.musculo:MaxSpeedEnv")
register(id="Walk-v0", entry_point="gait_envs.envs.musculo:WalkEnv")
